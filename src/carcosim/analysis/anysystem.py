"""Any SSP system of co-simulation FMUs through carcosim's master: what a run of it is (:class:`SystemScenario`: the
values given to its components, its clock), made from the .ssp and the command line (:func:`system_scenario`), and
the checks that apply to every system (:func:`system_checks`: every FMI call returned OK, every recorded value is
finite, the run reached its stop time).

CarIsmc (components ``plant`` and ``controller`` of carcosim's two FMUs) is the system the paper's scenarios,
metrics and checks are written for (:func:`is_carcosim_system`); any other system runs here with its own
experiment and ``--set INSTANCE.VARIABLE=VALUE``.
"""

from __future__ import annotations

import math
from dataclasses import field, replace

import numpy as np

from ..core.params import InvalidParameter
from ..core.records import Record, record
from ..errors import OverrideError, SspError
from ..scenarios.model import check_clock
from ..scenarios.names import coerce_typed

__all__ = ["SystemScenario", "system_scenario", "is_carcosim_system", "system_checks", "SYSTEM_CHECK_NAMES",
           "tracking_metrics", "TRACKING_COLUMNS", "load_system_scenario", "declared_checks", "check_names",
           "ComponentVariables", "recorded_variables", "tracking_controller", "STATISTICS", "output_statistics",
           "select_columns", "value_kind", "input_targets", "no_system_scenario"]

# what the paper's tracking metrics read of IsmcController.fmu, whatever drives it: its measured position (its inputs
# x, y: the plant's, as it sees them) and its outputs
TRACKING_COLUMNS = ("x", "y", "x_r", "y_r", "u1", "u2", "s1", "s2")

SYSTEM_CHECK_NAMES = ("fmi_calls_ok", "all_values_finite", "reached_stop_time")
_SETTABLE = ("parameter", "input")  # the causalities a value may be given to before the run


@record(frozen=True, repr=False, eq=False)
class SystemScenario(Record):
    """One run of any system: its name, the values given to its components' variables (``{instance: {variable:
    value}}``, over the .ssp's bindings), the clock ``[start, stop]`` at ``step``."""

    name: str
    parameters: dict = field(default_factory=dict)
    start: float = 0.0
    step: float = 1e-3
    stop: float = 1.0
    checks: list = field(default_factory=list)  # declared by a scenario file (load_system_scenario)
    # an input table (carcosim.cosim.inputs) and what it drives: ((column, instance, input, kind), ...)
    input_table: object = None
    input_targets: tuple = ()

    def __post_init__(self):
        check_clock(self.start, self.stop, self.step)

    @property
    def stop_time(self) -> float:
        return self.stop

    @property
    def any_system(self) -> bool:
        """Marks the run record of a system other than CarIsmc (run.json's ``"kind": "system"``)."""
        return True

    @property
    def n_steps(self) -> int:
        return int(round((self.stop - self.start) / self.step))

    def values(self) -> dict:
        """The values given to the components, ``{instance: {variable: value}}`` (a copy)."""
        return {inst: dict(vals) for inst, vals in self.parameters.items()}

    def with_values(self, values) -> "SystemScenario":
        """This run with ``values`` (``(instance, variable, value)``, each of its variable's type: a sweep's
        checked values) given over its own."""
        merged = self.values()
        for inst, param, value in values:
            merged.setdefault(inst, {})[param] = value
        return replace(self, parameters=merged)

    def with_settings(self, step=None, stop=None, name=None) -> "SystemScenario":
        return replace(self, step=self.step if step is None else step, stop=self.stop if stop is None else stop,
                       name=self.name if name is None else name)


def is_carcosim_system(system) -> bool:
    """Whether ``system`` is CarIsmc's shape: components ``plant`` and ``controller`` and nothing else, the
    systems the paper's scenarios parametrize (their FMUs are checked as they load)."""
    return sorted(c.name for c in system.components) == ["controller", "plant"]


