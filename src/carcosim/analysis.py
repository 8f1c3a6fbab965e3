"""Metrics, checks, plots and the reproduction report of a run.

Declared once, here, before any result was looked at:

- the steady window is ``t >= STEADY_FROM`` (8 s): after the transient from the initial error;
- chattering of a signal: total variation per second of its high-frequency part (the signal minus its centred
  moving average over ``SMOOTH_STEPS`` communication steps), over the steady window;
- check thresholds per scenario (:data:`THRESHOLDS`): agreement with the monolithic reference of the same scenario
  and coupling to 1e-9 m; s(t0) = 0 exactly for ISMC; position error within 1 mm for ``nominal``.
"""

from __future__ import annotations

import html
import json
from pathlib import Path

import numpy as np

from .errors import ResultError
from .io.results import read_results, write_json_atomic
from .reference import simulate_sampled
from .scenarios import BUILTIN, apply_overrides

__all__ = ["STEADY_FROM", "METRIC_NAMES", "CHECK_NAMES", "metrics", "checks", "evaluate_run", "check_dir",
           "plot_dir", "write_report", "CLAIMS"]

STEADY_FROM = 8.0
SMOOTH_STEPS = 25
THRESHOLDS = {"reference_agreement_m": 1e-9, "nominal_error_m": 1e-3}


def _window(cols):
    return cols["time"] >= STEADY_FROM


def position_error(cols):
    return np.hypot(cols["plant.x"] - cols["controller.x_r"], cols["plant.y"] - cols["controller.y_r"])


def chattering(signal, time):
    """Total variation per second of the high-frequency part of ``signal`` (declared in the module docstring)."""
    if len(signal) < 2 * SMOOTH_STEPS:
        return float("nan")
    kernel = np.ones(SMOOTH_STEPS) / SMOOTH_STEPS
    smooth = np.convolve(signal, kernel, mode="same")
    hf = (signal - smooth)[SMOOTH_STEPS:-SMOOTH_STEPS]
    duration = time[-SMOOTH_STEPS - 1] - time[SMOOTH_STEPS]
    return float(np.sum(np.abs(np.diff(hf))) / duration) if duration > 0 else float("nan")


def metrics(cols) -> dict:
    """The figures of a run (units: m, 1/m, m/s, rad/s; effort in m^2/s + rad^2/s)."""
    t = cols["time"]
    w = _window(cols)
    window_from = STEADY_FROM
    if not np.any(w):  # a run shorter than the transient: the figures cover the whole run
        w = np.ones_like(t, dtype=bool)
        window_from = float(t[0])
    e = position_error(cols)
    u1, u2 = cols["controller.u1"], cols["controller.u2"]
    dt = np.diff(t)
    effort = float(np.sum((u1[:-1] ** 2 + u2[:-1] ** 2) * dt))
    return {
        "steady_window_from_s": window_from,
        "rms_position_error_m": float(np.sqrt(np.mean(e[w] ** 2))),
        "peak_position_error_m": float(np.max(e[w])),
        "final_position_error_m": float(e[-1]),
        "peak_position_error_whole_run_m": float(np.max(e)),
        "peak_abs_s1": float(np.max(np.abs(cols["controller.s1"][w]))),
        "peak_abs_s2": float(np.max(np.abs(cols["controller.s2"][w]))),
        "peak_abs_s1_whole_run": float(np.max(np.abs(cols["controller.s1"]))),
        "peak_abs_s2_whole_run": float(np.max(np.abs(cols["controller.s2"]))),
        "s_at_t0": [float(cols["controller.s1"][0]), float(cols["controller.s2"][0])],
        "chattering_u1_per_s": chattering(u1[w], t[w]),
        "chattering_u2_per_s": chattering(u2[w], t[w]),
        "control_effort": effort,
        "peak_abs_u1_mps": float(np.max(np.abs(u1))),
        "peak_abs_u2_radps": float(np.max(np.abs(u2))),
    }


