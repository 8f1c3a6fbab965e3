"""Dynamic feedback linearization and integral sliding mode control, equations (12)-(28), corrected.

Standard library only (bundled into the FMUs). The controller works in the new time ``sigma`` of (12):
its own states are ``w1``, ``dw1 = dw1/dsigma`` (the dynamic extension) and the integral term ``Z`` of (25);
the inputs applied to the car are ``u = w * sigma_dot`` (12).

Sampled-data semantics (shared by the IsmcController FMU and the reference simulation): at a communication
point t_n the controller reads the pose q(t_n), evaluates the law once and outputs ``u(t_n)``; that output is held
by the plant over [t_n, t_n+1]. Over the same step the controller's states are advanced *with the values of that
same evaluation held* (``W1``, ``v_c`` and the frozen ``zeta``), exactly in sigma over ``dsigma = sigma(t_n+1) -
sigma(t_n)``. Re-evaluating the discontinuous law inside the step would integrate a ``Z`` that disagrees with
the input the plant actually received, and ``s`` would drift away from 0.
"""

from __future__ import annotations

import math

from .errors import SingularControl
from .planner import blended_time_scaling, flat_output, peak_sigma_dot, time_scaling

__all__ = [
    "SCHEDULED_GAIN",
    "TIMING_LAW",
    "controller_time_scaling",
    "gain_schedule",
    "error_state",
    "controller_outputs",
    "drift",
    "decoupling_matrix",
    "linearizing_feedback",
    "continuous_control",
    "sliding_surface",
    "integral_rate",
    "discontinuous_control",
    "ControlEvaluation",
    "evaluate_control",
    "advance_controller_state",
    "initial_controller_state",
    "IsmcControllerModel",
    "SingularControl",
    "loss_of_control",
]


SCHEDULED_GAIN = 1  # remedy bit: the switching gain scheduled in time (gain_schedule)
TIMING_LAW = 2  # remedy bit: the timing law bounded away from rest (planner.blended_time_scaling)


def controller_time_scaling(t: float, params):
    """The controller's timing law at time t: the quintic (10), or with the remedy bit TIMING_LAW the blended law
    of :func:`~.planner.blended_time_scaling`.

    Parameters
    ----------
    t : float
        Time in s.
    params : ControllerParams
        The path, ``remedy`` and ``timing_blend``.

    Returns
    -------
    tuple of 3 floats
        ``(sigma, sigma_dot, sigma_ddot)`` in m, m/s, m/s^2.
    """
    if params.remedy & TIMING_LAW:
        return blended_time_scaling(t, params.path, params.timing_blend)
    return time_scaling(t, params.path)


def gain_schedule(sigma_dot: float, params) -> float:
    """Remedy 1's factor of the switching gains: ``rho = sigma_dot_ref / max(|sigma_dot|, sigma_dot_ref /
    gain_cap)``, ``sigma_dot_ref`` the quintic's peak speed (:func:`~.planner.peak_sigma_dot`).

    The law (27) switches in sigma-time, so its authority in time is ``M |sigma_dot|``, which vanishes at the ends
    of the quintic; ``M rho`` keeps it at ``M sigma_dot_ref`` (the paper's law's at its fastest) wherever
    ``|sigma_dot| >= sigma_dot_ref / gain_cap``, and bounds the gain by ``M gain_cap`` where it is slower.

    Parameters
    ----------
    sigma_dot : float
        The timing law's speed in m/s.
    params : ControllerParams
        The path and ``gain_cap``.

    Returns
    -------
    float
        ``rho >= 1`` wherever ``|sigma_dot| <= sigma_dot_ref``.
    """
    ref = peak_sigma_dot(params.path)
    floor = ref / params.gain_cap
    a = abs(sigma_dot)
    return ref / (a if a > floor else floor)


def error_state(q, w1: float, dw1: float, sigma: float, p: float, dp: float, d2p: float, L: float):
    """The state ``zeta`` of (13) for the reference ``x_r = sigma``, ``y_r = p(sigma)``.

    Since ``x_r = sigma``, ``dx_r/dsigma = 1`` and ``d2x_r/dsigma2 = 0``.

    Parameters
    ----------
    q : tuple of 4 floats
        The pose ``(x, y, theta, phi)``.
    w1, dw1 : float
        The dynamic extension's states (12): ``w1`` and ``dw1/dsigma``.
    sigma, p, dp, d2p : float
        The flat output ``x_r = sigma``, ``y_r = p(sigma)`` and its first two sigma-derivatives (11).
    L : float
        Wheelbase in m.

    Returns
    -------
    tuple of 6 floats
        ``(zeta1, ..., zeta6)``: the errors of x and y and of their first two sigma-derivatives.
    """
    x, y, theta, phi = q
    c = math.cos(theta)
    s = math.sin(theta)
    k = math.tan(phi) / L * w1 * w1
    return (
        x - sigma,
        w1 * c - 1.0,
        dw1 * c - s * k,
        y - p,
        w1 * s - dp,
        dw1 * s + c * k - d2p,
    )


