"""Flatness-based trajectory planning, equations (6)-(11) of the paper, corrected.

Standard library only (bundled into the FMUs). The flat output is z = (x, y); the reference is
parameterised as ``x_r = sigma(t)``, ``y_r = p(sigma)`` with the quintic ``s(tau) = tau^3 (10 - 15 tau + 6 tau^2)``
(the print of (10)-(11) drops the 15), so that sigma, p and their first two derivatives take the rest-to-rest
boundary values at t0 and tf.
"""

from __future__ import annotations

import math

from .errors import InvalidParameter

__all__ = [
    "quintic",
    "time_scaling",
    "blended_time_scaling",
    "peak_sigma_dot",
    "flat_output",
    "curvature",
    "reference_state",
    "check_path",
]


def quintic(tau: float):
    """``s(tau) = tau^3 (10 - 15 tau + 6 tau^2)`` and its first three derivatives, clamped outside [0, 1].

    Returns ``(s, ds, d2s, d3s)``. Outside [0, 1] the curve is at rest: s = 0 or 1, derivatives 0.
    """
    if tau <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0, 0.0, 0.0
    t2 = tau * tau
    s = t2 * tau * (10.0 + tau * (-15.0 + 6.0 * tau))
    ds = 30.0 * t2 * (1.0 - tau) * (1.0 - tau)
    d2s = 60.0 * tau * (1.0 + tau * (-3.0 + 2.0 * tau))
    d3s = 60.0 + tau * (-360.0 + 360.0 * tau)
    return s, ds, d2s, d3s


def time_scaling(t: float, path):
    """The time law ``sigma(t)`` of (10) and its time derivatives.

    ``sigma(t) = x_start + (x_final - x_start) s((t - t0) / (tf - t0))`` with the quintic ``s``; at rest before t0
    and after tf.

    Parameters
    ----------
    t : float
        Time in s.
    path : PathParams
        The planned rest-to-rest path.

    Returns
    -------
    tuple of 3 floats
        ``(sigma, sigma_dot, sigma_ddot)`` in m, m/s, m/s^2.
    """
    T = path.tf - path.t0
    dx = path.x_final - path.x_start
    s, ds, d2s, _ = quintic((t - path.t0) / T)
    return path.x_start + dx * s, dx * ds / T, dx * d2s / (T * T)


def blended_time_scaling(t: float, path, beta: float):
    """Remedy 2's timing law: ``sigma(t) = x_start + (x_final - x_start) ((1 - beta) s(tau) + beta tau)``.

    A blend of the quintic (10) and the constant-speed law, on the same geometric path: ``sigma_dot >= beta
    (x_final - x_start) / (tf - t0)`` over the whole of [t0, tf], ends included, so that the inputs ``u = w
    sigma_dot`` (12) keep their authority there. What it costs: the car is no longer brought from and to rest
    smoothly; ``sigma_dot`` steps from 0 to ``beta`` times the mean speed at t0 and back to 0 after tf (the
    kinematic car (4) takes its speed as an input, so the step is one the model allows; a real car's would be an
    acceleration limit). Before t0 and after tf the reference is at rest, as the quintic's is.

    Parameters
    ----------
    t : float
        Time in s.
    path : PathParams
        The planned path.
    beta : float
        The share of the constant-speed law, in (0, 1] (1: constant speed).

    Returns
    -------
    tuple of 3 floats
        ``(sigma, sigma_dot, sigma_ddot)`` in m, m/s, m/s^2.
    """
    T = path.tf - path.t0
    dx = path.x_final - path.x_start
    tau = (t - path.t0) / T
    if tau < 0.0:
        return path.x_start, 0.0, 0.0
    if tau > 1.0:
        return path.x_final, 0.0, 0.0
    s, ds, d2s, _ = quintic(tau)
    a = 1.0 - beta
    return path.x_start + dx * (a * s + beta * tau), dx * (a * ds + beta) / T, dx * (a * d2s) / (T * T)


def peak_sigma_dot(path, blend: float = 0.0) -> float:
    """The largest ``|sigma_dot|`` of the quintic timing law (10): ``1.875 |x_final - x_start| / (tf - t0)`` (the
    peak of ``30 tau^2 (1 - tau)^2``, at tau = 1/2); with ``blend`` (beta > 0), of the blended law of
    :func:`blended_time_scaling`: ``((1 - beta) 1.875 + beta) |x_final - x_start| / (tf - t0)``, also at tau = 1/2
    (the linear part's speed is constant). ``blend = 0`` gives the quintic's to the bit (the C core's
    ``cc_peak_sigma_dot``).

    Parameters
    ----------
    path : PathParams
        The planned path.
    blend : float, optional
        The blended law's share of constant speed, beta in [0, 1] (0: the quintic).

    Returns
    -------
    float
        The peak speed in m/s.
    """
    factor = 1.875 if blend == 0.0 else (1.0 - blend) * 1.875 + blend
    return abs(path.x_final - path.x_start) * factor / (path.tf - path.t0)


