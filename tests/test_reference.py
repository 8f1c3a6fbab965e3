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
from carcosim.analysis.checks import checks
from carcosim.io.results import COLUMNS
from carcosim.reference import reference_deviation, simulate_sampled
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


def test_a_reference_that_reads_its_disturbance_terms_from_the_tape_has_the_bits_of_one_that_computes_them():
    """A kernel that shares its tape (as a sweep's worker does) against one that does not, reference after
    reference: pairs of runs with one perturbation and another controller (a sweep's modes: the second reads every
    term back), then another perturbation (the tape empties), another step or sub-steps (times whose bits differ:
    computed and recorded in their place), a run cut short by a loss of control, and the Python reference: the
    same rows, to the bit, in both couplings."""
    path = kernel.load().path
    taped, plain = kernel.Kernel(path), kernel.Kernel(path)
    taped.share_terms()
    rng = random.Random(2612)
    base = BUILTIN["paper-ismc"].with_settings(stop=2.0)
    read_back = 0
    for k in range(12):
        plant = [o for o in _random_overrides(rng) if o[0] == "plant"]
        first = apply_overrides(base, plant, name=f"first-{k}")
        modes = [first, apply_overrides(first, [("controller", "ismc", not first.controller.ismc),
                                                ("controller", "k3", rng.uniform(30, 150))], name=f"mode-{k}")]
        if k % 3 == 1:
            modes.append(first.with_settings(step=first.step * 0.5, stop=1.0))
        if k % 3 == 2:
            modes.append(apply_overrides(first, [("plant", "substeps", first.plant.substeps % 3 + 1)],
                                         name=f"substeps-{k}"))
        for i, sc in enumerate(modes):
            jacobi = bool((k + i) % 2)
            a = taped.reference(sc.plant, sc.controller, sc.start, sc.step, sc.n_steps, jacobi)
            b = plain.reference(sc.plant, sc.controller, sc.start, sc.step, sc.n_steps, jacobi)
            assert a[0] == b[0] and a[2] == b[2] and a[1].tobytes() == b[1].tobytes(), (k, i)
            read, computed, held = taped.tape_counts()
            if i == 0 and a[0] == "ok":
                assert computed > 0 and held <= computed + read
            if i == 1 and a[0] == "ok" and modes[0].n_steps == sc.n_steps:
                assert read > 0, (k, read, computed)  # the first mode's terms, read back
                read_back += 1
            if a[0] == "ok":
                py = simulate_sampled(sc, coupling="jacobi" if jacobi else "gauss-seidel", engine="python")
                assert all(py[name].tobytes() == a[1][:, j].copy().tobytes() for j, name in enumerate(COLUMNS)), k
    assert read_back >= 6
    assert plain.tape_counts() is None  # it never made a tape
    lost = apply_overrides(BUILTIN["paper-vc"], [("plant", "a1", 8.0), ("plant", "a2", 8.0),
                                                 ("controller", "max_heading_error", 0.3)], name="lost")
    counts = []
    for sc in (lost, apply_overrides(lost, [("controller", "max_heading_error", 3.0)], name="kept")):
        a, b = (kern.reference(sc.plant, sc.controller, sc.start, sc.step, sc.n_steps, False)
                for kern in (taped, plain))
        assert a[0] == b[0] and a[2] == b[2] and a[1].tobytes() == b[1].tobytes()
        counts.append((a[0], taped.tape_counts()))
    (lost_status, (_, cut, _)), (kept_status, (read, computed, held)) = counts
    assert (lost_status, kept_status) == ("lost", "ok")
    assert read == cut and computed > 0 and held == read + computed  # the lost run's terms, then the rest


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


