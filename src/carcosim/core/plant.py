"""The perturbed kinematic car-like robot, equations (3), (4) and (36) of the paper.

Standard library only (bundled into the FMUs). State ``q = (x, y, theta, phi)`` in m, m, rad, rad;
inputs ``u = (u1, u2)``: rear-axle speed in m/s and steering rate in rad/s.
"""

from __future__ import annotations

import math

__all__ = ["perturbation", "car_rhs", "plant_step", "CarPlantModel"]


def perturbation(t: float, theta: float, pert):
    """The perturbation ``P(q, t)`` of (36) at real time t, as a tuple (P1, P2, P3, P4).

    ``pert`` is a :class:`~carcosim.core.params.Perturbation`; a disabled one (or component) gives 0.
    """
    if not pert.enabled:
        return 0.0, 0.0, 0.0, 0.0
    sc = math.sin(theta) * math.cos(theta)
    p1 = pert.a1 * math.sin(pert.f1 * t + pert.ph1) * sc if pert.on1 else 0.0
    p2 = pert.a2 * math.cos(pert.f2 * t + pert.ph2) * sc if pert.on2 else 0.0
    p3 = pert.a3 * math.sin(pert.f3 * t + pert.ph3) if pert.on3 else 0.0
    p4 = pert.a4 * math.sin(pert.f4 * t + pert.ph4) if pert.on4 else 0.0
    return p1, p2, p3, p4


def car_rhs(t: float, q, u, L: float, pert, ext=(0.0, 0.0, 0.0, 0.0)):
    """Right-hand side of (4): ``dq/dt = g(q) u + P(q, t) + ext``.

    ``g(q) u = (u1 cos theta, u1 sin theta, u1 tan(phi) / L, u2)`` is the nominal model (3);
    ``ext`` is an optional external additive term (the FMU's disturbance inputs).
    """
    x, y, theta, phi = q
    u1, u2 = u
    p1, p2, p3, p4 = perturbation(t, theta, pert)
    return (
        u1 * math.cos(theta) + p1 + ext[0],
        u1 * math.sin(theta) + p2 + ext[1],
        u1 * math.tan(phi) / L + p3 + ext[2],
        u2 + p4 + ext[3],
    )


def plant_step(t: float, h: float, q, u, L: float, pert, substeps: int, ext=(0.0, 0.0, 0.0, 0.0)):
    """Advance (4) from t to t + h with the input ``u`` (and ``ext``) held, by ``substeps`` classical RK4 steps.

    Sub-step k starts at ``t + k * (h / substeps)``. Returns the new state as a tuple.
    """
    dt = h / substeps
    half = 0.5 * dt
    x, y, th, ph = q
    u1, u2 = u
    e0, e1, e2, e3 = ext
    for k in range(substeps):
        tk = t + k * dt
        a = car_rhs(tk, (x, y, th, ph), u, L, pert, ext)
        b = car_rhs(tk + half, (x + half * a[0], y + half * a[1], th + half * a[2], ph + half * a[3]), u, L, pert, ext)
        c = car_rhs(tk + half, (x + half * b[0], y + half * b[1], th + half * b[2], ph + half * b[3]), u, L, pert, ext)
        d = car_rhs(tk + dt, (x + dt * c[0], y + dt * c[1], th + dt * c[2], ph + dt * c[3]), u, L, pert, ext)
        s = dt / 6.0
        x += s * (a[0] + 2.0 * (b[0] + c[0]) + d[0])
        y += s * (a[1] + 2.0 * (b[1] + c[1]) + d[1])
        th += s * (a[2] + 2.0 * (b[2] + c[2]) + d[2])
        ph += s * (a[3] + 2.0 * (b[3] + c[3]) + d[3])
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