def drift(theta: float, phi: float, w1: float, dw1: float, L: float):
    """The drift ``phi(zeta, w~1)`` of (14): the part of ``d3e/dsigma3`` that does not depend on ``W``.

    Parameters
    ----------
    theta, phi : float
        Heading and steering angle in rad.
    w1, dw1 : float
        The dynamic extension's states (12).
    L : float
        Wheelbase in m.

    Returns
    -------
    tuple of 2 floats
        ``(phi1, phi2)``.
    """
    c = math.cos(theta)
    s = math.sin(theta)
    r = math.tan(phi) / L
    a = 3.0 * r * w1 * dw1
    b = r * r * w1 * w1 * w1
    return -s * a - c * b, c * a - s * b


def decoupling_matrix(theta: float, phi: float, w1: float, L: float):
    """The matrix ``gamma(zeta)`` of (14): how ``W = (d2w1/dsigma2, w2)`` enters ``d3e/dsigma3``.

    Parameters
    ----------
    theta, phi : float
        Heading and steering angle in rad.
    w1 : float
        The speed in sigma-time (12).
    L : float
        Wheelbase in m.

    Returns
    -------
    tuple of 2 tuples of 2 floats
        Row-major ``((g11, g12), (g21, g22))``; ``det = w1^2 / (L cos^2 phi)``.
    """
    c = math.cos(theta)
    s = math.sin(theta)
    cp = math.cos(phi)
    m = w1 * w1 / (L * (cp * cp))
    return (c, -s * m), (s, c * m)


def linearizing_feedback(theta: float, phi: float, w1: float, dw1: float, v1: float, v2: float, L: float):
    """The dynamic linearizing feedback (18), corrected: ``W = gamma^-1 (v - phi)`` = ``(d2w1/dsigma2, w2)``.

    ``d2w1/dsigma2 = v1 cos(theta) + v2 sin(theta) + w1^3 (tan(phi)/L)^2``,
    ``w2 = (L cos^2(phi) / w1^2) (v2 cos(theta) - v1 sin(theta) - 3 w1 dw1 tan(phi) / L)``.

    Parameters
    ----------
    theta, phi : float
        Heading and steering angle in rad.
    w1, dw1 : float
        The dynamic extension's states (12).
    v1, v2 : float
        The new input ``v`` of the linearized chain (19).
    L : float
        Wheelbase in m.

    Returns
    -------
    tuple of 2 floats
        ``(W1, w2)``: ``d2w1/dsigma2`` and the sigma-time steering input.

    Raises
    ------
    SingularControl
        When ``w1 == 0`` (and ZeroDivisionError when ``w1^2`` underflows to 0).
    """
    if w1 == 0.0:
        raise SingularControl("the linearizing feedback (18) is singular at w1 = 0")
    c = math.cos(theta)
    s = math.sin(theta)
    r = math.tan(phi) / L
    W1 = v1 * c + v2 * s + w1 * w1 * w1 * r * r
    cp = math.cos(phi)
    w2 = L * (cp * cp) / (w1 * w1) * (v2 * c - v1 * s - 3.0 * w1 * dw1 * r)  # cp * cp, not ** 2: a C compiler
    # turns pow(x, 2) into x * x, and the native FMUs must give the same bits
    return W1, w2


def continuous_control(zeta, k1: float, k2: float, k3: float):
    """``v_c = -K zeta`` of (21), the same gains on both axes.

    Parameters
    ----------
    zeta : tuple of 6 floats
        The error state (13).
    k1, k2, k3 : float
        The gains of ``zeta3``, ``zeta2``, ``zeta1`` (and of ``zeta6``, ``zeta5``, ``zeta4``).

    Returns
    -------
    tuple of 2 floats
        ``(v_c1, v_c2)``.
    """
    return (
        -k1 * zeta[2] - k2 * zeta[1] - k3 * zeta[0],
        -k1 * zeta[5] - k2 * zeta[4] - k3 * zeta[3],
    )


