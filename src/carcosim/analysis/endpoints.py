"""Beyond the paper, part two: where the paper's ISMC loses control near the ends of the path, and what its remedies
(``controller.remedy``, docs/equations.md "Remedies at the ends") buy, measured against the paper's law.

Declared before the study's runs of this module were looked at (docs/equations.md, "Remedies at the ends", gives
the derivation; a first exploratory bisection of delta2 and P4 under each remedy, and one run of paper-ismc and
matched-ismc each, were made while the remedies were written, before these were fixed):

- **The authority in time.** In time the sliding variable obeys ``ds/dt = sigma_dot v_disc + gamma d`` with ``d``
  the disturbance in time; the switching term's authority in time is ``M_i rho |sigma_dot|``: the paper's law
  (``rho = 1``) loses it at t0 and tf, remedy 1 keeps it at ``M_i sigma_dot_ref`` (``sigma_dot_ref`` the quintic's
  peak speed, 1.875 m/s: 18.75 rad/s on s2), remedy 2 keeps ``M_i |sigma_dot| >= M_i beta dx / T`` (5 rad/s on
  s2), remedy 3 keeps ``M_i sigma_dot_ref``. A disturbance on the steering rate enters s2 at least at its own size
  (``cos(theta) w1^2 / (L cos^2 phi) >= 1`` near the start), so no law of this form keeps sliding beyond its
  authority.
- **E1 (delta2, the issue's target).** Remedy 1 or 3 holds at least 10 x the paper's law's largest held amplitude
  of delta2 (2 rad/s: 10 x is 21 rad/s, near the authority of 18.75 rad/s: a close call).
- **E2 (P4).** No remedy holds 10 x the paper's law on P4: the paper's law holds P4 up to where its open-loop drift
  ``a4 / 5`` reaches pi/2 (7.9 rad/s), and 10 x that is four times the authority. Remedies 1 and 3 hold P4 and
  delta2 up to between 0.5 and 2 times ``M2 sigma_dot_ref``: what limits them is the authority, not the ends.
- **E3 (remedy 2).** The timing law alone holds more than the paper's law on both matched channels, and less than
  remedy 1 on delta2 (its authority at the ends is a quarter of remedy 1's).
- **E4 (unmatched).** Remedy 1 changes only the switching gain, which acts where the input does: on P1, P2, P3 and
  delta1 it holds within a factor 2 of the paper's ISMC.
- **E5 (the bound).** Under remedies 1 and 3 one step of the switching term moves ``s_i`` by ``M_i rho |dsigma|
  <= M_i sigma_dot_ref h``: prediction 2's bound stands as derived (``sigma_dot_max = sigma_dot_ref``); under
  remedy 2 it is derived with the blended law's peak speed. Each remedy's steady peak error on matched-ismc stays
  inside its bound, and so does its run at 10 x the paper's law's delta2 when it holds it.
- **The targets on the paper's perturbation** (36) are the issue's: no loss of control, and the steady RMS error
  at most 1.1 x the paper's law's, per remedy.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from ..core.control import SCHEDULED_GAIN, TIMING_LAW, controller_time_scaling, gain_schedule
from ..core.planner import peak_sigma_dot
from ..cosim import Execution, MemoryObserver
from ..errors import CarcosimError, Diverged, SimulationError
from ..scenarios import BUILTIN, Scenario
from .metrics import metrics

__all__ = ["CONTROLLERS", "SEARCH_FACTORS", "ENDS_CASE", "held_amplitudes", "sliding_margin", "ends_table",
           "remedy_bound", "endpoint_predictions", "targets"]

# The controllers compared: the name and what it changes of the Table 1 controller
CONTROLLERS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("v_c", {"ismc": False}), ("ISMC", {}), ("remedy 1", {"remedy": 1}), ("remedy 2", {"remedy": 2}),
    ("remedy 3", {"remedy": 3}))
SEARCH_FACTORS = (0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0, 3000.0)  # brackets: x a channel's reference
BISECTIONS = 5  # geometric halvings of a bracket of 3: the held amplitude to within 3^(1/32), 3.5 %
ENDS_CASE = ("delta2", 10.0)  # the case of the ends figure: delta2 at 10 rad/s (the paper's law lost it in the grid)
ENDS_WINDOW = 0.1  # "near the ends": the first and the last tenth of [t0, tf]
TARGET_FACTOR = 10.0
MARGIN_SHOWN = 1e4  # the ends figure draws the sliding margin clipped to +-this (1/m^2)
ERROR_TOLERANCE = 1.10  # the paper's perturbation: a remedy's steady RMS error at most 1.1 x the paper's law's


def controller(name: str):
    """The Table 1 controller as ``name`` of :data:`CONTROLLERS` has it."""
    return replace(BUILTIN["nominal"].controller, **dict(CONTROLLERS)[name])


def run_columns(scenario, system) -> tuple:
    """One co-simulation in memory: ``(columns, outcome)``; the columns hold the rows up to a loss of control, the
    outcome is ``{"status": "ok"}``, ``{"status": "diverged", "diverged_at_s", "reason"}`` or ``{"status":
    "failed", "reason"}``."""
    ex = Execution(system, "gauss-seidel")
    obs = MemoryObserver()
    ex.add_observer(obs)
    try:
        ex.run(scenario.values(), scenario.start, scenario.step, scenario.n_steps)
        outcome: dict[str, Any] = {"status": "ok"}
    except SimulationError as e:
        d = Diverged.of(e)
        outcome = ({"status": "diverged", "diverged_at_s": d.time, "reason": d.reason} if d is not None
                   else {"status": "failed", "reason": str(e).splitlines()[0]})
    except CarcosimError as e:
        outcome = {"status": "failed", "reason": str(e).splitlines()[0]}
    return obs.columns(), outcome


def _summary(cols, outcome: dict, params, with_metrics: bool = True) -> dict:
    """A run's outcome with its steady metrics (a run that held; a search needs only that it held) and, for one
    that lost control, ``sigma_dot`` of the controller's timing law at the time it lost it."""
    row = dict(outcome)
    if outcome["status"] == "ok" and with_metrics:
        m = metrics(cols)
        row.update({k: m[k] for k in ("rms_position_error_m", "peak_position_error_m", "chattering_u2_per_s")})
        row["peak_abs_phi_rad"] = float(np.max(np.abs(cols["plant.phi"])))
    elif outcome["status"] == "diverged":
        row["sigma_dot_at_loss_mps"] = controller_time_scaling(outcome["diverged_at_s"], params)[1]
    return row


