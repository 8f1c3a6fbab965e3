"""The master's two step loops, the C kernel and the Python loop: the same plan, the same results, the same errors."""

import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import numpy as np
import pytest

from carcosim.cosim import kernel
from carcosim.errors import SimulationError
from carcosim.cosim import Execution, MemoryObserver, RunSettings, run_scenario
from carcosim.scenarios import BUILTIN, apply_overrides
from carcosim.ssp import Component, System

ENGINES = ("c", "python")


def test_the_c_kernel_is_built_and_used_by_default(built, open_system):
    assert kernel.load() is not None, "carcosim._steploop was not built: pip install needs a C compiler"
    res = run_scenario(BUILTIN["nominal"].with_settings(stop=0.1), built["ssp"])
    assert res.engine == "c"
    ex = Execution(open_system())
    ex.run({}, 0.0, 1e-3, 10)
    assert ex.holds_python_lock is True  # both FMUs run Python (pythonfmu's)


@pytest.mark.slow
@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("scenario", ["paper-ismc", "paper-vc"])
def test_both_engines_give_the_same_results_bit_for_bit(built, coupling, scenario):
    runs = {e: run_scenario(BUILTIN[scenario], built["ssp"], None, RunSettings(coupling=coupling, engine=e))
            for e in ENGINES}
    assert [r.engine for r in runs.values()] == list(ENGINES)
    c, py = runs["c"].columns, runs["python"].columns
    assert list(c) == list(py) and len(c["time"]) == 20001
    for name in c:
        assert np.array_equal(c[name], py[name]), name


def test_timed_runs_count_the_same_calls_in_both_engines(built):
    sc = BUILTIN["paper-ismc"].with_settings(stop=0.5)
    runs = {e: run_scenario(sc, built["ssp"], None, RunSettings(timed=True, engine=e)) for e in ENGINES}
    counts = {e: {k: n for k, (_t, n) in r.call_times.items()} for e, r in runs.items()}
    assert counts["c"] == counts["python"]
    assert counts["c"][("plant", "fmi2DoStep")] == sc.n_steps
    for r in runs.values():  # every call took some time, and all of them less than the run
        assert all(t > 0 for t, _n in r.call_times.values())
        assert 0 < r.time_in_fmus < r.wall_time


def test_a_failing_call_gives_the_same_error_and_rows_in_both_engines(built, open_system):
    """A perturbation so large that the law overflows a few steps in (fmi2Discard from an FMU)."""
    sc = apply_overrides(BUILTIN["paper-ismc"], [("plant", "a1", 1e250), ("plant", "f1", 1.0)])
    seen = {}
    for e in ENGINES:
        ex = Execution(open_system(), engine=e)
        obs = MemoryObserver()
        ex.add_observer(obs)
        with pytest.raises(SimulationError) as err:
            ex.run(sc.values(), sc.start, sc.step, sc.n_steps)
        seen[e] = (str(err.value), err.value.instance, err.value.call, err.value.time, ex.steps_done, obs.columns())
    (msg_c, *rest_c, cols_c), (msg_py, *rest_py, cols_py) = seen["c"], seen["python"]
    assert msg_c == msg_py and rest_c == rest_py
    assert "fmi2" in msg_c and 0 < rest_c[3] < sc.n_steps
    assert list(cols_c) == list(cols_py) and 0 < len(cols_c["time"]) <= rest_c[3] + 1
    for name in cols_c:
        assert np.array_equal(cols_c[name], cols_py[name]), name



def _foreign_columns(ssp, engine, parameters=None, steps=200):
    """The recorded columns of ``steps`` steps of 1 ms of a foreign .ssp (tests/foreign_fmus.py), run to the end."""
    from carcosim.ssp import read_system

    system = read_system(ssp)
    try:
        ex = Execution(system, engine=engine)
        obs = MemoryObserver()
        ex.add_observer(obs)
        ex.run(parameters or {}, 0.0, 1e-3, steps)
    finally:
        system.close()
    assert ex.steps_done == steps
    return obs.columns()