METRIC_NAMES = (
    "steady_window_from_s", "rms_position_error_m", "peak_position_error_m", "final_position_error_m",
    "peak_position_error_whole_run_m", "peak_abs_s1", "peak_abs_s2", "peak_abs_s1_whole_run",
    "peak_abs_s2_whole_run", "s_at_t0", "chattering_u1_per_s", "chattering_u2_per_s", "control_effort",
    "peak_abs_u1_mps", "peak_abs_u2_radps",
)
# every check a run can have (the last two apply to ISMC and to the nominal scenario only)
CHECK_NAMES = ("fmi_calls_ok", "all_values_finite", "agrees_with_reference", "sliding_variable_starts_at_zero",
               "nominal_error_within_1mm")


def _check(name, passed, value, threshold, note=""):
    return {"name": name, "pass": bool(passed), "value": value, "threshold": threshold, "note": note}


def checks(cols, scenario, coupling="gauss-seidel", fmi_calls_ok=True, reference=None) -> list:
    """Pass/fail checks of a run, each with its measured value and threshold."""

    out = [_check("fmi_calls_ok", fmi_calls_ok, fmi_calls_ok, True, "every FMU call returned OK or warning")]
    finite = all(bool(np.all(np.isfinite(v))) for v in cols.values())
    out.append(_check("all_values_finite", finite, finite, True))
    ref = reference if reference is not None else simulate_sampled(scenario, coupling=coupling)
    n = min(len(ref["time"]), len(cols["time"]))
    dev = float(max(np.max(np.abs(cols["plant.x"][:n] - ref["plant.x"][:n])),
                    np.max(np.abs(cols["plant.y"][:n] - ref["plant.y"][:n]))))
    same_len = len(ref["time"]) == len(cols["time"])
    out.append(_check("agrees_with_reference", same_len and dev <= THRESHOLDS["reference_agreement_m"], dev,
                      THRESHOLDS["reference_agreement_m"],
                      f"max |x - x_ref|, |y - y_ref| against the monolithic {coupling} reference"
                      + ("" if same_len else f"; {len(cols['time'])} rows, reference has {len(ref['time'])}")))
    if scenario.controller.ismc:
        s0 = [float(cols["controller.s1"][0]), float(cols["controller.s2"][0])]
        out.append(_check("sliding_variable_starts_at_zero", s0 == [0.0, 0.0], s0, [0.0, 0.0]))
    if scenario.name == "nominal":
        peak = float(np.max(position_error(cols)))
        out.append(_check("nominal_error_within_1mm", peak <= THRESHOLDS["nominal_error_m"], peak,
                          THRESHOLDS["nominal_error_m"]))
    return out


def _scenario_of(out_dir):

    try:
        meta = json.loads((Path(out_dir) / "run.json").read_text())
        overrides = [(i, p, v) for i, vals in meta["parameters"].items() for p, v in vals.items()]
    except (ValueError, KeyError, AttributeError) as e:
        raise ResultError(f"{out_dir}/run.json is malformed: {e}") from None
    sc = apply_overrides(BUILTIN["paper-ismc"], overrides, name=meta["scenario"])
    return sc.with_settings(step=meta["step"], stop=meta["stop"]), meta


def evaluate_run(out_dir, scenario, coupling="gauss-seidel", fmi_calls_ok=True, quiet=False) -> bool:
    """Write metrics.json and checks.json next to the results.csv and run.json of a run
    (:func:`~carcosim.cosim.run_scenario`); print failed checks; True if all pass."""
    out_dir = Path(out_dir)
    cols = read_results(out_dir)
    write_json_atomic(out_dir / "metrics.json", metrics(cols))
    result = checks(cols, scenario, coupling, fmi_calls_ok)
    write_json_atomic(out_dir / "checks.json", result)
    failed = [c for c in result if not c["pass"]]
    if not quiet:
        for c in failed:
            print(f"carcosim: check failed: {c['name']}: value {c['value']!r}, threshold {c['threshold']!r}")
    return not failed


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
    if not (out_dir / "run.json").is_file():
        raise ResultError(f"{out_dir}: no run.json (not a folder written by 'carcosim run')")
    sc, meta = _scenario_of(out_dir)
    cols = read_results(out_dir)
    return checks(cols, sc, meta["coupling"], meta.get("fmi_calls_ok", True))


# --- plots ------------------------------------------------------------------------------------------------------