def _search(run_at, known: dict, start: float) -> dict:
    """The largest held factor: a bracket on :data:`SEARCH_FACTORS` from ``start`` (held: up, lost: down), then
    :data:`BISECTIONS` geometric halvings. ``run_at(factor)`` gives a run's row; ``known`` rows already run."""
    rows = dict(known)

    def at(f):
        if f not in rows:
            rows[f] = run_at(f)
        return rows[f]

    grid = list(SEARCH_FACTORS)
    k = grid.index(start)
    if at(grid[k])["status"] == "ok":
        while k + 1 < len(grid) and at(grid[k + 1])["status"] == "ok":
            k += 1
        if k + 1 == len(grid):  # held at the search's top: a lower bound
            return {"held_factor": grid[k], "lost_factor": None, "lost": None, "runs": rows}
        lo, hi = grid[k], grid[k + 1]
    else:
        while k > 0 and at(grid[k - 1])["status"] != "ok":
            k -= 1
        if k == 0:  # lost at the smallest amplitude of the search
            return {"held_factor": 0.0, "lost_factor": grid[0], "lost": at(grid[0]), "runs": rows}
        lo, hi = grid[k - 1], grid[k]
    for _ in range(BISECTIONS):
        mid = math.sqrt(lo * hi)
        if at(mid)["status"] == "ok":
            lo = mid
        else:
            hi = mid
    return {"held_factor": lo, "lost_factor": hi, "lost": at(hi), "runs": rows}