class ComponentVariables:
    """The variables of a system's components, each FMU's model description read once, on first use: which may be
    given a value before a run (parameters and inputs, not constants), of which type and unit."""

    def __init__(self, system):
        self.system = system
        self._by_name = {c.name: c for c in system.components}
        self._variables: dict = {}

    def variable(self, inst: str, name: str):
        """The fmpy ModelVariable of ``inst.name``; :class:`OverrideError` naming it when there is none."""
        from ..fmu.validate import fmpy_description  # lazy: start-up time

        comp = self._by_name.get(inst)
        if comp is None:
            raise OverrideError(f"unknown instance {inst!r} in {inst}.{name}: the system {self.system.name!r} has "
                                f"{', '.join(sorted(self._by_name)) or 'no components'}")
        if inst not in self._variables:
            self._variables[inst] = {v.name: v for v in fmpy_description(comp.fmu).modelVariables}
        v = self._variables[inst].get(name)
        if v is None:
            raise OverrideError(f"unknown variable {inst}.{name}: the FMU of {inst!r} has no variable {name!r}")
        return v

    def settable(self, inst: str, name: str):
        """:meth:`variable`, refused (naming it) unless it is a parameter or an input that is no constant."""
        v = self.variable(inst, name)
        if v.causality not in _SETTABLE or v.variability == "constant":
            raise OverrideError(f"{inst}.{name} is a {v.variability} {v.causality}: a value is given to a "
                                "parameter or an input before the run")
        return v

    def value(self, inst: str, name: str, raw):
        """``raw`` (a string as typed, or a number or bool) as a value of the settable ``inst.name``'s type."""
        return coerce_typed(f"{inst}.{name}", self.settable(inst, name).type, raw, finite=True)

    def unit(self, inst: str, name: str) -> str | None:
        """The unit of ``inst.name``: its FMU variable's, else the one its connector declares in the .ssd."""
        from ..ssp.units import variable_unit

        return variable_unit(self.variable(inst, name)) or self.system.connector_units.get((inst, name))


def value_kind(fmi_type: str) -> str | None:
    """What carcosim exchanges a variable of ``fmi_type`` (FMI 2.0's or 3.0's names) as: Real, Integer or Boolean,
    None for a type it gives no value (String, Enumeration, ...)."""
    if fmi_type in ("Real", "Float64", "Float32"):
        return "Real"
    if fmi_type == "Boolean":
        return "Boolean"
    if fmi_type == "Integer" or fmi_type.startswith(("Int", "UInt")):
        return "Integer"
    return None


def input_targets(system, table, variables: ComponentVariables) -> tuple[tuple[str, str, str, str], ...]:
    """What each column of the input ``table`` drives: an input connector of the system (every component input it
    is connected to), or ``INSTANCE.VARIABLE``, an input connector of a component that no connection drives.

    Parameters
    ----------
    system : System
        As read.
    table : InputTable
        As :func:`carcosim.cosim.inputs.read_input_table` reads it.
    variables : ComponentVariables
        The system's variables (their types).

    Returns
    -------
    tuple
        ``((column, instance, input, kind), ...)``, kind Real, Integer or Boolean.

    Raises
    ------
    OverrideError
        A column that names neither, an input some connection drives, an input two columns give, a type
        carcosim gives no value.
    """
    from ..io.bounded import excerpt

    driven = {(e, ec): f"{s}.{sc}" for s, sc, e, ec in system.connections}
    system_inputs: dict[str, list] = {}
    for s, sc, e, ec in system.boundary:
        if s is None and e is not None:
            system_inputs.setdefault(sc, []).append((e, ec))
    free = [f"{c.name}.{n}" for c in system.components for n, k, _t in c.connectors
            if k == "input" and (c.name, n) not in driven]
    by_name = {c.name: c for c in system.components}
    seen: dict[tuple, str] = {}
    targets = []
    where = f"input table {table.path!r}"
    for column in table.columns:
        if column in system_inputs:
            ends = system_inputs[column]
        else:
            inst, _dot, var = column.partition(".")
            comp = by_name.get(inst)
            if comp is None or not any(n == var and k == "input" for n, k, _t in comp.connectors):
                known = sorted(system_inputs) + free
                raise OverrideError(f"{where}: column {excerpt(column)} is neither an input of the system connected to "
                                    "its components nor INSTANCE.VARIABLE of a component's input connector; it may "
                                    f"give {', '.join(known[:20]) or 'nothing'}")
            if (inst, var) in driven:
                raise OverrideError(f"{where}: {column} is driven by the connection {driven[inst, var]} -> {column}; "
                                    "the table gives inputs that nothing else drives")
            ends = [(inst, var)]
        for end in ends:
            if end in seen:
                raise OverrideError(f"{where}: {end[0]}.{end[1]} is given twice, by the columns {seen[end]} and "
                                    f"{column}")
            seen[end] = column
            fmi_type = variables.variable(*end).type
            kind = value_kind(fmi_type)
            if kind is None:
                raise OverrideError(f"{where}: {end[0]}.{end[1]} is a {fmi_type}, to which carcosim gives no value")
            targets.append((column, end[0], end[1], kind))
    return tuple(targets)


