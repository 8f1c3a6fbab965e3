"""Tier 1: properties of the pure equations (planner, plant, linearizing feedback, ISMC) and of the reference."""

import math
import random

import numpy as np
import pytest

from carcosim.core import control, planner, plant
from carcosim.core.params import (
    ControllerParams, InvalidParameter, PathParams, Perturbation, PlantParams, is_hurwitz_cubic,
    is_hurwitz_quadratic,
)
from carcosim.reference import simulate_continuous, simulate_sampled
from carcosim.scenarios import BUILTIN, Scenario

PATH = PathParams()
L = 1.0


# --- planner (10)-(11) ---------------------------------------------------------------------------------------

def test_quintic_boundary_values():
    assert planner.quintic(0.0) == (0.0, 0.0, 0.0, 0.0)
    s, ds, d2s, _ = planner.quintic(1.0 - 1e-15)
    assert s == pytest.approx(1.0, abs=1e-12) and abs(ds) < 1e-12 and abs(d2s) < 1e-9


def test_quintic_derivatives_match_finite_differences():
    h = 1e-6
    for tau in np.linspace(0.05, 0.95, 19):
        s, ds, d2s, d3s = planner.quintic(tau)
        sp, dsp, d2sp, _ = planner.quintic(tau + h)
        sm, dsm, d2sm, _ = planner.quintic(tau - h)
        assert (sp - sm) / (2 * h) == pytest.approx(ds, abs=1e-7)
        assert (dsp - dsm) / (2 * h) == pytest.approx(d2s, abs=1e-6)
        assert (d2sp - d2sm) / (2 * h) == pytest.approx(d3s, abs=1e-5)


@pytest.mark.parametrize("path", [PATH, PathParams(t0=1.0, tf=7.0, x_start=3.0, y_start=-2.0, x_final=-5.0,
                                                   y_final=4.0)])
def test_planner_boundary_conditions(path):
    for t, xb, yb in ((path.t0, path.x_start, path.y_start), (path.tf, path.x_final, path.y_final)):
        sigma, sd, sdd = planner.time_scaling(t, path)
        p, dp, d2p, _ = planner.flat_output(sigma, path)
        assert sigma == pytest.approx(xb, abs=1e-12) and p == pytest.approx(yb, abs=1e-12)
        assert abs(sd) < 1e-12 and abs(sdd) < 1e-12
        assert abs(dp) < 1e-12 and abs(d2p) < 1e-12


def test_reference_is_flat_trajectory_of_nominal_model():
    """d/dt q_r - g(q_r) u_r = 0 along the whole horizon (checks (6)-(9), the erratum of phi among them)."""
    no_pert = Perturbation(enabled=False)
    dt = 1e-4
    worst = 0.0
    for t in np.linspace(PATH.t0 + 0.01, PATH.tf - 0.01, 400):
        def q(tt):
            r = planner.reference_state(tt, PATH, L)
            return np.array([r["x_r"], r["y_r"], r["theta_r"], r["phi_r"]])
        dq = (q(t + dt) - q(t - dt)) / (2 * dt)
        r = planner.reference_state(t, PATH, L)
        g = np.array(plant.car_rhs(t, tuple(q(t)), (r["u1_r"], r["u2_r"]), L, no_pert))
        worst = max(worst, float(np.max(np.abs(dq - g))))
    assert worst <= 1e-6


def test_misprinted_steering_formula_is_not_flat():
    """The printed (6) (y' x'' - y' y'') differs from the derived one: guard against re-introducing it."""
    t = 7.0
    sigma, sd, sdd = planner.time_scaling(t, PATH)
    _, dp, d2p, _ = planner.flat_output(sigma, PATH)
    xd, xdd = sd, sdd
    yd, ydd = dp * sd, d2p * sd * sd + dp * sdd
    derived = math.atan(L * (xd * ydd - yd * xdd) / (xd * xd + yd * yd) ** 1.5)
    printed = math.atan(L * (yd * xdd - yd * ydd) / (xd * xd + yd * yd) ** 1.5)
    phi_r = planner.reference_state(t, PATH, L)["phi_r"]
    assert phi_r == pytest.approx(derived, abs=1e-12)
    assert abs(phi_r - printed) > 1e-3


# --- linearizing feedback (13), (14), (18) -------------------------------------------------------------------