def plot_dir(out_dir, title=None) -> list:
    """The equivalents of the paper's Figs. 5-12 from a saved result, as PNG files in ``out_dir``."""
    import matplotlib  # lazy: start-up time

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: start-up time

    out_dir = Path(out_dir)
    c = read_results(out_dir)
    name = title or out_dir.name
    t = c["time"]
    files = []

    def save(fig, fname):
        fig.tight_layout()
        path = out_dir / fname
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path)

    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    ax.plot(c["plant.x"], c["plant.y"], "b-", label="robot")
    ax.plot(c["controller.x_r"], c["controller.y_r"], "r:", label="reference")
    ax.set(xlabel="x [m]", ylabel="y [m]", title=f"{name}: x-y path (Figs. 5/8)")
    ax.axis("equal")
    ax.legend()
    save(fig, "path.png")

    fig, axes = plt.subplots(4, 1, figsize=(7, 8), sharex=True)
    for ax, (var, ref, unit) in zip(axes, (("x", "x_r", "m"), ("y", "y_r", "m"), ("theta", "theta_r", "rad"),
                                           ("phi", "phi_r", "rad")), strict=True):
        ax.plot(t, c[f"plant.{var}"], "b-", label=var)
        ax.plot(t, c[f"controller.{ref}"], "r:", label=ref)
        ax.set_ylabel(f"{var} [{unit}]")
        ax.legend(loc="best")
    axes[0].set_title(f"{name}: states and references (Figs. 6/9)")
    axes[-1].set_xlabel("t [s]")
    save(fig, "states.png")

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(t, c["plant.x"] - c["controller.x_r"], label="e_x")
    ax.plot(t, c["plant.y"] - c["controller.y_r"], label="e_y")
    ax.set(xlabel="t [s]", ylabel="position error [m]", title=f"{name}: position error (Figs. 7/10)")
    ax.legend()
    save(fig, "error.png")

    def two_panels(top, bottom, title, fname):
        """Two stacked signals of the controller: (column, label, unit) each."""
        fig, axes = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
        for ax, (col, label, unit), color in zip(axes, (top, bottom), ("tab:blue", "tab:orange"), strict=True):
            ax.plot(t, c[f"controller.{col}"], label=label, color=color)
            ax.set_ylabel(f"{label} [{unit}]")
            ax.legend()
        axes[1].set_xlabel("t [s]")
        axes[0].set_title(f"{name}: {title}")
        save(fig, fname)

    two_panels(("u1", "u1", "m/s"), ("u2", "u2", "rad/s"), "control inputs (Fig. 11)", "inputs.png")
    two_panels(("s1", "s1", "1/m"), ("s2", "s2", "1/m"), "sliding variables (Fig. 12)", "sliding.png")
    return files


# --- the reproduction report --------------------------------------------------------------------------------------

CLAIMS = (
    "v_c alone: the position error does not converge (Figs. 5-7)",
    "ISMC: the position error converges quickly to zero (Fig. 10)",
    "ISMC: the reaching phase is eliminated, s stays at 0 from t0 (Fig. 12)",
    "ISMC: no chattering in u1 (Fig. 11)",
    "ISMC is more robust than v_c alone",
)
CONVERGED_M = 0.01  # declared: a steady-window peak error below 1 cm counts as converged