def test_an_fmu_that_allocates_through_the_callbacks_runs_as_one_that_does_not(tmp_path):
    """An FMU carcosim did not write allocates its instance and a buffer at every step through fmi2CallbackFunctions'
    allocateMemory, and frees them through freeMemory (as the FMUs of many tools do): in both engines it runs to the
    end with the same columns as the same FMU built on the C library's calloc and free."""
    import foreign_fmus

    seen = {}
    for variant, defines in (("Calloc", ()), ("Callbacks", ("CALLBACK_MEMORY",))):
        fmu = foreign_fmus.build(tmp_path / variant, "Alloc", defines=defines, edit=foreign_fmus.outputs_on_states_only)
        # a.u keeps its start value 1: a.x = t drives b.u
        ssp = foreign_fmus.ssp(tmp_path / variant, "alloc", fmu, connections=(("a", "x", "b", "u"),))
        for e in ENGINES:
            seen[variant, e] = _foreign_columns(ssp, e)
    reference = seen["Calloc", "c"]
    assert reference["a.x"][-1] > 0.1 and reference["b.x"][-1] > 0.01  # both moved
    for key, cols in seen.items():
        assert list(cols) == list(reference), key
        for name in cols:
            assert np.array_equal(cols[name], reference[name]), (key, name)


@pytest.mark.parametrize("engine", ENGINES)
def test_an_input_no_connection_drives_keeps_its_start_or_the_value_given_to_it(tmp_path, engine):
    """An input that no connection drives keeps its declared start (u = 1 here), or the value a run gives it, for
    the whole run, in both engines: the master never drives it with a 0 of its own (it did)."""
    import foreign_fmus

    fmu = foreign_fmus.build(tmp_path, "Open", edit=foreign_fmus.outputs_on_states_only)
    ssp = foreign_fmus.ssp(tmp_path, "open", fmu, connections=(("a", "x", "b", "u"),))  # a.u: no connection
    for given, u in ((None, 1.0), (2.0, 2.0)):
        cols = _foreign_columns(ssp, engine, None if given is None else {"a": {"u": given}})
        assert np.all(cols["a.u"] == u), (given, cols["a.u"][:3])
        assert abs(cols["a.x"][-1] - 0.2 * u) < 1e-12, (given, cols["a.x"][-1])  # x' = k u, k = 1, for 0.2 s
        assert np.array_equal(cols["b.u"], cols["a.x"])  # the connected input follows its output


@pytest.mark.parametrize("engine", ENGINES)
def test_an_unconnected_input_holds_a_hostile_declared_start_as_declared(tmp_path, engine):
    """The start an FMU declares for an unconnected input is held as written, bit for bit (-0 keeps its sign, 1e308
    its magnitude); a NaN or infinite start makes the FMU's output non-finite at the first step, which the run
    reports, naming the instance and the output, instead of stepping on."""
    import foreign_fmus

    def fmu(start):
        def edit(md):
            md = foreign_fmus.outputs_on_states_only(md)
            return md.replace('causality="input" variability="continuous"><Real start="1"/>',
                              f'causality="input" variability="continuous"><Real start="{start}"/>')
        folder = tmp_path / start
        return foreign_fmus.ssp(folder, "open", foreign_fmus.build(folder, "Open", edit=edit),
                                connections=(("a", "x", "b", "u"),))

    cols = _foreign_columns(fmu("-0"), engine)
    assert np.all(cols["a.u"] == 0.0) and np.all(np.signbit(cols["a.u"]))
    cols = _foreign_columns(fmu("1e308"), engine)
    assert np.all(cols["a.u"] == 1e308) and np.isfinite(cols["a.x"][-1]) and cols["a.x"][-1] > 1e307
    for start in ("NaN", "INF"):
        with pytest.raises(SimulationError) as err:
            _foreign_columns(fmu(start), engine)
        assert err.value.instance == "a" and "output x" in str(err.value) and "not finite" in str(err.value), err.value
        assert abs(err.value.time - 1e-3) < 1e-12, err.value.time

SPIKE = '''
import math
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class Spike(Fmi2Slave):
    """y = u + 1 after each step, or NaN once the step ends at or after t_bad."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u, self.y, self.t_bad = 0.0, 0.0, 1e9
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Real("t_bad", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))

    def do_step(self, current_time, step_size):
        self.y = math.nan if current_time + step_size >= self.t_bad else self.u + 1.0
        return True
'''


@pytest.fixture(scope="module")
def spike_fmu(tmp_path_factory):
    """A third FMU, built by pythonfmu here, whose output turns NaN at a chosen time."""
    folder = tmp_path_factory.mktemp("spike")
    script = folder / "Spike.py"
    script.write_text(textwrap.dedent(SPIKE))
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(folder)],
                   check=True, capture_output=True, cwd=folder)
    return folder / "Spike.fmu"