def _random_states(n, seed=1):
    rng = random.Random(seed)
    for _ in range(n):
        q = (rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-1.3, 1.3), rng.uniform(-1.2, 1.2))
        w1 = rng.choice((-1, 1)) * rng.uniform(0.3, 3.0)
        yield q, w1, rng.uniform(-2, 2), (rng.uniform(-50, 50), rng.uniform(-50, 50)), rng.uniform(0.3, 3.0)


def test_phi_plus_gamma_W_equals_v():
    for q, w1, dw1, v, LL in _random_states(500):
        W1, w2 = control.linearizing_feedback(q[2], q[3], w1, dw1, v[0], v[1], LL)
        ph = control.drift(q[2], q[3], w1, dw1, LL)
        g = control.decoupling_matrix(q[2], q[3], w1, LL)
        for i in range(2):
            lhs = ph[i] + g[i][0] * W1 + g[i][1] * w2
            assert lhs == pytest.approx(v[i], abs=1e-8 * max(1.0, abs(v[i])))


def _sigma_flow(X, W1, w2, LL):
    x, y, th, ph, w1, dw1 = X
    return np.array([w1 * math.cos(th), w1 * math.sin(th), w1 * math.tan(ph) / LL, w2, dw1, W1])


def _rk4(X, h, W1, w2, LL):
    k1 = _sigma_flow(X, W1, w2, LL)
    k2 = _sigma_flow(X + 0.5 * h * k1, W1, w2, LL)
    k3 = _sigma_flow(X + 0.5 * h * k2, W1, w2, LL)
    k4 = _sigma_flow(X + h * k3, W1, w2, LL)
    return X + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _derivatives(q, w1, dw1, LL, W1, w2, sigma0):
    """``(d zeta / d sigma, zeta, the flat output's third derivative, scale)`` at ``sigma0`` along the nominal
    sigma-time model (12) driven by ``(W1, w2)`` held: fourth-order central differences over RK4 substeps
    (truncation O(h^4))."""
    X0 = np.array([*q, w1, dw1])
    h = 1e-4 / (1.0 + abs(w2) / 10.0)

    def zeta_at(ds):
        X = X0
        for _ in range(4):
            X = _rk4(X, ds / 4, W1, w2, LL)
        p, dp, d2p, _ = planner.flat_output(sigma0 + ds, PATH)
        return np.array(control.error_state(tuple(X[:4]), X[4], X[5], sigma0 + ds, p, dp, d2p, LL))

    dz = (-zeta_at(2 * h) + 8 * zeta_at(h) - 8 * zeta_at(-h) + zeta_at(-2 * h)) / (12 * h)
    z0 = zeta_at(0.0)
    return dz, z0, planner.flat_output(sigma0, PATH)[3], max(1.0, float(np.max(np.abs(z0))))


def test_third_derivative_of_error_equals_v_by_finite_differences():
    """Along the nominal sigma-time model (12), d zeta1 = zeta2, d zeta2 = zeta3 and d zeta3 = v - z_r'''."""
    for q, w1, dw1, v, LL in _random_states(60, seed=7):
        sigma0 = random.Random(hash(q)).uniform(2.0, 18.0)
        W1, w2 = control.linearizing_feedback(q[2], q[3], w1, dw1, v[0], v[1], LL)
        dz, z0, d3p, scale = _derivatives(q, w1, dw1, LL, W1, w2, sigma0)
        scale = max(scale, abs(v[0]), abs(v[1]))
        assert dz[0] == pytest.approx(z0[1], abs=1e-8 * scale)
        assert dz[1] == pytest.approx(z0[2], abs=1e-8 * scale)
        assert dz[3] == pytest.approx(z0[4], abs=1e-8 * scale)
        assert dz[4] == pytest.approx(z0[5], abs=1e-8 * scale)
        assert dz[2] == pytest.approx(v[0], abs=1e-8 * scale)
        assert dz[5] == pytest.approx(v[1] - d3p, abs=1e-8 * scale)


def test_misprinted_w2_formula_does_not_linearize():
    """The paper's printed w2 (the errata in docs/equations.md) in place of carcosim's: on every one of 60 random
    states the closed loop's third derivatives are not v - z_r''' (the chain of integrators (13) is lost), by far
    more than the finite differences' error, to which the test above holds carcosim's formula (1e-8 of the scale)."""
    closest = math.inf
    for q, w1, dw1, v, LL in _random_states(60, seed=7):
        sigma0 = random.Random(hash(q)).uniform(2.0, 18.0)
        W1, _w2 = control.linearizing_feedback(q[2], q[3], w1, dw1, v[0], v[1], LL)
        c, s, r = math.cos(q[2]), math.sin(q[2]), math.tan(q[3]) / LL
        printed = (LL * math.tan(q[3]) / w1) ** 2 * (v[1] * c - v[0] * s - 3 * w1 * dw1 * r)
        dz, _z0, d3p, scale = _derivatives(q, w1, dw1, LL, W1, printed, sigma0)
        scale = max(scale, abs(v[0]), abs(v[1]))
        closest = min(closest, max(abs(dz[2] - v[0]), abs(dz[5] - (v[1] - d3p))) / scale)
    assert closest > 1e-5, closest  # a thousand times the tolerance a linearizing w2 meets


