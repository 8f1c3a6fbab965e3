"""The demo's reproduction report: a verdict per claim of the paper, the metrics, the figures, a sweep's summary."""

from __future__ import annotations

import html
import re
from pathlib import Path
from typing import Any

from ..errors import ResultError
from ..io.atomic import write_text_atomic
from ..io.bounded import read_json
from ..io.results import CHECKS_NAME, METRICS_NAME
from ..scenarios import BUILTIN
from .metrics import METRIC_UNITS, METRICS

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


# --- a small document: blocks rendered as markdown and as HTML (no markdown inside the HTML) --------------------
# ("h1"|"h2"|"h3", text), ("p", text), ("table", header, rows), ("img", src, alt), ("ul", items),
# ("links", [(text, href), ...]); text may hold `code` and **bold** spans.

def _inline_html(text: str) -> str:
    """`code` and **bold** spans as HTML, the rest escaped (nothing of markdown is left in the page)."""
    out, code, bold = [], False, False
    for token in re.split(r"(`|\*\*)", str(text)):
        if token == "`":
            out.append("</code>" if code else "<code>")
            code = not code
        elif token == "**" and not code:
            out.append("</b>" if bold else "<b>")
            bold = not bold
        else:
            out.append(html.escape(token))
    if code:
        out.append("</code>")
    if bold:
        out.append("</b>")
    return "".join(out)


HEADINGS = ("h1", "h2", "h3", "h4")


def demoted(blocks) -> list:
    """``blocks`` one heading level down (h2 -> h3, ...): a part placed under a section of its own."""
    return [(f"h{min(int(b[0][1]) + 1, 4)}", *b[1:]) if b[0] in HEADINGS else b for b in blocks]


def render_markdown(blocks) -> str:
    out = []
    for b in blocks:
        kind = b[0]
        if kind in HEADINGS:
            out += ["#" * int(kind[1]) + " " + b[1], ""]
        elif kind == "p":
            out += [b[1], ""]
        elif kind == "ul":
            out += [f"- {x}" for x in b[1]] + [""]
        elif kind == "links":
            out += [f"- [{text}]({href})" for text, href in b[1]] + [""]
        elif kind == "img":
            out += [f"![{b[2]}]({b[1]})", ""]
        elif kind == "table":
            out.append("| " + " | ".join(b[1]) + " |")
            out.append("|" + "---|" * len(b[1]))
            out += ["| " + " | ".join(str(c).replace("|", "\\|") for c in row) + " |" for row in b[2]]
            out.append("")
    return "\n".join(out)


