"""The perturbed kinematic car-like robot, equations (3), (4) and (36) of the paper.

Standard library only (bundled into the FMUs). State ``q = (x, y, theta, phi)`` in m, m, rad, rad;
inputs ``u = (u1, u2)``: rear-axle speed in m/s and steering rate in rad/s.
"""

from __future__ import annotations

import math

from .params import ActuatorDisturbance

__all__ = ["perturbation_terms", "disturbance_terms", "car_rhs_at", "car_rhs", "plant_step", "saturate",
           "CarPlantModel"]

_NO_PERTURBATION = (0.0, 0.0, 0.0, 0.0)
_NO_ACTUATOR = ActuatorDisturbance()  # amplitudes 0: delta is exactly 0


def perturbation_terms(t: float, pert):
    """The time factors of the perturbation (36) at real time t: ``(A1, A2, P3, P4)``.

    ``P1 = A1 sin(theta) cos(theta)`` with ``A1 = a1 sin(f1 t + ph1)``, ``P2 = A2 sin(theta) cos(theta)`` with
    ``A2 = a2 cos(f2 t + ph2)``, ``P3 = a3 sin(f3 t + ph3)``, ``P4 = a4 sin(f4 t + ph4)``. ``pert`` is a
    :class:`~carcosim.core.params.Perturbation`; a disabled one (or component) gives 0. Split from the state so a
    step evaluates them once per distinct time.

    Parameters
    ----------
    t : float
        Time in s.
    pert : Perturbation
        Amplitudes, frequencies, phases and switches of (36).

    Returns
    -------
    tuple of 4 floats
        ``(A1, A2, P3, P4)``.
    """
    if not pert.enabled:
        return _NO_PERTURBATION
    return (
        pert.a1 * math.sin(pert.f1 * t + pert.ph1) if pert.on1 else 0.0,
        pert.a2 * math.cos(pert.f2 * t + pert.ph2) if pert.on2 else 0.0,
        pert.a3 * math.sin(pert.f3 * t + pert.ph3) if pert.on3 else 0.0,
        pert.a4 * math.sin(pert.f4 * t + pert.ph4) if pert.on4 else 0.0,
    )


def disturbance_terms(t: float, pert, act):
    """The time factors of everything that disturbs the car at t: ``(A1, A2, P3, P4, delta1, delta2)``.

    The first four are :func:`perturbation_terms` of (36); ``delta = (delta1, delta2)`` is the matched (actuator)
    disturbance of ``act`` (an :class:`~carcosim.core.params.ActuatorDisturbance`), which enters where the inputs
    do, ``g(q) (u + delta)``: ``delta1 = a_u1 sin(f_u1 t + ph_u1)`` in m/s on u1, ``delta2 = a_u2 sin(f_u2 t +
    ph_u2)`` in rad/s on u2. A zero amplitude gives exactly 0.

    Parameters
    ----------
    t : float
        Time in s.
    pert : Perturbation
        The perturbation (36).
    act : ActuatorDisturbance
        The matched disturbance.

    Returns
    -------
    tuple of 6 floats
        ``(A1, A2, P3, P4, delta1, delta2)``.
    """
    a1, a2, p3, p4 = perturbation_terms(t, pert)
    return (
        a1, a2, p3, p4,
        act.a_u1 * math.sin(act.f_u1 * t + act.ph_u1) if act.a_u1 != 0.0 else 0.0,
        act.a_u2 * math.sin(act.f_u2 * t + act.ph_u2) if act.a_u2 != 0.0 else 0.0,
    )


def car_rhs_at(x: float, y: float, theta: float, phi: float, u1: float, u2: float, L: float, terms, ext):
    """Right-hand side of (4) for the disturbance factors ``terms`` of :func:`disturbance_terms`.

    ``g(q) (u + delta) = ((u1 + delta1) cos theta, (u1 + delta1) sin theta, (u1 + delta1) tan(phi) / L,
    u2 + delta2)`` is the nominal model (3) with the matched disturbance, plus ``P`` of (36) and ``ext``.

    Parameters
    ----------
    x, y, theta, phi : float
        The state (x and y do not enter; they keep the signature of the state).
    u1, u2 : float
        The inputs.
    L : float
        Wheelbase in m.
    terms : tuple of 6 floats
        :func:`disturbance_terms` at the time of the stage.
    ext : tuple of 4 floats
        External additive terms.

    Returns
    -------
    tuple of 4 floats
        ``(dx/dt, dy/dt, dtheta/dt, dphi/dt)``.
    """
    c = math.cos(theta)
    s = math.sin(theta)
    sc = s * c
    v1 = u1 + terms[4]
    return (
        v1 * c + terms[0] * sc + ext[0],
        v1 * s + terms[1] * sc + ext[1],
        v1 * math.tan(phi) / L + terms[2] + ext[2],
        u2 + terms[5] + terms[3] + ext[3],
    )


