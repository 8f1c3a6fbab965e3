"""Scenarios: the paper's three cases and user scenario files (TOML or .ssv).

A :class:`Scenario` is the complete, validated description of one closed-loop run: the plant's and the
controller's parameters, the communication step and the stop time. Built-in scenarios:

- ``paper-ismc``: perturbation (36), robot starting at (2 m, 2 m, 10 deg, 0), ISMC (the paper's Figs. 8-12);
- ``paper-vc``: the same with v_c alone (Figs. 5-7);
- ``nominal``: no perturbation, no initial error, ISMC.

A scenario file is either a TOML file::

    base = "paper-ismc"          # a built-in scenario name (default paper-ismc)
    step = 0.001                 # s, optional
    stop = 20.0                  # s, optional
    [set]
    "plant.a1" = 3.0             # INSTANCE.PARAM = value, FMU variable names
    "controller.M1" = 80.0

or an SSP parameter set (``.ssv``) whose parameter names are ``plant.NAME`` / ``controller.NAME``, applied on
top of ``paper-ismc``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

from .core.params import (
    CONTROLLER_VARIABLES,
    ActuatorDisturbance,
    PLANT_VARIABLES,
    ControllerParams,
    InvalidParameter,
    PlantParams,
    Perturbation,
    controller_params_from_values,
    controller_params_to_values,
    plant_params_from_values,
    plant_params_to_values,
)
from .errors import OverrideError, ScenarioError
from .ssp import read_ssv

__all__ = ["Scenario", "BUILTIN", "get_scenario", "load_scenario", "apply_overrides", "parse_override",
           "INSTANCES", "VARIABLE_TYPES"]

INSTANCES = ("controller", "plant")
VARIABLE_TYPES = {
    "plant": {n: t for n, t, *_ in PLANT_VARIABLES},
    "controller": {n: t for n, t, *_ in CONTROLLER_VARIABLES},
}


MAX_STEPS = 5_000_000  # communication points of one run (results.csv grows by about 300 bytes a step)


@dataclass(frozen=True)
class Scenario:
    """One closed-loop run: parameters of both blocks, the communication step ``step`` and the stop time.

    ``start`` is the controller's t0; ``stop`` defaults to its tf.
    """

    name: str
    plant: PlantParams = field(default_factory=PlantParams)
    controller: ControllerParams = field(default_factory=ControllerParams)
    step: float = 1e-3
    stop: float | None = None

    def __post_init__(self):
        for attr in ("step", "stop"):
            v = getattr(self, attr)
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InvalidParameter(attr, v, "must be a finite number")
        if not self.step > 0.0:
            raise InvalidParameter("step", self.step, "must be > 0")
        if self.stop is not None and not self.stop > self.start:
            raise InvalidParameter("stop", self.stop, f"must be > the start time {self.start!r}")
        n = (self.stop_time - self.start) / self.step
        if not math.isfinite(n) or n > MAX_STEPS + 0.5:
            raise InvalidParameter("step", self.step, f"gives more than {MAX_STEPS} steps over the run "
                                   f"[{self.start!r}, {self.stop_time!r}] s; use a larger step or a shorter run")
        if round(n) < 1:
            raise InvalidParameter("step", self.step, f"is longer than the run [{self.start!r}, {self.stop_time!r}] s")
        # whole steps: t0 + N h must land on the stop, to 1e-9 of a step beyond the rounding of the clock itself
        tolerance = max(1e-9 * self.step, 8 * math.ulp(max(abs(self.start), abs(self.stop_time))))
        if abs(self.start + round(n) * self.step - self.stop_time) > tolerance:
            raise InvalidParameter(
                "step", self.step, f"must divide the run [{self.start!r}, {self.stop_time!r}] s into whole steps")

    @property
    def start(self) -> float:
        return self.controller.path.t0

    @property
    def stop_time(self) -> float:
        return self.controller.path.tf if self.stop is None else self.stop

    @property
    def n_steps(self) -> int:
        return int(round((self.stop_time - self.start) / self.step))

    def values(self) -> dict:
        """All FMU parameter values, ``{"plant": {...}, "controller": {...}}``."""
        return {"plant": plant_params_to_values(self.plant),
                "controller": controller_params_to_values(self.controller)}

    def with_settings(self, step=None, stop=None, name=None) -> "Scenario":
        return replace(self, step=self.step if step is None else step,
                       stop=self.stop if stop is None else stop, name=self.name if name is None else name)


# The matched disturbance of the matched-* scenarios: delta2 = 1 rad/s sin(2 rad/s t) on the steering rate u2 (a
# moderate actuator disturbance, slower than the path). It enters where the control input W of (14) does, so ISMC
# can reject it; the car starts on the reference and (36) is off, so that nothing else disturbs it.
MATCHED_DISTURBANCE = ActuatorDisturbance(a_u2=1.0, f_u2=2.0)


def _builtin():
    paper = PlantParams()
    nominal_plant = PlantParams(x0=0.0, y0=0.0, theta0=0.0, phi0=0.0, perturbation=Perturbation(enabled=False))
    matched_plant = replace(nominal_plant, actuator=MATCHED_DISTURBANCE)
    return {
        "paper-ismc": Scenario("paper-ismc", paper, ControllerParams(ismc=True)),
        "paper-vc": Scenario("paper-vc", paper, ControllerParams(ismc=False)),
        "nominal": Scenario("nominal", nominal_plant, ControllerParams(ismc=True)),
        "matched-ismc": Scenario("matched-ismc", matched_plant, ControllerParams(ismc=True)),
        "matched-vc": Scenario("matched-vc", matched_plant, ControllerParams(ismc=False)),
    }


BUILTIN = _builtin()


def get_scenario(name_or_path) -> Scenario:
    """A built-in scenario by name, or a scenario file (.toml or .ssv) by path."""
    key = str(name_or_path)
    if key in BUILTIN:
        return BUILTIN[key]
    path = Path(key)
    if path.suffix.lower() in (".toml", ".ssv") or path.exists():
        return load_scenario(path)
    raise ScenarioError(
        f"unknown scenario {key!r}: expected one of {', '.join(sorted(BUILTIN))} or a .toml/.ssv scenario file")


def split_name(name: str, what: str = "parameter") -> tuple[str, str]:
    """``INSTANCE.PARAM`` as ``(instance, param)``: the one parser of carcosim's parameter names (CLI, scenario
    files, .ssv files, sweeps). Raises :class:`OverrideError` naming ``what`` when there is no instance."""
    name = str(name).strip()
    inst, dot, param = name.partition(".")
    if not dot or not inst or not param:
        raise OverrideError(f"{what} {name!r} must be named INSTANCE.PARAM (instances: {', '.join(INSTANCES)})")
    return inst, param


def check_name(instance: str, param: str) -> str:
    """The FMI type of ``instance.param``; :class:`OverrideError` naming it (and what exists) if there is none."""
    if instance not in VARIABLE_TYPES:
        raise OverrideError(f"unknown instance {instance!r} in {instance}.{param}: "
                            f"expected one of {', '.join(INSTANCES)}")
    types = VARIABLE_TYPES[instance]
    if param not in types:
        raise OverrideError(f"unknown parameter {instance}.{param}: {instance} has no parameter {param!r}; its "
                            f"parameters: {', '.join(types)}")
    return types[param]


def parse_override(text: str):
    """Split ``INSTANCE.PARAM=VALUE`` into ``(instance, param, raw_value)``."""
    if "=" not in text:
        raise OverrideError(f"override {text!r} must have the form INSTANCE.PARAM=VALUE")
    lhs, raw = text.split("=", 1)
    inst, param = split_name(lhs, "override")
    return inst, param, raw.strip()


def coerce_value(instance: str, param: str, value):
    """Check that ``instance.param`` exists and convert ``value`` (a string or a number) to its FMI type."""
    kind = check_name(instance, param)
    name = f"{instance}.{param}"
    if kind == "Boolean":
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "1", "yes", "on"):
            return True
        if isinstance(value, str) and value.lower() in ("false", "0", "no", "off"):
            return False
        raise OverrideError(f"{name} is a Boolean; {value!r} is not one of true/false")
    if kind == "Integer":
        if isinstance(value, bool):
            raise OverrideError(f"{name} is an Integer; got the Boolean {value!r}")
        try:
            if isinstance(value, float) and value.is_integer():
                return int(value)
            return int(str(value), 10)
        except ValueError:
            raise OverrideError(f"{name} is an Integer; {value!r} is not one") from None
    if isinstance(value, bool):
        raise OverrideError(f"{name} is a Real; got the Boolean {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise OverrideError(f"{name} is a Real; {value!r} is not a number") from None


def apply_overrides(scenario: Scenario, overrides, name=None) -> Scenario:
    """A new scenario with ``overrides`` applied: an iterable of ``(instance, param, value)``.

    Values are type-checked against the FMU variable tables; the result is validated again, so a value outside
    its domain raises :class:`InvalidParameter` naming it as the user does (``controller.tf``, ``plant.a1``).
    """
    values = scenario.values()
    for inst, param, raw in overrides:
        values[inst][param] = coerce_value(inst, param, raw)
    try:
        plant = plant_params_from_values(values["plant"])
        controller = controller_params_from_values(values["controller"])
    except InvalidParameter as e:
        raise InvalidParameter(user_name(e.name), e.value, e.reason) from None
    return replace(scenario, plant=plant, controller=controller, name=name or scenario.name)


# the core's parameter sets nest the path in the controller and the perturbation in the plant; users name FMU
# variables, INSTANCE.PARAM
_USER_NAMES = {"perturbation.enabled": "plant.perturbation"}
_USER_PREFIXES = (("path.", "controller."), ("perturbation.", "plant."))


def user_name(name: str) -> str:
    """The INSTANCE.PARAM a user writes for a parameter the core names ``path.tf`` or ``perturbation.a1``."""
    if name in _USER_NAMES:
        return _USER_NAMES[name]
    for core, user in _USER_PREFIXES:
        if name.startswith(core):
            return user + name[len(core):]
    return name


def load_scenario(path) -> Scenario:
    """Read a scenario file: TOML (base, step, stop, [set]) or an SSP parameter set (.ssv)."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"scenario file {str(path)!r} does not exist")
    if path.suffix.lower() == ".ssv":
        values = read_ssv(path)
        overrides = []
        try:
            overrides = [split_name(full) + (v,) for full, v in values.items()]
            return apply_overrides(BUILTIN["paper-ismc"], overrides, name=path.stem)
        except OverrideError as e:
            raise ScenarioError(f"{path}: {e}") from None
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ScenarioError(f"{path}: not a valid TOML scenario file: {e}") from None
    unknown = set(data) - {"base", "step", "stop", "set", "name"}
    if unknown:
        raise ScenarioError(f"{path}: unknown key(s) {', '.join(sorted(unknown))}; "
                            "expected base, name, step, stop and a [set] table")
    base_name = data.get("base", "paper-ismc")
    if base_name not in BUILTIN:
        raise ScenarioError(f"{path}: unknown base scenario {base_name!r}: expected one of "
                            f"{', '.join(sorted(BUILTIN))}")
    table = data.get("set", {})
    if not isinstance(table, dict):
        raise ScenarioError(f"{path}: [set] must be a table of \"INSTANCE.PARAM\" = value")
    overrides = []
    for key, v in table.items():
        if isinstance(v, dict):  # [set.plant] a1 = 3.0 style
            overrides.extend((key, p, pv) for p, pv in v.items())
        else:
            overrides.append(split_name(key) + (v,))
    try:
        sc = apply_overrides(BUILTIN[base_name], overrides, name=str(data.get("name", path.stem)))
    except OverrideError as e:
        raise ScenarioError(f"{path}: {e}") from None
    return sc.with_settings(step=data.get("step"), stop=data.get("stop"))