def test_linearizing_feedback_refuses_w1_zero():
    with pytest.raises(control.SingularControl):
        control.linearizing_feedback(0.1, 0.1, 0.0, 1.0, 1.0, 1.0, 1.0)


# --- gains -----------------------------------------------------------------------------------------------------

def test_default_gains_are_hurwitz_and_match_table1_roots():
    c = ControllerParams()
    roots = np.roots([1, c.k1, c.k2, c.k3])
    assert np.all(roots.real < 0)
    assert sorted(roots.real) == pytest.approx([-21.86, -3.44, -1.20], abs=0.01)
    assert np.all(np.roots([1, c.lambda2, c.lambda1]).real < 0)


def test_hurwitz_test_agrees_with_roots():
    rng = np.random.default_rng(0)
    for a, b, cc in rng.uniform(-5, 30, size=(2000, 3)):
        assert is_hurwitz_cubic(a, b, cc) == bool(np.all(np.roots([1, a, b, cc]).real < 0))
    for a, b in rng.uniform(-5, 30, size=(500, 2)):
        assert is_hurwitz_quadratic(a, b) == bool(np.all(np.roots([1, a, b]).real < 0))


@pytest.mark.parametrize("kw", [dict(k1=1.0, k2=1.0, k3=5.0), dict(k1=-26.5), dict(lambda2=-9.0), dict(lambda1=0.0)])
def test_non_hurwitz_gains_are_refused(kw):
    with pytest.raises(InvalidParameter) as e:
        ControllerParams(**kw)
    assert next(iter(kw)) in str(e.value)


# --- invalid parameters ------------------------------------------------------------------------------------------

NAN, INF = float("nan"), float("inf")


@pytest.mark.parametrize("factory,kw,culprit", [
    (PlantParams, dict(L=0.0), "plant.L"),
    (PlantParams, dict(L=-1.0), "plant.L"),
    (PlantParams, dict(x0=NAN), "plant.x0"),
    (PlantParams, dict(theta0=INF), "plant.theta0"),
    (PlantParams, dict(phi0=2.0), "plant.phi0"),
    (PlantParams, dict(theta0=-1.6), "plant.theta0"),
    (PlantParams, dict(substeps=0), "plant.substeps"),
    (Perturbation, dict(a1=NAN), "perturbation.a1"),
    (Perturbation, dict(enabled="yes"), "perturbation.enabled"),
    (PathParams, dict(tf=0.0), "path.tf"),
    (PathParams, dict(t0=5.0, tf=1.0), "path.tf"),
    (PathParams, dict(x_final=0.0), "path.x_final"),
    (PathParams, dict(y_final=NAN), "path.y_final"),
    (ControllerParams, dict(L=0.0), "controller.L"),
    (ControllerParams, dict(M1=-1.0), "controller.M1"),
    (ControllerParams, dict(M2=NAN), "controller.M2"),
    (ControllerParams, dict(boundary_layer=-0.1), "controller.boundary_layer"),
    (ControllerParams, dict(k2=INF), "controller.k2"),
    (ControllerParams, dict(path=PathParams(y_final=1e18)), "controller.path"),
])
def test_invalid_parameters_raise_naming_the_parameter(factory, kw, culprit):
    with pytest.raises(InvalidParameter) as e:
        factory(**kw)
    assert culprit in str(e.value)
    assert e.value.name.startswith(culprit)


def test_scenario_refuses_bad_step_and_stop():
    with pytest.raises(InvalidParameter, match="step"):
        Scenario("x", step=0.0)
    with pytest.raises(InvalidParameter, match="stop"):
        Scenario("x", stop=-1.0)
    with pytest.raises(InvalidParameter, match="step"):
        Scenario("x", step=0.3)  # does not divide 20 s


# --- ISMC (22)-(28) and the sampled-data controller ---------------------------------------------------------