def _numpy_deviation(x, y, ref) -> float:
    n = min(len(x), len(ref["plant.x"]))
    return float(np.max([np.max(np.abs(x[:n] - ref["plant.x"][:n])), np.max(np.abs(y[:n] - ref["plant.y"][:n]))]))


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_the_deviation_measured_as_the_reference_runs_is_that_of_its_columns(coupling):
    """reference_deviation (the check agrees_with_reference without the reference's rows in memory) against the
    Python reference's columns: a co-simulation equal to it, off by known amounts at a few rows, with a NaN in
    its y only (NaN: numpy's max, not a first finite value), shorter than it, and read as views of a rows block."""
    rng = np.random.default_rng(5)
    for name in sorted(BUILTIN):
        sc = BUILTIN[name].with_settings(stop=2.0)
        ref = simulate_sampled(sc, coupling=coupling, engine="python")
        rows = np.stack([ref[c] for c in COLUMNS], axis=1)  # (n, 21): the run's columns are views of rows
        x, y = rows[:, COLUMNS.index("plant.x")], rows[:, COLUMNS.index("plant.y")]
        assert reference_deviation(sc, coupling, x, y) == (len(x), 0.0)
        at = rng.integers(0, len(x), 3)
        rows[at, COLUMNS.index("plant.x")] += rng.normal(0, 1e-6, 3)
        rows[at[0], COLUMNS.index("plant.y")] -= 3e-7
        assert reference_deviation(sc, coupling, x, y) == (len(x), _numpy_deviation(x, y, ref))
        assert _numpy_deviation(x, y, ref) > 0
        short = reference_deviation(sc, coupling, x[:40].copy(), y[:40].copy())
        assert short == (len(x), _numpy_deviation(x[:40], y[:40], ref))
        rows[len(x) // 2, COLUMNS.index("plant.y")] = np.nan
        rows_done, dev = reference_deviation(sc, coupling, x, y)
        assert rows_done == len(x) and math.isnan(dev) and math.isnan(_numpy_deviation(x, y, ref))


def test_the_deviation_leaves_to_the_reference_what_only_its_rows_say():
    """A loss of control, a case for the Python loop, columns the kernel cannot read as they are: None, so that
    the check computes the reference's rows (and raises or compares as it always did)."""
    lost = apply_overrides(BUILTIN["paper-vc"], [("plant", "a1", 8.0), ("plant", "a2", 8.0),
                                                  ("controller", "max_heading_error", 0.3)], name="lost")
    overflow = apply_overrides(BUILTIN["paper-ismc"].with_settings(stop=1.0),
                               [("plant", "a1", 1.7e308), ("plant", "f1", 0.0), ("plant", "ph1", math.pi / 2),
                                ("plant", "theta0", 0.785)], name="overflow")
    column = np.zeros(lost.n_steps + 1)
    for sc in (lost, overflow):
        assert reference_deviation(sc, "gauss-seidel", column, column) is None
    nominal = BUILTIN["nominal"].with_settings(stop=1.0)
    x = np.zeros(nominal.n_steps + 1)
    assert reference_deviation(nominal, "gauss-seidel", x, x.astype(np.float32)) is None
    assert reference_deviation(nominal, "gauss-seidel", x, x[::-1]) is None
    assert reference_deviation(nominal, "gauss-seidel", x[:0], x[:0]) is None


@pytest.mark.parametrize("given", [True, False])
def test_a_nan_in_y_alone_fails_the_agreement_check(given):
    """Whether the check is handed the reference's columns or measures the deviation as the reference runs."""
    sc = BUILTIN["nominal"].with_settings(stop=1.0)
    ref = simulate_sampled(sc)
    cols = {k: v.copy() for k, v in ref.items()}
    cols["plant.y"][10] = np.nan
    check = next(c for c in checks(cols, sc, reference=ref if given else None)
                 if c["name"] == "agrees_with_reference")
    assert not check["pass"] and math.isnan(check["value"])


def test_the_c_engine_is_refused_clearly_without_the_kernel(monkeypatch):
    monkeypatch.setattr(kernel, "_KERNEL", [None, "disabled by the test"])
    with pytest.raises(CarcosimError, match="engine 'c': disabled by the test"):
        simulate_sampled(BUILTIN["nominal"], engine="c")
    cols = simulate_sampled(BUILTIN["nominal"].with_settings(stop=0.5))  # auto: the Python loop
    assert np.array_equal(cols["time"], np.arange(501) * 1e-3)


def test_the_reference_thread_finishes_while_another_thread_holds_the_import_lock():
    """A signal that lands in the main thread while it imports can leave the interpreter's import lock held (its
    release is in a finally the signal can come before); a reference thread that imported would then wait for ever,
    and the run that joins it with it (seen: test_signals' random moments, a run hung in BackgroundReference's
    exit). Held here on purpose, in a fresh process where nothing the thread could import is imported yet."""
    script = (
        "import _imp\n"
        "from carcosim.cosim import kernel\n"
        "from carcosim.reference import ReferenceThread\n"
        "from carcosim.scenarios import BUILTIN\n"
        "k = kernel.load()\n"
        "_imp.acquire_lock()\n"
        "try:\n"
        "    ref = ReferenceThread(k, BUILTIN['paper-ismc'])\n"
        "    ref.thread.join(60)\n"
        "    print('alive' if ref.thread.is_alive() else 'finished')\n"
        "finally:\n"
        "    _imp.release_lock()\n"
        "print(ref.result()['plant.x'].shape[0])\n"
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["finished", str(BUILTIN["paper-ismc"].n_steps + 1)]
