"""The perturbed kinematic car-like robot, equations (3), (4) and (36) of the paper.

Standard library only (bundled into the FMUs). State ``q = (x, y, theta, phi)`` in m, m, rad, rad;
inputs ``u = (u1, u2)``: rear-axle speed in m/s and steering rate in rad/s.
"""

from __future__ import annotations

import math

__all__ = ["perturbation_terms", "car_rhs_at", "car_rhs", "plant_step", "CarPlantModel"]

_NO_PERTURBATION = (0.0, 0.0, 0.0, 0.0)


def perturbation_terms(t: float, pert):
    """The time factors of the perturbation (36) at real time t: ``(A1, A2, P3, P4)``.

    ``P1 = A1 sin(theta) cos(theta)`` with ``A1 = a1 sin(f1 t + ph1)``, ``P2 = A2 sin(theta) cos(theta)`` with
    ``A2 = a2 cos(f2 t + ph2)``, ``P3 = a3 sin(f3 t + ph3)``, ``P4 = a4 sin(f4 t + ph4)``. ``pert`` is a
    :class:`~carcosim.core.params.Perturbation`; a disabled one (or component) gives 0. Split from the state so a
    step evaluates them once per distinct time.
    """
    if not pert.enabled:
        return _NO_PERTURBATION
    return (
        pert.a1 * math.sin(pert.f1 * t + pert.ph1) if pert.on1 else 0.0,
        pert.a2 * math.cos(pert.f2 * t + pert.ph2) if pert.on2 else 0.0,
        pert.a3 * math.sin(pert.f3 * t + pert.ph3) if pert.on3 else 0.0,
        pert.a4 * math.sin(pert.f4 * t + pert.ph4) if pert.on4 else 0.0,
    )


def car_rhs_at(x: float, y: float, theta: float, phi: float, u1: float, u2: float, L: float, terms, ext):
    """Right-hand side of (4) for the perturbation factors ``terms`` of :func:`perturbation_terms`.

    ``g(q) u = (u1 cos theta, u1 sin theta, u1 tan(phi) / L, u2)`` is the nominal model (3), plus ``P`` and ``ext``.
    """
    c = math.cos(theta)
    s = math.sin(theta)
    sc = s * c
    return (
        u1 * c + terms[0] * sc + ext[0],
        u1 * s + terms[1] * sc + ext[1],
        u1 * math.tan(phi) / L + terms[2] + ext[2],
        u2 + terms[3] + ext[3],
    )


def car_rhs(t: float, q, u, L: float, pert, ext=(0.0, 0.0, 0.0, 0.0)):
    """Right-hand side of (4): ``dq/dt = g(q) u + P(q, t) + ext``, with ``P`` the perturbation (36).

    Parameters
    ----------
    t : float
        Time in s (the perturbation's clock).
    q : tuple of 4 floats
        The state ``(x, y, theta, phi)`` in m, m, rad, rad.
    u : tuple of 2 floats
        The inputs ``(u1, u2)``: rear-axle speed in m/s, steering rate in rad/s.
    L : float
        Wheelbase in m (> 0).
    pert : Perturbation
        The perturbation (36) and its switches.
    ext : tuple of 4 floats, optional
        An external additive term on each derivative (the FMU's disturbance inputs).

    Returns
    -------
    tuple of 4 floats
        ``(dx/dt, dy/dt, dtheta/dt, dphi/dt)``.
    """
    x, y, theta, phi = q
    u1, u2 = u
    return car_rhs_at(x, y, theta, phi, u1, u2, L, perturbation_terms(t, pert), ext)


def plant_step(t: float, h: float, q, u, L: float, pert, substeps: int, ext=(0.0, 0.0, 0.0, 0.0)):
    """Advance (4) from t to t + h with the input ``u`` (and ``ext``) held, by ``substeps`` classical RK4 steps.

    Sub-step k starts at ``t + k * (h / substeps)``; its two mid-point stages share one evaluation of the
    perturbation's time factors.

    Parameters
    ----------
    t, h : float
        Start of the step and its length in s.
    q : tuple of 4 floats
        The state at t, ``(x, y, theta, phi)``.
    u : tuple of 2 floats
        ``(u1, u2)``, held over the step.
    L : float
        Wheelbase in m.
    pert : Perturbation
        The perturbation (36).
    substeps : int
        RK4 sub-steps (>= 1).
    ext : tuple of 4 floats, optional
        External additive terms, held over the step.

    Returns
    -------
    tuple of 4 floats
        The state at t + h.
    """
    dt = h / substeps
    half = 0.5 * dt
    sixth = dt / 6.0
    x, y, th, ph = q
    u1, u2 = u
    rhs = car_rhs_at
    for k in range(substeps):
        tk = t + k * dt
        mid = perturbation_terms(tk + half, pert)
        a0, a1, a2, a3 = rhs(x, y, th, ph, u1, u2, L, perturbation_terms(tk, pert), ext)
        b0, b1, b2, b3 = rhs(x + half * a0, y + half * a1, th + half * a2, ph + half * a3, u1, u2, L, mid, ext)
        c0, c1, c2, c3 = rhs(x + half * b0, y + half * b1, th + half * b2, ph + half * b3, u1, u2, L, mid, ext)
        d0, d1, d2, d3 = rhs(x + dt * c0, y + dt * c1, th + dt * c2, ph + dt * c3, u1, u2, L,
                             perturbation_terms(tk + dt, pert), ext)
        x += sixth * (a0 + 2.0 * (b0 + c0) + d0)
        y += sixth * (a1 + 2.0 * (b1 + c1) + d1)
        th += sixth * (a2 + 2.0 * (b2 + c2) + d2)
        ph += sixth * (a3 + 2.0 * (b3 + c3) + d3)
    return x, y, th, ph


class CarPlantModel:
    """The plant as a discrete-time block: the one object the CarPlant FMU and the reference simulation step.

    ``q`` is the state at the current communication point, ``u``/``ext`` the held inputs.
    ``step(t, h)`` advances the state over [t, t + h]. The state is plain floats, so it can be saved and
    restored (``get_state``/``set_state``) exactly.
    """

    __slots__ = ("params", "q", "u", "ext")

    def __init__(self, params):
        self.params = params
        self.q = (params.x0, params.y0, params.theta0, params.phi0)
        self.u = (0.0, 0.0)
        self.ext = (0.0, 0.0, 0.0, 0.0)

    def step(self, t: float, h: float):
        p = self.params
        self.q = plant_step(t, h, self.q, self.u, p.L, p.perturbation, p.substeps, self.ext)
        return self.q

    def get_state(self):
        return list(self.q)

    def set_state(self, state):
        self.q = tuple(float(v) for v in state)