def sliding_surface(zeta, Z, lambda1: float, lambda2: float):
    """``s0`` of (23) and ``s = s0 + Z`` of (22).

    Parameters
    ----------
    zeta : tuple of 6 floats
        The error state (13).
    Z : tuple of 2 floats
        The integral terms (25).
    lambda1, lambda2 : float
        The coefficients of ``zeta1`` and ``zeta2`` (of ``zeta4``, ``zeta5``) in ``s0``.

    Returns
    -------
    tuple of 4 floats
        ``(s0_1, s0_2, s_1, s_2)``.
    """
    s01 = zeta[2] + lambda2 * zeta[1] + lambda1 * zeta[0]
    s02 = zeta[5] + lambda2 * zeta[4] + lambda1 * zeta[3]
    return s01, s02, s01 + Z[0], s02 + Z[1]


def integral_rate(zeta, vc, lambda1: float, lambda2: float):
    """``dZ/dsigma`` of (25), using ``phi + gamma W_c = v_c``: ``-(lambda1 zeta2 + lambda2 zeta3 + v_c1, ...)``.

    Parameters
    ----------
    zeta : tuple of 6 floats
        The error state (13).
    vc : tuple of 2 floats
        ``v_c`` of (21).
    lambda1, lambda2 : float
        The coefficients of ``s0`` (23).

    Returns
    -------
    tuple of 2 floats
        ``(dZ1/dsigma, dZ2/dsigma)``.
    """
    return (
        -(lambda1 * zeta[1] + lambda2 * zeta[2] + vc[0]),
        -(lambda1 * zeta[4] + lambda2 * zeta[5] + vc[1]),
    )


def discontinuous_control(s1: float, s2: float, M1: float, M2: float, boundary_layer: float):
    """``v_disc = -M sign(s)`` of (27); with ``boundary_layer > 0``, ``-M sat(s / boundary_layer)``.

    Parameters
    ----------
    s1, s2 : float
        The sliding variables (22).
    M1, M2 : float
        The switching gains.
    boundary_layer : float
        The width of the saturation (1/m); 0 gives sign, the paper's law.

    Returns
    -------
    tuple of 2 floats
        ``(v_disc1, v_disc2)``.
    """
    if boundary_layer > 0.0:
        a = s1 / boundary_layer
        b = s2 / boundary_layer
        a = 1.0 if a > 1.0 else (-1.0 if a < -1.0 else a)
        b = 1.0 if b > 1.0 else (-1.0 if b < -1.0 else b)
    else:
        a = 1.0 if s1 > 0.0 else (-1.0 if s1 < 0.0 else 0.0)
        b = 1.0 if s2 > 0.0 else (-1.0 if s2 < 0.0 else 0.0)
    return -M1 * a, -M2 * b


class ControlEvaluation:
    """One evaluation of the control law (28) at a sampling instant: everything the step and the outputs need."""

    __slots__ = (
        "t", "sigma", "sigma_dot", "u1", "u2", "W1", "w2", "zeta", "v", "vc", "Z", "s", "dZ",
        "x_r", "y_r", "theta_r", "phi_r",
    )
    t: float
    sigma: float
    sigma_dot: float
    u1: float
    u2: float
    W1: float
    w2: float
    zeta: tuple
    v: tuple
    vc: tuple
    Z: tuple
    s: tuple
    dZ: tuple
    x_r: float
    y_r: float
    theta_r: float
    phi_r: float