def held_amplitudes(system, grid: list, channels, progress=None) -> list:
    """For each channel and each of :data:`CONTROLLERS`, the largest amplitude held through the whole run: one row
    each, with where and why the next amplitude of the search lost control.

    ``grid`` is the study's channel grid (v_c and ISMC at the study's factors, reused here); a remedy's search
    starts at the largest factor the paper's ISMC held in it.

    Parameters
    ----------
    system : System or path
        The system the runs go through (read once by the caller).
    grid : list of dict
        The study's channel grid (:func:`~.study.channel_grid`).
    channels : sequence of Channel
        The channels to search.
    progress : callable, optional
        Called once per run.

    Returns
    -------
    list of dict
        Per channel and controller: ``held`` (amplitude, the channel's unit), ``held_factor``, ``lost_amplitude``,
        ``capped`` (held at the search's top), ``lost_at_s``, ``lost_reason``, ``lost_status``,
        ``sigma_dot_at_loss_mps`` and ``runs`` (the runs this search added).
    """
    out = []
    for ch in channels:
        by = {(r["controller"], r["factor"]): r for r in grid if r["channel"] == ch.name}
        ismc_held = [f for f in SEARCH_FACTORS if by.get(("ISMC", f), {}).get("status") == "ok"]
        for name, _change in CONTROLLERS:
            params = controller(name)

            def run_at(f, ch=ch, params=params):
                if progress:
                    progress()
                cols, outcome = run_columns(Scenario(f"{ch.name} x{f:g}", ch.plant(f * ch.base), params), system)
                return _summary(cols, outcome, params, with_metrics=False)

            known = {f: r for (c, f), r in by.items() if c == name}
            start = SEARCH_FACTORS[0] if name in ("v_c", "ISMC") or not ismc_held else max(ismc_held)
            found = _search(run_at, known, start)
            lost = dict(found["lost"] or {})
            if lost.get("status") == "diverged" and "sigma_dot_at_loss_mps" not in lost:  # a row of the grid
                lost["sigma_dot_at_loss_mps"] = controller_time_scaling(lost["diverged_at_s"], params)[1]
            out.append({"channel": ch.name, "matched": ch.matched, "unit": ch.unit, "controller": name,
                        "held": found["held_factor"] * ch.base, "held_factor": found["held_factor"],
                        "lost_amplitude": None if found["lost_factor"] is None else found["lost_factor"] * ch.base,
                        "capped": found["lost_factor"] is None, "lost_at_s": lost.get("diverged_at_s"),
                        "lost_reason": lost.get("reason"), "lost_status": lost.get("status"),
                        "sigma_dot_at_loss_mps": lost.get("sigma_dot_at_loss_mps"),
                        "runs": sum(1 for f in found["runs"] if f not in known)})
    return out


