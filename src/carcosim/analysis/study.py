"""Beyond the paper: which disturbances ISMC rejects, how large they may be before the loop fails, and what its
chattering costs. Co-simulated through an .ssp (the native one is fast), written as tables, figures and markdown.

Declared before any result of it was looked at (docs/equations.md, "Which disturbances ISMC rejects"):

- **Where each channel enters.** In sigma-time the error state (13) is a chain ``zeta1' = zeta2 + ...``,
  ``zeta2' = zeta3 + ...``, ``zeta3' = phi + gamma W + ...`` (and the same for zeta4..6), with the control input
  ``W = (w1'', w2)`` of (14) and an invertible ``gamma``. A disturbance that enters at the level of ``zeta3'``,
  ``zeta6'`` lies in the range of ``gamma``: it is *matched*, and the integral sliding mode can cancel it while
  ``M`` exceeds it. One that enters higher up the chain is *unmatched*: no choice of ``W`` cancels it.
  P1, P2 (on dx/dt, dy/dt) and delta1 (on u1, hence on dx/dt, dy/dt, dtheta/dt) enter at ``zeta1'``, P3 (on
  dtheta/dt) at ``zeta2'``: unmatched. P4 and delta2 (on dphi/dt) enter through ``tan(phi)`` at ``zeta3'``:
  matched. delta1 lies in the range of the car's input matrix g(q), yet is unmatched for the controller: the
  dynamic extension (12) makes ``w1`` a state two integrators above its input ``W1``.
- **Prediction 1** (unmatched): at every amplitude where both loops keep control, ISMC's steady RMS error is at
  least half of v_c's: ISMC does not reject these channels.
- **Prediction 2** (matched): while the sliding condition ``M_i > |d_i|`` holds, ``s' = v_disc + d`` keeps
  ``|s_i| <= S_i = b + 2 M_i sigma_dot_max h`` (the boundary layer b, plus one step of the held switching term),
  and since ``e''' + k1 e'' + k2 e' + k3 e = s'`` the error is ``e = G s`` with ``G(p) = p / (p^3 + k1 p^2 + k2 p
  + k3)``, so ``|e_i| <= ||g||_1 S_i``, ``||g||_1`` the L1 norm of G's impulse response. ISMC's steady peak
  position error stays below ``||g||_1 sqrt(S1^2 + S2^2)`` at every amplitude where it keeps control.
- **Prediction 3** (matched): v_c alone has no such bound: its error grows with the amplitude, and at the
  matched-* scenarios' amplitude it exceeds ISMC's bound.
- **The boundary layer's width** (issue 44, declared before it ran; it replaces the first study's rule, the widest
  width within 10 % of the sign law's error on both perturbations, which chose by accuracy alone and picked 0.03
  1/m where u2 still chattered at 2.6e4 rad/s^2): on each perturbation's trade-off curve (log chattering of u2
  against log steady RMS error, one point per width, each axis normalised over the curve) the knee is the point
  farthest from the chord joining the sign law and the widest layer, on the side of the ideal corner; the
  recommended width is the narrower of the two knees.

The endpoints and the remedies (``controller.remedy``) are declared in :mod:`carcosim.analysis.endpoints`.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..interrupts import pyplot
from ..core.params import ActuatorDisturbance, Perturbation
from ..core.planner import peak_sigma_dot
from ..cosim import RunSettings, run_scenario
from ..errors import CarcosimError, Diverged
from ..io.atomic import atomic_file, save_figure
from ..io.lock import output_lock
from ..io.results import write_json_atomic
from ..scenarios import BUILTIN, MATCHED_DISTURBANCE, Scenario
from ..ssp import check_system, read_system
from .metrics import METRIC_UNITS, metrics

__all__ = ["CHANNELS", "FACTORS", "WIDTHS", "Channel", "run_study", "matched_bound", "error_gain"]


@dataclass(frozen=True)
class Channel:
    """One disturbance channel: its name, what it is, the plant parameter of its amplitude and its reference value,
    where it enters the error chain, and whether that is matched."""

    name: str
    label: str
    amplitude: str
    base: float
    unit: str
    enters: str
    matched: bool

    def plant(self, amplitude: float):
        """The nominal car (on the reference, nothing else disturbing it) with this channel alone at ``amplitude``."""
        p = BUILTIN["nominal"].plant
        if self.amplitude in ("a_u1", "a_u2"):
            act = replace(MATCHED_DISTURBANCE, **{"a_u2": 0.0, self.amplitude: amplitude})
            return replace(p, actuator=act)
        fields: dict[str, Any] = {f"on{k}": f"a{k}" == self.amplitude for k in range(1, 5)}
        fields[self.amplitude] = amplitude
        return replace(p, perturbation=replace(Perturbation(), enabled=True, **fields), actuator=ActuatorDisturbance())


CHANNELS = (
    Channel("P1", "P1 = a1 sin(5 t) sin(theta) cos(theta) on dx/dt", "a1", 1.5, "m/s", "zeta1'", False),
    Channel("P2", "P2 = a2 cos(5 t) cos(theta) sin(theta) on dy/dt", "a2", 1.5, "m/s", "zeta4'", False),
    Channel("P3", "P3 = a3 sin(20 t) on dtheta/dt", "a3", 0.1, "rad/s", "zeta2', zeta5'", False),
    Channel("P4", "P4 = a4 sin(10 t) on dphi/dt", "a4", 0.01, "rad/s", "zeta3', zeta6' (as W)", True),
    Channel("delta1", "delta1 = a_u1 sin(3 t) on u1", "a_u1", 0.2, "m/s", "zeta1', zeta4'", False),
    Channel("delta2", "delta2 = a_u2 sin(2 t) on u2", "a_u2", 1.0, "rad/s", "zeta3', zeta6' (as W)", True),
)
FACTORS = (0.1, 0.3, 1.0, 3.0, 10.0, 30.0)  # amplitudes: these times each channel's reference value
WIDTHS = (0.0, 1e-4, 3e-4, 1e-3, 3e-3, 1e-2, 3e-2, 0.1, 0.3, 1.0)  # boundary layers, in 1/m (0: sign)


def error_gain(k1: float, k2: float, k3: float) -> float:
    """``||g||_1``: the L1 norm of the impulse response of ``G(p) = p / (p^3 + k1 p^2 + k2 p + k3)`` (in sigma, m).

    ``e = G s`` links the sliding variable (22) to the error under ISMC (``e''' + k1 e'' + k2 e' + k3 e = s'``), so
    ``|e| <= ||g||_1 sup |s|``.

    Parameters
    ----------
    k1, k2, k3 : float
        The gains of (21) (Hurwitz).

    Returns
    -------
    float
        The L1 norm, by the trapezoidal rule over 40 time constants of the slowest pole.
    """
    poles = np.roots([1.0, k1, k2, k3])
    if np.max(poles.real) >= 0:
        raise CarcosimError(f"k = ({k1}, {k2}, {k3}) is not Hurwitz")
    residues = [p / np.prod([p - q for j, q in enumerate(poles) if j != i]) for i, p in enumerate(poles)]
    span = 40.0 / float(np.min(-poles.real))  # e^-40 of the slowest mode remains
    sigma = np.linspace(0.0, span, 400_001)
    impulse = np.zeros(sigma.shape, dtype=complex)  # 0 + the first mode is that mode's bits
    for r, p in zip(residues, poles, strict=True):
        impulse = impulse + r * np.exp(p * sigma)
    g = np.real(impulse)
    return float(np.sum(np.abs(g[:-1]) + np.abs(g[1:])) * 0.5 * (sigma[1] - sigma[0]))


def matched_bound(scenario: Scenario, sigma_dot_max: float | None = None) -> dict:
    """Prediction 2's bound for ``scenario``'s gains, boundary layer, path and step.

    Parameters
    ----------
    scenario : Scenario
        The controller's gains and boundary layer, its path, the communication step.
    sigma_dot_max : float, optional
        The largest speed ``|sigma_dot| rho`` at which the switching term moves s (default: the quintic's peak;
        :func:`~.endpoints.remedy_bound` gives a remedy's).

    Returns
    -------
    dict
        ``error_gain`` (``||g||_1``), ``S1``, ``S2``, ``bound_m`` (the bound on the position error in m) and
        ``sigma_dot_max``.
    """
    c = scenario.controller
    if sigma_dot_max is None:
        sigma_dot_max = peak_sigma_dot(c.path)  # max of 30 t^2 (1-t)^2
    gain = error_gain(c.k1, c.k2, c.k3)
    s1 = c.boundary_layer + 2.0 * c.M1 * sigma_dot_max * scenario.step
    s2 = c.boundary_layer + 2.0 * c.M2 * sigma_dot_max * scenario.step
    return {"error_gain": gain, "S1": s1, "S2": s2, "bound_m": gain * math.hypot(s1, s2),
            "sigma_dot_max": sigma_dot_max}


def _run(scenario: Scenario, ssp) -> dict:
    """One co-simulation in memory: its metrics, or how it failed."""
    try:
        res = run_scenario(scenario, ssp, None, RunSettings())
    except Diverged as e:
        return {"status": "diverged", "diverged_at_s": e.time, "reason": e.reason}
    except CarcosimError as e:
        return {"status": "failed", "reason": str(e).splitlines()[0]}
    m = metrics(res.columns)
    return {"status": "ok", **{k: m[k] for k in ("rms_position_error_m", "peak_position_error_m",
                                                   "chattering_u2_per_s", "peak_abs_s1", "peak_abs_s2")}}


def _controllers(base: Scenario):
    for name, ismc in (("v_c", False), ("ISMC", True)):
        yield name, replace(base, controller=replace(base.controller, ismc=ismc))


def channel_grid(ssp, factors=FACTORS, progress=None) -> list:
    """Each channel alone, at each amplitude, under v_c alone and under ISMC: one row each."""
    rows = []
    for ch in CHANNELS:
        for f in factors:
            amp = f * ch.base
            base = Scenario(f"{ch.name} x{f:g}", ch.plant(amp), BUILTIN["nominal"].controller)
            for ctrl, sc in _controllers(base):
                rows.append({"channel": ch.name, "matched": ch.matched, "factor": f, "amplitude": amp,
                             "unit": ch.unit, "controller": ctrl, **_run(sc, ssp)})
                if progress:
                    progress()
    return rows


def width_sweep(ssp, widths=WIDTHS, progress=None) -> list:
    """ISMC at each boundary-layer width on the paper's perturbation and on the matched one; v_c alone as a point."""
    rows = []
    for label, ismc_name, vc_name in (("paper (36)", "paper-ismc", "paper-vc"),
                                      ("matched delta2", "matched-ismc", "matched-vc")):
        for b in widths:
            sc = BUILTIN[ismc_name]
            sc = replace(sc, controller=replace(sc.controller, boundary_layer=b))
            rows.append({"perturbation": label, "controller": "ISMC", "boundary_layer": b, **_run(sc, ssp)})
            if progress:
                progress()
        rows.append({"perturbation": label, "controller": "v_c", "boundary_layer": float("nan"),
                     **_run(BUILTIN[vc_name], ssp)})
    return rows


def predictions(grid: list, bound: dict) -> list:
    """The declared predictions, each with what the numbers say: (name, statement, measured, holds)."""
    out = []
    by = {(r["channel"], r["factor"], r["controller"]): r for r in grid}
    ratios: list = []
    worst: Any = None
    for ch in (c for c in CHANNELS if not c.matched):
        for f in FACTORS:
            vc, sm = by.get((ch.name, f, "v_c")), by.get((ch.name, f, "ISMC"))
            if vc and sm and vc["status"] == sm["status"] == "ok" and vc["rms_position_error_m"] > 0:
                r = sm["rms_position_error_m"] / vc["rms_position_error_m"]
                ratios.append(r)
                if worst is None or r < worst[0]:
                    worst = (r, ch.name, f)
    out.append(("1 unmatched", "ISMC's steady RMS error >= 0.5 x v_c's on P1, P2, P3, delta1 (not rejected)",
                f"ISMC / v_c RMS ratio from {min(ratios):.3g} ({worst[1]} x{worst[2]:g}) to {max(ratios):.3g} "
                f"over {len(ratios)} pairs" if ratios else "no pair ran", bool(ratios) and min(ratios) >= 0.5))
    peaks = [(r["peak_position_error_m"], r["channel"], r["factor"]) for r in grid
             if r["matched"] and r["controller"] == "ISMC" and r["status"] == "ok"]
    lost = [(r["channel"], r["factor"]) for r in grid if r["matched"] and r["controller"] == "ISMC"
            and r["status"] == "diverged"]
    failed = [(r["channel"], r["factor"]) for r in grid if r["matched"] and r["controller"] == "ISMC"
              and r["status"] == "failed"]
    top: Any = max(peaks) if peaks else None
    out.append(("2 matched, ISMC", f"ISMC's steady peak error <= ||g||_1 sqrt(S1^2 + S2^2) = {bound['bound_m']:.3g} m "
                "on P4 and delta2 wherever it keeps control",
                (f"largest {top[0]:.3g} m ({top[1]} x{top[2]:g}) over {len(peaks)} runs" if top else "no run")
                + (f"; lost control at {', '.join(f'{c} x{f:g}' for c, f in lost)}" if lost else "")
                + (f"; failed at {', '.join(f'{c} x{f:g}' for c, f in failed)}" if failed else ""),
                bool(peaks) and not failed and top[0] <= bound["bound_m"]))
    d2 = [by[("delta2", f, "v_c")] for f in FACTORS]
    ok = [r for r in d2 if r["status"] == "ok"]
    at_scenario = by[("delta2", 1.0, "v_c")]
    grows = len(ok) >= 2 and all(b["peak_position_error_m"] > a["peak_position_error_m"]
                                   for a, b in zip(ok, ok[1:], strict=False))
    exceeds = at_scenario["status"] == "diverged" or (at_scenario["status"] == "ok"
                                                       and at_scenario["peak_position_error_m"] > bound["bound_m"])
    out.append(("3 matched, v_c", "v_c alone's error grows with delta2's amplitude and exceeds ISMC's bound at the "
                "matched-* scenarios' amplitude (1 rad/s)",
                ", ".join(f"x{r['factor']:g}: " + _outcome(r) for r in d2),
                grows and exceeds and all(r["status"] != "failed" for r in d2)))
    return out


def _outcome(row: dict) -> str:
    """A run's peak error, its loss of control, or its failure (a run that did not run is no loss of control)."""
    if row["status"] == "ok":
        return f"{row['peak_position_error_m']:.3g} m"
    if row["status"] == "diverged":
        return f"lost control at t = {row['diverged_at_s']:.4g} s"
    return f"failed ({row.get('reason', 'no reason given')})"


def failed_runs(result: dict) -> list:
    """The study's runs that failed (an error, not a loss of control): their rows (a search of the endpoints whose
    bracket ended on a failed run counts as one)."""
    return ([r for r in result["grid"] + result["widths"] + result.get("ends", []) if r["status"] == "failed"]
            + [{**r, "status": "failed", "reason": r["lost_reason"]} for r in result.get("held", [])
               if r.get("lost_status") == "failed"])


def study_runs(result: dict) -> int:
    """How many entries :func:`failed_runs` counts among: the grid's, the widths', the ends' runs and the
    searches."""
    return sum(len(result.get(k, [])) for k in ("grid", "widths", "ends", "held"))


def knee(points: list) -> float | None:
    """The knee of one trade-off curve: ``points`` are ``(width, chattering, rms)`` in order of width.

    On log-log axes (chattering of u2, steady RMS error), each normalised to [0, 1] over the curve, the knee is the
    point farthest from the chord joining the first (b = 0) and the last (widest) point, on the side of the ideal
    corner (least chattering, least error): where a wider layer stops buying much less chattering for a little more
    error. A curve with no point off the chord (a straight trade-off) has no knee: the sign law, the narrowest, is
    returned. None for fewer than 3 points."""
    if len(points) < 3:
        return None
    xs = [math.log10(max(c, 1e-12)) for _b, c, _r in points]
    ys = [math.log10(max(r, 1e-300)) for _b, _c, r in points]

    def norm(v):
        lo, hi = min(v), max(v)
        return [(x - lo) / (hi - lo) if hi > lo else 0.0 for x in v]

    X, Y = norm(xs), norm(ys)
    ax, ay, bx, by = X[0], Y[0], X[-1], Y[-1]
    length = math.hypot(bx - ax, by - ay)
    if length == 0.0:
        return None

    def side(px, py):  # signed distance from the chord
        return ((bx - ax) * (py - ay) - (by - ay) * (px - ax)) / length

    corner = 1.0 if side(0.0, 0.0) > 0 else -1.0
    scores = [max(side(x, y) * corner, 0.0) for x, y in zip(X, Y, strict=True)]
    scores = [v if v > 1e-9 else 0.0 for v in scores]  # on the chord (to rounding): no knee there
    best = max(range(len(points)), key=lambda i: (scores[i], -i))  # a tie: the narrower width
    return points[best][0]


def recommend_width(widths: list):
    """The declared rule: the knee (:func:`knee`) of each perturbation's trade-off curve of ISMC, and of the two
    the narrower (the one that keeps the accuracy where it costs more). Returns (width, {perturbation: (rms,
    chattering, rms at b = 0, chattering at b = 0)}, {perturbation: its knee})."""
    labels = sorted({r["perturbation"] for r in widths})
    ismc = {(r["perturbation"], r["boundary_layer"]): r for r in widths if r["controller"] == "ISMC"}
    knees: dict[str, Any] = {}
    for p in labels:
        pts = [(b, ismc[p, b]["chattering_u2_per_s"], ismc[p, b]["rms_position_error_m"]) for b in WIDTHS
               if (p, b) in ismc and ismc[p, b]["status"] == "ok"]
        knees[p] = knee(pts) if pts and pts[0][0] == 0.0 else None  # the curve starts at the sign law
    if not knees or any(k is None for k in knees.values()):
        return None, {}, knees
    best = min(knees.values())
    why = {p: (ismc[p, best]["rms_position_error_m"], ismc[p, best]["chattering_u2_per_s"],
               ismc[p, 0.0]["rms_position_error_m"], ismc[p, 0.0]["chattering_u2_per_s"]) for p in labels}
    return best, why, knees


def _write_csv(path: Path, rows: list) -> None:
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with atomic_file(path, "w", newline="", encoding="utf-8") as f:  # a reader sees a whole table or none
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)


def _plots(out: Path, grid: list, widths: list, bound: dict, width=None, knees=None) -> list:
    """channels.png and boundary_layer.png; ``width``, the boundary layer the declared rule recommends, is marked,
    and so is each curve's knee (``knees``: {perturbation: width}) with the chord that defines it."""
    plt = pyplot()  # lazy: start-up time
    from matplotlib.ticker import FuncFormatter

    plain = FuncFormatter(lambda v, _pos: f"{v:.3g}")  # 0.114, not 1.14x10^-1, on a narrow log range

    def _two_five(v, _pos):  # the minor ticks 2 and 5 of each decade labelled as plainly
        mantissa = v / 10 ** math.floor(math.log10(v)) if v > 0 else 0.0
        return f"{v:.3g}" if round(mantissa, 6) in (2.0, 5.0) else ""

    fig, axes = plt.subplots(2, 3, figsize=(13, 7.5), layout="constrained")
    for ax, ch in zip(axes.flat, CHANNELS, strict=True):
        for ctrl, style in (("v_c", "o-"), ("ISMC", "s-")):
            rs = [r for r in grid if r["channel"] == ch.name and r["controller"] == ctrl]
            ok = [r for r in rs if r["status"] == "ok"]
            line, = ax.loglog([r["amplitude"] for r in ok], [r["peak_position_error_m"] for r in ok], style,
                              label=f"{ctrl}")
            top = max([r["peak_position_error_m"] for r in grid if r["status"] == "ok"] + [1e-3])
            for status, marker, what in (("diverged", "x", "lost control"), ("failed", "D", "failed (no result)")):
                off = [r for r in rs if r["status"] == status]
                if off:
                    ax.plot([r["amplitude"] for r in off], [top * 2.0] * len(off), marker, ms=8, mew=2,
                            color=line.get_color(), mfc="none", label=f"{ctrl}: {what}")
        if ch.matched:
            ax.axhline(bound["bound_m"], color="k", ls=":", label="ISMC bound (prediction 2)")
        ax.set_title(f"{ch.name} ({'matched' if ch.matched else 'unmatched'}): {ch.label}", fontsize=8)
        ax.set_xlabel(f"amplitude [{ch.unit}]")
        ax.set_ylabel("steady peak position error [m]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Each disturbance channel alone: steady (t >= 8 s) peak position error against amplitude")
    files = [out / "channels.png"]
    save_figure(fig, files[0], dpi=150)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(15, 5.2), layout="constrained")
    for ax, label in zip(axes, ("paper (36)", "matched delta2"), strict=True):
        rs = [r for r in widths if r["perturbation"] == label and r["status"] == "ok"]
        sm = [r for r in rs if r["controller"] == "ISMC"]
        xs = [max(r["chattering_u2_per_s"], 1e-12) for r in sm]
        ax.loglog(xs, [r["rms_position_error_m"] for r in sm], "-", color="0.6", lw=1, zorder=1)
        colors = plt.get_cmap("viridis")
        for k, r in enumerate(sm):  # one marker and legend entry per width: labels that cannot overlap
            ax.loglog([xs[k]], [r["rms_position_error_m"]], "o", ms=6, color=colors(k / max(1, len(sm) - 1)),
                      label=f"ISMC, b = {r['boundary_layer']:g} 1/m", zorder=2)
            if knees and knees.get(label) == r["boundary_layer"] and r["boundary_layer"] != width:
                ax.loglog([xs[k]], [r["rms_position_error_m"]], "s", ms=14, mfc="none", mec="0.3", mew=1.5,
                          label=f"this curve's knee: b = {r['boundary_layer']:g} 1/m", zorder=3)
            if width is not None and r["boundary_layer"] == width:
                ax.loglog([xs[k]], [r["rms_position_error_m"]], "o", ms=14, mfc="none", mec="red", mew=2,
                          label=f"recommended: b = {width:g} 1/m (the narrower knee)", zorder=3)
        if len(sm) >= 2:  # the chord the knee is measured from
            ax.loglog([xs[0], xs[-1]], [sm[0]["rms_position_error_m"], sm[-1]["rms_position_error_m"]], ":",
                      color="0.5", lw=1, label="chord: sign law to widest layer", zorder=1)
        for r in (r for r in rs if r["controller"] == "v_c"):
            ax.loglog([max(r["chattering_u2_per_s"], 1e-12)], [r["rms_position_error_m"]], "*", ms=14,
                      color="k", label="v_c alone")
        ax.yaxis.set_major_formatter(plain)
        lo, hi = ax.get_ylim()
        narrow = lo > 0 and math.log10(hi / lo) < 1.0  # under a decade: every minor tick labelled
        ax.yaxis.set_minor_formatter(plain if narrow else FuncFormatter(_two_five))
        ax.set(xlabel=f"chattering of u2 [{METRIC_UNITS['chattering_u2_per_s']}]",
               ylabel="steady RMS position error [m]", title=f"{label}: accuracy against chattering")
        ax.grid(True, which="both", alpha=0.3)
        if rs:
            ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        else:  # every run failed or lost control: said on the axes, not left blank
            ax.text(0.5, 0.5, "no run finished", transform=ax.transAxes, ha="center", va="center", fontsize=12)
    files.append(out / "boundary_layer.png")
    save_figure(fig, files[1], dpi=150)
    plt.close(fig)
    return files


def run_study(ssp, out_dir, progress=True) -> dict:
    """Run the channel grid, the boundary-layer sweep and the endpoints study on the FMUs of ``ssp``; write
    ``channels.csv``, ``boundary_layer.csv``, ``held.csv``, ``ends.csv``, ``study.json``, ``channels.png``,
    ``boundary_layer.png``, ``held.png`` and ``ends.png`` into ``out_dir``.

    Parameters
    ----------
    ssp : path
        The system to co-simulate (the native .ssp runs the study's few hundred runs in seconds).
    out_dir : path
        The study's folder.
    progress : bool, optional
        A progress bar.

    Returns
    -------
    dict
        ``grid`` and ``widths`` (the rows), ``bound`` (prediction 2's), ``predictions`` (name, statement,
        measured, holds), ``width`` (the recommended boundary layer), ``width_numbers`` and ``knees``; the
        endpoints: ``held`` (the largest held amplitude of each channel under each controller), ``ends`` (peaks and
        sliding margins near t0 and tf), ``bounds`` (each controller's matched bound), ``endpoint_predictions`` and
        ``targets`` (target, measured, met).
    """
    check_system(ssp)  # a broken or foreign .ssp is one refusal here, not a study of failed runs
    with output_lock(out_dir):  # one writer per folder
        system = read_system(ssp)  # read once: the study's runs share it
        try:
            return _run_study(system, Path(out_dir), progress)
        finally:
            system.close()


def _run_study(ssp, out: Path, progress) -> dict:
    from . import endpoints as ep

    bar = None
    if progress:
        from tqdm import tqdm  # lazy: start-up time

        bar = tqdm(total=len(CHANNELS) * len(FACTORS) * 2 + 2 * (len(WIDTHS) + 1), unit="run", desc="study",
                   leave=False)
    tick = bar.update if bar else None
    try:
        grid = channel_grid(ssp, progress=tick)
        widths = width_sweep(ssp, progress=tick)
        if bar is not None:  # the searches' run count is not known ahead: a count, not a share
            bar.reset(total=None)
            bar.set_description("endpoints")
        held = ep.held_amplitudes(ssp, grid, CHANNELS, progress=tick)
        channel = {c.name: c for c in CHANNELS}
        d2 = channel["delta2"]
        ten = ep.TARGET_FACTOR * next(r["held"] for r in held if r["channel"] == "delta2" and r["controller"] == "ISMC")
        case, amp = ep.ENDS_CASE
        ends, traces = ep.ends_table(ssp, [
            (f"{case} at {amp:g} {channel[case].unit}", channel[case].plant(amp)),
            ("matched-ismc", BUILTIN["matched-ismc"].plant),
            (f"delta2 at {ten:.3g} rad/s ({ep.TARGET_FACTOR:g}x)", d2.plant(ten)),
            ("paper (36)", BUILTIN["paper-ismc"].plant)], progress=tick)
    finally:
        if bar is not None:
            bar.close()
    bound = matched_bound(BUILTIN["matched-ismc"])
    preds = predictions(grid, bound)
    width, why, knees = recommend_width(widths)
    base = BUILTIN["matched-ismc"]
    bounds = {name: ep.remedy_bound(replace(base, controller=ep.controller(name)), matched_bound)["bound_m"]
              for name, _c in ep.CONTROLLERS[1:]}
    authority = BUILTIN["nominal"].controller.M2 * peak_sigma_dot(BUILTIN["nominal"].controller.path)
    rows_of = {label: [r for r in ends if r["case"] == label] for label in dict.fromkeys(r["case"] for r in ends)}
    labels = list(rows_of)
    at_ten = [r for r in rows_of[labels[2]] if r["controller"] != "ISMC"]
    eps = ep.endpoint_predictions(held, authority, bounds, rows_of["matched-ismc"], at_ten)
    tg = ep.targets(held, at_ten, rows_of["paper (36)"], bounds, BUILTIN["nominal"].controller.max_steering)
    result = {"grid": grid, "widths": widths, "bound": bound, "predictions": preds, "width": width,
              "width_numbers": why, "knees": knees, "held": held, "ends": ends, "bounds": bounds,
              "authority_radps": authority, "endpoint_predictions": eps, "targets": tg}
    _write_csv(out / "channels.csv", grid)
    _write_csv(out / "boundary_layer.csv", widths)
    _write_csv(out / "held.csv", held)
    _write_csv(out / "ends.csv", ends)
    write_json_atomic(out / "study.json", result)
    _plots(out, grid, widths, bound, width, knees)
    ep.plots(out, held, traces, labels[0], amp, BUILTIN["nominal"].controller, CHANNELS, authority)
    return result