def system_scenario(system, ssp_path, overrides=(), step=None, stop=None, name=None, checks=(),
                    inputs=None) -> SystemScenario:
    """The run of ``system`` (read from ``ssp_path``) that the command line asks: ``overrides`` (``(instance,
    variable, raw value)``, as ``--set`` gives them) checked against the FMUs' model descriptions and converted to
    their types, the clock from the .ssp's DefaultExperiment (start, stop, the OSP FixedStepAlgorithm's
    baseStepSize) unless ``step`` or ``stop`` replace it.

    Parameters
    ----------
    system : System
        As :func:`~carcosim.ssp.read_system` returns it.
    ssp_path : path
        Its file, for messages.
    overrides : iterable of (str, str, object), optional
        The values to give.
    step, stop : float, optional
        Replace the experiment's.
    name : str, optional
        The run's name (default: the system's).
    checks : list of dict, optional
        Declared checks (:func:`load_system_scenario`).
    inputs : path, optional
        An input table (:mod:`carcosim.cosim.inputs`): values over time for inputs no connection drives.

    Returns
    -------
    SystemScenario
        Validated.

    Raises
    ------
    OverrideError
        An unknown instance or variable, one that is no parameter or input, a value not of its type.
    SspError
        No step, or no stop, in the .ssp and none given.
    """
    variables = ComponentVariables(system)
    values: dict = {}
    for inst, param, raw in overrides:
        values.setdefault(inst, {})[param] = variables.value(inst, param, raw)
    step = step if step is not None else system.step
    if step is None:
        raise SspError(f"{ssp_path}: no communication step: its DefaultExperiment names no baseStepSize (an OSP "
                       "FixedStepAlgorithm annotation); pass --step")
    if stop is None and not system.stop_declared:
        raise SspError(f"{ssp_path}: no stop time: its DefaultExperiment names no stopTime; pass --stop")
    stop = stop if stop is not None else system.stop
    table = None
    targets: tuple[tuple[str, str, str, str], ...] = ()
    if inputs is not None:
        from ..cosim.inputs import read_input_table  # lazy: start-up time

        table = read_input_table(inputs)
        targets = input_targets(system, table, variables)
    try:
        sc = SystemScenario(name or system.name, values, system.start, step, stop, list(checks), table, targets)
    except InvalidParameter as e:
        raise InvalidParameter(e.name, e.value, f"{e.reason} (the system {system.name!r} starts at "
                               f"{system.start!r} s)") from None
    if table is not None:  # its values fit the inputs they drive, its samples the memory: refused before the run
        from ..cosim.inputs import check_input_table

        check_input_table(table, [(column, kind) for column, _inst, _variable, kind in targets], sc.n_steps)
    return sc


def system_checks(columns: dict, scenario, fmi_calls_ok: bool) -> list:
    """The checks of any system's run, each ``{"name", "pass", "value", "threshold"}``: every FMI call returned
    OK (or a warning), every recorded value is finite, the last row is at the stop time.

    Parameters
    ----------
    columns : dict
        ``{column: array}`` of the run (``time`` first).
    scenario : SystemScenario
        What was run.
    fmi_calls_ok : bool
        What the master saw.

    Returns
    -------
    list of dict
        In :data:`SYSTEM_CHECK_NAMES` order.
    """
    t = np.asarray(columns["time"])
    bad = [name for name, col in columns.items() if not np.all(np.isfinite(col))]
    last = float(t[-1]) if len(t) else math.nan
    tolerance = max(1e-9 * scenario.step, 8 * math.ulp(max(abs(scenario.start), abs(scenario.stop))))
    return [
        {"name": "fmi_calls_ok", "pass": bool(fmi_calls_ok), "value": bool(fmi_calls_ok), "threshold": True},
        {"name": "all_values_finite", "pass": not bad, "value": bad[:10] if bad else len(columns) - 1,
         "threshold": "every recorded column finite"},
        {"name": "reached_stop_time", "pass": bool(abs(last - scenario.stop) <= tolerance), "value": last,
         "threshold": scenario.stop},
    ]