def sliding_margin(cols, params, lo: float | None = None, hi: float | None = None) -> dict:
    """The sliding condition's margin along a run (or its samples in [lo, hi]), in sigma-time: ``M_i rho - |d_i|``
    for i = 1, 2.

    ``d_i`` is estimated from the run's own samples as what the switching term does not explain of the sliding
    variable's rate: ``d_i = (s_i(t_n+1) - s_i(t_n)) / (sigma(t_n+1) - sigma(t_n)) - v_disc_i(t_n)``, with ``v_disc =
    -M rho sign(s)`` (the sign law).

    Parameters
    ----------
    cols : dict
        A run's columns (``time``, ``controller.s1``, ``controller.s2``).
    params : ControllerParams
        The controller the run had (its gains, remedy and timing law).
    lo, hi : float, optional
        Only the samples in [lo, hi] s.

    Returns
    -------
    dict
        ``time``, ``sigma_dot``, ``rho``, ``margin1``, ``margin2``: arrays at each step's start (NaN where the step
        does not advance sigma), the margins in 1/m^2.
    """
    time = np.asarray(cols["time"])
    keep = np.ones(len(time), dtype=bool)
    if lo is not None:
        keep &= time >= lo
    if hi is not None:
        keep &= time <= hi
    t_all = time[keep]
    sc = np.array([controller_time_scaling(float(x), params)[:2] for x in t_all]).reshape(-1, 2)
    sigma, sigma_dot = sc[:, 0], sc[:, 1]
    dsigma = np.diff(sigma)
    rho = (np.array([gain_schedule(float(v), params) for v in sigma_dot[:-1]])
           if params.remedy & SCHEDULED_GAIN else np.ones(max(len(t_all) - 1, 0)))
    out: dict[str, Any] = {"time": t_all[:-1], "sigma_dot": sigma_dot[:-1], "rho": rho}
    with np.errstate(divide="ignore", invalid="ignore"):
        for i, (name, M) in enumerate((("controller.s1", params.M1), ("controller.s2", params.M2)), start=1):
            s = np.asarray(cols[name])[keep]
            gain = M * rho
            v_disc = -gain * np.sign(s[:-1])
            d = np.where(dsigma != 0.0, np.diff(s) / dsigma, np.nan) - v_disc
            out[f"margin{i}"] = gain - np.abs(d)
    return out


def _window_peaks(cols, margin: dict, lo: float, hi: float) -> dict:
    t = np.asarray(cols["time"])
    w = (t >= lo) & (t <= hi)
    if not np.any(w):
        return {}
    m2 = margin["margin2"]
    m2 = m2[np.isfinite(m2)]
    return {"peak_abs_u1_mps": float(np.max(np.abs(cols["controller.u1"][w]))),
            "peak_abs_u2_radps": float(np.max(np.abs(cols["controller.u2"][w]))),
            "peak_abs_phi_rad": float(np.max(np.abs(cols["plant.phi"][w]))),
            "min_margin2": float(np.min(m2)) if m2.size else float("nan"),
            "share_sliding2": float(np.mean(m2 > 0.0)) if m2.size else float("nan")}


def ends_table(system, cases, progress=None) -> tuple:
    """For each case ``(label, plant)`` and each of :data:`CONTROLLERS` with ISMC: the outcome, and near t0 and
    near tf (the first and last :data:`ENDS_WINDOW` of [t0, tf]) the peaks of |u1|, |u2|, |phi|, the smallest
    sliding margin of s2 and the share of steps it is positive, and that share over the whole run.

    Parameters
    ----------
    system : System or path
        The system the runs go through.
    cases : sequence of (str, PlantParams)
        Each case's label and plant.
    progress : callable, optional
        Called once per run.

    Returns
    -------
    tuple
        ``(rows, traces)``: one row per case and controller, and ``{(label, controller): {"time", "phi",
        "margin": {"t0": ..., "tf": ...}}}`` (:func:`sliding_margin` near each end), the ends figure's data.
    """
    rows, traces = [], {}
    for label, plant in cases:
        for name, _change in CONTROLLERS[1:]:
            params = controller(name)
            cols, outcome = run_columns(Scenario(label, plant, params), system)
            if progress:
                progress()
            p = params.path
            span = ENDS_WINDOW * (p.tf - p.t0)
            row = {"case": label, "controller": name, **_summary(cols, outcome, params)}
            margins = {}
            for end, lo, hi in (("t0", p.t0, p.t0 + span), ("tf", p.tf - span, p.tf)):
                margins[end] = sliding_margin(cols, params, lo, hi)
                row.update({f"{k}_near_{end}": v for k, v in _window_peaks(cols, margins[end], lo, hi).items()})
            whole = sliding_margin(cols, params)["margin2"]
            whole = whole[np.isfinite(whole)]
            row["share_sliding2_whole_run"] = float(np.mean(whole > 0.0)) if whole.size else float("nan")
            rows.append(row)
            traces[label, name] = {"time": np.asarray(cols["time"]), "phi": np.asarray(cols["plant.phi"]),
                                   "margin": margins}
    return rows, traces