def render_html(blocks, title: str) -> str:
    out = ["<!DOCTYPE html>", "<html lang='en'><head><meta charset='utf-8'>", f"<title>{html.escape(title)}</title>",
           "<style>body{font-family:sans-serif;max-width:1150px;margin:auto;padding:0 1em;line-height:1.4}"
           "table{border-collapse:collapse;margin:0.5em 0}td,th{border:1px solid #aaa;padding:3px 6px;"
           "font-size:0.9em;vertical-align:top}th{background:#eee}img{max-width:100%;border:1px solid #ddd;"
           "margin:4px 0}code{background:#f4f4f4;padding:0 2px}.verdict{background:#f6f8ff;border-left:4px solid "
           "#36c;padding:0.5em 1em}</style></head><body>"]
    sections = [b[1] for b in blocks if b[0] == "h2"]
    n_section = 0
    for b in blocks:
        kind = b[0]
        if kind == "h2":  # each section an anchor of the contents
            n_section += 1
            out.append(f"<h2 id='s{n_section}'>{_inline_html(b[1])}</h2>")
        elif kind in HEADINGS:
            out.append(f"<{kind}>{_inline_html(b[1])}</{kind}>")
            if kind == "h1" and sections:
                out.append("<nav><p><strong>Contents</strong></p><ol>" + "".join(
                    f"<li><a href='#s{k}'>{_inline_html(text)}</a></li>" for k, text in enumerate(sections, 1))
                    + "</ol></nav>")
        elif kind == "p":
            cls = " class='verdict'" if len(b) > 2 and b[2] == "verdict" else ""
            out.append(f"<p{cls}>{_inline_html(b[1])}</p>")
        elif kind == "ul":
            out.append("<ul>" + "".join(f"<li>{_inline_html(x)}</li>" for x in b[1]) + "</ul>")
        elif kind == "links":
            out.append("<ul>" + "".join(f"<li><a href='{html.escape(href)}'>{_inline_html(text)}</a></li>"
                                        for text, href in b[1]) + "</ul>")
        elif kind == "img":
            out.append(f"<figure><img src='{html.escape(b[1])}' alt='{html.escape(b[2])}'>"
                       f"<figcaption>{_inline_html(b[2])}</figcaption></figure>")
        elif kind == "table":
            out.append("<table><tr>" + "".join(f"<th>{_inline_html(h)}</th>" for h in b[1]) + "</tr>")
            out += ["<tr>" + "".join(f"<td>{_inline_html(c)}</td>" for c in row) + "</tr>" for row in b[2]]
            out.append("</table>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"


def _fmt(x) -> str:
    if isinstance(x, float):
        return f"{x:.4g}"
    if isinstance(x, list):
        return "[" + ", ".join(_fmt(v) for v in x) + "]"
    return str(x)


def _rel(folder, out_dir) -> str:
    folder, out_dir = Path(folder), Path(out_dir)
    return (folder.relative_to(out_dir) if folder.is_relative_to(out_dir) else folder).as_posix()


def metrics_blocks(m: dict, names) -> list:
    """The metrics of several runs in one table with units, and the table of definitions (from METRICS)."""
    rows = [[f"`{name}`", unit] + [_fmt(m[k].get(name, "-")) for k in names] for name, unit, _ in METRICS]
    return [("table", ["metric", "unit", *names], rows),
            ("p", "Definitions (one table, `carcosim.analysis.metrics.METRICS`, also the units in metrics.json):"),
            ("table", ["metric", "unit", "definition"], [[f"`{n}`", u, d] for n, u, d in METRICS])]


def study_blocks(study: dict, prefix: str) -> list:
    """Which disturbances ISMC rejects, and the boundary layer's trade-off, from :func:`~.study.run_study`."""
    from .study import CHANNELS

    b = study["bound"]
    blocks: list[Any] = [("h2", "Which disturbances ISMC rejects"),
              ("p", "The error state (13) is a chain in sigma-time: `zeta1' = zeta2`, `zeta2' = zeta3`, "
                    "`zeta3' = phi + gamma W` (and zeta4..6), with the control input `W = (w1'', w2)` of (14) and an "
                    "invertible `gamma`. A disturbance entering at the level of `zeta3'` lies in the range of `gamma`:"
                    " it is matched, and the integral sliding mode cancels it while `M` exceeds it. One entering "
                    "higher up the chain is unmatched: no `W` cancels it. The car's input matrix g(q) is not what "
                    "counts: delta1 on u1 lies in its range, yet the dynamic extension (12) makes `w1` a state two "
                    "integrators above the input `W1`."),
              ("table", ["channel", "what", "enters at", "matched"],
               [[c.name, c.label, f"`{c.enters}`", "yes" if c.matched else "no"] for c in CHANNELS]),
              ("p", f"Declared bound for matched channels (prediction 2): while `M_i > |d_i|`, `|s_i| <= S_i = b + "
                    f"2 M_i sigma_dot_max h` and `e = G s` with `G(p) = p / (p^3 + k1 p^2 + k2 p + k3)`, so the "
                    f"position error is at most `||g||_1 sqrt(S1^2 + S2^2)` = {b['error_gain']:.4g} m x "
                    f"sqrt({b['S1']:.4g}^2 + {b['S2']:.4g}^2) = {b['bound_m']:.3g} m (Table 1 gains, sign law, "
                    "h = 1 ms)."),
              ("table", ["prediction", "statement", "measured", "holds"],
               [[n, st, me, "**yes**" if ok else "**no**"] for n, st, me, ok in study["predictions"]]),
              ("img", f"{prefix}channels.png", "each channel alone: steady peak error against amplitude, v_c and "
                                               "ISMC, lost control marked x")]
    lost = [r for r in study["grid"] if r["status"] != "ok"]
    if lost:
        blocks.append(("p", "Runs that lost control (the controller refused its step; the run stopped there): "
                            + "; ".join(f"{r['channel']} x{r['factor']:g} {r['controller']} at t = "
                                        f"{_fmt(r.get('diverged_at_s', float('nan')))} s" for r in lost) + "."))
    w, why = study["width"], study["width_numbers"]
    knees = study.get("knees", {})
    blocks += [("h2", "Chattering against accuracy: the boundary layer"),
               ("table", ["perturbation", "controller", "boundary layer [1/m]", "steady RMS error [m]",
                          "chattering u2 [rad/s^2]"],
                [[r["perturbation"], r["controller"], "-" if r["controller"] == "v_c" else _fmt(r["boundary_layer"]),
                  _fmt(r.get("rms_position_error_m", r["status"])), _fmt(r.get("chattering_u2_per_s", "-"))]
                 for r in study["widths"]]),
               ("p", "Declared rule (weighs accuracy and chattering both): on each perturbation's trade-off curve "
                     "(log chattering of u2 against log steady RMS error, each axis normalised over the curve) the "
                     "knee is the point farthest from the chord joining the sign law and the widest layer, on the "
                     "side of the ideal corner; the recommended width is the narrower of the two knees. "
                     + ("Knees: " + ", ".join(f"{p} b = {_fmt(b)}" for p, b in knees.items()) + ". " if knees else "")
                     + (f"It gives b = {_fmt(w)}: "
                        + "; ".join(f"{p}: RMS {v[0]:.4g} m against {v[2]:.4g} m at b = 0 ({v[0] / v[2]:.3g}x), "
                                    f"chattering of u2 {v[1]:.3g} against {v[3]:.3g} rad/s^2" for p, v in why.items())
                        + "." if w is not None else "No width met the declared rule.")),
               ("img", f"{prefix}boundary_layer.png", "steady RMS error against chattering of u2, one point per "
                                                      "boundary layer, each curve's knee and chord, v_c alone as a "
                                                      "star")]
    if "held" in study:
        blocks += endpoint_blocks(study, prefix)
    return blocks


REMEDIES = (  # (remedy, what, where it comes from, what it costs, what it changes in the declared bound)
    ("0", "the paper's law", "the paper, (12)-(28)", "-", "prediction 2's bound, sigma_dot_max the quintic's peak"),
    ("1", "switching gain scheduled in time: `M rho`, `rho = sigma_dot_ref / max(|sigma_dot|, sigma_dot_ref / "
          "gain_cap)`", "time-varying switching gains of sliding mode control (Utkin, Guldner and Shi, Sliding "
          "Mode Control in Electro-Mechanical Systems), applied to the paper's time scaling (12): the gain "
          "the sigma-time law needs for a constant authority in time", "the gain near the ends (up to `M gain_cap`),"
          " more chattering of u2 mid-path where `rho > 1`", "the same: one step moves s by at most `M "
          "sigma_dot_ref h`"),
    ("2", "timing law bounded away from rest: `sigma = x0 + dx ((1 - beta) s(tau) + beta tau)`, beta = "
          "`timing_blend`", "time scaling of flat trajectories (Fliess, Levine, Martin and Rouchon 1995; the "
          "paper's own (10) with a constant-speed share): the same path, `sigma_dot >= beta dx / T`", "no smooth start"
          " or stop: the speed steps from 0 to `beta dx / T` at t0 and back to 0 after tf (the kinematic car takes "
          "its speed as an input)", "sigma_dot_max of the blended law, `((1 - beta) 1.875 + beta) dx / T`"),
    ("3", "both", "1 and 2", "both costs", "as 1"),
)


def endpoint_blocks(study: dict, prefix: str) -> list:
    """Where the paper's ISMC loses control near the ends of the path, and what the remedies buy (issue 44):
    from :func:`~.study.run_study`'s ``held``, ``ends``, ``endpoint_predictions`` and ``targets``."""
    from .endpoints import CONTROLLERS

    names = [n for n, _c in CONTROLLERS]
    channels = list(dict.fromkeys(r["channel"] for r in study["held"]))
    by = {(r["channel"], r["controller"]): r for r in study["held"]}

    def held(r):
        return f"{'>= ' if r['capped'] else ''}{_fmt(r['held'])}"

    def lost(r):
        if r["capped"]:
            return "held at the search's top"
        if r.get("lost_status") != "diverged":
            return f"failed ({r.get('lost_reason')})"
        return (f"at {_fmt(r['lost_amplitude'])}: t = {_fmt(r['lost_at_s'])} s, sigma_dot = "
                f"{_fmt(r['sigma_dot_at_loss_mps'])} m/s, {r['lost_reason']}")

    ends = study["ends"]

    def outcome(r):
        if r["status"] == "ok":
            return "held"
        return f"lost control at t = {_fmt(r['diverged_at_s'])} s" if r["status"] == "diverged" else "failed"

    def near(r, end):
        def get(k):
            return _fmt(r.get(f"{k}_near_{end}", "-"))
        return (", ".join(get(k) for k in ("peak_abs_u1_mps", "peak_abs_u2_radps", "peak_abs_phi_rad")),
                f"{get('min_margin2')}, {get('share_sliding2')}")

    return [
        ("h2", "Near the ends of the path: the paper's ISMC and its remedies (`controller.remedy`)"),
        ("p", "The law (12)-(28) runs in sigma-time and applies `u = w sigma_dot`; the quintic timing law makes "
              "`sigma_dot` vanish at t0 and tf, so the switching term's authority in time, `M rho |sigma_dot|`, "
              "vanishes there, and a disturbance seen in sigma-time, `d / sigma_dot`, is unbounded. The remedies, "
              "each an option of IsmcController.fmu (`remedy`, `gain_cap`, `timing_blend`; remedy 0, the default, "
              "keeps every bit of the paper's law):"),
        ("table", ["remedy", "what", "from", "what it costs", "the declared bound"], [list(r) for r in REMEDIES]),
        ("p", f"Switching authority in time of remedies 1 and 3 on s2: `M2 sigma_dot_ref` = "
              f"{_fmt(study['authority_radps'])} rad/s. Bounds of the matched channels (prediction 2, re-derived): "
              + ", ".join(f"{n} {_fmt(b)} m" for n, b in study["bounds"].items()) + "."),
        ("p", "The largest amplitude of each channel held through the whole run (a search from a bracket of "
              "amplitudes 3x apart, then 5 geometric bisections: to 3.5 %; held at every amplitude of the search "
              "below it), and where the next amplitude lost control:"),
        ("table", ["channel", *(f"{n} held" for n in names)],
         [[f"{c} [{by[c, names[0]]['unit']}]", *(held(by[c, n]) for n in names)] for c in channels]),
        ("table", ["channel", "controller", "lost"],
         [[c, n, lost(by[c, n])] for c in channels for n in names]),
        ("img", f"{prefix}held.png", "the largest held amplitude of each channel, per controller"),
        ("table", ["prediction", "statement", "measured", "holds"],
         [[n, st, me, "**yes**" if ok else "**no**"] for n, st, me, ok in study["endpoint_predictions"]]),
        ("table", ["target (issue 44)", "measured", "met"],
         [[t, me, "**yes**" if ok else "**no**"] for t, me, ok in study["targets"]]),
        ("p", "Near the ends (the first and last tenth of [t0, tf]): peaks and the sliding margin of s2, `M2 rho - "
              "|d2|` in sigma-time, `d2` estimated from the run's own samples (positive: sliding):"),
        ("table", ["case", "controller", "outcome", "near t0: peak u1 [m/s], u2 [rad/s], phi [rad]",
                   "near t0: min margin, share sliding", "near tf: peak u1, u2, phi", "near tf: min margin, share",
                   "share sliding, whole run"],
         [[r["case"], r["controller"], outcome(r), *(part for e in ("t0", "tf") for part in near(r, e)),
           _fmt(r.get("share_sliding2_whole_run", "-"))] for r in ends]),
        ("img", f"{prefix}ends.png", "near t0 and tf: sigma_dot, the switching authority in time, the sliding "
                                     "margin of s2 and the steering, the paper's ISMC against the remedies"),
        ("p", endpoint_verdict(study)),
    ]


def endpoint_verdict(study: dict) -> str:
    """What the paper's design can and cannot do near the ends, and what the remedies buy, in numbers (each from
    the study's rows; nothing here is a number written in advance)."""
    by = {(r["channel"], r["controller"]): r for r in study["held"]}
    need = [(c, n) for c in ("delta2", "P4") for n in ("v_c", "ISMC", "remedy 1", "remedy 2", "remedy 3")]
    if any(k not in by or by[k]["held"] <= 0 for k in need):
        return "Verdict: the searches did not hold any amplitude of delta2 or P4 under some controller; no verdict."
    d2, p4 = by["delta2", "ISMC"], by["P4", "ISMC"]
    best = max((by["delta2", n] for n in ("remedy 1", "remedy 2", "remedy 3")), key=lambda r: r["held"])
    best4 = max((by["P4", n] for n in ("remedy 1", "remedy 2", "remedy 3")), key=lambda r: r["held"])
    authority = study["authority_radps"]
    where = ""
    if d2.get("lost_status") == "diverged":
        where = (f"; the next amplitude lost control at t = {_fmt(d2['lost_at_s'])} s, where sigma_dot is "
                 f"{_fmt(d2['sigma_dot_at_loss_mps'])} m/s")
    text = (f"Verdict. The paper's design holds delta2 up to {_fmt(d2['held'])} rad/s and P4 up to "
            f"{_fmt(p4['held'])} rad/s, {d2['held'] / by['delta2', 'v_c']['held']:.3g}x and "
            f"{p4['held'] / by['P4', 'v_c']['held']:.3g}x what v_c alone holds{where}: its switching authority in "
            f"time, `M2 |sigma_dot|`, vanishes at the ends. Keeping that authority bounded away from zero buys "
            f"{best['held'] / d2['held']:.3g}x on delta2 ({best['controller']}: {_fmt(best['held'])} rad/s) and "
            f"{best4['held'] / p4['held']:.3g}x on P4 ({best4['controller']}: {_fmt(best4['held'])} rad/s), "
            f"amplitudes of {best['held'] / authority:.3g} and {best4['held'] / authority:.3g} times the authority "
            f"`M2 sigma_dot_ref` = {_fmt(authority)} rad/s: with a remedy the gains, not the ends, set the limit.")
    tg = [(t, ok) for t, _m, ok in study["targets"] if "x)" in t and "at delta2" in t]
    if tg:
        text += (f" At 10x the paper's law's delta2, {sum(ok for _t, ok in tg)} of {len(tg)} remedies hold with the "
                 "error inside the declared bound.")
    paper = {r["controller"]: r for r in study["ends"] if r["case"] == "paper (36)"}
    if "ISMC" in paper and all(r["status"] == "ok" for r in paper.values()):
        base = paper["ISMC"]["rms_position_error_m"]
        text += (" On the paper's perturbation (36) the remedies' steady RMS error is " + ", ".join(
            f"{n} {paper[n]['rms_position_error_m'] / base:.3g}x" for n in ("remedy 1", "remedy 2", "remedy 3")
            if n in paper) + " the paper's law's; the authority is paid for near t0, where the initial error is "
            "corrected: peak |u2| " + ", ".join(f"{n} {_fmt(paper[n].get('peak_abs_u2_radps_near_t0', '-'))}"
                                               for n in ("ISMC", "remedy 1", "remedy 2", "remedy 3") if n in paper)
            + " rad/s.")
    return text


MAX_SUMMARY_COLUMNS = 6  # the metrics of a sweep of any system its summary's table shows (all are in summary.json)


def _system_summary_blocks(summary: dict, prefix: str) -> list:
    """The summary of a sweep of a system other than CarIsmc: per mode, counts and the medians of its metrics."""
    units = summary["metrics"]
    keys = list(units)[:MAX_SUMMARY_COLUMNS]
    more = len(units) - len(keys)
    blocks: list[Any] = [
        ("h2", f"Sweep `{summary['sweep']}`: {summary['runs']} runs"),
        ("table", ["mode", "runs", "ok", "failed", "checks pass",
                   *(f"`{k}` median [{units[k]}] (p5 to p95)" for k in keys)],
         [[m, e["runs"], e["ok"], e["failed"], e["checks_pass"],
           *(f"{_fmt(e[k]['median'])} ({_fmt(e[k]['p5'])} to {_fmt(e[k]['p95'])})" if e.get(k) else "-"
             for k in keys)] for m, e in summary["modes"].items()]),
        ("p", "Checks: every run gets the checks of any system (every FMI call OK, every recorded value finite, the "
              "stop time reached) and the base scenario's declared checks; \"checks pass\" counts the runs that "
              "passed them all." + (f" {more} more metric(s) in summary.json." if more else ""))]
    return blocks + _influence_blocks(summary, prefix)


def _influence_blocks(summary: dict, prefix: str) -> list:
    """The influence of each varied parameter on the sweep's first metric, and the figures."""
    blocks: list[Any] = []
    objective = summary.get("objective", "rms_position_error_m")
    what = "the RMS error" if objective == "rms_position_error_m" else f"`{objective}`"
    if summary["influence"]:
        n = summary.get("influence_n", 0)
        caveat = ("" if n >= summary.get("influence_min_n", 20) else
                  f" With n = {n} (< {summary.get('influence_min_n', 20)}) these correlations mean little.")
        blocks.append(("p", f"Influence on {what} (|Spearman rank correlation|, n = {n} successful runs per "
                            f"mode, largest over the modes): "
                            + ", ".join(f"`{k}` {v:.2f}" for k, v in sorted(summary["influence"].items(),
                                                                            key=lambda kv: -kv[1])) + "." + caveat))
    paper = objective == "rms_position_error_m"
    blocks += [("img", f"{prefix}boxplots.png", "per mode: errors and chattering (log scales), successful runs"
                if paper else "per mode: the first metrics, successful runs"),
               ("img", f"{prefix}scatter.png", f"{'RMS error' if paper else objective} against "
                                               f"{summary['most_influential']}, every mode")]
    return blocks


def summary_blocks(summary: dict, prefix: str = "") -> list:
    """A sweep's summary (:func:`carcosim.sweep.summarize`): per mode, the paired comparison, influence, figures."""
    if summary.get("kind") == "system":
        return _system_summary_blocks(summary, prefix)
    blocks: list[Any] = [("h2", f"Sweep `{summary['sweep']}`: {summary['runs']} runs"),
              ("table", ["mode", "runs", "ok", "diverged", "failed", "checks pass",
                         f"RMS error median [{METRIC_UNITS['rms_position_error_m']}]", "RMS p95",
                         f"peak error median [{METRIC_UNITS['peak_position_error_m']}]", "peak p95",
                         f"chattering u1 median [{METRIC_UNITS['chattering_u1_per_s']}]",
                         f"chattering u2 median [{METRIC_UNITS['chattering_u2_per_s']}]"],
               [[m, e["runs"], e["ok"], e.get("diverged", 0), e["failed"], e["checks_pass"],
                 *(_fmt(e[k][st]) if e.get(k) else "-" for k, st in (
                     ("rms_position_error_m", "median"), ("rms_position_error_m", "p95"),
                     ("peak_position_error_m", "median"), ("peak_position_error_m", "p95"),
                     ("chattering_u1_per_s", "median"), ("chattering_u2_per_s", "median")))]
                for m, e in summary["modes"].items()]),
              ("p", "Checks: every run gets every check that applies to it, except `agrees_with_reference` (against "
                    "the monolithic reference, computed again), which ran on "
                    + ", ".join(f"{e.get('reference_checked', e['ok'])} of {e['ok']} successful `{m}` runs "
                                f"({e.get('reference_pass', '?')} passed)" for m, e in summary["modes"].items())
                    + " (the spec's `reference_every`); \"checks pass\" counts the checks that ran.")]
    pairs = summary.get("paired") or []
    if pairs:
        blocks += [("h3", "Paired comparison (the same realizations in both modes)"),
                   ("table", ["comparison", "pairs", "better in", "fraction better (95 % interval)",
                              "median RMS ratio", "median chattering u2 ratio"],
                    [[f"`{p['mode']}` against `{p['against']}`", p["n"], f"{p['better']} of {p['n']}",
                      f"{p['fraction']:.3f} ({p['ci'][0]:.3f} to {p['ci'][1]:.3f})", _fmt(p["median_rms_ratio"]),
                      _fmt(p["median_chattering_u2_ratio"])] for p in pairs]),
                   ("p", "Better: a lower steady RMS position error on the same realization. The interval is the "
                         "exact (Clopper-Pearson) one of the sign test.")]
    return blocks + _influence_blocks(summary, prefix)


def summary_markdown(summary, image_prefix="") -> str:
    """A sweep's summary as markdown (:func:`summary_blocks`)."""
    return render_markdown(summary_blocks(summary, image_prefix))


def verdict_paragraph(rows, study=None) -> str:
    """The few sentences at the top of the report: what was reproduced and what the study found."""
    counts: dict[str, int] = {}
    for _claim, _measured, v in rows:
        counts[v] = counts.get(v, 0) + 1
    text = (f"Of the paper's {len(rows)} claims, {counts.get('reproduced', 0)} are reproduced, "
            f"{counts.get('partly', 0)} partly and {counts.get('not reproduced', 0)} not. ISMC does not drive the "
            "error of the paper's perturbation (36) to zero: P1 and P2 enter dx/dt and dy/dt directly, above the "
            "control input in the error chain (unmatched).")
    if study is not None:
        held = [n for n, _s, _m, ok in study["predictions"] if ok]
        text += (f" A disturbance that enters where the input does (matched: P4, delta2 on the steering rate) "
                 f"is rejected: ISMC stays within the declared bound {study['bound']['bound_m']:.2g} m while v_c "
                 f"alone's error grows with the amplitude; {len(held)} of {len(study['predictions'])} declared "
                 "predictions hold. Both loops lose control when a disturbance outgrows the control authority "
                 "near t0, where `u = w sigma_dot` vanishes.")
        if study["width"] is not None and study["width_numbers"]:
            text += (f" The boundary layer's declared rule (the knee of accuracy against chattering) picks "
                     f"{study['width']:g} 1/m: " + "; ".join(
                         f"{p}: {v[0] / v[2]:.3g}x the sign law's RMS error for {v[1] / v[3]:.2g}x its chattering"
                         for p, v in study["width_numbers"].items()) + ".")
        if "held" in study:
            text += " " + endpoint_verdict(study).removeprefix("Verdict. ")
    return text


def write_report(out_dir, runs: dict, notes=(), sweep=None, study=None, comparisons=()) -> tuple:
    """Write report.md and report.html in ``out_dir``; returns ``(md path, html path, claim rows)``.

    ``runs``: ``{scenario: folder}`` (paper-vc, paper-ismc and nominal at least); ``sweep``: an optional
    ``(folder, summary)``; ``study``: an optional ``(folder, result of run_study)``; ``comparisons``: figures that
    overlay v_c and ISMC, as paths.
    """
    out_dir = Path(out_dir)
    m = {k: read_json(Path(v) / METRICS_NAME, "a metrics file", ResultError) for k, v in runs.items()}
    ch = {k: read_json(Path(v) / CHECKS_NAME, "a checks file", ResultError) for k, v in runs.items()}
    sc = BUILTIN["paper-ismc"]
    c = sc.controller
    sigma_dot_max = abs(c.path.x_final - c.path.x_start) * 1.875 / (c.path.tf - c.path.t0)
    band = 2 * max(c.M1, c.M2) * sigma_dot_max * sc.step
    rows = verdicts(m["paper-vc"], m["paper-ismc"], m["nominal"], band)
    study_result: Any = study[1] if study is not None else None
    blocks: list[Any] = [("h1", "carcosim: the paper reproduced, and beyond it"),
              ("p", verdict_paragraph(rows, study_result), "verdict"),
              ("p", "Co-simulation of CarPlant.fmu and IsmcController.fmu by carcosim's master (Gauss-Seidel, "
                    "h = 1 ms). Thresholds and definitions are declared in `carcosim.analysis` (steady window "
                    "t >= 8 s) and `carcosim.analysis.study`. Nothing was tuned toward a verdict."),
              ("h2", "The paper's claims"), ("table", ["claim", "measured", "verdict"],
                                            [[a, b, f"**{v}**"] for a, b, v in rows])]
    if comparisons:
        blocks.append(("h2", "v_c alone against ISMC"))
        blocks += [("img", _rel(f, out_dir), Path(f).stem.replace("-", " ")) for f in comparisons]
    if study is not None:
        blocks += study_blocks(study_result, f"{_rel(study[0], out_dir)}/")
    blocks += [("h2", "Metrics"), *metrics_blocks(m, list(runs)),
               ("h2", "Checks"), ("table", ["scenario", "check", "result", "value", "threshold"],
                                  [[k, f"`{x['name']}`", "pass" if x["pass"] else "**FAIL**", _fmt(x["value"]),
                                    _fmt(x["threshold"])] for k in runs for x in ch[k]])]
    if sweep is not None:
        folder, summary = sweep
        prefix = f"{_rel(folder, out_dir)}/"
        blocks += [("h2", "Robustness"), *demoted(summary_blocks(summary, prefix)),
                   ("links", [("every run's row", f"{prefix}runs.csv"), ("the summary", f"{prefix}summary.md")])]
    else:
        blocks += [("h2", "Robustness"), ("p", "No sweep in this report: `carcosim demo --sweep "
                                               "sweeps/paper-robustness.toml` adds v_c alone against ISMC over 200 "
                                               "realizations of the perturbation and the initial error.")]
    blocks.append(("h2", "Figures of each run"))
    for k, folder in runs.items():
        blocks.append(("h3", k))
        blocks += [("img", f"{_rel(folder, out_dir)}/{f}.png", f"{k}: {f}")
                   for f in ("path", "states", "error", "inputs", "sliding")]
    blocks += [("p", n) for n in notes]
    md_path = out_dir / "report.md"
    write_text_atomic(md_path, render_markdown(blocks))
    html_path = out_dir / "report.html"
    write_text_atomic(html_path, render_html(blocks, "carcosim report"))
    return md_path, html_path, rows