def saturate(phi: float, phi_max: float) -> float:
    """The steering angle held in ``[-phi_max, phi_max]`` like a real car's steering stop.

    Parameters
    ----------
    phi : float
        Steering angle in rad.
    phi_max : float
        The stop in rad; 0: none.

    Returns
    -------
    float
        ``phi`` clamped to the stop.
    """
    if phi_max > 0.0:
        if phi > phi_max:
            return phi_max
        if phi < -phi_max:
            return -phi_max
    return phi


def car_rhs(t: float, q, u, L: float, pert, ext=(0.0, 0.0, 0.0, 0.0), act=None):
    """Right-hand side of (4): ``dq/dt = g(q) (u + delta(t)) + P(q, t) + ext``, with ``P`` the perturbation (36)
    and ``delta`` the matched disturbance of ``act`` (none when ``act`` is None).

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
    act : ActuatorDisturbance, optional
        The matched disturbance delta on the inputs.

    Returns
    -------
    tuple of 4 floats
        ``(dx/dt, dy/dt, dtheta/dt, dphi/dt)``.
    """
    x, y, theta, phi = q
    u1, u2 = u
    terms = disturbance_terms(t, pert, _NO_ACTUATOR if act is None else act)
    return car_rhs_at(x, y, theta, phi, u1, u2, L, terms, ext)


def plant_step(t: float, h: float, q, u, L: float, pert, substeps: int, ext=(0.0, 0.0, 0.0, 0.0), act=None,
               phi_max: float = 0.0):
    """Advance (4) from t to t + h with the input ``u`` (and ``ext``) held, by ``substeps`` classical RK4 steps.

    Sub-step k starts at ``t + k * (h / substeps)``; its two mid-point stages share one evaluation of the
    disturbances' time factors. With ``phi_max > 0`` the steering angle is held in ``[-phi_max, phi_max]`` after
    every sub-step (:func:`saturate`).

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
    act : ActuatorDisturbance, optional
        The matched disturbance on the inputs (none when None).
    phi_max : float, optional
        The steering stop in rad (0: none).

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
    act = _NO_ACTUATOR if act is None else act
    for k in range(substeps):
        tk = t + k * dt
        mid = disturbance_terms(tk + half, pert, act)
        a0, a1, a2, a3 = rhs(x, y, th, ph, u1, u2, L, disturbance_terms(tk, pert, act), ext)
        b0, b1, b2, b3 = rhs(x + half * a0, y + half * a1, th + half * a2, ph + half * a3, u1, u2, L, mid, ext)
        c0, c1, c2, c3 = rhs(x + half * b0, y + half * b1, th + half * b2, ph + half * b3, u1, u2, L, mid, ext)
        d0, d1, d2, d3 = rhs(x + dt * c0, y + dt * c1, th + dt * c2, ph + dt * c3, u1, u2, L,
                             disturbance_terms(tk + dt, pert, act), ext)
        x += sixth * (a0 + 2.0 * (b0 + c0) + d0)
        y += sixth * (a1 + 2.0 * (b1 + c1) + d1)
        th += sixth * (a2 + 2.0 * (b2 + c2) + d2)
        ph = saturate(ph + sixth * (a3 + 2.0 * (b3 + c3) + d3), phi_max)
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
        self.q = plant_step(t, h, self.q, self.u, p.L, p.perturbation, p.substeps, self.ext, p.actuator, p.phi_max)
        return self.q

    def get_state(self):
        return list(self.q)

    def set_state(self, state):
        x, y, theta, phi = (float(v) for v in state)  # checked whole by state_problem before
        self.q = (x, y, theta, phi)

    @staticmethod
    def state_problem(state) -> str | None:
        """What is wrong with a saved state (:meth:`get_state`'s shape: the pose, 4 finite numbers), or None."""
        if not isinstance(state, list) or len(state) != 4 or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in state):
            return "the pose must be 4 finite numbers"
        return None