def remedy_bound(scenario, bound_of) -> dict:
    """Prediction 2's bound for ``scenario``'s controller, re-derived for its remedy (E5): the switching term moves
    ``s_i`` by at most ``M_i sigma_dot_ref h`` a step under remedies 1 and 3, ``M_i sigma_dot_max h`` under the
    paper's law and remedy 2, ``sigma_dot_max`` the peak of the timing law in use.

    Parameters
    ----------
    scenario : Scenario
        Its controller (gains, remedy, timing law), path and step.
    bound_of : callable
        ``bound_of(scenario, sigma_dot_max)``: the study's :func:`~.study.matched_bound`.

    Returns
    -------
    dict
        What ``bound_of`` returns (``bound_m`` the bound on the position error in m).
    """
    c = scenario.controller
    blended_alone = bool(c.remedy & TIMING_LAW) and not c.remedy & SCHEDULED_GAIN  # remedy 2: its law's own peak
    return bound_of(scenario, peak_sigma_dot(c.path, c.timing_blend if blended_alone else 0.0))


def _held(held: list, channel: str, name: str) -> dict:
    return next(r for r in held if r["channel"] == channel and r["controller"] == name)


def _ratio(a: float, b: float) -> float:
    """a / b; inf for a > 0 = b, NaN when both are 0 (which no comparison passes)."""
    return a / b if b > 0 else (math.inf if a > 0 else math.nan)


def _x(ratio: float) -> str:
    return f"{ratio:.3g}x" if not math.isnan(ratio) else "no ratio"


def _lost(r: dict) -> str:
    """A run that did not hold: where it lost control, or that it failed (no loss of control)."""
    if r["status"] == "diverged":
        return f"lost control at t = {r['diverged_at_s']:.4g} s"
    return f"failed ({r.get('reason', 'no reason given')})"


def _amp(r: dict) -> str:
    return f"{'>= ' if r['capped'] else ''}{r['held']:.3g} {r['unit']}"