def recorded_variables(system) -> list:
    """The ``INSTANCE.VARIABLE`` columns a run of ``system`` records: every input and output connector of its
    components, in the .ssd's order."""
    return [f"{c.name}.{n}" for c in system.components for n, k, _t in c.connectors if k in ("input", "output")]


def select_columns(system, patterns) -> list:
    """The recorded columns of ``system`` (:func:`recorded_variables`) that ``patterns`` select: each a name or a
    shell-style pattern (``car.*``, ``ismc.u?``), matched case-sensitively; the selection in the system's order.

    Parameters
    ----------
    system : System
        As read.
    patterns : iterable of str
        What ``--record`` (or a scenario file's ``record``) gives.

    Returns
    -------
    list of str
        ``INSTANCE.VARIABLE`` names.

    Raises
    ------
    OverrideError
        A pattern that selects nothing, naming it and what the system records.
    """
    from fnmatch import fnmatchcase

    from ..io.bounded import excerpt

    recorded = recorded_variables(system)
    chosen: set[str] = set()
    for pattern in patterns:
        hits = {c for c in recorded if fnmatchcase(c, str(pattern))}
        if not hits:
            listed = ", ".join(recorded[:20]) + (f" and {len(recorded) - 20} more" if len(recorded) > 20 else "")
            raise OverrideError(f"record {excerpt(str(pattern))} selects nothing: the system {system.name!r} records "
                                f"{listed or 'nothing'}")
        chosen |= hits
    return [c for c in recorded if c in chosen]


def tracking_controller(system) -> tuple[str | None, list]:
    """The instance of IsmcController.fmu in ``system`` (the first, found by its FMU's modelName) and the columns
    its tracking metrics read that the system does not record: ``(None, [])`` without the controller."""
    from ..ssp.read import model_name

    found = [c.name for c in system.components if model_name(c.fmu) == "IsmcController"]
    if not found:
        return None, []
    recorded = set(recorded_variables(system))
    return found[0], [n for n in TRACKING_COLUMNS if f"{found[0]}.{n}" not in recorded]


STATISTICS = ("final", "min", "max")  # what a sweep records of each variable it summarizes, as VARIABLE_final, ...


def output_statistics(columns: dict, variables) -> dict:
    """``{VARIABLE_final, VARIABLE_min, VARIABLE_max}`` of each of ``variables`` in a run's columns (NaN for a
    run without rows).

    Parameters
    ----------
    columns : dict
        The run's ``{column: array}``.
    variables : iterable of str
        Recorded columns.

    Returns
    -------
    dict
        Floats, :data:`STATISTICS` of each variable in order.
    """
    out = {}
    for v in variables:
        y = np.asarray(columns[v], dtype=float)
        empty = not len(y)
        out[f"{v}_final"] = math.nan if empty else float(y[-1])
        out[f"{v}_min"] = math.nan if empty else float(np.min(y))
        out[f"{v}_max"] = math.nan if empty else float(np.max(y))
    return out


def tracking_metrics(system, columns: dict, controller: str | None = None) -> tuple[str | None, dict | None, str]:
    """The paper's tracking metrics of a run in which IsmcController.fmu drives some plant, whatever the plant is
    and whatever the instances are named: ``(controller instance, metrics, note)``.

    The metrics (:func:`carcosim.analysis.metrics.metrics`) read the controller's measured position (its inputs
    ``x``, ``y``: the plant's, in the controller's units once the master converted them) and its outputs; the
    component is found by its FMU's modelName. ``(None, None, why)`` when no component is the controller, or
    when the system does not record what the metrics read (its connectors do not name them).

    Parameters
    ----------
    system : System
        As read.
    columns : dict
        The run's ``{column: array}``.
    controller : str, optional
        The controller's instance, when the caller knows it (a sweep found it once): its FMU is not looked up again.

    Returns
    -------
    tuple
        ``(instance or None, metrics or None, note)``.
    """
    from .metrics import metrics

    name = controller if controller is not None else tracking_controller(system)[0]
    if name is None:
        return None, None, "no component is IsmcController.fmu"
    missing = [n for n in TRACKING_COLUMNS if f"{name}.{n}" not in columns]
    if missing:
        return name, None, (f"the system records no {', '.join(f'{name}.{n}' for n in missing)} (declare them as "
                            "connectors of the component to get the tracking metrics)")
    view = {"time": columns["time"], "plant.x": columns[f"{name}.x"], "plant.y": columns[f"{name}.y"]}
    view.update({f"controller.{n}": columns[f"{name}.{n}"] for n in TRACKING_COLUMNS[2:]})
    return name, metrics(view), f"{name} (IsmcController.fmu) tracking the plant it measures"


