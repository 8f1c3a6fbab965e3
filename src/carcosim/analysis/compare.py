"""A signal against a reference within a tolerance: the comparison a scenario's declared check makes of a run with a
reference CSV (and the one ``carcosim validate`` is to make of an FMU with its cross-check ``_ref.csv``).

The run's signal is interpolated linearly at the reference's times that lie inside the run, and each of them must
satisfy ``|run - reference| <= atol + rtol * |reference|``. The result names the first time the signal leaves that
band and the largest deviation, so a failure says where and by how much.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Comparison", "compare_signal"]


@dataclass(frozen=True)
class Comparison:
    """What :func:`compare_signal` found: ``passed``; ``first_outside`` the first reference time the signal leaves
    the band (None if never); ``max_deviation`` the largest ``|run - reference|``; ``points`` the reference times
    compared."""

    passed: bool
    first_outside: float | None
    max_deviation: float
    points: int


def compare_signal(t, y, t_ref, y_ref, atol: float, rtol: float = 0.0) -> Comparison:
    """Compare the signal ``y(t)`` of a run with ``y_ref(t_ref)``.

    Parameters
    ----------
    t, y : array
        The run's times (increasing) and values.
    t_ref, y_ref : array
        The reference's times (non-decreasing) and values; times outside ``[t[0], t[-1]]`` are not compared.
    atol, rtol : float
        The absolute and relative tolerances (>= 0).

    Returns
    -------
    Comparison
        No reference time inside the run fails (``points`` 0).
    """
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    t_ref, y_ref = np.asarray(t_ref, dtype=float), np.asarray(y_ref, dtype=float)
    inside = (t_ref >= t[0]) & (t_ref <= t[-1])
    t_ref, y_ref = t_ref[inside], y_ref[inside]
    if len(t_ref) == 0:
        return Comparison(False, None, math.inf, 0)
    run = np.interp(t_ref, t, y)
    deviation = np.abs(run - y_ref)
    outside = ~(deviation <= atol + rtol * np.abs(y_ref))  # a NaN is outside
    first = float(t_ref[np.argmax(outside)]) if outside.any() else None
    worst = float(np.max(deviation)) if np.all(np.isfinite(deviation)) else math.inf
    return Comparison(first is None, first, worst, len(t_ref))