def _spike_system(fmu):
    io = [("u", "input", "Real"), ("y", "output", "Real")]
    comps = [Component("a", fmu, io, {}), Component("b", fmu, io, {})]
    return System("spikes", comps, [("a", "y", "b", "u")], 0.0, 0.02, 1e-3, tempfile.TemporaryDirectory())


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("culprit", ["a", "b"])
def test_a_non_finite_output_is_named_at_its_time_in_both_engines(spike_fmu, culprit, coupling):
    """The step over [0.005, 0.006] makes the culprit's output NaN: the master stops at t = 0.006 naming it.

    In Gauss-Seidel, b (fed by a, feed-through by default) is read at each t_n before the step and a after it; in
    Jacobi both after it: the check runs on either read.
    """
    seen = {}
    for e in ENGINES:
        ex = Execution(_spike_system(spike_fmu), coupling, engine=e)
        obs = MemoryObserver()
        ex.add_observer(obs)
        with pytest.raises(SimulationError) as err:
            ex.run({culprit: {"t_bad": 0.0055}}, 0.0, 1e-3, 20)
        ex.system.close()
        seen[e] = (str(err.value), ex.steps_done, obs.columns())
        assert err.value.instance == culprit and err.value.call == "fmi2GetReal"
        assert "output y = nan is not finite" in str(err.value)
        assert err.value.time == pytest.approx(0.006, abs=1e-15)
        rows = obs.columns()
        assert np.all(np.isfinite(rows[f"{culprit}.y"]))  # the NaN never reaches the results
        assert rows["time"][-1] == pytest.approx(0.005, abs=1e-15)  # the rows up to the last good point
    assert seen["c"][:2] == seen["python"][:2]
    for name, values in seen["c"][2].items():
        assert np.array_equal(values, seen["python"][2][name]), name


def test_unknown_engine_is_refused():
    from carcosim.errors import CarcosimError

    with pytest.raises(CarcosimError, match="unknown engine 'fortran'"):
        RunSettings(engine="fortran")


