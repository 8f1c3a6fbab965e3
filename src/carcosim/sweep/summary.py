"""The summary of a sweep: per mode, the distribution of the metrics; the influence of each parameter; plots."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..analysis import summary_markdown
from ..io.results import write_json_atomic
from .runlog import read_rows
from .spec import SUMMARY_METRICS, SweepSpec


def _float(text):
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


def summarize(out_dir, spec: SweepSpec) -> dict:
    """Per mode: counts and the distribution of the errors and chattering; the most influential parameter.

    Influence of a varied parameter: the largest |Spearman rank correlation| between it and the RMS position
    error over the successful runs of any mode. Writes summary.json, summary.md, boxplots.png, scatter.png.
    """

    out_dir = Path(out_dir)
    rows = read_rows(out_dir)
    modes = [m for m, _ in spec.modes]
    summary: dict = {"sweep": spec.name, "runs": len(rows), "modes": {}, "influence": {}}
    ok = {m: [r for r in rows if r["mode"] == m and r["status"] == "ok"] for m in modes}
    for m in modes:
        mine = [r for r in rows if r["mode"] == m]
        entry = {"runs": len(mine), "ok": len(ok[m]), "failed": len(mine) - len(ok[m]),
                 "checks_pass": sum(r.get("checks_pass") == "true" for r in ok[m]),
                 "reference_checked": sum(r.get("check_agrees_with_reference") in ("pass", "fail") for r in ok[m]),
                 "reference_pass": sum(r.get("check_agrees_with_reference") == "pass" for r in ok[m])}
        for key in SUMMARY_METRICS:
            x = np.array([_float(r[key]) for r in ok[m]])
            x = x[np.isfinite(x)]
            entry[key] = ({"min": float(x.min()), "p5": float(np.percentile(x, 5)),
                           "median": float(np.median(x)), "mean": float(x.mean()),
                           "p95": float(np.percentile(x, 95)), "max": float(x.max())} if len(x) else None)
        summary["modes"][m] = entry
    for v in spec.varied:
        best = 0.0
        for m in modes:
            pv = np.array([_float(r[v.name]) for r in ok[m]])
            ev = np.array([_float(r["rms_position_error_m"]) for r in ok[m]])
            good = np.isfinite(pv) & np.isfinite(ev)
            if good.sum() >= 3 and np.ptp(pv[good]) > 0 and np.ptp(ev[good]) > 0:
                best = max(best, abs(_spearman(pv[good], ev[good])))
        summary["influence"][v.name] = best
    summary["most_influential"] = (max(summary["influence"], key=summary["influence"].get)
                                   if summary["influence"] else None)

    write_json_atomic(out_dir / "summary.json", summary)
    _plots(out_dir, spec, ok, summary)
    (out_dir / "summary.md").write_text(summary_markdown(summary), encoding="utf-8")
    return summary


def _spearman(a, b) -> float:

    ra = np.argsort(np.argsort(a)).astype(float)
    rb = np.argsort(np.argsort(b)).astype(float)
    return float(np.corrcoef(ra, rb)[0, 1])


def _plots(out_dir, spec, ok, summary):
    import matplotlib  # lazy: start-up time

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: start-up time

    modes = list(ok)
    labels = {"rms_position_error_m": "RMS position error [m]", "peak_position_error_m": "peak position error [m]",
              "chattering_u1_per_s": "chattering u1 [m/s^2]", "chattering_u2_per_s": "chattering u2 [rad/s^2]"}
    fig, axes = plt.subplots(1, len(SUMMARY_METRICS), figsize=(4 * len(SUMMARY_METRICS), 4))
    for ax, key in zip(axes, SUMMARY_METRICS, strict=True):
        data = [np.array([_float(r[key]) for r in ok[m]]) for m in modes]
        data = [d[np.isfinite(d)] if len(d) else np.array([np.nan]) for d in data]
        ax.boxplot(data)
        ax.set_xticks(range(1, len(modes) + 1), modes)
        ax.set(title=labels[key], ylabel=labels[key])
    fig.suptitle(f"sweep {spec.name}: steady window (t >= 8 s), successful runs")
    fig.tight_layout()
    fig.savefig(out_dir / "boxplots.png", dpi=100)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    p = summary["most_influential"]
    for m in modes:
        if p is not None:
            ax.plot([_float(r[p]) for r in ok[m]], [_float(r["rms_position_error_m"]) for r in ok[m]], "o",
                    ms=3, label=m)
    ax.set(xlabel=p or "(nothing varied)", ylabel="RMS position error [m]",
           title=f"sweep {spec.name}: RMS error against the most influential parameter")
    if modes and p is not None:
        ax.legend()
    fig.tight_layout()
    fig.savefig(out_dir / "scatter.png", dpi=100)
    plt.close(fig)
