"""Pass/fail checks of a run, each with its value and threshold; evaluating a folder and checking it again."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..core.params import InvalidParameter
from ..errors import ResultError
from ..io.bounded import excerpt, read_json
from ..io.results import CHECKS_NAME, COLUMNS, METRICS_NAME, RUN_RECORD_NAME, read_results, write_json_atomic
from ..reference import reference_deviation, simulate_sampled
from ..scenarios import BUILTIN, apply_overrides
from .metrics import metrics, metrics_record, position_error

THRESHOLDS = {"reference_agreement_m": 1e-9, "nominal_error_m": 1e-3}


REFERENCE_KINDS = ("reference", "continuous reference")  # run.json's kind of a 'carcosim reference' folder

# every check a run can have (the last two apply to ISMC and to the nominal scenario only)
CHECK_NAMES = ("fmi_calls_ok", "all_values_finite", "agrees_with_reference", "sliding_variable_starts_at_zero",
               "nominal_error_within_1mm")


def _check(name, passed, value, threshold, note=""):
    return {"name": name, "pass": bool(passed), "value": value, "threshold": threshold, "note": note}


def _not_applicable(name, why):
    return {"name": name, "pass": True, "value": None, "threshold": None, "note": f"not applicable: {why}",
            "applies": False}


def checks(cols, scenario, coupling="gauss-seidel", fmi_calls_ok=True, reference=None,
           with_reference: bool = True, of_reference: bool = False) -> list:
    """Pass/fail checks of a run, each with its measured value and threshold.

    ``reference``: the monolithic reference's columns when the caller has them (else computed here);
    ``with_reference=False`` leaves ``agrees_with_reference`` out (a sweep's declared subset, ``reference_every``);
    ``of_reference``: the columns are the reference's own (``carcosim reference``), so the FMI check and the
    comparison with the reference do not apply and say so (``applies`` false).
    """
    if of_reference:
        out = [_not_applicable("fmi_calls_ok", "a reference simulation calls no FMU")]
    else:
        out = [_check("fmi_calls_ok", fmi_calls_ok, fmi_calls_ok, True, "every FMU call returned OK or warning")]
    finite = _all_finite(cols)
    out.append(_check("all_values_finite", finite, finite, True))
    if of_reference:
        out.append(_not_applicable("agrees_with_reference", "this folder is the reference itself"))
    elif with_reference:
        out.append(_reference_check(cols, scenario, coupling, reference))
    if scenario.controller.ismc:
        s0 = [float(cols["controller.s1"][0]), float(cols["controller.s2"][0])]
        out.append(_check("sliding_variable_starts_at_zero", s0 == [0.0, 0.0], s0, [0.0, 0.0]))
    if scenario.name == "nominal":
        peak = float(np.max(position_error(cols)))
        out.append(_check("nominal_error_within_1mm", peak <= THRESHOLDS["nominal_error_m"], peak,
                          THRESHOLDS["nominal_error_m"]))
    return out


def _all_finite(cols) -> bool:
    rows = getattr(cols, "rows", None)  # a run's Columns: its rows in one array, read in one pass
    owner = rows.base if rows is not None and rows.base is not None else rows
    if rows is not None and rows.shape[1:] == (len(cols),) and all(v.base is owner for v in cols.values()):
        return bool(np.isfinite(rows).all())
    return all(bool(np.all(np.isfinite(v))) for v in cols.values())


def _reference_check(cols, scenario, coupling, reference) -> dict:
    x, y = cols["plant.x"], cols["plant.y"]
    measured = None if reference is not None else reference_deviation(scenario, coupling, x, y)
    if measured is not None:
        ref_rows, dev = measured
    else:
        ref = reference if reference is not None else simulate_sampled(scenario, coupling=coupling)
        ref_rows = len(ref["time"])
        n = min(ref_rows, len(cols["time"]))
        # numpy's max: NaN when either is (Python's max would keep a first finite value)
        dev = float(np.max([np.max(np.abs(x[:n] - ref["plant.x"][:n])), np.max(np.abs(y[:n] - ref["plant.y"][:n]))]))
    same_len = ref_rows == len(cols["time"])
    return _check("agrees_with_reference", same_len and dev <= THRESHOLDS["reference_agreement_m"], dev,
                  THRESHOLDS["reference_agreement_m"],
                  f"max |x - x_ref|, |y - y_ref| against the monolithic {coupling} reference"
                  + ("" if same_len else f"; {len(cols['time'])} rows, reference has {ref_rows}"))


def _check_system_dir(out_dir: Path, meta: dict) -> list:
    """The checks of a folder of a system other than CarIsmc (run.json's ``"kind": "system"``), again."""
    from .anysystem import SystemScenario, declared_checks, system_checks

    _failed_run(out_dir, meta)
    declared = meta.get("declared_checks", [])
    try:
        sc = SystemScenario(str(meta["scenario"]), {}, meta["start"], meta["step"], meta["stop"])
        if not isinstance(declared, list) or not all(isinstance(c, dict) and c.get("kind") in (
                "bounds", "final", "reference") and isinstance(c.get("variable"), str) for c in declared):
            raise TypeError("declared_checks is not a list of checks")
    except (KeyError, TypeError, InvalidParameter) as e:
        raise ResultError(f"{out_dir}/{RUN_RECORD_NAME} is malformed: {e}") from None
    cols = read_results(out_dir, min_rows=2)
    try:
        return system_checks(cols, sc, meta.get("fmi_calls_ok") is True) + declared_checks(cols, declared)
    except (KeyError, TypeError, ValueError) as e:
        raise ResultError(f"{out_dir}/{RUN_RECORD_NAME}: a declared check is malformed: {e}") from None


def _failed_run(out_dir, meta: dict) -> None:
    """Refuse the folder of a failed run: nothing complete to check."""
    if meta.get("status") == "failed":
        failure = meta.get("failure") or {}
        error = str(failure.get("error"))
        when = "" if "at t =" in error else f"at t = {failure.get('time')!r} s: "  # the time once
        raise ResultError(f"{out_dir}: the run failed ({when}{error}); its rows are in results.incomplete.csv and "
                          "there is nothing complete to check")


def _run_record(out_dir) -> dict:
    """run.json of a folder, a JSON object."""
    meta = read_json(Path(out_dir) / RUN_RECORD_NAME, "a run record (run.json)", ResultError)
    if not isinstance(meta, dict):
        raise ResultError(f"{out_dir}/{RUN_RECORD_NAME} is not a run record: a JSON object was expected, got "
                          f"{type(meta).__name__}")
    return meta


def _scenario_of(out_dir):
    meta = _run_record(out_dir)
    where = f"{out_dir}/{RUN_RECORD_NAME}"
    missing = [k for k in ("scenario", "step", "stop", "coupling", "parameters") if k not in meta]
    if missing:
        raise ResultError(f"{where} is malformed: no {', '.join(repr(k) for k in missing)}")
    kinds = {"scenario": str, "coupling": str, "parameters": dict}
    wrong = [k for k, kind in kinds.items() if not isinstance(meta[k], kind)]
    wrong += [k for k in ("step", "stop") if isinstance(meta[k], bool) or not isinstance(meta[k], (int, float))]
    if "fmi_calls_ok" in meta and not isinstance(meta["fmi_calls_ok"], bool):  # "no" passed by its truth
        wrong.append("fmi_calls_ok")
    if wrong:
        shown = ", ".join(f"{k} = {excerpt(meta[k]) if isinstance(meta[k], str) else excerpt(json.dumps(meta[k]))}"
                          for k in wrong)
        raise ResultError(f"{where} is malformed: {shown}: not of its type")
    try:
        overrides = [(i, p, v) for i, vals in meta["parameters"].items() for p, v in vals.items()]
    except (ValueError, KeyError, AttributeError) as e:
        raise ResultError(f"{out_dir}/run.json is malformed: {e}") from None
    sc = apply_overrides(BUILTIN["paper-ismc"], overrides, name=meta["scenario"])
    return sc.with_settings(step=meta["step"], stop=meta["stop"]), meta


def evaluate_run(out_dir, scenario, coupling="gauss-seidel", fmi_calls_ok=True, quiet=False, columns=None,
                 reference=None) -> list:
    """Write metrics.json and checks.json next to the results.csv and run.json of a run
    (:func:`~carcosim.cosim.run_scenario`); print failed checks; return the checks (as written).

    ``columns``: the run's columns when the caller has them (``RunResult.columns``), else read from results.csv;
    ``reference``: the monolithic reference's columns when the caller computed them (a
    :class:`~carcosim.reference.BackgroundReference`), else computed here."""
    out_dir = Path(out_dir)
    cols = columns if columns is not None else read_results(out_dir)
    write_json_atomic(out_dir / METRICS_NAME, metrics_record(metrics(cols)))
    result = checks(cols, scenario, coupling, fmi_calls_ok, reference=reference)
    write_json_atomic(out_dir / CHECKS_NAME, result)
    failed = [c for c in result if not c["pass"]]
    if not quiet:
        for c in failed:
            print(f"carcosim: check failed: {c['name']}: value {c['value']!r}, threshold {c['threshold']!r}")
    return result


def check_dir(out_dir) -> list:
    """Re-evaluate the checks of a saved result folder.

    Parameters
    ----------
    out_dir : path
        A folder with results.csv and run.json (as written by :func:`~carcosim.cosim.run_scenario`).

    Returns
    -------
    list of dict
        One check each: ``name``, ``pass``, ``value``, ``threshold``.
    """
    out_dir = Path(out_dir)
    if not (out_dir / RUN_RECORD_NAME).is_file():
        raise ResultError(f"{out_dir}: no run.json (not a folder written by 'carcosim run')")
    meta = _run_record(out_dir)
    if meta.get("kind") == "system":
        return _check_system_dir(out_dir, meta)
    sc, meta = _scenario_of(out_dir)
    _failed_run(out_dir, meta)
    cols = read_results(out_dir, required=COLUMNS, min_rows=2)
    return checks(cols, sc, meta["coupling"], meta.get("fmi_calls_ok", True),
                  of_reference=meta.get("kind") in REFERENCE_KINDS)
