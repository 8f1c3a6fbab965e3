"""A sweep's specification (TOML): what is varied, how, in which modes; read and checked once."""

from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import CarcosimError, InvalidParameter, OverrideError, SweepError
from ..io.bounded import excerpt, read_toml
from ..options import Coupling, choice
from ..scenarios import apply_overrides, check_name, get_scenario, split_name

if TYPE_CHECKING:
    from ..analysis.anysystem import SystemScenario

RUNS_FILE = "runs.csv"


MAX_RUNS = 1_000_000  # runs one sweep may plan (each a row in memory and in runs.csv)


SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}")  # a sweep or mode name: a file name, never a path


DISTRIBUTIONS = ("uniform", "normal", "grid")


# wall_time_s: the run's whole time in its worker (loading, stepping, metrics, checks, reference); step_loop_s:
# its co-simulation's step loop alone (empty when the run failed before or in it)
FIXED_COLUMNS = ("run", "realization", "mode", "status", "error", "wall_time_s", "step_loop_s")
TIMING_COLUMNS = ("wall_time_s", "step_loop_s")  # the columns that differ from one execution of a run to the next
ADDED_COLUMNS = ("step_loop_s",)  # a runs.csv written before these lacks them: resumed in its own columns


SUMMARY_METRICS = ("rms_position_error_m", "peak_position_error_m", "chattering_u1_per_s", "chattering_u2_per_s")


@dataclass(frozen=True)
class Varied:
    """One varied parameter: ``kind`` in uniform / normal / grid and its arguments."""

    name: str  # INSTANCE.PARAM
    kind: str
    args: tuple