def verdicts(m_vc, m_ismc, m_nom, ismc_band) -> list:
    """One row per claim: (claim, measurement, verdict), from the metrics of the three scenarios."""
    rows = []
    v = m_vc["peak_position_error_m"]
    rows.append((CLAIMS[0], f"steady peak error {v:.4g} m, RMS {m_vc['rms_position_error_m']:.4g} m "
                 f"(converged means < {CONVERGED_M} m)", "reproduced" if v >= CONVERGED_M else "not reproduced"))
    p = m_ismc["peak_position_error_m"]
    ratio = m_ismc["rms_position_error_m"] / m_vc["rms_position_error_m"]
    verdict = "reproduced" if p < CONVERGED_M else ("partly" if ratio < 0.5 else "not reproduced")
    rows.append((CLAIMS[1], f"steady peak error {p:.4g} m, RMS {m_ismc['rms_position_error_m']:.4g} m "
                 f"({ratio:.2f} x v_c alone); nominal (no perturbation) peak {m_nom['peak_position_error_m']:.2g} m",
                 verdict))
    s_peak = max(m_ismc["peak_abs_s1_whole_run"], m_ismc["peak_abs_s2_whole_run"])
    s0_zero = m_ismc["s_at_t0"] == [0.0, 0.0]
    verdict = "reproduced" if s0_zero and s_peak <= ismc_band else ("partly" if s0_zero else "not reproduced")
    rows.append((CLAIMS[2], f"s(t0) = {m_ismc['s_at_t0']}; peak |s| over the run {s_peak:.3g} "
                 f"against the sampling band 2 M sigma_dot_max h = {ismc_band:.3g}; steady-window peak "
                 f"|s1| {m_ismc['peak_abs_s1']:.3g}, |s2| {m_ismc['peak_abs_s2']:.3g}", verdict))
    c1, c2 = m_ismc["chattering_u1_per_s"], m_ismc["chattering_u2_per_s"]
    c1_vc = m_vc["chattering_u1_per_s"]
    verdict = "reproduced" if c1 <= 0.01 * c2 else ("partly" if c1 < c2 else "not reproduced")
    rows.append((CLAIMS[3], f"chattering u1 {c1:.3g} m/s^2, u2 {c2:.3g} rad/s^2 (v_c alone: u1 {c1_vc:.3g})",
                 verdict))
    ratio_peak = m_ismc["peak_position_error_m"] / m_vc["peak_position_error_m"]
    verdict = "reproduced" if ratio <= 0.5 else ("partly" if ratio < 1.0 else "not reproduced")
    rows.append((CLAIMS[4], f"ISMC / v_c: steady RMS error ratio {ratio:.2f}, peak ratio {ratio_peak:.2f}", verdict))
    return rows


def write_report(out_dir, runs: dict, notes=(), sweep=None) -> tuple:
    """Write report.md and report.html in ``out_dir`` from ``{scenario: folder}``; returns their paths.

    ``sweep``: an optional ``(folder, summary)`` of :func:`carcosim.sweep.summarize`, reported with its figures.
    """


    out_dir = Path(out_dir)
    m = {k: json.loads((Path(v) / "metrics.json").read_text()) for k, v in runs.items()}
    ch = {k: json.loads((Path(v) / "checks.json").read_text()) for k, v in runs.items()}
    sc = BUILTIN["paper-ismc"]
    c = sc.controller
    sigma_dot_max = abs(c.path.x_final - c.path.x_start) * 1.875 / (c.path.tf - c.path.t0)
    band = 2 * max(c.M1, c.M2) * sigma_dot_max * sc.step
    rows = verdicts(m["paper-vc"], m["paper-ismc"], m["nominal"], band)
    lines = ["# carcosim: reproduction of the paper", "",
             "Co-simulation of CarPlant.fmu and IsmcController.fmu by carcosim's master (Gauss-Seidel, h = 1 ms), "
             "scenarios `paper-vc`, `paper-ismc`, `nominal`. Thresholds and definitions are declared in "
             "`carcosim.analysis` (steady window t >= 8 s). Nothing was tuned toward a verdict.", "",
             "## Claims", "", "| claim | measured | verdict |", "|---|---|---|"]
    lines += [f"| {a} | {b} | **{v}** |" for a, b, v in rows]
    lines += ["", "## Metrics", "", "| metric | " + " | ".join(runs) + " |", "|---|" + "---|" * len(runs)]
    for key in m["paper-ismc"]:
        vals = []
        for k in runs:
            x = m[k][key]
            vals.append(f"{x:.4g}" if isinstance(x, float) else str(x))
        lines.append(f"| {key} | " + " | ".join(vals) + " |")
    lines += ["", "## Checks", ""]
    for k in runs:
        lines.append(f"- `{k}`: " + ", ".join(f"{x['name']} {'pass' if x['pass'] else 'FAIL'}" for x in ch[k]))
    lines += ["", "## Figures", ""]
    for k, folder in runs.items():
        rel = Path(folder).relative_to(out_dir) if Path(folder).is_relative_to(out_dir) else Path(folder)
        for f in ("path", "states", "error", "inputs", "sliding"):
            lines.append(f"![{k} {f}]({rel.as_posix()}/{f}.png)")
        lines.append("")
    sweep_rel = None
    if sweep is not None:
        folder, summary = sweep
        sweep_rel = (Path(folder).relative_to(out_dir) if Path(folder).is_relative_to(out_dir)
                     else Path(folder)).as_posix()
        lines += ["## Robustness", "", summary_markdown(summary, image_prefix=f"{sweep_rel}/"),
                  f"Every run's row: [{sweep_rel}/runs.csv]({sweep_rel}/runs.csv); "
                  f"summary: [{sweep_rel}/summary.md]({sweep_rel}/summary.md).", ""]
    else:
        lines += ["## Robustness", "", "No sweep in this report: `carcosim demo --sweep sweeps/paper-robustness.toml` "
                  "adds v_c alone against ISMC over 200 realizations of the perturbation and the initial error.", ""]
    lines += list(notes)
    md = "\n".join(lines) + "\n"
    md_path = out_dir / "report.md"
    md_path.write_text(md, encoding="utf-8")
    body = ["<!DOCTYPE html><html><head><meta charset='utf-8'><title>carcosim report</title>",
            "<style>body{font-family:sans-serif;max-width:1000px;margin:auto}td,th{border:1px solid #999;"
            "padding:4px}table{border-collapse:collapse}</style></head><body>",
            "<h1>carcosim: reproduction of the paper</h1><h2>Claims</h2><table><tr><th>claim</th><th>measured</th>"
            "<th>verdict</th></tr>"]
    body += [f"<tr><td>{html.escape(a)}</td><td>{html.escape(b)}</td><td><b>{v}</b></td></tr>" for a, b, v in rows]
    body.append("</table><h2>Figures</h2>")
    for k, folder in runs.items():
        rel = Path(folder).relative_to(out_dir) if Path(folder).is_relative_to(out_dir) else Path(folder)
        body.append(f"<h3>{k}</h3>")
        body += [f"<img src='{rel.as_posix()}/{f}.png' width='480'>" for f in ("path", "states", "error", "inputs",
                                                                               "sliding")]
    if sweep_rel is not None:
        body.append(f"<h2>Robustness sweep</h2><p><a href='{sweep_rel}/summary.md'>summary</a>, "
                    f"<a href='{sweep_rel}/runs.csv'>every run</a></p>")
        body += [f"<img src='{sweep_rel}/{f}' width='900'>" for f in ("boxplots.png", "scatter.png")]
    body.append(f"<h2>Full report</h2><pre>{html.escape(md)}</pre></body></html>")
    html_path = out_dir / "report.html"
    html_path.write_text("\n".join(body), encoding="utf-8")
    return md_path, html_path, rows