_CHECK_KINDS = {"bounds": ({"variable"}, {"min", "max"}), "final": ({"variable", "final"}, {"tolerance"}),
                "reference": ({"variable", "reference", "tolerance"}, {"rtol", "column"})}


def no_system_scenario() -> dict:
    """What :func:`load_system_scenario` gives without a file: nothing set, declared or selected (the .ssp's own
    experiment)."""
    return {"name": None, "step": None, "stop": None, "overrides": [], "checks": [], "record": None, "input": None}


def load_system_scenario(path, system) -> dict:
    """A scenario file of any system (TOML): ``name``, ``step``, ``stop``, ``record`` (the columns to record, as
    ``--record`` takes them: :func:`select_columns`), ``input`` (an input table, relative to the file), ``[set]``
    (``"INSTANCE.VARIABLE" = value``) and ``[[check]]`` tables, each one of: ``variable`` with ``min`` and/or
    ``max`` (every value within);
    ``variable``, ``final`` and optional ``tolerance`` (the last value, default 0); ``variable``, ``reference`` (a
    CSV file with a ``time`` column and one of the variable's name, or ``column``; relative to the scenario file)
    and ``tolerance`` (absolute; ``rtol`` relative), compared by :func:`carcosim.fmu.crosscheck.compare_signal`.

    Parameters
    ----------
    path : path
        The file.
    system : System
        The system it is for: the checks' variables must be recorded columns of it.

    Returns
    -------
    dict
        ``{"name", "step", "stop", "overrides": [(instance, variable, value)], "checks": [dict], "record":
        [pattern] or None, "input": path or None}``, the references' and the input table's paths made absolute.

    Raises
    ------
    ScenarioError
        Naming the file and the culprit.
    """
    from pathlib import Path

    from ..errors import ScenarioError
    from ..io.bounded import excerpt, read_toml
    from ..scenarios.files import SCENARIO_NAME
    from ..scenarios.names import split_name

    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"scenario file {str(path)!r} does not exist")
    data = read_toml(path, "a valid TOML scenario file", ScenarioError)
    unknown = set(data) - {"name", "step", "stop", "set", "check", "record", "input"}
    if unknown:
        raise ScenarioError(f"{path}: unknown key(s) {', '.join(sorted(unknown))}; a scenario of the system "
                            f"{system.name!r} has name, step, stop, record, input, a [set] table and [[check]] "
                            "tables")
    input_table = data.get("input")
    if input_table is not None and not isinstance(input_table, str):
        raise ScenarioError(f"{path}: input must be the path of an input table (CSV), got "
                            f"{excerpt(str(input_table))}")
    record = data.get("record")
    if record is not None and (not isinstance(record, list) or not all(isinstance(r, str) for r in record)):
        raise ScenarioError(f"{path}: record must be a list of \"INSTANCE.VARIABLE\" names or patterns, got "
                            f"{excerpt(str(record))}")
    table = data.get("set", {})
    if not isinstance(table, dict):
        raise ScenarioError(f"{path}: [set] must be a table of \"INSTANCE.VARIABLE\" = value")
    try:
        overrides = [split_name(k) + (v,) for k, v in table.items()]
    except OverrideError as e:
        raise ScenarioError(f"{path}: {e}") from None
    recorded = recorded_variables(system)
    checks = []
    raw = data.get("check", [])
    if not isinstance(raw, list):
        raise ScenarioError(f"{path}: check must be an array of tables, [[check]]")
    for i, spec in enumerate(raw, 1):
        where = f"{path}: check {i}"
        if not isinstance(spec, dict):
            raise ScenarioError(f"{where} must be a table")
        kind = next((k for k, (need, may) in _CHECK_KINDS.items() if need <= set(spec) <= need | may
                     and (k != "bounds" or set(spec) & may)), None)
        if kind is None:
            raise ScenarioError(f"{where} has the keys {', '.join(sorted(map(str, spec)))}: expected variable with "
                                "min and/or max; variable, final and tolerance; or variable, reference and "
                                "tolerance (rtol, column)")
        variable = spec["variable"]
        if variable not in recorded:
            raise ScenarioError(f"{where}: {excerpt(str(variable))} is not recorded: the system records "
                                f"{', '.join(sorted(recorded)) or 'nothing'}")
        numbers = {k: v for k, v in spec.items() if k in ("min", "max", "final", "tolerance", "rtol")}
        for k, v in numbers.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ScenarioError(f"{where}: {k} = {excerpt(str(v))} must be a finite number")
            if k in ("tolerance", "rtol") and v < 0:
                raise ScenarioError(f"{where}: {k} = {v!r} must be >= 0")
        check = {"kind": kind, **spec}
        if kind == "reference":
            check["reference"] = str((path.parent / str(spec["reference"])).resolve())
            check.setdefault("column", variable)
        checks.append(check)
    name = data.get("name", path.stem)
    if "name" in data and (not isinstance(name, str) or not SCENARIO_NAME.fullmatch(name)):
        raise ScenarioError(f"{path}: name must be 1-100 letters, digits, spaces or '_.+-', starting with a letter or "
                            f"digit; got {excerpt(str(name))}")
    return {"name": name, "step": data.get("step"), "stop": data.get("stop"), "overrides": overrides,
            "checks": checks, "record": record,
            "input": str((path.parent / input_table).resolve()) if input_table is not None else None}