@dataclass(frozen=True)
class SweepSpec:
    name: str
    base: str
    samples: int
    seed: int
    varied: tuple
    modes: tuple = (("base", ()),)  # (mode name, ((instance, param, value), ...)) in spec order
    step: float | None = None
    stop: float | None = None
    coupling: Coupling = Coupling.GAUSS_SEIDEL
    reference_every: int = 1  # the reference check on realizations 0, k, 2k, ... (both modes of each)
    source: dict = field(default_factory=dict, compare=False)  # the parsed TOML, for the folder's record
    # a sweep of a system other than CarIsmc: the recorded variables it summarizes (VARIABLE_final, _min, _max), the
    # instance of IsmcController.fmu whose tracking metrics it records (None: none), its checks' names (the ones of
    # every system, then the base scenario's declared checks), the base run itself (the .ssp's experiment and the
    # base scenario file's values), and the units of its varied parameters and summarized variables
    any_system: bool = False
    metrics: tuple = ()
    tracking: str | None = None
    checks: tuple = ()
    base_run: SystemScenario | None = field(default=None, compare=False)
    units: dict = field(default_factory=dict, compare=False)

    @property
    def grid_points(self) -> list:
        """Every combination of the grids' values, in :func:`itertools.product`'s order (the last grid fastest)."""
        return [self.grid_point(i) for i in range(self.n_grid_points)]

    @property
    def n_grid_points(self) -> int:
        return math.prod(len(v.args) for v in self.varied if v.kind == "grid")

    def grid_point(self, i: int) -> dict:
        """The ``i``-th combination of :attr:`grid_points`, decoded from ``i`` (each realization took the whole list
        once, which made planning quadratic: 4 096 points took 11 s, an allowed 10^5 hours)."""
        grids = [v for v in self.varied if v.kind == "grid"]
        point = {}
        for g in reversed(grids):
            i, k = divmod(i, len(g.args))
            point[g.name] = g.args[k]
        return {g.name: point[g.name] for g in grids}

    @property
    def realizations(self) -> int:
        return self.samples * self.n_grid_points

    def fingerprint(self) -> str:
        text = json.dumps(self.source, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def _number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def load_spec(path, system=None, ssp_path=None) -> SweepSpec:
    """Read and check a sweep specification (TOML).

    Parameters
    ----------
    path : path
        The specification file.
    system : System, optional
        The system the sweep runs (:func:`~carcosim.ssp.read_system` of ``ssp_path``). CarIsmc, or none given:
        the paper's scenarios (``base`` one of them, carcosim's parameter names). Any other system: ``base`` a
        scenario file of that system (:func:`~carcosim.analysis.anysystem.load_system_scenario`) or none (the
        .ssp's own experiment), the names of its components' parameters and inputs, ``metrics`` the recorded
        variables each run's row summarizes (default: every output of every component, at most 100).
    ssp_path : path, optional
        The .ssp of ``system``, for messages.

    Returns
    -------
    SweepSpec
        The validated spec: every varied name exists, every mode's values are applied to the base scenario once.

    Raises
    ------
    SweepError
        Naming the file and the key.
    """
    from ..analysis.anysystem import is_carcosim_system

    path = Path(path)
    if not path.is_file():
        raise SweepError(f"sweep specification {str(path)!r} does not exist")
    data = read_toml(path, "a valid TOML sweep specification", SweepError)
    allowed = {"name", "base", "samples", "seed", "step", "stop", "coupling", "vary", "modes", "reference_every",
               "metrics"}
    unknown = set(data) - allowed
    if unknown:
        raise SweepError(f"{path}: unknown key(s) {', '.join(sorted(unknown))}; expected {', '.join(sorted(allowed))}")

    def bad(msg):
        return SweepError(f"{path}: {msg}")

    samples = _whole(data, "samples", 1, 1, bad)
    seed = _whole(data, "seed", 0, 0, bad)
    reference_every = _whole(data, "reference_every", 1, 1, bad, " (1: every run)")
    for key in ("step", "stop"):
        if key in data and not (_number(data[key]) and data[key] > 0):
            raise bad(f"{key} must be a positive number, got {data[key]!r}")
    try:
        coupling = choice(Coupling, data.get("coupling", Coupling.GAUSS_SEIDEL.value), "coupling")
    except CarcosimError as e:
        raise bad(str(e)) from None
    target = (_SystemTarget(system, ssp_path, data, bad) if system is not None and not is_carcosim_system(system)
              else _PaperTarget(data, bad))
    varied = _varied(data.get("vary", {}), target, bad)
    if not varied and samples > 1:
        raise bad("samples > 1 with nothing in [vary]: every run would be the same")
    modes = _modes(data.get("modes"), target, bad)
    in_vary = {v.name for v in varied}
    for mode, ov in modes:
        for inst, param, _value in ov:
            if f"{inst}.{param}" in in_vary:
                raise bad(f"{inst}.{param} is set in two places, vary.{inst}.{param} and modes.{mode}: the sampled "
                          "value would replace the mode's (or the other way round), so the modes would not differ "
                          "as written; set each parameter in one place")
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not SAFE_NAME.fullmatch(name):
        raise bad(f"name must be 1-100 letters, digits, '_', '-' or '.', starting with a letter or digit (it names the "
                  f"output folder sweep-NAME); got {excerpt(name)}")
    for mode, _ov in modes:
        if not SAFE_NAME.fullmatch(str(mode)):
            raise bad(f"mode name {excerpt(mode)} must be 1-100 letters, digits, '_', '-' or '.' (it names runs)")
    n_grid = math.prod(len(v.args) for v in varied if v.kind == "grid")
    if samples * n_grid * len(modes) > MAX_RUNS:
        raise bad(f"{samples} samples x {n_grid} grid points x {len(modes)} modes = {samples * n_grid * len(modes)} "
                  f"runs, more than the {MAX_RUNS} a sweep may plan")
    # the fixed part must be valid: a bad step or stop is the spec's fault, not a failed run
    try:
        base_run = target.scenario.with_settings(step=data.get("step"), stop=data.get("stop"))
    except InvalidParameter as e:
        raise bad(str(e)) from None
    spec = SweepSpec(name=name, base=target.base, samples=samples, seed=seed,
                     varied=tuple(varied), modes=modes, step=data.get("step"), stop=data.get("stop"),
                     coupling=coupling, reference_every=reference_every, source=data, **target.fields(base_run))
    return spec


class _PaperTarget:
    """What a sweep of CarIsmc varies: the paper's scenarios (``base``), carcosim's parameter names."""

    def __init__(self, data: dict, bad):
        base = data.get("base", "paper-ismc")
        try:
            self.scenario = get_scenario(base)
        except CarcosimError as e:
            raise bad(f"base: {e}") from None
        self.base = str(base)
        if "metrics" in data:
            raise bad("metrics names what a sweep of another system summarizes; a sweep of CarIsmc records the "
                      "paper's metrics")

    def type_of(self, inst: str, param: str) -> str:
        return check_name(inst, param)

    def mode_values(self, overrides: list) -> tuple:
        """The mode's values, applied to the base scenario once (a value out of its domain raises)."""
        apply_overrides(self.scenario, overrides)
        return tuple(overrides)

    def fields(self, base_run) -> dict:
        return {}


MAX_METRICS = 100  # the variables a sweep of any system summarizes without being told which


class _SystemTarget:
    """What a sweep of any other system varies: its components' parameters and inputs, over the .ssp's experiment
    and an optional scenario file of the system (``base``); its rows summarize ``metrics``."""

    def __init__(self, system, ssp_path, data: dict, bad):
        from ..analysis.anysystem import (SYSTEM_CHECK_NAMES, ComponentVariables, check_names,
                                          load_system_scenario, no_system_scenario, recorded_variables,
                                          system_scenario, tracking_controller)

        self.variables = ComponentVariables(system)
        where = f"the system {system.name!r}"
        if "reference_every" in data:
            raise bad(f"reference_every: the monolithic reference is CarIsmc's; {where} has none (every run gets the "
                      "checks of any system and its base scenario's declared checks)")
        base = data.get("base")
        scenario = no_system_scenario()
        if base is not None:
            if not isinstance(base, str) or not base.lower().endswith(".toml"):
                raise bad(f"base = {excerpt(base)}: a sweep of {where} starts from a scenario file of that system "
                          "(.toml), or from the .ssp's own experiment when base is left out")
            try:
                scenario = load_system_scenario(base, system)
            except CarcosimError as e:
                raise bad(f"base: {e}") from None
        self.base = base or ""
        step = data.get("step", scenario["step"])
        stop = data.get("stop", scenario["stop"])
        if step is None and system.step is None:
            raise bad(f"no step: {where}'s DefaultExperiment names no baseStepSize; give step = SECONDS")
        if stop is None and not system.stop_declared:
            raise bad(f"no stop: {where}'s DefaultExperiment names no stopTime; give stop = SECONDS")
        try:
            self.scenario = system_scenario(system, ssp_path, scenario["overrides"], step=step, stop=stop,
                                            name=scenario["name"], checks=scenario["checks"],
                                            inputs=scenario["input"])
        except CarcosimError as e:
            raise bad(f"base: {e}") from None
        recorded = recorded_variables(system)
        controller, missing = tracking_controller(system)
        self.tracking = controller if controller is not None and not missing else None
        metrics = data.get("metrics")
        if metrics is None:
            outputs = [f"{c.name}.{n}" for c in system.components for n, k, _t in c.connectors if k == "output"]
            if len(outputs) > MAX_METRICS:
                raise bad(f"{where} has {len(outputs)} outputs: name the ones each run's row summarizes, metrics "
                          f"= [\"INSTANCE.VARIABLE\", ...] (without it, every output, at most {MAX_METRICS})")
            metrics = outputs
        if not isinstance(metrics, list) or not all(isinstance(m, str) for m in metrics) \
                or len(set(metrics)) != len(metrics):
            raise bad(f"metrics must be a list of distinct \"INSTANCE.VARIABLE\" names, got {excerpt(metrics)}")
        unknown = [m for m in metrics if m not in recorded]
        if unknown:
            raise bad(f"metrics: {excerpt(unknown[0])} is not recorded: {where} records "
                      f"{', '.join(recorded) or 'nothing'}")
        if not metrics and self.tracking is None:
            raise bad(f"{where} records no output a row could summarize: name some in metrics (recorded: "
                      f"{', '.join(recorded) or 'nothing'})")
        self.metrics = tuple(metrics)
        self.checks = SYSTEM_CHECK_NAMES + tuple(check_names(self.scenario.checks))
        self.units = {m: self.variables.unit(*split_name(m)) for m in self.metrics}

    def type_of(self, inst: str, param: str) -> str:
        from ..analysis.anysystem import value_kind

        fmi_type = self.variables.settable(inst, param).type
        self.units[f"{inst}.{param}"] = self.variables.unit(inst, param)
        kind = value_kind(fmi_type)
        if kind is None:
            raise OverrideError(f"{inst}.{param} is a {fmi_type}, which a sweep does not vary")
        return kind

    def mode_values(self, overrides: list) -> tuple:
        """The mode's values, each converted to its variable's type."""
        return tuple((inst, param, self.variables.value(inst, param, value)) for inst, param, value in overrides)

    def fields(self, base_run) -> dict:
        return {"any_system": True, "metrics": self.metrics, "tracking": self.tracking, "checks": self.checks,
                "base_run": base_run, "units": self.units}


def _whole(data: dict, key: str, default: int, lowest: int, bad, note: str = "") -> int:
    """``data[key]``, a whole number >= ``lowest`` (not a bool), or ``default``; else ``bad``'s error."""
    value = data.get(key, default)
    if not isinstance(value, int) or isinstance(value, bool) or value < lowest:
        raise bad(f"{key} must be an integer >= {lowest}{note}, got {value!r}")
    return value


def _varied(vary, target, bad) -> list:
    """The [vary] table as :class:`Varied` entries, each name and distribution checked."""
    if not isinstance(vary, dict):
        raise bad('[vary] must be a table of "INSTANCE.PARAM" = { uniform | normal | grid = [...] }')
    varied = []
    for name, dist in vary.items():
        try:
            fmi_type = target.type_of(*split_name(name))
        except CarcosimError as e:
            raise bad(f"vary: {e}") from None
        if not isinstance(dist, dict) or len(dist) != 1 or next(iter(dist)) not in DISTRIBUTIONS:
            raise bad(f"vary.{name} must be exactly one of {{ uniform = [lo, hi] }}, {{ normal = [mean, sd] }}, "
                      f"{{ grid = [v1, v2, ...] }}; got {dist!r}")
        kind, args = next(iter(dist.items()))
        if fmi_type in ("Boolean", "Integer"):  # drawn from a continuous distribution, every run failed
            if kind != "grid":
                example = "[false, true]" if fmi_type == "Boolean" else "[1, 2, 3]"
                article = "a" if fmi_type == "Boolean" else "an"
                raise bad(f"vary.{name}: {name} is {article} {fmi_type}, which {kind} cannot draw; vary it with a "
                          f"grid, e.g. grid = {example}")
            boolean = fmi_type == "Boolean"
            if not isinstance(args, list) or not all(isinstance(a, bool) if boolean else
                                                     isinstance(a, int) and not isinstance(a, bool) for a in args):
                values = "true and false" if boolean else "whole numbers"
                raise bad(f"vary.{name}.grid must be a list of {values} ({name}: {fmi_type}), got {excerpt(args)}")
        elif not isinstance(args, list) or not all(_number(a) for a in args):
            raise bad(f"vary.{name}.{kind} must be a list of finite numbers, got {args!r}")
        if kind == "uniform" and not (len(args) == 2 and args[0] <= args[1]):
            raise bad(f"vary.{name}.uniform must be [lo, hi] with lo <= hi, got {args!r}")
        if kind == "uniform" and not math.isfinite(args[1] - args[0]):
            raise bad(f"vary.{name}.uniform: the span of {args!r} is larger than a double holds")
        if kind == "normal" and not (len(args) == 2 and args[1] >= 0):
            raise bad(f"vary.{name}.normal must be [mean, sd] with sd >= 0, got {args!r}")
        if kind == "grid" and not args:
            raise bad(f"vary.{name}.grid must not be empty")
        if kind == "grid" and fmi_type == "Real":  # a grid of whole numbers on a Real gives it Reals
            args = [float(a) for a in args]
        varied.append(Varied(name, kind, tuple(args)))
    return varied


def _modes(modes_table, target, bad) -> tuple:
    """The [modes] tables as ``((mode, ((instance, parameter, value), ...)), ...)``, each value checked by the
    ``target`` once (a value of the wrong kind or outside its domain is the spec's fault, not a failed run);
    one mode ``base`` without them."""
    if modes_table is None:
        return (("base", ()),)
    if not isinstance(modes_table, dict) or not modes_table:
        raise bad('[modes] must hold one table per mode, e.g. [modes.ismc] "controller.ismc" = true')
    listed = []
    for mode, table in modes_table.items():
        if not isinstance(table, dict):
            raise bad(f"modes.{mode} must be a table of \"INSTANCE.PARAM\" = value")
        ov = []
        for key, value in table.items():
            try:
                inst, param = split_name(key)
                target.type_of(inst, param)
            except CarcosimError as e:
                raise bad(f"modes.{mode}: {e}") from None
            ov.append((inst, param, value))
        try:
            checked = target.mode_values(ov)
        except CarcosimError as e:
            raise bad(f"modes.{mode}: {e}") from None
        listed.append((mode, checked))
    return tuple(listed)