def flat_output(sigma: float, path):
    """The planned curve ``y = p(sigma)`` of (11) and its sigma-derivatives.

    ``p(sigma) = y_start + (y_final - y_start) s(xi)``, ``xi = (sigma - x_start) / (x_final - x_start)``.

    Parameters
    ----------
    sigma : float
        The flat output ``x_r = sigma`` in m.
    path : PathParams
        The planned path.

    Returns
    -------
    tuple of 4 floats
        ``(p, p', p'', p''')``.
    """
    dx = path.x_final - path.x_start
    dy = path.y_final - path.y_start
    s, ds, d2s, d3s = quintic((sigma - path.x_start) / dx)
    r = dy / dx
    return path.y_start + dy * s, r * ds, r * d2s / dx, r * d3s / (dx * dx)


def curvature(dp: float, d2p: float, d3p: float):
    """Curvature ``chi = p'' / (1 + p'^2)^(3/2)`` of (9) and its sigma-derivative ``chi'``.

    Parameters
    ----------
    dp, d2p, d3p : float
        ``p'``, ``p''``, ``p'''`` of the planned curve (11).

    Returns
    -------
    tuple of 2 floats
        ``(chi, chi')`` in 1/m and 1/m^2.
    """
    g = 1.0 + dp * dp
    chi = d2p / (g * math.sqrt(g))
    dchi = d3p / (g * math.sqrt(g)) - 3.0 * dp * d2p * d2p / (g * g * math.sqrt(g))
    return chi, dchi


def reference_state(t: float, path, L: float):
    """Reference states and inputs at time t, (8)-(9) and (12).

    Parameters
    ----------
    t : float
        Time in s.
    path : PathParams
        The planned path.
    L : float
        Wheelbase in m.

    Returns
    -------
    dict
        ``sigma, sigma_dot, x_r, y_r, theta_r, phi_r, w1_r, w2_r, u1_r, u2_r`` and the flat-output derivatives
        ``dp, d2p, d3p``; ``w`` are the inputs in sigma-time (12), ``u = w * sigma_dot``.
    """
    sigma, sigma_dot, _ = time_scaling(t, path)
    p, dp, d2p, d3p = flat_output(sigma, path)
    chi, dchi = curvature(dp, d2p, d3p)
    w1 = math.sqrt(1.0 + dp * dp)
    w2 = L * dchi / (1.0 + L * L * chi * chi)
    return {
        "sigma": sigma,
        "sigma_dot": sigma_dot,
        "x_r": sigma,
        "y_r": p,
        "theta_r": math.atan(dp),
        "phi_r": math.atan(L * chi),
        "w1_r": w1,
        "w2_r": w2,
        "u1_r": w1 * sigma_dot,
        "u2_r": w2 * sigma_dot,
        "dp": dp,
        "d2p": d2p,
        "d3p": d3p,
    }


def check_path(path, L: float, samples: int = 401):
    """Refuse a planned path whose heading or steering reaches +-pi/2 (or stops being finite).

    The parameterisation ``y = p(x)`` of (10)-(11) is valid only while ``|theta_r|, |phi_r| < pi/2``.

    Parameters
    ----------
    path : PathParams
        The planned path.
    L : float
        Wheelbase in m.
    samples : int, optional
        Instants checked, evenly spaced over ``[t0, tf]``.

    Returns
    -------
    tuple of 2 floats
        The largest ``|theta_r|`` and ``|phi_r|`` found.

    Raises
    ------
    InvalidParameter
        Naming ``controller.path``.
    """
    worst_theta = worst_phi = 0.0
    for i in range(samples):
        t = path.t0 + (path.tf - path.t0) * i / (samples - 1)
        ref = reference_state(t, path, L)
        th, ph = ref["theta_r"], ref["phi_r"]
        if not (math.isfinite(th) and math.isfinite(ph)):
            raise InvalidParameter("controller.path", path, f"gives a non-finite reference at t = {t!r}")
        worst_theta = max(worst_theta, abs(th))
        worst_phi = max(worst_phi, abs(ph))
    limit = 0.5 * math.pi * (1.0 - 1e-9)
    if worst_theta >= limit:
        raise InvalidParameter("controller.path", path, "needs |theta_r| < pi/2 along the planned path")
    if worst_phi >= limit:
        raise InvalidParameter("controller.path", path, "needs |phi_r| < pi/2 along the planned path")
    return worst_theta, worst_phi
