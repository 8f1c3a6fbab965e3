"""A sweep's specification (TOML): what is varied, how, in which modes; read and checked once."""

from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import CarcosimError, InvalidParameter, SweepError
from ..io.bounded import excerpt, read_toml
from ..options import Coupling, choice
from ..scenarios import apply_overrides, check_name, get_scenario, split_name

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


def load_spec(path) -> SweepSpec:
    """Read and check a sweep specification (TOML).

    Parameters
    ----------
    path : path
        The specification file.

    Returns
    -------
    SweepSpec
        The validated spec: every varied name exists, every mode's values are applied to the base scenario once.

    Raises
    ------
    SweepError
        Naming the file and the key.
    """
    path = Path(path)
    if not path.is_file():
        raise SweepError(f"sweep specification {str(path)!r} does not exist")
    data = read_toml(path, "a valid TOML sweep specification", SweepError)
    allowed = {"name", "base", "samples", "seed", "step", "stop", "coupling", "vary", "modes", "reference_every"}
    unknown = set(data) - allowed
    if unknown:
        raise SweepError(f"{path}: unknown key(s) {', '.join(sorted(unknown))}; expected {', '.join(sorted(allowed))}")

    def bad(msg):
        return SweepError(f"{path}: {msg}")

    base = data.get("base", "paper-ismc")
    try:
        base_scenario = get_scenario(base)
    except CarcosimError as e:
        raise bad(f"base: {e}") from None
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
    varied = _varied(data.get("vary", {}), bad)
    if not varied and samples > 1:
        raise bad("samples > 1 with nothing in [vary]: every run would be the same")
    modes = _modes(data.get("modes"), base_scenario, bad)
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
    spec = SweepSpec(name=name, base=str(base), samples=samples, seed=seed,
                     varied=tuple(varied), modes=modes, step=data.get("step"), stop=data.get("stop"),
                     coupling=coupling, reference_every=reference_every, source=data)
    # the fixed part must be valid: a bad step or stop is the spec's fault, not a failed run
    try:
        base_scenario.with_settings(step=spec.step, stop=spec.stop)
    except InvalidParameter as e:
        raise bad(str(e)) from None
    return spec


def _whole(data: dict, key: str, default: int, lowest: int, bad, note: str = "") -> int:
    """``data[key]``, a whole number >= ``lowest`` (not a bool), or ``default``; else ``bad``'s error."""
    value = data.get(key, default)
    if not isinstance(value, int) or isinstance(value, bool) or value < lowest:
        raise bad(f"{key} must be an integer >= {lowest}{note}, got {value!r}")
    return value


def _varied(vary, bad) -> list:
    """The [vary] table as :class:`Varied` entries, each name and distribution checked."""
    if not isinstance(vary, dict):
        raise bad('[vary] must be a table of "INSTANCE.PARAM" = { uniform | normal | grid = [...] }')
    varied = []
    for name, dist in vary.items():
        try:
            fmi_type = check_name(*split_name(name))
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
        varied.append(Varied(name, kind, tuple(args)))
    return varied


def _modes(modes_table, base_scenario, bad) -> tuple:
    """The [modes] tables as ``((mode, ((instance, parameter, value), ...)), ...)``, each value applied to the
    base scenario once (a value of the wrong kind or outside its domain is the spec's fault, not a failed run);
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
                check_name(inst, param)
            except CarcosimError as e:
                raise bad(f"modes.{mode}: {e}") from None
            ov.append((inst, param, value))
        try:
            apply_overrides(base_scenario, ov)
        except CarcosimError as e:
            raise bad(f"modes.{mode}: {e}") from None
        listed.append((mode, tuple(ov)))
    return tuple(listed)