def summary_markdown(summary, image_prefix="") -> str:
    """A sweep's summary (:func:`carcosim.sweep.summarize`) as markdown: the table per mode, the influence
    of each varied parameter, the figures (under ``image_prefix``)."""
    lines = [f"## Sweep `{summary['sweep']}`: {summary['runs']} runs", "",
             "| mode | runs | ok | failed | checks pass | RMS error median [m] | RMS p95 [m] | peak error median [m] "
             "| peak p95 [m] | chattering u1 median [m/s^2] | chattering u2 median [rad/s^2] |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]

    def q(entry, key, stat):
        return f"{entry[key][stat]:.4g}" if entry.get(key) else "-"

    for m, e in summary["modes"].items():
        lines.append(f"| {m} | {e['runs']} | {e['ok']} | {e['failed']} | {e['checks_pass']} | "
                     f"{q(e, 'rms_position_error_m', 'median')} | {q(e, 'rms_position_error_m', 'p95')} | "
                     f"{q(e, 'peak_position_error_m', 'median')} | {q(e, 'peak_position_error_m', 'p95')} | "
                     f"{q(e, 'chattering_u1_per_s', 'median')} | {q(e, 'chattering_u2_per_s', 'median')} |")
    if summary["influence"]:
        lines += ["", "Influence on the RMS error (|Spearman rank correlation|): "
                  + ", ".join(f"`{k}` {v:.2f}" for k, v in sorted(summary["influence"].items(),
                                                                  key=lambda kv: -kv[1])), ""]
    lines += [f"![box plots]({image_prefix}boxplots.png)", "",
              f"![RMS error against {summary['most_influential']}]({image_prefix}scatter.png)", ""]
    return "\n".join(lines)
