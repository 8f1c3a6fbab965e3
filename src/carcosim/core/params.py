"""Validated parameter sets of the car-like robot, its planner and its controller.

Standard library only: this module is bundled into the FMUs, which run on a bare Python.
Every dataclass is frozen and validated on construction; a bad value raises
:class:`InvalidParameter`, whose message names the parameter and the value.
Defaults are the paper's Table 1 and the project's documented choices (docs/equations.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

from .errors import InvalidParameter
from .planner import check_path

__all__ = [
    "InvalidParameter",
    "Domain",
    "check_kind",
    "check_parameter",
    "PLANT_DOMAINS",
    "PLANT_INITIAL_DEPENDENCIES",
    "CONTROLLER_DOMAINS",
    "Perturbation",
    "ActuatorDisturbance",
    "PlantParams",
    "PathParams",
    "ControllerParams",
    "is_hurwitz_cubic",
    "is_hurwitz_quadratic",
    "PLANT_VARIABLES",
    "CONTROLLER_VARIABLES",
    "PLANT_INPUT_VARIABLES",
    "PLANT_OUTPUT_VARIABLES",
    "CONTROLLER_INPUT_VARIABLES",
    "CONTROLLER_OUTPUT_VARIABLES",
    "plant_params_from_values",
    "plant_params_to_values",
    "controller_params_from_values",
    "controller_params_to_values",
]

HALF_PI = 0.5 * math.pi


def check_kind(kind: str, name: str, value) -> None:
    """Refuse a value that is not of the FMI type ``kind``: a finite real ("Real"; NaN and +-inf refused), an
    integer in fmi2Integer's range ("Integer"; a bool refused), a bool ("Boolean").

    Parameters
    ----------
    kind : str
        "Real", "Integer" or "Boolean".
    name : str
        The parameter, for the message.
    value : object
        The value.

    Raises
    ------
    InvalidParameter
        Naming ``name`` and the value.
    """
    if kind == "Real":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InvalidParameter(name, value, "must be a real number")
        if not math.isfinite(value):
            raise InvalidParameter(name, value, "must be finite")
    elif kind == "Boolean":
        if not isinstance(value, bool):
            raise InvalidParameter(name, value, "must be a boolean")
    elif kind == "Integer":
        if isinstance(value, bool) or not isinstance(value, int):
            raise InvalidParameter(name, value, "must be an integer")
        if not INT32_MIN <= value <= INT32_MAX:
            raise InvalidParameter(name, value, f"must lie in the range of a 32-bit integer [{INT32_MIN}, {INT32_MAX}]")


_KIND_OF_FIELD_TYPE = {"float": "Real", float: "Real", "bool": "Boolean", bool: "Boolean", "int": "Integer",
                       int: "Integer"}


def _finite(prefix: str, obj) -> None:
    """Refuse any non-finite float field (NaN, +-inf) and any bool/number of the wrong kind."""
    for f in fields(obj):
        kind = _KIND_OF_FIELD_TYPE.get(f.type)
        if kind is not None:
            check_kind(kind, prefix + f.name, getattr(obj, f.name))


@dataclass(frozen=True)
class Domain:
    """The interval a parameter must lie in; ``None`` leaves an end unbounded, ``*_open`` excludes it.

    ``reason`` is the message of a value outside it. :attr:`fmi_min` and :attr:`fmi_max` are the inclusive bounds
    the model descriptions declare (an open end as the nearest double inside it), so an importer refuses exactly
    the values this check refuses.
    """

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    reason: str = ""

    def check(self, name: str, value) -> None:
        """Raise :class:`InvalidParameter` naming ``name`` when ``value`` lies outside the interval."""
        ok = ((self.lo is None or (value > self.lo if self.lo_open else value >= self.lo))
              and (self.hi is None or (value < self.hi if self.hi_open else value <= self.hi)))
        if not ok:
            raise InvalidParameter(name, value, self.reason)

    @property
    def fmi_min(self):
        if self.lo is None:
            return None
        return math.nextafter(self.lo, math.inf) if self.lo_open else self.lo

    @property
    def fmi_max(self):
        if self.hi is None:
            return None
        return math.nextafter(self.hi, -math.inf) if self.hi_open else self.hi


INT32_MIN, INT32_MAX = -2**31, 2**31 - 1
MAX_SUBSTEPS = 10000
POSITIVE = Domain(lo=0.0, lo_open=True, reason="must be > 0")
NONNEGATIVE = Domain(lo=0.0, reason="must be >= 0")
OPEN_HALF_PI = Domain(-HALF_PI, HALF_PI, True, True, "must lie in (-pi/2, pi/2) rad")
SUBSTEPS = Domain(1, MAX_SUBSTEPS, reason=f"must lie in [1, {MAX_SUBSTEPS}]")
STEERING_STOP = Domain(0.0, HALF_PI, False, True, "must lie in [0, pi/2) rad (0: no steering stop)")
STEERING_BOUND = Domain(0.0, HALF_PI, True, False, "must lie in (0, pi/2] rad")
HEADING_BOUND = Domain(0.0, math.pi, True, False, "must lie in (0, pi] rad")


def is_hurwitz_cubic(a: float, b: float, c: float) -> bool:
    """True when ``p^3 + a p^2 + b p + c`` has all roots in the open left half-plane (Routh-Hurwitz).

    Parameters
    ----------
    a, b, c : float
        The coefficients of ``p^3 + a p^2 + b p + c``.

    Returns
    -------
    bool
        All roots in the open left half-plane.
    """
    return a > 0.0 and b > 0.0 and c > 0.0 and a * b > c


def is_hurwitz_quadratic(a: float, b: float) -> bool:
    """True when ``p^2 + a p + b`` has both roots in the open left half-plane.

    Parameters
    ----------
    a, b : float
        The coefficients of ``p^2 + a p + b``.

    Returns
    -------
    bool
        Both roots in the open left half-plane.
    """
    return a > 0.0 and b > 0.0


@dataclass(frozen=True)
class Perturbation:
    """Additive perturbation ``P(q, t)`` of (4), in the form of the paper's (36).

    ``P1 = a1 sin(f1 t + ph1) sin(theta) cos(theta)``, ``P2 = a2 cos(f2 t + ph2) cos(theta) sin(theta)``,
    ``P3 = a3 sin(f3 t + ph3)``, ``P4 = a4 sin(f4 t + ph4)``; amplitudes in m/s, m/s, rad/s, rad/s,
    frequencies in rad/s, phases in rad. ``enabled`` switches all of it, ``on1..on4`` each component.
    """

    enabled: bool = True
    on1: bool = True
    on2: bool = True
    on3: bool = True
    on4: bool = True
    a1: float = 1.5
    f1: float = 5.0
    ph1: float = 0.0
    a2: float = 1.5
    f2: float = 5.0
    ph2: float = 0.0
    a3: float = 0.1
    f3: float = 20.0
    ph3: float = 0.0
    a4: float = 0.01
    f4: float = 10.0
    ph4: float = 0.0

    def __post_init__(self):
        _finite("perturbation.", self)


@dataclass(frozen=True)
class ActuatorDisturbance:
    """The matched disturbance ``delta(t)`` on the inputs, ``dq/dt = g(q) (u + delta) + ...`` (not in the paper).

    ``delta1 = a_u1 sin(f_u1 t + ph_u1)`` in m/s is added to the speed u1, ``delta2 = a_u2 sin(f_u2 t + ph_u2)`` in
    rad/s to the steering rate u2. It enters through the input channels, so ISMC's discontinuous term can cancel
    it (docs/equations.md). Amplitudes 0 (the default) switch it off.
    """

    a_u1: float = 0.0
    f_u1: float = 3.0
    ph_u1: float = 0.0
    a_u2: float = 0.0
    f_u2: float = 5.0
    ph_u2: float = 0.0

    def __post_init__(self):
        _finite("plant.", self)


@dataclass(frozen=True)
class PlantParams:
    """The perturbed kinematic car (4): wheelbase, initial pose, perturbation, RK4 sub-steps per step, the matched
    disturbance and the steering stop (``phi_max``, 0: none, the paper's car)."""

    L: float = 1.0
    x0: float = 2.0
    y0: float = 2.0
    theta0: float = math.radians(10.0)
    phi0: float = 0.0
    substeps: int = 1
    perturbation: Perturbation = field(default_factory=Perturbation)
    actuator: ActuatorDisturbance = field(default_factory=ActuatorDisturbance)
    phi_max: float = 0.0

    def __post_init__(self):
        _finite("plant.", self)
        _check_domains("plant.", self, PLANT_DOMAINS)
        if not isinstance(self.perturbation, Perturbation):
            raise InvalidParameter("plant.perturbation", self.perturbation, "must be a Perturbation")
        if not isinstance(self.actuator, ActuatorDisturbance):
            raise InvalidParameter("plant.actuator", self.actuator, "must be an ActuatorDisturbance")
        if self.phi_max > 0.0 and not abs(self.phi0) <= self.phi_max:
            raise InvalidParameter("plant.phi0", self.phi0, f"must lie within the steering stop phi_max = "
                                   f"{self.phi_max!r} rad")


@dataclass(frozen=True)
class PathParams:
    """The planned rest-to-rest path (10)-(11): from (x_start, y_start) at t0 to (x_final, y_final) at tf."""

    t0: float = 0.0
    tf: float = 20.0
    x_start: float = 0.0
    y_start: float = 0.0
    x_final: float = 20.0
    y_final: float = 10.0

    def __post_init__(self):
        _finite("path.", self)
        if not self.tf > self.t0:
            raise InvalidParameter("path.tf", self.tf, f"must be > t0 = {self.t0!r}")
        T = self.tf - self.t0
        if not T * T > 0.0:  # the planner divides by (tf - t0)^2
            raise InvalidParameter("path.tf", self.tf, f"must exceed t0 = {self.t0!r} by more than 1e-154 s")
        if self.x_final == self.x_start:
            raise InvalidParameter(
                "path.x_final", self.x_final,
                f"must differ from x_start = {self.x_start!r} (the path is parameterised as y = p(x))",
            )
        dx = self.x_final - self.x_start
        if not dx * dx > 0.0:  # the planner divides by (x_final - x_start)^2
            raise InvalidParameter("path.x_final", self.x_final,
                                   f"must differ from x_start = {self.x_start!r} by more than 1e-154 m")


@dataclass(frozen=True)
class ControllerParams:
    """Gains and options of the flatness-based controller with ISMC (13)-(28).

    ``k1, k2, k3``: ``p^3 + k1 p^2 + k2 p + k3`` (21), the same on both axes; ``lambda1, lambda2``:
    ``p^2 + lambda2 p + lambda1`` of s0 (23); ``M1, M2``: the switching gains (27);
    ``ismc``: False gives v_c alone; ``boundary_layer``: width of the saturation that replaces sign
    (0 means sign, the paper's law); ``feedforward``: add the reference's third derivative to v.
    ``max_steering``, ``max_heading_error``, ``min_w1``: the domain where the law is defined, as declared bounds;
    a sample outside it is a loss of control (:func:`~carcosim.core.control.loss_of_control`) and stops the run.
    """

    L: float = 1.0
    path: PathParams = field(default_factory=PathParams)
    k1: float = 26.5
    k2: float = 105.5
    k3: float = 90.0
    lambda1: float = 25.0
    lambda2: float = 9.0
    M1: float = 50.0
    M2: float = 10.0
    ismc: bool = True
    boundary_layer: float = 0.0
    feedforward: bool = False
    max_steering: float = 1.57
    max_heading_error: float = math.pi
    min_w1: float = 0.01

    def __post_init__(self):
        _finite("controller.", self)
        _check_domains("controller.", self, CONTROLLER_DOMAINS)
        if not is_hurwitz_cubic(self.k1, self.k2, self.k3):
            raise InvalidParameter(
                "controller.k1,k2,k3", (self.k1, self.k2, self.k3),
                "must make p^3 + k1 p^2 + k2 p + k3 Hurwitz (k1, k2, k3 > 0 and k1*k2 > k3)",
            )
        if not is_hurwitz_quadratic(self.lambda2, self.lambda1):
            raise InvalidParameter(
                "controller.lambda1,lambda2", (self.lambda1, self.lambda2),
                "must make p^2 + lambda2 p + lambda1 Hurwitz (both > 0)",
            )
        if not isinstance(self.path, PathParams):
            raise InvalidParameter("controller.path", self.path, "must be a PathParams")
        check_path(self.path, self.L)


def _check_domains(prefix: str, obj, domains) -> None:
    for name, domain in domains.items():
        domain.check(prefix + name, getattr(obj, name))


# --- flat parameter tables -------------------------------------------------------------------------------
# One row per FMU parameter: (name, type, unit, description). The FMU slaves register exactly these, the SSP
# parameter sets bind exactly these, and the two converters below map them to and from the dataclasses.

PERTURBATION_VARIABLES = (
    ("perturbation", "Boolean", "", "apply the perturbation P(q, t) of (36)"),
    ("on1", "Boolean", "", "apply the component P1 of (36)"),
    ("on2", "Boolean", "", "apply the component P2 of (36)"),
    ("on3", "Boolean", "", "apply the component P3 of (36)"),
    ("on4", "Boolean", "", "apply the component P4 of (36)"),
    ("a1", "Real", "m/s", "amplitude of P1 = a1 sin(f1 t + ph1) sin(theta) cos(theta)"),
    ("f1", "Real", "rad/s", "angular frequency of P1"),
    ("ph1", "Real", "rad", "phase of P1"),
    ("a2", "Real", "m/s", "amplitude of P2 = a2 cos(f2 t + ph2) cos(theta) sin(theta)"),
    ("f2", "Real", "rad/s", "angular frequency of P2"),
    ("ph2", "Real", "rad", "phase of P2"),
    ("a3", "Real", "rad/s", "amplitude of P3 = a3 sin(f3 t + ph3)"),
    ("f3", "Real", "rad/s", "angular frequency of P3"),
    ("ph3", "Real", "rad", "phase of P3"),
    ("a4", "Real", "rad/s", "amplitude of P4 = a4 sin(f4 t + ph4)"),
    ("f4", "Real", "rad/s", "angular frequency of P4"),
    ("ph4", "Real", "rad", "phase of P4"),
)

PLANT_VARIABLES = (
    ("L", "Real", "m", "wheelbase: distance between the rear and front axles"),
    ("x0", "Real", "m", "initial x of the rear-axle midpoint"),
    ("y0", "Real", "m", "initial y of the rear-axle midpoint"),
    ("theta0", "Real", "rad", "initial heading, in (-pi/2, pi/2)"),
    ("phi0", "Real", "rad", "initial steering angle, in (-pi/2, pi/2)"),
    ("substeps", "Integer", "", "RK4 sub-steps per communication step (input held)"),
) + PERTURBATION_VARIABLES + (
    ("a_u1", "Real", "m/s", "amplitude of the matched disturbance delta1 = a_u1 sin(f_u1 t + ph_u1) on u1 (0: off)"),
    ("f_u1", "Real", "rad/s", "angular frequency of delta1"),
    ("ph_u1", "Real", "rad", "phase of delta1"),
    ("a_u2", "Real", "rad/s", "amplitude of the matched disturbance delta2 = a_u2 sin(f_u2 t + ph_u2) on u2 (0: off)"),
    ("f_u2", "Real", "rad/s", "angular frequency of delta2"),
    ("ph_u2", "Real", "rad", "phase of delta2"),
    ("phi_max", "Real", "rad", "steering stop: |phi| held <= phi_max like a real car's; 0 = none (the paper)"),
)

CONTROLLER_VARIABLES = (
    ("L", "Real", "m", "wheelbase assumed by the controller and the planner"),
    ("t0", "Real", "s", "start time of the planned trajectory"),
    ("tf", "Real", "s", "end time of the planned trajectory (> t0)"),
    ("x_start", "Real", "m", "x of the planned start point"),
    ("y_start", "Real", "m", "y of the planned start point"),
    ("x_final", "Real", "m", "x of the planned goal (!= x_start)"),
    ("y_final", "Real", "m", "y of the planned goal"),
    ("k1", "Real", "1/m", "gain of zeta3 in v_c (21); p^3 + k1 p^2 + k2 p + k3 Hurwitz"),
    ("k2", "Real", "1/m2", "gain of zeta2 in v_c (21)"),
    ("k3", "Real", "1/m3", "gain of zeta1 in v_c (21)"),
    ("lambda1", "Real", "1/m2", "coefficient of zeta1 in s0 (23); p^2 + lambda2 p + lambda1 Hurwitz"),
    ("lambda2", "Real", "1/m", "coefficient of zeta2 in s0 (23)"),
    ("M1", "Real", "1/m2", "switching gain of s1 (27)"),
    ("M2", "Real", "1/m2", "switching gain of s2 (27)"),
    ("ismc", "Boolean", "", "add the integral sliding mode term v_disc (false: v_c alone)"),
    ("boundary_layer", "Real", "1/m", "width of the saturation replacing sign(s); 0 = sign (the paper)"),
    ("feedforward", "Boolean", "", "add the reference's third sigma-derivative to v (off reproduces the paper)"),
    ("max_steering", "Real", "rad", "loss of control when the measured |phi| reaches this (the law is singular at "
     "pi/2)"),
    ("max_heading_error", "Real", "rad", "loss of control when |theta - theta_r| exceeds this"),
    ("min_w1", "Real", "1", "loss of control when the speed in sigma-time w1 falls below this (the law divides by "
     "w1^2)"),
)

# The interval of each parameter whose domain is one (the others: any finite value of their type). The checks of the
# dataclasses above, the FMUs' refusal of a value at fmi2Set*, and the min/max of the model descriptions all read
# these. Conditions between parameters (k1 k2 > k3, tf > t0, x_final != x_start, the path's curvature) are checked
# when a whole set is built, which the FMUs do when they enter and leave initialization.
PLANT_DOMAINS = {"L": POSITIVE, "theta0": OPEN_HALF_PI, "phi0": OPEN_HALF_PI, "substeps": SUBSTEPS,
                 "phi_max": STEERING_STOP}
CONTROLLER_DOMAINS = {
    "L": POSITIVE, "k1": POSITIVE, "k2": POSITIVE, "k3": POSITIVE, "lambda1": POSITIVE, "lambda2": POSITIVE,
    "M1": NONNEGATIVE, "M2": NONNEGATIVE, "boundary_layer": NONNEGATIVE, "max_steering": STEERING_BOUND,
    "max_heading_error": HEADING_BOUND, "min_w1": NONNEGATIVE,
}


def check_parameter(table, domains, name: str, value) -> None:
    """Refuse one value of the parameter ``name`` of ``table`` (its kind, then its domain), naming it.

    Parameters
    ----------
    table : tuple
        Rows ``(name, kind, unit, description)`` (``PLANT_VARIABLES``, ``CONTROLLER_VARIABLES``).
    domains : dict
        ``{name: Domain}``.
    name : str
        The parameter.
    value : object
        The value.

    Raises
    ------
    InvalidParameter
        An unknown name, a value of the wrong kind or outside its domain.
    """
    kind = next((k for n, k, *_ in table if n == name), None)
    if kind is None:
        raise InvalidParameter(name, value, "is not a parameter")
    check_kind(kind, name, value)
    if name in domains:
        domains[name].check(name, value)


# Inputs and outputs of the FMUs: (name, unit, description). The slaves register these, the build writes their
# units, the SSP declares them as connectors and the results files name their columns after them.
PLANT_INPUT_VARIABLES = (
    ("u1", "m/s", "rear-axle speed u1 (held over the step)"),
    ("u2", "rad/s", "steering rate u2 (held over the step)"),
    ("d_x", "m/s", "external additive disturbance on dx/dt (default 0)"),
    ("d_y", "m/s", "external additive disturbance on dy/dt (default 0)"),
    ("d_theta", "rad/s", "external additive disturbance on dtheta/dt (default 0)"),
    ("d_phi", "rad/s", "external additive disturbance on dphi/dt (default 0)"),
)
PLANT_OUTPUT_VARIABLES = (
    ("x", "m", "x of the rear-axle midpoint"),
    ("y", "m", "y of the rear-axle midpoint"),
    ("theta", "rad", "heading"),
    ("phi", "rad", "steering angle"),
)
# At initialization the plant's outputs are its initial pose: each depends on one parameter and on no input (the
# model descriptions' InitialUnknowns say so, so that importers see no loop through u1, u2).
PLANT_INITIAL_DEPENDENCIES = {"x": ("x0",), "y": ("y0",), "theta": ("theta0",), "phi": ("phi0",)}
CONTROLLER_INPUT_VARIABLES = (
    ("x", "m", "measured x of the rear-axle midpoint"),
    ("y", "m", "measured y of the rear-axle midpoint"),
    ("theta", "rad", "measured heading"),
    ("phi", "rad", "measured steering angle"),
)
CONTROLLER_OUTPUT_VARIABLES = (
    ("u1", "m/s", "rear-axle speed command u1 = w1 sigma_dot (12)"),
    ("u2", "rad/s", "steering rate command u2 = w2 sigma_dot (12)"),
    ("x_r", "m", "reference x_r = sigma(t) (10)"),
    ("y_r", "m", "reference y_r = p(sigma(t)) (11)"),
    ("theta_r", "rad", "reference heading (8)"),
    ("phi_r", "rad", "reference steering angle (8)"),
    ("e_x", "m", "position error x - x_r"),
    ("e_y", "m", "position error y - y_r"),
    ("s1", "1/m", "sliding variable s1 = s0_1 + Z1 (22)"),
    ("s2", "1/m", "sliding variable s2 = s0_2 + Z2 (22)"),
)

_PATH_FIELDS = ("t0", "tf", "x_start", "y_start", "x_final", "y_final")
_PERTURBATION_FIELDS = tuple(n for n, *_ in PERTURBATION_VARIABLES if n != "perturbation")
_ACTUATOR_FIELDS = ("a_u1", "f_u1", "ph_u1", "a_u2", "f_u2", "ph_u2")


def plant_params_from_values(values) -> PlantParams:
    """Build (and validate) :class:`PlantParams` from a mapping of the flat names of ``PLANT_VARIABLES``."""
    pert = Perturbation(enabled=values["perturbation"], **{n: values[n] for n in _PERTURBATION_FIELDS})
    act = ActuatorDisturbance(**{n: values[n] for n in _ACTUATOR_FIELDS})
    return PlantParams(
        L=values["L"], x0=values["x0"], y0=values["y0"], theta0=values["theta0"], phi0=values["phi0"],
        substeps=values["substeps"], perturbation=pert, actuator=act, phi_max=values["phi_max"],
    )


def plant_params_to_values(p: PlantParams) -> dict:
    """The flat names of ``PLANT_VARIABLES`` and their values for ``p``."""
    out = {n: getattr(p, n) for n in ("L", "x0", "y0", "theta0", "phi0", "substeps")}
    out["perturbation"] = p.perturbation.enabled
    out.update({n: getattr(p.perturbation, n) for n in _PERTURBATION_FIELDS})
    out.update({n: getattr(p.actuator, n) for n in _ACTUATOR_FIELDS})
    out["phi_max"] = p.phi_max
    return out


def controller_params_from_values(values) -> ControllerParams:
    """Build (and validate) :class:`ControllerParams` from the flat names of ``CONTROLLER_VARIABLES``."""
    path = PathParams(**{n: values[n] for n in _PATH_FIELDS})
    rest = {n: values[n] for n, *_ in CONTROLLER_VARIABLES if n not in _PATH_FIELDS}
    return ControllerParams(path=path, **rest)


def controller_params_to_values(c: ControllerParams) -> dict:
    """The flat names of ``CONTROLLER_VARIABLES`` and their values for ``c``."""
    out = {}
    for n, *_ in CONTROLLER_VARIABLES:
        out[n] = getattr(c.path, n) if n in _PATH_FIELDS else getattr(c, n)
    return out