def evaluate_control(t: float, q, w1: float, dw1: float, Z, params, initialize: bool = False, scaling=None):
    """Evaluate the control law (19)-(28) at time t for the measured pose q and the controller states.

    With ``initialize`` (the first sample, t = t0) the integral term is set to ``Z(t0) = -s0(zeta(t0))`` of (25),
    so that ``s(t0) = 0`` exactly.

    Parameters
    ----------
    t : float
        Sampling instant in s.
    q : tuple of 4 floats
        Measured pose ``(x, y, theta, phi)``.
    w1, dw1 : float
        The dynamic extension's states (12): ``w1`` and its sigma-derivative.
    Z : tuple of 2 floats
        The integral terms of the sliding variables (22).
    params : ControllerParams
        Gains and options.
    initialize : bool, optional
        The first sample: set ``Z`` from (25).
    scaling : tuple, optional
        ``controller_time_scaling(t, params)`` when the caller already has it.

    Returns
    -------
    ControlEvaluation
        The inputs ``u1, u2`` (12), ``v``, ``v_c`` (21), ``s`` (22), ``dZ`` (24) and the references (8)-(11).
    """
    path = params.path
    L = params.L
    sigma, sigma_dot, _ = controller_time_scaling(t, params) if scaling is None else scaling
    p, dp, d2p, d3p = flat_output(sigma, path)
    zeta = error_state(q, w1, dw1, sigma, p, dp, d2p, L)
    vc = continuous_control(zeta, params.k1, params.k2, params.k3)
    s01, s02, s1, s2 = sliding_surface(zeta, Z, params.lambda1, params.lambda2)
    if initialize:
        Z = (-s01, -s02)
        s1 = s01 + Z[0]
        s2 = s02 + Z[1]
    v1, v2 = vc
    if params.ismc:
        M1, M2 = params.M1, params.M2
        if params.remedy & SCHEDULED_GAIN:
            rho = gain_schedule(sigma_dot, params)
            M1 = M1 * rho
            M2 = M2 * rho
        d1, d2 = discontinuous_control(s1, s2, M1, M2, params.boundary_layer)
        v1 += d1
        v2 += d2
    if params.feedforward:
        v2 += d3p  # d3x_r/dsigma3 = 0
    theta, phi = q[2], q[3]
    W1, w2 = linearizing_feedback(theta, phi, w1, dw1, v1, v2, L)
    ev = ControlEvaluation()
    ev.t = t
    ev.sigma = sigma
    ev.sigma_dot = sigma_dot
    ev.u1 = w1 * sigma_dot
    ev.u2 = w2 * sigma_dot
    ev.W1 = W1
    ev.w2 = w2
    ev.zeta = zeta
    ev.v = (v1, v2)
    ev.vc = vc
    ev.Z = Z
    ev.s = (s1, s2)
    ev.dZ = integral_rate(zeta, vc, params.lambda1, params.lambda2)
    ev.x_r = sigma
    ev.y_r = p
    g = 1.0 + dp * dp
    ev.theta_r = math.atan(dp)
    ev.phi_r = math.atan(L * d2p / (g * math.sqrt(g)))
    return ev


def advance_controller_state(w1: float, dw1: float, ev: ControlEvaluation, dsigma: float):
    """Advance ``(w1, dw1, Z)`` over one step of ``dsigma`` with the evaluation ``ev`` held.

    ``d2w1/dsigma2 = W1`` is constant over the step, so ``w1`` and ``dw1`` are advanced exactly;
    ``Z`` integrates the held ``dZ/dsigma`` of the same evaluation (its ``v_c`` is the one applied).

    Parameters
    ----------
    w1, dw1 : float
        The dynamic extension's states (12) at the start of the step.
    ev : ControlEvaluation
        The evaluation of the law at the start of the step (:func:`evaluate_control`).
    dsigma : float
        ``sigma(t_n+1) - sigma(t_n)``.

    Returns
    -------
    tuple
        ``(w1, dw1, Z)`` at the end of the step.
    """
    W1 = ev.W1
    return (
        w1 + dsigma * (dw1 + 0.5 * W1 * dsigma),
        dw1 + W1 * dsigma,
        (ev.Z[0] + ev.dZ[0] * dsigma, ev.Z[1] + ev.dZ[1] * dsigma),
    )


def initial_controller_state(params):
    """The controller's own states at t0, on the reference: ``w1 = sqrt(1 + p'^2)``, ``dw1 = p' p'' / w1``, Z = 0.

    (Z is then set to ``-s0(zeta(t0))`` at the first evaluation.)
    """
    sigma, _, _ = controller_time_scaling(params.path.t0, params)
    _, dp, d2p, _ = flat_output(sigma, params.path)
    w1 = math.sqrt(1.0 + dp * dp)
    return w1, dp * d2p / w1, (0.0, 0.0)


