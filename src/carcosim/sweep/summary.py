"""The summary of a sweep: per mode, the distribution of the metrics; the influence of each parameter; plots."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..interrupts import import_held, pyplot
from ..analysis import METRIC_UNITS, summary_markdown
from ..io.atomic import file_stamp, save_figure, write_text_atomic
from ..errors import SweepError
from ..io.bounded import read_json
from ..io.results import write_json_atomic
from .runlog import read_rows
from .spec import RUNS_FILE, SUMMARY_METRICS, SweepSpec


def _float(text):
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


def summary_metrics(spec: SweepSpec) -> dict:
    """The metrics a sweep's summary describes, ``{runs.csv column: unit}``, the first the one each parameter's
    influence is measured on: the paper's errors and chattering (CarIsmc, or another system that
    IsmcController.fmu drives), then, for another system, the final value of each variable of its ``metrics``."""
    from ..analysis.anysystem import STATISTICS

    keys = {k: METRIC_UNITS[k] for k in SUMMARY_METRICS} if not spec.any_system or spec.tracking else {}
    keys.update({f"{m}_{STATISTICS[0]}": spec.units.get(m) or "-" for m in spec.metrics})
    return keys


def summarize(out_dir, spec: SweepSpec) -> dict:
    """Per mode: counts and the distribution of each metric (:func:`summary_metrics`); the most influential
    parameter.

    Influence of a varied parameter: the largest |Spearman rank correlation| between it and the first metric
    (the RMS position error, where the paper's metrics apply) over the successful runs of any mode. Writes
    summary.json, summary.md, boxplots.png, scatter.png.
    """

    out_dir = Path(out_dir)
    rows_digest = file_stamp(out_dir / RUNS_FILE)
    rows = read_rows(out_dir)
    modes = [m for m, _ in spec.modes]
    units = summary_metrics(spec)
    objective = next(iter(units))
    summary: dict = {"sweep": spec.name, "runs": len(rows), "modes": {}, "influence": {},
                     "kind": "system" if spec.any_system else "carcosim", "metrics": units, "objective": objective}
    ok = {m: [r for r in rows if r["mode"] == m and r["status"] == "ok"] for m in modes}
    for m in modes:
        mine = [r for r in rows if r["mode"] == m]
        entry = {"runs": len(mine), "ok": len(ok[m]), "failed": len(mine) - len(ok[m]),
                 "diverged": sum(r["status"] == "diverged" for r in mine),
                 "checks_pass": sum(r.get("checks_pass") == "true" for r in ok[m]),
                 "reference_checked": sum(r.get("check_agrees_with_reference") in ("pass", "fail") for r in ok[m]),
                 "reference_pass": sum(r.get("check_agrees_with_reference") == "pass" for r in ok[m])}
        for key in units:
            x = np.array([_float(r[key]) for r in ok[m]])
            x = x[np.isfinite(x)]
            entry[key] = ({"min": float(x.min()), "p5": float(np.percentile(x, 5)),
                           "median": float(np.median(x)), "mean": float(x.mean()),
                           "p95": float(np.percentile(x, 95)), "max": float(x.max())} if len(x) else None)
        summary["modes"][m] = entry
    summary["paired"] = _paired(rows, modes) if objective == SUMMARY_METRICS[0] else []
    summary["influence_n"] = min((len(ok[m]) for m in modes), default=0)
    summary["influence_min_n"] = MIN_INFLUENCE_N
    for v in spec.varied:
        best = 0.0
        for m in modes:
            pv = np.array([_float(r[v.name]) for r in ok[m]])
            ev = np.array([_float(r[objective]) for r in ok[m]])
            good = np.isfinite(pv) & np.isfinite(ev)
            if good.sum() >= 3 and np.ptp(pv[good]) > 0 and np.ptp(ev[good]) > 0:
                best = max(best, abs(_spearman(pv[good], ev[good])))
        summary["influence"][v.name] = best
    summary["most_influential"] = (max(summary["influence"], key=summary["influence"].get)
                                   if summary["influence"] else None)

    _plots(out_dir, spec, ok, summary)
    write_text_atomic(out_dir / "summary.md", summary_markdown(summary))
    # last: the record that the files above summarize these rows (summary_if_current)
    write_json_atomic(out_dir / "summary.json", {**summary, "runs_csv": rows_digest})
    return summary


SUMMARY_FILES = ("summary.md", "boxplots.png", "scatter.png")


def summary_if_current(out_dir, digest: str | None) -> dict | None:
    """The summary already in ``out_dir`` when it was made from runs.csv as it is (its stamp ``digest``,
    :func:`~carcosim.io.atomic.file_stamp`) and its files are all there, else None: a resumed sweep with no
    new row does not summarize 100 000 rows again.

    Parameters
    ----------
    out_dir : path
        The sweep's folder.
    digest : str or None
        runs.csv's stamp (None: unknown, the summary is made again).

    Returns
    -------
    dict or None
        As :func:`summarize` returns it.
    """
    out_dir = Path(out_dir)
    if digest is None or not all((out_dir / name).is_file() for name in SUMMARY_FILES):
        return None
    try:
        summary = read_json(out_dir / "summary.json", "a sweep summary (summary.json)", SweepError)
    except SweepError:
        return None
    if not isinstance(summary, dict) or summary.pop("runs_csv", None) != digest:
        return None
    return summary


MIN_INFLUENCE_N = 20  # below it, a rank correlation is reported with a caveat


def _paired(rows, modes) -> list:
    """Each later mode against the first, on the realizations where both ran: how often it has the lower steady
    RMS error, the exact sign-test interval of that fraction, the median ratios of RMS error and chattering of u2."""
    binomtest = import_held("scipy.stats").binomtest  # lazy: start-up time

    out: list[dict] = []
    if len(modes) < 2:
        return out
    by = {(r["realization"], r["mode"]): r for r in rows if r["status"] == "ok"}
    first = modes[0]
    for m in modes[1:]:
        pairs = [(by[(k, first)], by[(k, m)]) for k, mode in by if mode == m and (k, first) in by]
        n = len(pairs)
        if n == 0:
            continue
        rms = [(_float(b["rms_position_error_m"]), _float(a["rms_position_error_m"])) for a, b in pairs]
        better = sum(x < y for x, y in rms)
        ci = binomtest(better, n).proportion_ci(confidence_level=0.95, method="exact")
        chat = [_float(b["chattering_u2_per_s"]) / _float(a["chattering_u2_per_s"]) for a, b in pairs
                if _float(a["chattering_u2_per_s"]) > 0]
        out.append({"mode": m, "against": first, "n": n, "better": better, "fraction": better / n,
                    "ci": [float(ci.low), float(ci.high)],
                    "median_rms_ratio": float(np.median([x / y for x, y in rms if y > 0])),
                    "median_chattering_u2_ratio": float(np.median(chat)) if chat else math.nan})
    return out


def _spearman(a, b) -> float:

    ra = np.argsort(np.argsort(a)).astype(float)
    rb = np.argsort(np.argsort(b)).astype(float)
    return float(np.corrcoef(ra, rb)[0, 1])


def _unit(full_name: str, spec: SweepSpec) -> str:
    """The unit of a varied parameter, INSTANCE.PARAM, from the parameter tables, or its FMU's for another system
    ('-' when it has none)."""
    from ..core.params import CONTROLLER_VARIABLES, PLANT_VARIABLES

    if spec.any_system:
        unit = spec.units.get(full_name)
        return unit if unit and unit != "1" else "-"
    instance, _, name = full_name.partition(".")
    table = PLANT_VARIABLES if instance == "plant" else CONTROLLER_VARIABLES
    unit = next((u for n, _k, u, _d in table if n == name), "")
    return unit if unit and unit != "1" else "-"


_LABELS = {"rms_position_error_m": "RMS position error", "peak_position_error_m": "peak position error",
           "chattering_u1_per_s": "chattering u1", "chattering_u2_per_s": "chattering u2"}
MAX_BOXPLOTS = 4  # the metrics the boxplots draw, in summary_metrics order


def _label(key: str) -> str:
    """A metric's name on a figure: the paper's in words, ``VARIABLE_final`` as "final VARIABLE"."""
    if key in _LABELS:
        return _LABELS[key]
    return f"final {key.removesuffix('_final')}" if key.endswith("_final") else key


def _plots(out_dir, spec, ok, summary):
    plt = pyplot()  # lazy: start-up time

    modes = list(ok)
    units = summary["metrics"]
    keys = list(units)[:MAX_BOXPLOTS]
    labels = {k: f"{_label(k)} [{units[k]}]" for k in keys}  # units from the one table, or the FMU's
    fig, axes = plt.subplots(1, len(keys), figsize=(4 * len(keys), 4.2), layout="constrained", squeeze=False)
    for ax, key in zip(axes[0], keys, strict=True):
        paper = key in _LABELS  # v_c's chattering is orders of magnitude below ISMC's: log scales
        data = [np.array([_float(r[key]) for r in ok[m]]) for m in modes]
        data = [d[np.isfinite(d) & ((d > 0) if paper else True)] if len(d) else np.array([np.nan]) for d in data]
        ax.boxplot([d if len(d) else np.array([np.nan]) for d in data])
        if paper:
            ax.set_yscale("log")
        ax.set_xticks(range(1, len(modes) + 1), modes)
        ax.set(title=labels[key], ylabel=f"{labels[key]}{' (log)' if paper else ''}")
        ax.grid(True, which="both", alpha=0.3)
    window = " steady window (t >= 8 s)," if keys[0] in _LABELS else ""
    fig.suptitle(f"sweep {spec.name}:{window} successful runs of each mode")
    save_figure(fig, out_dir / "boxplots.png", dpi=150)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6.5, 4.5), layout="constrained")
    p = summary["most_influential"]
    objective = summary["objective"]
    for m in modes:
        if p is not None:
            ax.plot([_float(r[p]) for r in ok[m]], [_float(r[objective]) for r in ok[m]], "o", ms=3, label=m)
    what = "steady RMS position error" if objective == SUMMARY_METRICS[0] else _label(objective)
    ax.set(xlabel=f"{p} [{_unit(p, spec)}]" if p else "(nothing varied) [-]", ylabel=f"{what} [{units[objective]}]",
           title=f"sweep {spec.name}: {what} against\nthe most influential parameter, every mode")
    ax.grid(True, alpha=0.3)
    if modes and p is not None:
        ax.legend(title="mode")
    save_figure(fig, out_dir / "scatter.png", dpi=150)
    plt.close(fig)
