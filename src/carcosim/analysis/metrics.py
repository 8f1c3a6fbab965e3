"""The figures of a run: RMS and peak position error over the steady window, chattering, effort."""

from __future__ import annotations

import numpy as np

STEADY_FROM = 8.0


SMOOTH_STEPS = 25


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