def test_sliding_variable_starts_at_zero_exactly():
    for name in ("paper-ismc", "nominal"):
        sc = BUILTIN[name]
        ctrl = control.IsmcControllerModel(sc.controller)
        ctrl.set_pose((sc.plant.x0, sc.plant.y0, sc.plant.theta0, sc.plant.phi0))
        assert ctrl.evaluation().s == (0.0, 0.0)


def _max_abs_s(step):
    res = simulate_sampled(BUILTIN["nominal"].with_settings(step=step))
    return np.max(np.abs(res["controller.s1"])), np.max(np.abs(res["controller.s2"]))


def test_nominal_sliding_variable_stays_within_M_h_and_scales_with_h():
    """On the nominal model |s_i| <= 2 M_i sigma_dot_max h over the whole run, and it shrinks with h."""
    c = BUILTIN["nominal"].controller
    sigma_dot_max = (c.path.x_final - c.path.x_start) * 1.875 / (c.path.tf - c.path.t0)
    for h in (1e-3, 2e-3):
        s1, s2 = _max_abs_s(h)
        assert s1 <= 2 * c.M1 * sigma_dot_max * h
        assert s2 <= 2 * c.M2 * sigma_dot_max * h
    s1a, _ = _max_abs_s(1e-3)
    s1b, _ = _max_abs_s(2e-3)
    assert 1.5 < s1b / s1a < 2.5


@pytest.mark.slow
def test_reevaluating_the_law_inside_the_step_makes_s_drift():
    """The counter-example the design avoids: RK4 on the controller states with the law (sign included)
    re-evaluated at every stage, while the plant holds the input of the sample. Z then disagrees with the
    applied input and |s| leaves the M h band that the consistent update keeps (previous test)."""
    sc = BUILTIN["nominal"]
    cp = sc.controller
    car = plant.CarPlantModel(sc.plant)
    w1, dw1, _ = control.initial_controller_state(cp)
    Z = (0.0, 0.0)
    h = sc.step
    worst = 0.0
    for n in range(sc.n_steps):
        t = n * h
        ev = control.evaluate_control(t, car.q, w1, dw1, Z, cp, initialize=(n == 0))
        Z = ev.Z
        worst = max(worst, abs(ev.s[0]), abs(ev.s[1]))
        car.u = (ev.u1, ev.u2)

        def f(tt, X):
            e = control.evaluate_control(tt, car.q, X[0], X[1], (X[2], X[3]), cp)
            return np.array([X[1], e.W1, e.dZ[0], e.dZ[1]]) * e.sigma_dot

        X = np.array([w1, dw1, Z[0], Z[1]])
        k1 = f(t, X)
        k2 = f(t + h / 2, X + h / 2 * k1)
        k3 = f(t + h / 2, X + h / 2 * k2)
        k4 = f(t + h, X + h * k3)
        X = X + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        w1, dw1, Z = X[0], X[1], (X[2], X[3])
        car.step(t, h)
    assert worst > 10 * max(_max_abs_s(1e-3))


# --- reference simulation -------------------------------------------------------------------------------------

def test_nominal_position_error_below_1mm():
    res = simulate_sampled(BUILTIN["nominal"])
    e = np.hypot(res["controller.e_x"], res["controller.e_y"])
    assert np.max(e) <= 1e-3


@pytest.mark.slow
def test_paper_vc_sampled_and_continuous_agree_within_1mm():
    sampled = simulate_sampled(BUILTIN["paper-vc"])
    cont = simulate_continuous(BUILTIN["paper-vc"])
    assert np.array_equal(sampled["time"], cont["time"])
    assert np.max(np.abs(sampled["plant.x"] - cont["plant.x"])) <= 1e-3
    assert np.max(np.abs(sampled["plant.y"] - cont["plant.y"])) <= 1e-3


def test_sampled_converges_to_continuous_at_first_order_in_h():
    """The sampled loop (the control held over each step, a zero-order hold) converges to the continuous loop at
    first order: the hold's error is O(h) with an O(h^2) remainder, so each halving of h halves the largest position
    error, to within the remainder (measured: orders 1.007, 1.004, 1.002 over 4, 2, 1, 0.5 ms; a first-order
    method's order estimate outside [0.95, 1.05] at these h would mean another error term than the hold's)."""
    sc = BUILTIN["paper-vc"].with_settings(stop=6.0)
    cont = simulate_continuous(sc.with_settings(step=4e-3))
    errs = []
    for h in (4e-3, 2e-3, 1e-3, 5e-4):
        s = simulate_sampled(sc.with_settings(step=h))
        k = int(round(4e-3 / h))
        errs.append(np.max(np.hypot(s["plant.x"][::k] - cont["plant.x"], s["plant.y"][::k] - cont["plant.y"])))
    orders = [math.log2(a / b) for a, b in zip(errs, errs[1:], strict=False)]
    assert all(0.95 < p < 1.05 for p in orders), orders