def check_names(checks: list) -> list:
    """The name of each declared check (:func:`load_system_scenario`): ``KIND VARIABLE``, a second check of the
    same kind on the same variable ``KIND VARIABLE (2)``, and so on: names that tell checks apart (a sweep's
    columns)."""
    names: list[str] = []
    for c in checks:
        name = f"{c['kind']} {c['variable']}"
        n = sum(1 for x in names if x == name or x.startswith(f"{name} ("))
        names.append(name if n == 0 else f"{name} ({n + 1})")
    return names


def declared_checks(columns: dict, checks: list) -> list:
    """The results of a scenario's declared checks (:func:`load_system_scenario`) on a run's columns, each
    ``{"name", "pass", "value", "threshold"}``; a reference that cannot be read fails its check, saying why.

    Parameters
    ----------
    columns : dict
        The run's ``{column: array}``.
    checks : list of dict
        As :func:`load_system_scenario` gives them (run.json keeps them).

    Returns
    -------
    list of dict
        One result per check, in order.
    """
    from ..fmu.crosscheck import compare_signal
    from ..errors import ResultError
    from ..io.results import read_results

    out = []
    t = np.asarray(columns["time"])
    for c, name in zip(checks, check_names(checks), strict=True):
        variable = c["variable"]
        y = np.asarray(columns[variable]) if variable in columns else np.full(len(t), math.nan)
        if c["kind"] == "bounds":
            lo, hi = c.get("min", -math.inf), c.get("max", math.inf)
            inside = (y >= lo) & (y <= hi)
            first = None if inside.all() else float(t[np.argmin(inside)])
            out.append({"name": name, "pass": first is None,
                        "value": [float(np.min(y)), float(np.max(y))] if len(y) else None,
                        "threshold": [lo if math.isfinite(lo) else None, hi if math.isfinite(hi) else None],
                        **({"first_outside_s": first} if first is not None else {})})
        elif c["kind"] == "final":
            last, tol = float(y[-1]), float(c.get("tolerance", 0.0))
            out.append({"name": name, "pass": bool(abs(last - c["final"]) <= tol), "value": last,
                        "threshold": [c["final"], tol]})
        else:
            try:
                ref = read_results(c["reference"], required=("time", c["column"]), min_rows=1)
            except ResultError as e:
                out.append({"name": name, "pass": False, "value": None,
                            "threshold": c["tolerance"], "note": str(e)})
                continue
            found = compare_signal(t, y, ref["time"], ref[c["column"]], c["tolerance"], c.get("rtol", 0.0))
            out.append({"name": name, "pass": found.passed, "value": found.max_deviation,
                        "threshold": c["tolerance"], "points": found.points,
                        **({"first_outside_s": found.first_outside} if found.first_outside is not None else {})})
    return out
