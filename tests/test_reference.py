"""The monolithic reference in C (cosim/_reference.c, on the native FMUs' equations) gives the Python reference's
bits: results.csv bytes on every built-in scenario in both couplings, the columns on random parameter sets, the same
loss of control with the same rows before it, and the Python loop's outcome where C hands a case back."""

import math
import random
import subprocess
import sys

import numpy as np
import pytest

from carcosim.core.errors import LossOfControl
from carcosim.cosim import kernel
from carcosim.errors import CarcosimError
from carcosim.reference import simulate_sampled
from carcosim.scenarios import BUILTIN, apply_overrides



@pytest.fixture(autouse=True)
def _kernel_built():
    assert kernel.load() is not None, f"the C kernel: {kernel.unavailable()}"


def _outcome(scenario, coupling, engine, out_dir=None):
    """The columns (or the error) of one reference run."""
    try:
        return simulate_sampled(scenario, out_dir=out_dir, coupling=coupling, engine=engine), None
    except Exception as e:  # noqa: BLE001 - the outcome compared, whatever it is (math.sin(inf) raises ValueError)
        return None, f"{type(e).__name__}: {e}"


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(a[k].tobytes() == b[k].tobytes() for k in a)


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("name", sorted(BUILTIN))
def test_both_engines_write_the_same_results_csv(name, coupling, tmp_path):
    for engine in ("c", "python"):
        cols, err = _outcome(BUILTIN[name], coupling, engine, tmp_path / engine)
        assert err is None, err
    assert (tmp_path / "c" / "results.csv").read_bytes() == (tmp_path / "python" / "results.csv").read_bytes()


def test_the_reference_command_writes_the_same_bytes_from_both_engines(tmp_path):
    for engine in ("c", "python"):
        proc = subprocess.run([sys.executable, "-m", "carcosim.cli", "reference", "paper-ismc", "--engine", engine,
                               "--stop", "5", "--out", str(tmp_path / engine)], capture_output=True, text=True,
                              timeout=300)
        assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "c" / "results.csv").read_bytes() == (tmp_path / "python" / "results.csv").read_bytes()
    assert (tmp_path / "c" / "run.json").read_bytes() == (tmp_path / "python" / "run.json").read_bytes()


def _random_overrides(rng: random.Random) -> list:
    """A valid parameter set around the paper's: every perturbation and disturbance channel, the initial pose, the
    gains (kept Hurwitz), the switching law and its options, sub-steps, the steering stop and the wheelbases."""
    k1, k2 = rng.uniform(15, 35), rng.uniform(60, 150)
    L = rng.uniform(0.8, 1.5)
    ov = [("plant", n, rng.uniform(0, 2)) for n in ("a1", "a2")]
    ov += [("plant", "a3", rng.uniform(0, 0.15)), ("plant", "a4", rng.uniform(0, 0.02))]
    ov += [("plant", n, rng.uniform(0, 30)) for n in ("f1", "f2", "f3", "f4")]
    ov += [("plant", n, rng.uniform(-3, 3)) for n in ("ph1", "ph2", "ph3", "ph4")]
    ov += [("plant", "perturbation", rng.random() < 0.8)] + [("plant", f"on{i}", rng.random() < 0.8)
                                                              for i in range(1, 5)]
    ov += [("plant", "a_u1", rng.choice([0.0, rng.uniform(-0.5, 0.5)])), ("plant", "a_u2", rng.choice([0.0, 0.2]))]
    ov += [("plant", "x0", rng.uniform(1.5, 2.5)), ("plant", "y0", rng.uniform(1.5, 2.5)),
           ("plant", "theta0", rng.uniform(0.0, 0.35)), ("plant", "substeps", rng.choice([1, 1, 2, 5]))]
    ov += [("plant", "phi_max", rng.choice([0.0, rng.uniform(1.0, 1.5)]))]
    ov += [("controller", "k1", k1), ("controller", "k2", k2), ("controller", "k3", rng.uniform(30, 150)),
           ("controller", "lambda1", rng.uniform(10, 40)), ("controller", "lambda2", rng.uniform(5, 12)),
           ("controller", "M1", rng.uniform(20, 60)), ("controller", "M2", rng.uniform(5, 15)),
           ("controller", "ismc", rng.random() < 0.7), ("controller", "feedforward", rng.random() < 0.3),
           ("controller", "boundary_layer", rng.choice([0.0, rng.uniform(0, 0.2)])),
           ("plant", "L", L), ("controller", "L", L * rng.uniform(0.95, 1.05))]
    return ov


def test_both_engines_give_the_same_bits_on_random_parameter_sets():
    rng = random.Random(27)
    base = BUILTIN["paper-ismc"].with_settings(stop=3.0)
    outcomes = {"ok": 0, "lost": 0}
    for k in range(40):
        sc = apply_overrides(base, _random_overrides(rng), name=f"random-{k}")
        for coupling in ("gauss-seidel", "jacobi"):
            (c, c_err), (py, py_err) = (_outcome(sc, coupling, e) for e in ("c", "python"))
            assert c_err == py_err, (k, coupling)
            if c is not None:
                assert _same(c, py), (k, coupling)
            outcomes["ok" if c is not None else "lost"] += 1
    assert outcomes["ok"] >= 40, outcomes  # most sets run through: the comparison is of real trajectories


def test_a_loss_of_control_is_the_same_and_leaves_the_same_incomplete_rows(tmp_path):
    sc = apply_overrides(BUILTIN["paper-vc"], [("plant", "a1", 8.0), ("plant", "a2", 8.0),
                                                ("controller", "max_heading_error", 0.3)], name="lost")
    errors = {}
    for engine in ("c", "python"):
        with pytest.raises(LossOfControl) as e:
            simulate_sampled(sc, out_dir=tmp_path / engine, engine=engine)
        errors[engine] = (e.value.time, str(e.value))
        assert not (tmp_path / engine / "results.csv").exists()
    assert errors["c"] == errors["python"]
    assert (tmp_path / "c" / "results.incomplete.csv").read_bytes() \
        == (tmp_path / "python" / "results.incomplete.csv").read_bytes()


def test_what_c_hands_back_python_decides():
    """A state that overflows (an amplitude near the largest double) is a case the C loop does not reproduce: it
    hands it back at once, and simulate_sampled gives the Python loop's outcome."""
    overflow = [("plant", "a1", 1.7e308), ("plant", "f1", 0.0), ("plant", "ph1", math.pi / 2),
                ("plant", "theta0", 0.785)]  # RK4's a + 2 (b + c) + d of P1 overflows in the first step
    sc = apply_overrides(BUILTIN["paper-ismc"].with_settings(stop=1.0), overflow, name="overflow")
    status, rows, _why = kernel.load().reference(sc.plant, sc.controller, sc.start, sc.step, sc.n_steps, False)
    assert status == "python" and len(rows) == 1  # the first row, then the step that overflowed
    (c, c_err), (py, py_err) = (_outcome(sc, "gauss-seidel", e) for e in ("c", "python"))
    assert c_err == py_err and (c is None) == (py is None) and (c is None or _same(c, py)), (c_err, py_err)


def test_the_c_engine_is_refused_clearly_without_the_kernel(monkeypatch):
    monkeypatch.setattr(kernel, "_KERNEL", [None, "disabled by the test"])
    with pytest.raises(CarcosimError, match="engine 'c': disabled by the test"):
        simulate_sampled(BUILTIN["nominal"], engine="c")
    cols = simulate_sampled(BUILTIN["nominal"].with_settings(stop=0.5))  # auto: the Python loop
    assert np.array_equal(cols["time"], np.arange(501) * 1e-3)