def test_the_kernel_loaded_was_built_from_the_source_here(tmp_path):
    k = kernel.load()
    assert k.abi == kernel.ABI and k.source == kernel.source_digest() and len(k.source) == 64
    # the ABI the kernel reports is the one its build is given (setup.py passes kernel.ABI), not one of its own
    import ctypes
    import subprocess
    import sysconfig

    here = Path(kernel.__file__).parent
    lib = tmp_path / "steploop_abi.so"
    proc = subprocess.run(["cc", "-shared", "-fPIC", "-O0", f"-I{sysconfig.get_paths()['include']}",
                           f"-I{here.parents[2] / 'fmu_src' / 'fmi2_headers'}",
                           f"-I{here.parents[2] / 'fmu_src' / 'fmi3_headers'}", "-DCARCOSIM_KERNEL_ABI=987",
                           str(here / "_steploop.c"), "-o", str(lib)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert ctypes.PyDLL(str(lib)).carcosim_kernel_abi() == 987


@pytest.mark.slow
@pytest.mark.parametrize("engine", ENGINES)
def test_ctrl_c_stops_the_run_cleanly_and_keeps_the_rows(built, tmp_path, engine):
    """SIGINT mid-run: exit status 130, one line, the rows so far kept as results.incomplete.csv (pythonfmu would
    turn a KeyboardInterrupt raised inside an FMU into fmi2Fatal; the master holds the signal until a chunk ends)."""
    import signal
    import time

    from carcosim.io.results import read_results

    cmd = [sys.executable, "-m", "carcosim.cli", "run", "paper-ismc", "--step", "0.0001", "--ssp", str(built["ssp"]),
           "--out", str(tmp_path), "--quiet", "--engine", engine]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,  # SIGINT not ignored
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 60
    while not list(tmp_path.glob(".results.csv.*.part")) and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    _out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip() == "carcosim: interrupted"
    assert not (tmp_path / "results.csv").exists()
    rows = read_results(tmp_path / "results.incomplete.csv")
    assert 1 < len(rows["time"]) < 200001
    assert np.array_equal(rows["time"], np.arange(len(rows["time"])) * 1e-4)


@pytest.mark.parametrize("change", ["source", "abi"])
def test_a_stale_kernel_is_not_used_and_says_so(built, monkeypatch, change):
    """A kernel built from another version of its sources (an editable install not rebuilt since a source
    changed): a warning, the Python loop for engine 'auto', a clear error for engine 'c'."""
    from carcosim.errors import CarcosimError

    if change == "abi":
        monkeypatch.setattr(kernel, "ABI", kernel.ABI + 1)
    else:
        monkeypatch.setattr(kernel, "source_digest", lambda: "0" * 64)
    monkeypatch.setattr(kernel, "_KERNEL", [])
    with pytest.warns(RuntimeWarning, match="another version of its sources"):
        assert kernel.load() is None
    sc = BUILTIN["nominal"].with_settings(stop=0.05)
    assert run_scenario(sc, built["ssp"]).engine == "python"
    with pytest.raises(CarcosimError, match=r"engine 'c': .*run 'pip install -e \.' again"):
        run_scenario(sc, built["ssp"], None, RunSettings(engine="c"))


@pytest.fixture(scope="module")
def c_fmu(tmp_path_factory):
    """A co-simulation FMU of compiled C (tests/data/integrator: x' = u, explicit Euler), built here with cc."""
    import os
    import zipfile

    from test_runtime import FMI_HEADERS

    src = Path(__file__).parent / "data" / "integrator"
    folder = tmp_path_factory.mktemp("integrator")
    lib = folder / "Integrator.so"
    subprocess.run([os.environ.get("CC", "cc"), "-shared", "-fPIC", "-O2", "-ffp-contract=off",
                    "-I", str(FMI_HEADERS), str(src / "Integrator.c"), "-o", str(lib)],
                   check=True, capture_output=True)
    fmu = folder / "Integrator.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.write(src / "modelDescription.xml", "modelDescription.xml")
        z.write(lib, "binaries/linux64/Integrator.so")
    return fmu


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_a_compiled_fmu_beside_a_pythonfmu_one(spike_fmu, c_fmu, coupling):
    """A loop of a pythonfmu FMU (a: y = u + 1 at each step's end) and a C one (i: x += h u): the kernel releases
    the Python lock (i may run long without it), and both engines give the values of the recurrence
    y_{n+1} = x_n + 1, x_{n+1} = x_n + h y_n, from x_0 = y_0 = 0, exactly."""
    io = [("u", "input", "Real"), ("y", "output", "Real")]
    h, n = 0.01, 50
    x, y = [0.0], [0.0]
    for _ in range(n):
        x, y = x + [x[-1] + h * y[-1]], y + [x[-1] + 1.0]
    for e in ENGINES:
        system = System("mixed", [Component("a", spike_fmu, io, {}),
                                  Component("i", c_fmu, [("x", "output", "Real"), ("u", "input", "Real")], {})],
                        [("a", "y", "i", "u"), ("i", "x", "a", "u")], 0.0, n * h, h, tempfile.TemporaryDirectory())
        ex = Execution(system, coupling, engine=e)
        obs = MemoryObserver()
        ex.add_observer(obs)
        ex.run({}, 0.0, h, n)
        system.close()
        cols = obs.columns()
        assert ex.engine_used == e and ex.holds_python_lock is (False if e == "c" else None)
        assert list(cols) == ["time", "a.y", "a.u", "i.x", "i.u"]
        assert cols["a.y"].tolist() == y and cols["i.u"].tolist() == y
        assert cols["i.x"].tolist() == x and cols["a.u"].tolist() == x


@pytest.mark.parametrize("slave,ops,culprit", [
    ((2, 2, 19, 1), [(kernel.COPY, -1, 1, 2)], "inputs"),          # inputs past the end of the row
    ((1, 2, 2, 0), [(kernel.COPY, -1, 1, 2)], "outputs"),          # outputs over the time cell
    ((1, 2, 3, 1), [(kernel.COPY, -1, 20, 2)], "copy 0"),          # a copy outside the row
    ((1, 2, 3, 1), [(kernel.SET, 1, 0, 0)], "slave 1 of 1"),       # a slave that does not exist
    ((1, 2, 3, 1), [(7, 0, 0, 0)], "unknown kind 7"),
])
def test_the_kernel_refuses_a_plan_it_could_not_run_safely(slave, ops, culprit):
    n_in, n_out, in_off, out_off = slave
    slaves = (kernel.CSlave * 1)(kernel.CSlave(None, None, None, None, None, None, n_in, n_out, in_off, out_off))
    with pytest.raises(ValueError, match=culprit):
        kernel.check_plan(slaves, ops, 20)