def endpoint_predictions(held: list, authority: float, bounds: dict, matched: list, at_ten: list) -> list:
    """E1-E5 with what the numbers say: (name, statement, measured, holds).

    Parameters
    ----------
    held : list of dict
        :func:`held_amplitudes`' rows.
    authority : float
        ``M2 sigma_dot_ref`` in rad/s.
    bounds : dict
        Each controller's bound in m (:func:`remedy_bound`).
    matched : list of dict
        :func:`ends_table`'s rows of matched-ismc, one per controller.
    at_ten : list of dict
        Its rows of each remedy at 10 x the paper's law's largest held delta2.

    Returns
    -------
    list of tuple
        ``(name, statement, measured, holds)``.
    """
    out = []
    remedies = ("remedy 1", "remedy 2", "remedy 3")
    for ch, name in (("delta2", "E1 delta2"), ("P4", "E2 P4")):
        paper = _held(held, ch, "ISMC")
        ratios = {r: _ratio(_held(held, ch, r)["held"], paper["held"]) for r in remedies}
        measured = f"the paper's ISMC holds {_amp(paper)}; " + ", ".join(
            f"{r} {_amp(_held(held, ch, r))} ({_x(ratios[r])})" for r in remedies)
        if ch == "delta2":
            out.append((name, f"remedy 1 or 3 holds >= {TARGET_FACTOR:g}x the paper's law's largest held delta2",
                        measured, max(ratios["remedy 1"], ratios["remedy 3"]) >= TARGET_FACTOR))
        else:
            inside = [0.5 <= _held(held, c, r)["held"] / authority <= 2.0 for c in ("P4", "delta2")
                      for r in ("remedy 1", "remedy 3")]
            out.append((name, f"no remedy holds {TARGET_FACTOR:g}x the paper's law on P4; remedies 1 and 3 hold P4 "
                        f"and delta2 between 0.5 and 2 x M2 sigma_dot_ref = {authority:.4g} rad/s", measured
                        + "; delta2: " + ", ".join(f"{r} {_held(held, 'delta2', r)['held'] / authority:.3g}"
                                                   for r in ("remedy 1", "remedy 3"))
                        + " x M2 sigma_dot_ref; P4: " + ", ".join(
                            f"{r} {_held(held, 'P4', r)['held'] / authority:.3g}" for r in ("remedy 1", "remedy 3"))
                        + " x", max(ratios.values()) < TARGET_FACTOR and all(inside)))
    h2 = {c: {r: _held(held, c, r)["held"] for r in ("ISMC", "remedy 1", "remedy 2")} for c in ("delta2", "P4")}
    out.append(("E3 remedy 2", "the timing law alone holds more than the paper's law on P4 and delta2, and less "
                "than remedy 1 on delta2",
                "; ".join(f"{c}: ISMC {v['ISMC']:.3g}, remedy 2 {v['remedy 2']:.3g}, remedy 1 {v['remedy 1']:.3g}"
                          for c, v in h2.items()),
                all(v["remedy 2"] > v["ISMC"] for v in h2.values())
                and h2["delta2"]["remedy 2"] < h2["delta2"]["remedy 1"]))
    unmatched = sorted({r["channel"] for r in held if not r["matched"]})
    pairs = []
    for c in unmatched:
        a, b = _held(held, c, "ISMC"), _held(held, c, "remedy 1")
        ok = (a["capped"] and b["capped"]) or 0.5 <= _ratio(b["held"], a["held"]) <= 2.0
        pairs.append((c, a, b, ok))
    out.append(("E4 unmatched", "remedy 1 holds P1, P2, P3 and delta1 within a factor 2 of the paper's ISMC",
                "; ".join(f"{c}: ISMC {_amp(a)}, remedy 1 {_amp(b)}" for c, a, b, _ok in pairs),
                all(ok for *_x, ok in pairs)))
    checks = []
    for r in matched + at_ten:
        b = bounds[r["controller"]]
        checks.append((r, b, r["status"] == "ok" and r["peak_position_error_m"] <= b))
    out.append(("E5 bound", "each controller's steady peak error on matched-ismc, and each remedy's at 10x the "
                "paper's law's delta2 where it holds it, stays inside its bound",
                "; ".join(f"{r['case']} {r['controller']}: "
                          + (f"{r['peak_position_error_m']:.3g} m of {b:.3g} m" if r["status"] == "ok"
                             else _lost(r))
                          for r, b, _ok in checks),
                all(ok for r, _b, ok in checks if r in matched or r["status"] == "ok")))
    return out


