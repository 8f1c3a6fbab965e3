"""The demo's reproduction report: a verdict per claim of the paper, the metrics, the figures, a sweep's summary."""

from __future__ import annotations

import html
import json
from pathlib import Path

from ..scenarios import BUILTIN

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
    lines += ["", "Checks: every run gets every check that applies to it, except `agrees_with_reference` (the "
              "monolithic reference recomputed in Python), which ran on "
              + ", ".join(f"{e.get('reference_checked', e['ok'])} of {e['ok']} successful `{m}` runs "
                          f"({e.get('reference_pass', '?')} passed)" for m, e in summary["modes"].items())
              + " (the spec's `reference_every`); \"checks pass\" counts the checks that ran."]
    if summary["influence"]:
        lines += ["", "Influence on the RMS error (|Spearman rank correlation|): "
                  + ", ".join(f"`{k}` {v:.2f}" for k, v in sorted(summary["influence"].items(),
                                                                  key=lambda kv: -kv[1])), ""]
    lines += [f"![box plots]({image_prefix}boxplots.png)", "",
              f"![RMS error against {summary['most_influential']}]({image_prefix}scatter.png)", ""]
    return "\n".join(lines)