def test_clock_is_t0_plus_n_h():
    res = simulate_sampled(BUILTIN["nominal"].with_settings(stop=1.0))
    assert len(res["time"]) == 1001
    assert np.array_equal(res["time"], 0.0 + np.arange(1001) * 1e-3)
    assert res["time"][-1] == 1.0


def test_plant_step_is_classical_rk4_of_car_rhs():
    """The fast stepper (shared time factors, unpacked stages) is textbook RK4 on car_rhs, to rounding."""
    pert = Perturbation(a1=0.7, f1=3.0, ph1=0.2, a2=-0.4, f2=2.0, a3=0.3, f3=7.0, a4=0.05, f4=11.0, ph4=1.0)
    u, L, ext = (1.1, -0.4), 1.3, (0.01, 0.02, -0.03, 0.04)

    def f(t, q):
        return np.array(plant.car_rhs(t, tuple(q), u, L, pert, ext))

    for substeps in (1, 3):
        t, h = 0.7, 0.02
        q = np.array([0.3, -0.2, 0.4, 0.1])
        dt = h / substeps
        for k in range(substeps):
            tk = t + k * dt
            a = f(tk, q)
            b = f(tk + dt / 2, q + dt / 2 * a)
            c = f(tk + dt / 2, q + dt / 2 * b)
            d = f(tk + dt, q + dt * c)
            q = q + dt / 6 * (a + 2 * b + 2 * c + d)
        fast = plant.plant_step(t, h, (0.3, -0.2, 0.4, 0.1), u, L, pert, substeps, ext)
        assert np.max(np.abs(np.array(fast) - q)) <= 1e-14


def test_plant_step_converges_at_fourth_order():
    pert = Perturbation()
    u, L, q0 = (1.0, 0.3), 1.0, (0.0, 0.0, 0.2, 0.1)

    def run(n):
        q = q0
        for i in range(n):
            q = plant.plant_step(i * (1.0 / n), 1.0 / n, q, u, L, pert, 1)
        return np.array(q)

    exact = run(4096)
    e1, e2 = np.max(np.abs(run(16) - exact)), np.max(np.abs(run(32) - exact))
    assert 3.7 < math.log2(e1 / e2) < 4.3


def test_controller_outputs_follow_the_output_table():
    """The one home of the controller's output layout: each value sits under its name in CONTROLLER_OUTPUT_VARIABLES."""
    from carcosim.core.params import CONTROLLER_OUTPUT_VARIABLES

    model = control.IsmcControllerModel(ControllerParams())
    q = (2.1, 1.7, 0.2, 0.05)
    model.set_pose(q)
    ev = model.evaluation()
    out = dict(zip((n for n, *_ in CONTROLLER_OUTPUT_VARIABLES), control.controller_outputs(ev, q), strict=True))
    assert (out["u1"], out["u2"], out["x_r"], out["y_r"]) == (ev.u1, ev.u2, ev.x_r, ev.y_r)
    assert (out["theta_r"], out["phi_r"], out["s1"], out["s2"]) == (ev.theta_r, ev.phi_r, ev.s[0], ev.s[1])
    assert (out["e_x"], out["e_y"]) == (q[0] - ev.x_r, q[1] - ev.y_r)


def test_each_parameter_has_the_kind_its_annotation_names():
    # declared_fields resolves the annotations by name, without typing.get_type_hints: the same types
    import typing
    from dataclasses import is_dataclass

    from carcosim.core import params as P

    seen = 0
    for cls in (P.PlantParams, P.ControllerParams, P.PathParams, P.Perturbation, P.ActuatorDisturbance):
        hints = typing.get_type_hints(cls)
        for f, kind in P.declared_fields(cls):
            assert kind == (hints[f.name] if is_dataclass(hints[f.name]) else P._KINDS[hints[f.name]]), f.name
            seen += 1
    assert seen > 20


def _frozen_records():
    from carcosim.core import params as P
    from carcosim.cosim.run import RunSettings
    from carcosim.fmu.specs import FMUS
    from carcosim.scenarios import BUILTIN

    sc = BUILTIN["paper-ismc"]
    return [P.Domain(0.0, 1.0, True, False, "why"), P.PLANT_PARAMETERS[0], P.Perturbation(), P.ActuatorDisturbance(),
            sc.plant, sc.controller.path, sc.controller, sc, RunSettings(stop=2.0), FMUS["CarPlant"]]