def targets(held: list, at_ten: list, paper: list, bounds: dict, max_steering: float) -> list:
    """The issue's targets, each ``(target, measured, met)``.

    Parameters
    ----------
    held : list of dict
        :func:`held_amplitudes`' rows.
    at_ten : list of dict
        :func:`ends_table`'s rows of each remedy at 10 x the paper's law's largest held delta2.
    paper : list of dict
        Its rows of the paper's perturbation (36), one per controller.
    bounds : dict
        Each controller's bound in m.
    max_steering : float
        The steering bound in rad.

    Returns
    -------
    list of tuple
        ``(target, measured, met)``.
    """
    out = []
    for ch in ("delta2", "P4"):
        paper_held = _held(held, ch, "ISMC")["held"]
        best = max((_held(held, ch, r) for r in ("remedy 1", "remedy 2", "remedy 3")), key=lambda r: r["held"])
        out.append((f"{ch}: some remedy holds >= {TARGET_FACTOR:g}x the paper's law ({TARGET_FACTOR * paper_held:.3g}"
                    f" {best['unit']}) through the whole run",
                    f"best: {best['controller']}, {_amp(best)} ({_x(_ratio(best['held'], paper_held))})",
                    best["held"] >= TARGET_FACTOR * paper_held))
    for r in at_ten:
        ok = (r["status"] == "ok" and r["peak_position_error_m"] <= bounds[r["controller"]]
              and r["peak_abs_phi_rad"] < max_steering)
        out.append((f"{r['controller']} at {r['case']}: held, steady peak error inside its bound, |phi| < "
                    f"{max_steering:g} rad",
                    (f"peak error {r['peak_position_error_m']:.3g} m (bound {bounds[r['controller']]:.3g} m), "
                     f"|phi| <= {r['peak_abs_phi_rad']:.3g} rad") if r["status"] == "ok"
                    else _lost(r), ok))
    base = next(r for r in paper if r["controller"] == "ISMC")
    for r in (r for r in paper if r["controller"] != "ISMC"):
        ok = (r["status"] == "ok" and base["status"] == "ok"
              and r["rms_position_error_m"] <= ERROR_TOLERANCE * base["rms_position_error_m"])
        out.append((f"paper (36), {r['controller']}: no loss of control, steady RMS error <= "
                    f"{ERROR_TOLERANCE:g}x the paper's law's",
                    (f"{r['rms_position_error_m']:.4g} m against {base['rms_position_error_m']:.4g} m "
                     f"({_x(_ratio(r['rms_position_error_m'], base['rms_position_error_m']))})")
                    if r["status"] == "ok" and base["status"] == "ok"
                    else _lost(r if r["status"] != "ok" else base), ok))
    return out


