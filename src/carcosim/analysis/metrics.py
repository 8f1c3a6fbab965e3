"""The figures of a run: RMS and peak position error over the steady window, chattering, effort."""

from __future__ import annotations

import numpy as np

STEADY_FROM = 8.0


SMOOTH_STEPS = 25


def _steady(t, dt):
    """The steady window of the time column ``t`` (``dt``: its differences): a slice from the first sample at or
    after :data:`STEADY_FROM` when ``t`` never decreases (a run's clock), else the mask ``t >= STEADY_FROM``; the
    same samples either way, in the same order. None when no sample lies in it."""
    if np.all(dt >= 0.0):  # sorted (a NaN fails this: the mask decides then)
        first = int(np.searchsorted(t, STEADY_FROM, side="left"))
        return slice(first, None) if first < len(t) else None
    w = t >= STEADY_FROM
    return w if np.any(w) else None


def position_error(cols):
    return np.hypot(cols["plant.x"] - cols["controller.x_r"], cols["plant.y"] - cols["controller.y_r"])


def chattering(signal, time):
    """Total variation per second of the high-frequency part of ``signal`` (declared in the module docstring).

    The centred moving average is computed where it is used only: its full windows, ``SMOOTH_STEPS`` samples in
    from each end (the same sums as ``np.convolve(signal, kernel, mode="same")`` there)."""
    n = len(signal)
    if n < 2 * SMOOTH_STEPS:
        return float("nan")
    kernel = np.ones(SMOOTH_STEPS) / SMOOTH_STEPS
    half = SMOOTH_STEPS // 2  # the window of sample i: i - half ... i - half + SMOOTH_STEPS - 1
    inner = signal[SMOOTH_STEPS:-SMOOTH_STEPS]
    windows = signal[SMOOTH_STEPS - half:n - SMOOTH_STEPS + SMOOTH_STEPS - 1 - half]  # those of inner's samples
    hf = inner - np.correlate(windows, kernel, "valid") if len(inner) else inner
    duration = time[-SMOOTH_STEPS - 1] - time[SMOOTH_STEPS]
    return float(np.sum(np.abs(np.diff(hf))) / duration) if duration > 0 else float("nan")


_READ = ("time", "plant.x", "plant.y", "controller.x_r", "controller.y_r", "controller.u1", "controller.u2",
         "controller.s1", "controller.s2")  # the columns the figures read


def _contiguous(cols) -> dict:
    """The columns of :data:`_READ` as contiguous arrays, copied out of a run's rows once: the figures then read
    each from consecutive memory, not one value in every row of 21 (the other columns are not read)."""
    if any(n not in cols for n in _READ):
        return cols
    return dict(zip(_READ, np.stack([cols[n] for n in _READ]), strict=True))


def metrics(cols) -> dict:
    """The figures of a run, named, with units and definitions, in :data:`METRICS`.

    Each column is read once into what the figures need (its absolute values, the steady window as a slice of a
    run's sorted clock): a sweep computes these for every run."""
    if getattr(cols, "rows", None) is not None:  # a run's Columns, views of its rows
        cols = _contiguous(cols)
    t = cols["time"]
    dt = np.diff(t)
    w = _steady(t, dt)
    window_from = STEADY_FROM
    if w is None:  # a run shorter than the transient: the figures cover the whole run
        w = slice(None)
        window_from = float(t[0])
    e = position_error(cols)
    u1, u2 = cols["controller.u1"], cols["controller.u2"]
    s1, s2 = np.abs(cols["controller.s1"]), np.abs(cols["controller.s2"])
    effort = float(np.sum((u1[:-1] ** 2 + u2[:-1] ** 2) * dt))
    e_w = e[w]
    t_w = t[w]
    return {
        "steady_window_from_s": window_from,
        "rms_position_error_m": float(np.sqrt(np.mean(e_w ** 2))),
        "peak_position_error_m": float(np.max(e_w)),
        "final_position_error_m": float(e[-1]),
        "peak_position_error_whole_run_m": float(np.max(e)),
        "peak_abs_s1": float(np.max(s1[w])),
        "peak_abs_s2": float(np.max(s2[w])),
        "peak_abs_s1_whole_run": float(np.max(s1)),
        "peak_abs_s2_whole_run": float(np.max(s2)),
        "s_at_t0": [float(cols["controller.s1"][0]), float(cols["controller.s2"][0])],
        "chattering_u1_per_s": chattering(u1[w], t_w),
        "chattering_u2_per_s": chattering(u2[w], t_w),
        "control_effort": effort,
        "peak_abs_u1_mps": float(np.max(np.abs(u1))),
        "peak_abs_u2_radps": float(np.max(np.abs(u2))),
    }


# The one table of the metrics: (name, unit, definition). metrics.json (its "units"), the report and the sweep
# summary take names, units and definitions from here.
METRICS = (
    ("steady_window_from_s", "s", "start of the steady window: 8 s, or the run's start when the run is shorter"),
    ("rms_position_error_m", "m", "RMS over the steady window of the position error |(x, y) - (x_r, y_r)|"),
    ("peak_position_error_m", "m", "maximum of the position error over the steady window"),
    ("final_position_error_m", "m", "the position error at the last sample"),
    ("peak_position_error_whole_run_m", "m", "maximum of the position error over the whole run"),
    ("peak_abs_s1", "1/m", "maximum of |s1| (22) over the steady window"),
    ("peak_abs_s2", "1/m", "maximum of |s2| (22) over the steady window"),
    ("peak_abs_s1_whole_run", "1/m", "maximum of |s1| over the whole run"),
    ("peak_abs_s2_whole_run", "1/m", "maximum of |s2| over the whole run"),
    ("s_at_t0", "1/m", "(s1, s2) at t0: 0 exactly for ISMC, by (25)"),
    ("chattering_u1_per_s", "m/s^2", "chattering of u1: total variation per second of u1 minus its centred "
     "25-step moving average, over the steady window"),
    ("chattering_u2_per_s", "rad/s^2", "chattering of u2, as for u1"),
    ("control_effort", "m^2/s + rad^2/s", "integral of u1^2 + u2^2 over the run (u1 in m/s, u2 in rad/s: a "
     "sum of two units, comparable between runs of one scenario only)"),
    ("peak_abs_u1_mps", "m/s", "maximum of |u1| over the run"),
    ("peak_abs_u2_radps", "rad/s", "maximum of |u2| over the run"),
)
METRIC_NAMES = tuple(name for name, *_ in METRICS)
METRIC_UNITS = {name: unit for name, unit, _ in METRICS}
METRIC_DEFINITIONS = {name: definition for name, _, definition in METRICS}


def metrics_record(values: dict) -> dict:
    """What metrics.json holds: the metrics and, under ``"units"``, the unit of each (from :data:`METRICS`)."""
    return {**values, "units": {k: METRIC_UNITS[k] for k in values if k in METRIC_UNITS}}