class IsmcControllerModel:
    """The controller as a discrete-time block: the one object the IsmcController FMU and the reference step.

    ``q`` is the last pose set as input; ``time`` the instant its outputs belong to. ``evaluation()`` evaluates
    the law for the current inputs (cached until an input or the state changes); ``step(t, h)`` advances the
    states over [t, t + h] with that evaluation held, after which ``time = t + h`` and the outputs are
    re-evaluated with the inputs last set (stale until the master sets the pose of t + h).
    """

    __slots__ = ("params", "q", "time", "w1", "dw1", "Z", "started", "_ev", "_scaling")

    def __init__(self, params, t0=None):
        self.params = params
        self.q = (params.path.x_start, params.path.y_start, 0.0, 0.0)
        self.time = params.path.t0 if t0 is None else t0
        self.w1, self.dw1, self.Z = initial_controller_state(params)
        self.started = False
        self._ev = None
        self._scaling = None  # (time, controller_time_scaling(time)) kept from the last step

    def set_pose(self, q):
        self.q = q
        self._ev = None

    def evaluation(self) -> ControlEvaluation:
        ev = self._ev
        if ev is None:
            sc = self._scaling
            ev = evaluate_control(self.time, self.q, self.w1, self.dw1, self.Z, self.params,
                                  initialize=not self.started,
                                  scaling=sc[1] if sc is not None and sc[0] == self.time else None)
            self._ev = ev
        return ev

    def step(self, t: float, h: float):
        ev = self.evaluation()
        t_end = t + h
        scaling = controller_time_scaling(t_end, self.params)
        self.w1, self.dw1, self.Z = advance_controller_state(self.w1, self.dw1, ev, scaling[0] - ev.sigma)
        self._scaling = (t_end, scaling)
        self.started = True
        self.time = t_end
        self._ev = None

    def get_state(self):
        return [self.time, self.w1, self.dw1, self.Z[0], self.Z[1], self.started, list(self.q)]

    @staticmethod
    def state_problem(state) -> str | None:
        """What is wrong with a saved state (:meth:`get_state`'s shape: time, w1, dw1, Z1, Z2 finite, started a
        boolean, the pose 4 finite numbers), or None."""
        def finite(v):
            return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)

        if not isinstance(state, list) or len(state) != 7:
            return "it must hold time, w1, dw1, Z1, Z2, started and the pose"
        if not all(finite(v) for v in state[:5]):
            return "time, w1, dw1, Z1 and Z2 must be finite numbers"
        if not isinstance(state[5], bool):
            return "started must be true or false"
        if not (isinstance(state[6], list) and len(state[6]) == 4 and all(finite(v) for v in state[6])):
            return "the pose must be 4 finite numbers"
        return None

    def set_state(self, state):
        self.time, self.w1, self.dw1 = float(state[0]), float(state[1]), float(state[2])
        self.Z = (float(state[3]), float(state[4]))
        self.started = bool(state[5])
        x, y, theta, phi = (float(v) for v in state[6])  # checked whole by state_problem before
        self.q = (x, y, theta, phi)
        self._ev = None
        self._scaling = None


def loss_of_control(q, w1: float, ev: ControlEvaluation, params):
    """Why the sample ``q`` (with the state ``w1`` and its evaluation ``ev``) lies outside the domain where the
    law is defined, or None when it lies inside.

    The domain, as the declared bounds of ``params``: ``|phi| < max_steering`` (the linearizing feedback (18) is
    singular at ``|phi| = pi/2``), ``|theta - theta_r| <= max_heading_error`` (the parameterisation y = p(x) and
    the error (13) assume the car heads along the path), ``|w1| >= min_w1`` ((18) divides by ``w1^2``).

    Parameters
    ----------
    q : tuple of 4 floats
        The measured pose.
    w1 : float
        The speed in sigma-time (12).
    ev : ControlEvaluation
        The evaluation of the law for ``q``.
    params : ControllerParams
        The declared bounds ``max_steering``, ``max_heading_error``, ``min_w1``.

    Returns
    -------
    str or None
        The quantity, its value and the bound (the caller adds the time), or None inside the domain.
    """
    phi = q[3]
    if not abs(phi) < params.max_steering:
        return f"|phi| = {abs(phi)!r} rad reached max_steering = {params.max_steering!r} rad"
    e = q[2] - ev.theta_r
    if not abs(e) <= params.max_heading_error:
        return f"|theta - theta_r| = {abs(e)!r} rad exceeds max_heading_error = {params.max_heading_error!r} rad"
    if not abs(w1) >= params.min_w1:
        return f"|w1| = {abs(w1)!r} fell below min_w1 = {params.min_w1!r}"
    return None


def controller_outputs(ev: ControlEvaluation, q) -> tuple:
    """The controller FMU's outputs for the evaluation ``ev`` made with the pose ``q``, in the order of
    :data:`~.params.CONTROLLER_OUTPUT_VARIABLES`: ``u1, u2, x_r, y_r, theta_r, phi_r, e_x, e_y, s1, s2`` (the
    FMU, the reference simulation and the results columns all take them from here).

    Parameters
    ----------
    ev : ControlEvaluation
        The evaluation of the law (:func:`evaluate_control`).
    q : tuple of 4 floats
        The pose it was made with.

    Returns
    -------
    tuple of 10 floats
        ``u1, u2, x_r, y_r, theta_r, phi_r, e_x, e_y, s1, s2``.
    """
    return (ev.u1, ev.u2, ev.x_r, ev.y_r, ev.theta_r, ev.phi_r, q[0] - ev.x_r, q[1] - ev.y_r, ev.s[0], ev.s[1])