@pytest.mark.parametrize("index", range(10))
def test_a_frozen_record_has_the_repr_eq_and_hash_dataclass_would_generate(index):
    # carcosim.core.records.Record against the methods of @dataclass(frozen=True) on the same fields and values
    import dataclasses

    from carcosim.core.records import Record

    record = _frozen_records()[index]
    cls = type(record)
    assert isinstance(record, Record)
    twin_cls = dataclasses.make_dataclass(cls.__qualname__, [(f.name, object) for f in dataclasses.fields(cls)],
                                          frozen=True)
    values = {f.name: getattr(record, f.name) for f in dataclasses.fields(cls)}
    twin = twin_cls(**values)
    assert repr(record) == repr(twin)
    try:
        expected_hash = hash(twin)
    except TypeError:  # a field holds a dict (FmuSpec's tables): unhashable, as dataclass's hash would be too
        with pytest.raises(TypeError):
            hash(record)
    else:
        assert hash(record) == expected_hash
    same = dataclasses.replace(record)
    assert record == same and not (record != same) and (record == twin) is False and (twin == record) is False
    first = dataclasses.fields(cls)[0].name
    other = object()  # a value no field holds: the records differ in that one field
    changed = object.__new__(cls)
    for name, value in values.items():
        object.__setattr__(changed, name, other if name == first else value)
    assert record != changed and not (record == changed)
    assert (twin == twin_cls(**{**values, first: other})) is False


def _twin_records():
    """The same fields, defaults, factory and __post_init__ declared as a record and as a frozen dataclass."""
    import dataclasses

    from carcosim.core.records import Record, record

    def post_init(self):
        self.seen.append(self.a)
        if self.a == "bad":
            raise ValueError("a is bad")

    def declare(decorate, base):
        ns = {"__annotations__": {"a": "object", "b": "object", "c": "object", "seen": "list"},
              "b": 2, "c": dataclasses.field(default=3.5, compare=False),
              "seen": dataclasses.field(default_factory=list, repr=False), "__post_init__": post_init}
        return decorate(type("Twin", base, ns))

    return (declare(record(frozen=True, repr=False, eq=False), (Record,)),
            declare(dataclasses.dataclass(frozen=True), ()))


@pytest.mark.parametrize("args, kwargs", [
    ((1,), {}), ((1, 5), {}), ((1, 5, 7.0), {}), ((), {"a": 1}), ((1,), {"c": 0.0}), ((), {"c": 1.0, "a": 9, "b": 8}),
    ((1, 2, 3, [4]), {}), ((1, 2, 3, [4], 5), {}), ((), {}), ((), {"b": 1}), ((1,), {"a": 1}), ((1, 2), {"b": 3}),
    ((1,), {"d": 4}), ((), {"a": 1, "zz": 0, "yy": 1}), (("bad",), {}),
])
def test_a_record_is_initialized_as_the_frozen_dataclass_of_its_fields(args, kwargs):
    # Record.__init__ (no code compiled per class) against the __init__ @dataclass(frozen=True) generates: the same
    # fields set, or the same exception and message (the class named alike), for every way of calling it
    import dataclasses

    rec_cls, twin_cls = _twin_records()
    outcomes = []
    for cls in (rec_cls, twin_cls):
        try:
            obj = cls(*args, **dict(kwargs))
        except (TypeError, ValueError) as e:
            outcomes.append((type(e), str(e)))
        else:
            outcomes.append({f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)})
    assert outcomes[0] == outcomes[1]


def test_a_record_is_frozen_and_is_rebuilt_from_its_fields():
    # every frozen record of the run path: assignment and deletion refused as a frozen dataclass refuses them, and
    # the class called with its fields' values, positionally or by keyword, gives an equal record
    import dataclasses
    import pickle

    for rec in _frozen_records():
        cls = type(rec)
        fs = dataclasses.fields(cls)
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(rec, fs[0].name, None)
        with pytest.raises(dataclasses.FrozenInstanceError):
            delattr(rec, fs[0].name)
        with pytest.raises(dataclasses.FrozenInstanceError):
            rec.not_a_field = 1
        assert cls(*[getattr(rec, f.name) for f in fs]) == rec
        assert cls(**{f.name: getattr(rec, f.name) for f in fs}) == rec
        assert pickle.loads(pickle.dumps(rec)) == rec