def plots(out, held: list, traces: dict, case: str, amplitude: float, base, channels,
          authority: float | None = None) -> list:
    """held.png (the largest held amplitude of each channel under each controller) and ends.png (for ``case``:
    the timing law's speed, the switching authority in time, the sliding margin of s2 and the steering near t0 and
    near tf, under the paper's ISMC and each remedy)."""
    from ..interrupts import pyplot
    from ..io.atomic import save_figure

    plt = pyplot()
    from matplotlib.ticker import SymmetricalLogLocator

    names = [n for n, _c in CONTROLLERS]
    colors = {n: plt.get_cmap("tab10")(i) for i, n in enumerate(names)}
    styles = {"ISMC": "-", "remedy 1": "--", "remedy 2": "-", "remedy 3": "--"}  # pairs that share a timing law
    fig, ax = plt.subplots(figsize=(12, 7.5))  # a fixed layout: constrained layout costs a second a figure here
    fig.subplots_adjust(left=0.15, right=0.98, top=0.95, bottom=0.11)
    bar = 0.16
    top, bottom = 1.0, 1.0
    for i, ch in enumerate(channels):
        for j, n in enumerate(names):
            r = _held(held, ch.name, n)
            y = i + (j - (len(names) - 1) / 2) * bar
            x = max(r["held_factor"], 1e-3)
            top, bottom = max(top, x), min(bottom, x)
            ax.barh(y, x, height=bar * 0.9, color=colors[n], hatch="//" if r["capped"] else None,
                    edgecolor="white" if not r["capped"] else "k", label=n if i == 0 else None)
            ax.text(x * 1.08, y, f"{'>= ' if r['capped'] else ''}{r['held']:.3g} {r['unit']}", va="center",
                    fontsize=7)
        if ch.matched:
            paper = _held(held, ch.name, "ISMC")["held_factor"]
            ax.plot([TARGET_FACTOR * paper] * 2, [i - 0.45, i + 0.45], "k--", lw=1.2,
                    label=f"{TARGET_FACTOR:g}x the paper's ISMC (target)" if ch.name == "P4" else None)
            if authority is not None:
                ax.plot([authority / ch.base] * 2, [i - 0.45, i + 0.45], ":", color="0.3", lw=1.5,
                        label=f"switching authority M2 sigma_dot_ref = {authority:.4g} rad/s"
                        if ch.name == "P4" else None)
    ax.set_xscale("log")
    ax.set_xlim(bottom / 3, top * 8)
    ax.set_yticks(range(len(channels)),
                  [f"{c.name} ({'matched' if c.matched else 'unmatched'})\nreference {c.base:g} {c.unit}"
                   for c in channels])
    ax.invert_yaxis()
    ax.set_xlabel("largest amplitude held through the whole run / the channel's reference amplitude [1]\n(below the "
                  "first loss of the search, bisected; hatched: held at the search's top, a lower bound)")
    ax.set_title("Each disturbance channel alone: how large it may be before the loop loses control")
    ax.grid(True, axis="x", which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    files = [out / "held.png"]
    save_figure(fig, files[0], dpi=150)
    plt.close(fig)

    p = base.path
    span = ENDS_WINDOW * (p.tf - p.t0)
    fig, axes = plt.subplots(4, 2, figsize=(13, 12), sharex="col")
    fig.subplots_adjust(left=0.09, right=0.985, top=0.93, bottom=0.05, hspace=0.12, wspace=0.2)
    for col, (lo, hi, where) in enumerate(((p.t0, p.t0 + span, "near t0"), (p.tf - span, p.tf, "near tf"))):
        for n in names[1:]:
            tr = traces.get((case, n))
            if tr is None:
                continue
            params = controller(n)
            m = tr["margin"]["t0" if col == 0 else "tf"]
            t = m["time"]
            w = (t >= lo) & (t <= hi)
            c = colors[n]
            axes[0, col].plot(t[w], m["sigma_dot"][w], color=c, label=n, ls=styles[n])
            axes[1, col].plot(t[w], params.M2 * m["rho"][w] * np.abs(m["sigma_dot"][w]), color=c, label=n, ls=styles[n])
            axes[2, col].plot(t[w], np.clip(m["margin2"][w], -MARGIN_SHOWN, MARGIN_SHOWN), color=c, lw=0.8,
                              label=n)
            tt = np.asarray(tr["time"])
            wp = (tt >= lo) & (tt <= hi)
            axes[3, col].plot(tt[wp], tr["phi"][wp], color=c, label=n, ls=styles[n])
            if len(tt) and tt[-1] < p.tf and lo <= tt[-1] <= hi:  # the run lost control here
                for row, v in ((3, tr["phi"][-1]),):
                    axes[row, col].plot([tt[-1]], [v], "x", ms=10, mew=2, color=c,
                                        label=f"{n}: lost control at t = {tt[-1]:.3g} s")
        axes[1, col].axhline(amplitude, color="k", ls=":", label=f"the disturbance's amplitude ({amplitude:g} rad/s)")
        axes[2, col].axhline(0.0, color="k", lw=0.8)
        axes[2, col].set_yscale("symlog", linthresh=1.0)
        axes[2, col].yaxis.set_major_locator(SymmetricalLogLocator(base=100.0, linthresh=1.0))
        axes[2, col].set_ylim(-2 * MARGIN_SHOWN, 2 * MARGIN_SHOWN)
        for sgn in (1, -1):
            axes[3, col].axhline(sgn * base.max_steering, color="r", ls="--", lw=1,
                                 label="max_steering (loss of control)" if sgn == 1 else None)
        axes[0, col].set_title(f"{case}: {where}")
        axes[0, col].set_ylabel("sigma_dot [m/s]")
        axes[1, col].set_ylabel("switching authority in time\nM2 rho |sigma_dot| [rad/s]")
        axes[2, col].set_ylabel(f"sliding margin of s2, M2 rho - |d2|\n[1/m^2] (symlog, clipped at +-{MARGIN_SHOWN:g})")
        axes[3, col].set_ylabel("steering phi [rad]")
        axes[3, col].set_xlabel("t [s]")
        for ax in axes[:, col]:
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7, loc="best")
    fig.suptitle("Near the ends of the path: the paper's law loses its authority where sigma_dot vanishes; the "
                 "remedies keep it (margin > 0: sliding)")
    files.append(out / "ends.png")
    save_figure(fig, files[1], dpi=130)
    plt.close(fig)
    return files
