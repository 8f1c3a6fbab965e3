"""Validated parameter sets of the car-like robot, its planner and its controller.

Standard library only: this module is bundled into the FMUs, which run on a bare Python.
Every dataclass is frozen and validated on construction; a bad value raises
:class:`InvalidParameter`, whose message names the parameter and the value.
Defaults are the paper's Table 1 and the project's documented choices (docs/equations.md).
"""

from __future__ import annotations

import functools
import math
import sys
import typing
from typing import Any
from dataclasses import field, fields, is_dataclass

from .errors import InvalidParameter
from .planner import check_path
from .records import Record, record

__all__ = [
    "InvalidParameter",
    "Domain",
    "Parameter",
    "param",
    "parameters",
    "declared_fields",
    "params_from_values",
    "params_to_values",
    "check_kind",
    "check_parameter",
    "PLANT_DOMAINS",
    "PLANT_INITIAL_DEPENDENCIES",
    "FMU_AUTHOR",
    "PLANT_FMU_DESCRIPTION",
    "CONTROLLER_FMU_DESCRIPTION",
    "FMU_DEFAULT_EXPERIMENT",
    "CONTROLLER_DOMAINS",
    "Perturbation",
    "ActuatorDisturbance",
    "PlantParams",
    "PathParams",
    "ControllerParams",
    "is_hurwitz_cubic",
    "is_hurwitz_quadratic",
    "PLANT_PARAMETERS",
    "CONTROLLER_PARAMETERS",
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


@record(frozen=True, repr=False, eq=False)
class Domain(Record):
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
REMEDIES = Domain(0, 3, reason="must be 0 (the paper's law), 1 (gain scheduled in time), 2 (timing law bounded away "
                  "from rest) or 3 (both)")
GAIN_CAP = Domain(lo=1.0, reason="must be >= 1")
BLEND = Domain(0.0, 1.0, True, False, "must lie in (0, 1]")


# --- the declaration of a parameter ---------------------------------------------------------------------------
# Each parameter is declared once, as a field of the dataclasses below: ``name: type = param(default, unit,
# description, domain)``. From these declarations come the flat tables the FMUs register (PLANT_VARIABLES, ...),
# the domains (PLANT_DOMAINS, ...), the converters between flat values and dataclasses, the model descriptions'
# types, units, starts and bounds, and the C structures of the native FMUs (carcosim.fmu.cparams). A field whose
# type is a dataclass is a group: its parameters join the flat table in its place.

_KINDS = {float: "Real", int: "Integer", bool: "Boolean"}
_BUILTIN_KINDS = {"float": float, "int": int, "bool": bool}


def param(default, unit: str, description: str, domain: Domain | None = None, fmu: str | None = None) -> Any:
    """Declare a parameter: a dataclass field with its default, unit, description and domain.

    Parameters
    ----------
    default : float, int or bool
        The default (its kind is the field's annotation: float Real, int Integer, bool Boolean).
    unit : str
        The unit ("" for none).
    description : str
        What it is, as the model descriptions say.
    domain : Domain, optional
        The interval its values must lie in (None: any finite value of its kind).
    fmu : str, optional
        The FMU variable's name, when it is not the field's.

    Returns
    -------
    dataclasses.Field
    """
    return field(default=default, metadata={"unit": unit, "description": description, "domain": domain,
                                            "fmu": fmu})


@record(frozen=True, repr=False, eq=False)
class Parameter(Record):
    """One parameter as its declaration gives it: the FMU variable ``name``, its FMI ``kind``, ``unit``,
    ``description``, ``default`` and ``domain``, and ``path``, the fields that lead to it from the top dataclass
    (``("perturbation", "enabled")`` for the plant's ``perturbation``)."""

    name: str
    kind: str
    unit: str
    description: str
    default: object
    domain: Domain | None
    path: tuple


_DECLARED: dict = {}  # class -> declared_fields(class)


def declared_fields(cls) -> tuple:
    """``(field, kind)`` of each field of the dataclass ``cls``, in order: its FMI kind ("Real", "Integer",
    "Boolean", from the annotation), or the dataclass of a group. The one walk over the declarations that the
    tables, the converters, the checks and the C structures (carcosim.fmu.cparams) make; computed once per class
    (resolving the annotations costs about a millisecond)."""
    out = _DECLARED.get(cls)
    if out is None:
        out = _DECLARED[cls] = tuple((f, t if is_dataclass(t) else _KINDS[t]) for f in fields(cls)
                                     for t in (_annotation(cls, f),))
    return out


def _annotation(cls, f):
    """The type a field of ``cls`` is annotated with. The annotations of the parameters are names (``float``, a
    group's class), here strings (``from __future__ import annotations``): a name is looked up where the class was
    defined, anything else is left to :func:`typing.get_type_hints` (which compiles every annotation of the class,
    2 ms of a run's start for the five classes of parameters)."""
    if not isinstance(f.type, str):
        return f.type
    if f.type in _BUILTIN_KINDS:
        return _BUILTIN_KINDS[f.type]
    found = vars(sys.modules[cls.__module__]).get(f.type) if f.type.isidentifier() else None
    return found if isinstance(found, type) else typing.get_type_hints(cls)[f.name]


def parameters(cls, _path: tuple = ()) -> tuple:
    """The parameters declared by the dataclass ``cls``, groups flattened in their place.

    Parameters
    ----------
    cls : type
        PlantParams, ControllerParams or one of their groups.

    Returns
    -------
    tuple of Parameter
    """
    out: list = []
    for f, kind in declared_fields(cls):
        if isinstance(kind, type):
            out += parameters(kind, _path + (f.name,))
        else:
            m = f.metadata
            out.append(Parameter(m.get("fmu") or f.name, kind, m["unit"], m["description"], f.default,
                                 m["domain"], _path + (f.name,)))
    return tuple(out)


def params_from_values(cls, values):
    """Build (and validate) the dataclass ``cls`` from a mapping of the flat names of its :func:`parameters`;
    its groups are built first, in their order.

    Parameters
    ----------
    cls : type
        The dataclass.
    values : mapping
        ``{name: value}``.

    Returns
    -------
    object
        The ``cls``.
    """
    kwargs = {}
    for f, kind in declared_fields(cls):
        kwargs[f.name] = params_from_values(kind, values) if isinstance(kind, type) \
            else values[f.metadata.get("fmu") or f.name]
    return cls(**kwargs)


def params_to_values(obj) -> dict:
    """The flat names of the parameters of the dataclass ``obj`` and their values, in declaration order.

    Parameters
    ----------
    obj : object
        A PlantParams, ControllerParams or one of their groups.

    Returns
    -------
    dict
    """
    out: dict = {}
    for f, kind in declared_fields(type(obj)):
        value = getattr(obj, f.name)
        if isinstance(kind, type):
            out.update(params_to_values(value))
        else:
            out[f.metadata.get("fmu") or f.name] = value
    return out


@functools.lru_cache(maxsize=256)
def _check_path_once(path, L: float) -> None:
    """:func:`~carcosim.core.planner.check_path` (401 samples of the reference, about 10 ms), once per path and
    wheelbase: a sweep builds thousands of controllers on a few paths. A refusal is not cached; it raises each
    time."""
    check_path(path, L)


def _validate_fields(prefix: str, obj) -> None:
    """The checks of single values, for the fields of ``obj`` itself (a group validates its own): every kind
    first (NaN, +-inf and a bool or number of the wrong kind refused), then every domain."""
    leaves = [(f, kind) for f, kind in declared_fields(type(obj)) if not isinstance(kind, type)]
    for f, kind in leaves:
        check_kind(kind, prefix + f.name, getattr(obj, f.name))
    for f, _kind in leaves:
        if f.metadata["domain"] is not None:
            f.metadata["domain"].check(prefix + f.name, getattr(obj, f.name))
    for f, kind in declared_fields(type(obj)):
        if isinstance(kind, type) and not isinstance(getattr(obj, f.name), kind):
            article = "an" if kind.__name__[0] in "AEIOU" else "a"
            raise InvalidParameter(prefix + f.name, getattr(obj, f.name), f"must be {article} {kind.__name__}")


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


@record(frozen=True, repr=False, eq=False)
class Perturbation(Record):
    """Additive perturbation ``P(q, t)`` of (4), in the form of the paper's (36).

    ``P1 = a1 sin(f1 t + ph1) sin(theta) cos(theta)``, ``P2 = a2 cos(f2 t + ph2) cos(theta) sin(theta)``,
    ``P3 = a3 sin(f3 t + ph3)``, ``P4 = a4 sin(f4 t + ph4)``; amplitudes in m/s, m/s, rad/s, rad/s,
    frequencies in rad/s, phases in rad. ``enabled`` switches all of it, ``on1..on4`` each component.
    """

    enabled: bool = param(True, "", "apply the perturbation P(q, t) of (36)", fmu="perturbation")
    on1: bool = param(True, "", "apply the component P1 of (36)")
    on2: bool = param(True, "", "apply the component P2 of (36)")
    on3: bool = param(True, "", "apply the component P3 of (36)")
    on4: bool = param(True, "", "apply the component P4 of (36)")
    a1: float = param(1.5, "m/s", "amplitude of P1 = a1 sin(f1 t + ph1) sin(theta) cos(theta)")
    f1: float = param(5.0, "rad/s", "angular frequency of P1")
    ph1: float = param(0.0, "rad", "phase of P1")
    a2: float = param(1.5, "m/s", "amplitude of P2 = a2 cos(f2 t + ph2) cos(theta) sin(theta)")
    f2: float = param(5.0, "rad/s", "angular frequency of P2")
    ph2: float = param(0.0, "rad", "phase of P2")
    a3: float = param(0.1, "rad/s", "amplitude of P3 = a3 sin(f3 t + ph3)")
    f3: float = param(20.0, "rad/s", "angular frequency of P3")
    ph3: float = param(0.0, "rad", "phase of P3")
    a4: float = param(0.01, "rad/s", "amplitude of P4 = a4 sin(f4 t + ph4)")
    f4: float = param(10.0, "rad/s", "angular frequency of P4")
    ph4: float = param(0.0, "rad", "phase of P4")

    def __post_init__(self):
        _validate_fields("perturbation.", self)


@record(frozen=True, repr=False, eq=False)
class ActuatorDisturbance(Record):
    """The matched disturbance ``delta(t)`` on the inputs, ``dq/dt = g(q) (u + delta) + ...`` (not in the paper).

    ``delta1 = a_u1 sin(f_u1 t + ph_u1)`` in m/s is added to the speed u1, ``delta2 = a_u2 sin(f_u2 t + ph_u2)`` in
    rad/s to the steering rate u2. It enters through the input channels, so ISMC's discontinuous term can cancel
    it (docs/equations.md). Amplitudes 0 (the default) switch it off.
    """

    a_u1: float = param(0.0, "m/s", "amplitude of the matched disturbance delta1 = a_u1 sin(f_u1 t + ph_u1) on u1 "
                        "(0: off)")
    f_u1: float = param(3.0, "rad/s", "angular frequency of delta1")
    ph_u1: float = param(0.0, "rad", "phase of delta1")
    a_u2: float = param(0.0, "rad/s", "amplitude of the matched disturbance delta2 = a_u2 sin(f_u2 t + ph_u2) on "
                        "u2 (0: off)")
    f_u2: float = param(5.0, "rad/s", "angular frequency of delta2")
    ph_u2: float = param(0.0, "rad", "phase of delta2")

    def __post_init__(self):
        _validate_fields("plant.", self)


@record(frozen=True, repr=False, eq=False)
class PlantParams(Record):
    """The perturbed kinematic car (4): wheelbase, initial pose, perturbation, RK4 sub-steps per step, the matched
    disturbance and the steering stop (``phi_max``, 0: none, the paper's car)."""

    L: float = param(1.0, "m", "wheelbase: distance between the rear and front axles", POSITIVE)
    x0: float = param(2.0, "m", "initial x of the rear-axle midpoint")
    y0: float = param(2.0, "m", "initial y of the rear-axle midpoint")
    theta0: float = param(math.radians(10.0), "rad", "initial heading, in (-pi/2, pi/2)", OPEN_HALF_PI)
    phi0: float = param(0.0, "rad", "initial steering angle, in (-pi/2, pi/2)", OPEN_HALF_PI)
    substeps: int = param(1, "", "RK4 sub-steps per communication step (input held)", SUBSTEPS)
    perturbation: Perturbation = field(default_factory=Perturbation)
    actuator: ActuatorDisturbance = field(default_factory=ActuatorDisturbance)
    phi_max: float = param(0.0, "rad", "steering stop: |phi| held <= phi_max like a real car's; 0 = none (the "
                           "paper)", STEERING_STOP)

    def __post_init__(self):
        _validate_fields("plant.", self)
        if self.phi_max > 0.0 and not abs(self.phi0) <= self.phi_max:
            raise InvalidParameter("plant.phi0", self.phi0, f"must lie within the steering stop phi_max = "
                                   f"{self.phi_max!r} rad")


@record(frozen=True, repr=False, eq=False)
class PathParams(Record):
    """The planned rest-to-rest path (10)-(11): from (x_start, y_start) at t0 to (x_final, y_final) at tf."""

    t0: float = param(0.0, "s", "start time of the planned trajectory")
    tf: float = param(20.0, "s", "end time of the planned trajectory (> t0)")
    x_start: float = param(0.0, "m", "x of the planned start point")
    y_start: float = param(0.0, "m", "y of the planned start point")
    x_final: float = param(20.0, "m", "x of the planned goal (!= x_start)")
    y_final: float = param(10.0, "m", "y of the planned goal")

    def __post_init__(self):
        _validate_fields("path.", self)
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


@record(frozen=True, repr=False, eq=False)
class ControllerParams(Record):
    """Gains and options of the flatness-based controller with ISMC (13)-(28).

    ``k1, k2, k3``: ``p^3 + k1 p^2 + k2 p + k3`` (21), the same on both axes; ``lambda1, lambda2``:
    ``p^2 + lambda2 p + lambda1`` of s0 (23); ``M1, M2``: the switching gains (27);
    ``ismc``: False gives v_c alone; ``boundary_layer``: width of the saturation that replaces sign
    (0 means sign, the paper's law); ``feedforward``: add the reference's third derivative to v.
    ``max_steering``, ``max_heading_error``, ``min_w1``: the domain where the law is defined, as declared bounds;
    a sample outside it is a loss of control (:func:`~carcosim.core.control.loss_of_control`) and stops the run.
    ``remedy``: 0 is the paper's law; bit 1 schedules the switching gain in time (``M rho``, ``rho = sigma_dot_ref /
    max(|sigma_dot|, sigma_dot_ref / gain_cap)``, :func:`~carcosim.core.control.gain_schedule`), bit 2 replaces the
    quintic timing law by one whose ``sigma_dot`` stays at least ``timing_blend`` times the mean speed
    (:func:`~carcosim.core.planner.blended_time_scaling`); 3 is both (docs/equations.md, "Remedies at the ends").
    """

    L: float = param(1.0, "m", "wheelbase assumed by the controller and the planner", POSITIVE)
    path: PathParams = field(default_factory=PathParams)
    k1: float = param(26.5, "1/m", "gain of zeta3 in v_c (21); p^3 + k1 p^2 + k2 p + k3 Hurwitz", POSITIVE)
    k2: float = param(105.5, "1/m2", "gain of zeta2 in v_c (21)", POSITIVE)
    k3: float = param(90.0, "1/m3", "gain of zeta1 in v_c (21)", POSITIVE)
    lambda1: float = param(25.0, "1/m2", "coefficient of zeta1 in s0 (23); p^2 + lambda2 p + lambda1 Hurwitz",
                           POSITIVE)
    lambda2: float = param(9.0, "1/m", "coefficient of zeta2 in s0 (23)", POSITIVE)
    M1: float = param(50.0, "1/m2", "switching gain of s1 (27)", NONNEGATIVE)
    M2: float = param(10.0, "1/m2", "switching gain of s2 (27)", NONNEGATIVE)
    ismc: bool = param(True, "", "add the integral sliding mode term v_disc (false: v_c alone)")
    boundary_layer: float = param(0.0, "1/m", "width of the saturation replacing sign(s); 0 = sign (the paper)",
                                  NONNEGATIVE)
    feedforward: bool = param(False, "", "add the reference's third sigma-derivative to v (off reproduces the "
                              "paper)")
    max_steering: float = param(1.57, "rad", "loss of control when the measured |phi| reaches this (the law is "
                                "singular at pi/2)", STEERING_BOUND)
    max_heading_error: float = param(math.pi, "rad", "loss of control when |theta - theta_r| exceeds this",
                                     HEADING_BOUND)
    min_w1: float = param(0.01, "1", "loss of control when the speed in sigma-time w1 falls below this (the law "
                          "divides by w1^2)", NONNEGATIVE)
    remedy: int = param(0, "", "0 = the paper's law; 1 = switching gain scheduled in time; 2 = timing law bounded "
                        "away from rest; 3 = both", REMEDIES)
    gain_cap: float = param(1e4, "1", "remedy 1: bound of the gain factor rho = sigma_dot_ref / |sigma_dot|",
                            GAIN_CAP)
    timing_blend: float = param(0.5, "1", "remedy 2: share beta of the constant-speed law in sigma(t); sigma_dot >= "
                                "beta (x_final - x_start) / (tf - t0)", BLEND)

    def __post_init__(self):
        _validate_fields("controller.", self)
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
        _check_path_once(self.path, self.L)


# --- flat parameter tables -------------------------------------------------------------------------------
# Generated from the declarations above. One row per FMU parameter: (name, type, unit, description). The FMU
# slaves register exactly these, the SSP parameter sets bind exactly these, and the converters below map them to
# and from the dataclasses.
PLANT_PARAMETERS = parameters(PlantParams)
CONTROLLER_PARAMETERS = parameters(ControllerParams)
PLANT_VARIABLES = tuple((p.name, p.kind, p.unit, p.description) for p in PLANT_PARAMETERS)
CONTROLLER_VARIABLES = tuple((p.name, p.kind, p.unit, p.description) for p in CONTROLLER_PARAMETERS)

# The interval of each parameter whose domain is one (the others: any finite value of their type). The checks of the
# dataclasses above, the FMUs' refusal of a value at fmi2Set*, and the min/max of the model descriptions all read
# these. Conditions between parameters (k1 k2 > k3, tf > t0, x_final != x_start, the path's curvature) are checked
# when a whole set is built, which the FMUs do when they enter and leave initialization.
PLANT_DOMAINS = {p.name: p.domain for p in PLANT_PARAMETERS if p.domain is not None}
CONTROLLER_DOMAINS = {p.name: p.domain for p in CONTROLLER_PARAMETERS if p.domain is not None}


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

# What each FMU says of itself in its model description (the slaves declare these to pythonfmu, carcosim's own
# generators of the model descriptions read them: carcosim.fmu.descriptions), and the experiment both propose.
FMU_AUTHOR = "carcosim"
PLANT_FMU_DESCRIPTION = ("Perturbed kinematic car-like robot (3)-(4) with the perturbation (36); RK4, input held over "
                         "a step")
CONTROLLER_FMU_DESCRIPTION = ("Flatness-based trajectory planning (10)-(11), dynamic feedback linearization (18) and "
                              "integral sliding mode control (22)-(28) of a car-like robot; sampled-data, output held "
                              "over a step")
FMU_DEFAULT_EXPERIMENT = (0.0, 20.0, 0.001)  # start, stop and step of the DefaultExperiment, in s

def plant_params_from_values(values) -> PlantParams:
    """Build (and validate) :class:`PlantParams` from a mapping of the flat names of ``PLANT_VARIABLES``."""
    return params_from_values(PlantParams, values)


def plant_params_to_values(p: PlantParams) -> dict:
    """The flat names of ``PLANT_VARIABLES`` and their values for ``p``."""
    return params_to_values(p)


def controller_params_from_values(values) -> ControllerParams:
    """Build (and validate) :class:`ControllerParams` from the flat names of ``CONTROLLER_VARIABLES``."""
    return params_from_values(ControllerParams, values)


def controller_params_to_values(c: ControllerParams) -> dict:
    """The flat names of ``CONTROLLER_VARIABLES`` and their values for ``c``."""
    return params_to_values(c)
