"""Tiers 2 and 3: the slaves instantiated directly, and the built FMUs loaded by fmpy and libcosim."""

import gc
import importlib
import math
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from carcosim.core.params import Perturbation, PlantParams
from carcosim.core.plant import plant_step
from carcosim.fmu import FMUS, build_fmus, stage_sources, validate_fmu
from carcosim.errors import SimulationError
from carcosim.cosim.slave import open_slave
from carcosim.reference import simulate_sampled
from carcosim.scenarios import BUILTIN

HERE = Path(__file__).parent


def test_fmpy_validation_reports_no_problem(fmus):
    from fmpy.validation import validate_fmu as fmpy_validate

    for name in ("CarPlant", "IsmcController"):
        assert fmpy_validate(str(fmus[name])) == []
        assert validate_fmu(fmus[name]) == []


def test_model_description_has_units_and_structure(fmus):
    for name in ("CarPlant", "IsmcController"):
        md = read_model_description(str(fmus[name]))
        reals = [v for v in md.modelVariables if v.type == "Real"]
        assert all(v.description for v in md.modelVariables)
        assert all(v.unit for v in reals), [v.name for v in reals if not v.unit]
        assert md.defaultExperiment.stopTime == "20.0" and md.defaultExperiment.stepSize == "0.001"
        assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
        outs = {u.variable.name: u.dependencies for u in md.outputs}
        if name == "CarPlant":
            assert all(d == [] for d in outs.values())  # no direct feed-through
        else:
            assert all({v.name for v in d} == {"x", "y", "theta", "phi"} for d in outs.values())


@pytest.mark.slow
def test_build_is_reproducible(tmp_path, built):
    again = build_fmus(tmp_path)
    for name in ("CarPlant", "IsmcController"):
        assert Path(again[name]).read_bytes() == Path(built[name]).read_bytes()


def test_fmu_bundles_core_under_unique_names(built):
    for name, spec in FMUS.items():
        files = zipfile.ZipFile(built[name]).namelist()
        assert f"resources/{spec.core_name}/control.py" in files
        assert not any(f.startswith("resources/carcosim") for f in files)


# --- tier 2: the slave class instantiated directly ---------------------------------------------------------------

@pytest.fixture
def staged_plant(tmp_path):
    spec = FMUS["CarPlant"]
    stage_sources(spec, tmp_path)
    sys.path.insert(0, str(tmp_path))
    try:
        mod = importlib.import_module(spec.model)
        yield mod.CarPlant
    finally:
        sys.path.remove(str(tmp_path))
        for m in [m for m in sys.modules if m == spec.model or m.split(".")[0] == spec.core_name]:
            del sys.modules[m]


def test_plant_slave_steps_like_the_library(staged_plant):
    slave = staged_plant(instance_name="direct")
    vr = {v.name: v.value_reference for v in slave.vars.values()}
    slave.set_real([vr["L"], vr["x0"]], [1.5, 3.0])
    slave.set_integer([vr["substeps"]], [2])
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    slave.set_real([vr["u1"], vr["u2"], vr["d_y"]], [1.2, -0.3, 0.05])
    p = PlantParams(L=1.5, x0=3.0, substeps=2)
    q = (p.x0, p.y0, p.theta0, p.phi0)
    for n in range(50):
        t = n * 0.01
        assert slave.do_step(t, 0.01)
        q = plant_step(t, 0.01, q, (1.2, -0.3), 1.5, Perturbation(), 2, (0.0, 0.05, 0.0, 0.0))
        assert tuple(slave.get_real([vr[k] for k in ("x", "y", "theta", "phi")])) == q


# --- tier 3: built FMUs -------------------------------------------------------------------------------------------

@pytest.mark.slow
def test_fmus_reproduce_reference_in_a_process_without_carcosim(built, tmp_path):
    out = tmp_path / "loop.csv"
    n = BUILTIN["paper-ismc"].n_steps
    proc = subprocess.run([sys.executable, str(HERE / "fmpy_loop.py"), str(built["CarPlant"]),
                           str(built["IsmcController"]), str(out), str(n)], capture_output=True, text=True,
                          cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    got = np.loadtxt(out, delimiter=",", skiprows=1)
    ref = simulate_sampled(BUILTIN["paper-ismc"])
    assert got.shape[0] == n + 1
    assert np.max(np.abs(got[:, 1] - ref["plant.x"])) <= 1e-9
    assert np.max(np.abs(got[:, 2] - ref["plant.y"])) <= 1e-9


def _load(path, unzipdir, name):
    md = read_model_description(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=name)
    fmu.instantiate()
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


class Loop:
    """A zero-delay closed loop over two fmpy FMU instances (used to interleave several loops). The loops of one
    process share each FMU's extracted folder (``unzipped``), and so its loaded binary, as a tool that instantiates
    one FMU twice does."""

    def __init__(self, built, unzipped, tag, ctrl_bools=None, plant_reals=None):
        self.plant, self.pv = _load(built["CarPlant"], unzipped(built["CarPlant"]), f"plant{tag}")
        self.ctrl, self.cv = _load(built["IsmcController"], unzipped(built["IsmcController"]), f"ctrl{tag}")
        for k, v in (plant_reals or {}).items():
            self.plant.setReal([self.pv[k]], [v])
        for k, v in (ctrl_bools or {}).items():
            self.ctrl.setBoolean([self.cv[k]], [v])
        for f in (self.plant, self.ctrl):
            f.setupExperiment(startTime=0.0)
            f.enterInitializationMode()
            f.exitInitializationMode()
        self.q_out = [self.pv[n] for n in ("x", "y", "theta", "phi")]
        self.q_in = [self.cv[n] for n in ("x", "y", "theta", "phi")]
        self.xs = []

    def step(self, n, h=1e-3):
        t = n * h
        q = self.plant.getReal(self.q_out)
        self.ctrl.setReal(self.q_in, q)
        self.plant.setReal([self.pv["u1"], self.pv["u2"]], self.ctrl.getReal([self.cv["u1"], self.cv["u2"]]))
        self.xs.append(q[:2])
        self.ctrl.doStep(t, h)
        self.plant.doStep(t, h)

    def close(self):
        for f in (self.plant, self.ctrl):
            f.terminate()
            f.freeInstance()


def test_two_instances_of_each_fmu_in_one_process_fmpy(fmus, unzipped):
    a = Loop(fmus, unzipped, "A")
    b = Loop(fmus, unzipped, "B", ctrl_bools={"ismc": False})
    n = 3000
    for k in range(n):
        a.step(k)
        b.step(k)
    a.close()
    b.close()
    ra = simulate_sampled(BUILTIN["paper-ismc"].with_settings(stop=3.0))
    rb = simulate_sampled(BUILTIN["paper-vc"].with_settings(stop=3.0))
    xa, xb = np.array(a.xs), np.array(b.xs)
    assert np.max(np.abs(xa[:, 0] - ra["plant.x"][:n])) <= 1e-12
    assert np.max(np.abs(xb[:, 0] - rb["plant.x"][:n])) <= 1e-12
    assert np.max(np.abs(xa - xb)) > 1e-3  # the two loops really differ


@pytest.mark.slow
def test_two_instances_of_each_fmu_in_one_process_libcosim(fmus, tmp_path):
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    from carcosim.cosim import RunSettings, run_scenario

    log_output_level(CosimLogLevel.ERROR)
    runs = {}
    for name in ("paper-ismc", "paper-vc"):
        ex = CosimExecution.from_ssp_file(str(fmus["ssp"]))
        obs = CosimObserver.create_last_value()
        ex.add_observer(obs)
        ci = ex.slave_index_from_instance_name("controller")
        pi = ex.slave_index_from_instance_name("plant")
        cvr = {v.name.decode(): v.reference for v in ex.slave_variables(ci)}
        pvr = {v.name.decode(): v.reference for v in ex.slave_variables(pi)}
        if name == "paper-vc":
            ex.boolean_initial_value(ci, cvr["ismc"], False)
        runs[name] = (ex, obs, pi, [pvr["x"], pvr["y"]], [])
    n = 2000
    for _ in range(n):
        for ex, obs, pi, vrs, xs in runs.values():
            assert ex.step(1)
            xs.append(obs.last_real_values(pi, vrs))
    for name, (_ex, _obs, _pi, _vrs, xs) in runs.items():
        ours = run_scenario(BUILTIN[name], fmus["ssp"], tmp_path / name, RunSettings(coupling="jacobi", stop=2.0))
        from carcosim.io.results import read_results

        r = read_results(ours.results_path)
        got = np.array(xs)
        assert np.max(np.abs(got[:, 0] - r["plant.x"][1:n + 1])) <= 1e-9
        assert np.max(np.abs(got[:, 1] - r["plant.y"][1:n + 1])) <= 1e-9
    assert np.max(np.abs(np.array(runs["paper-ismc"][4]) - np.array(runs["paper-vc"][4]))) > 1e-3


@pytest.mark.parametrize("serialize", [False, True])
def test_state_rollback_is_bit_identical(fmus, unzipped, serialize):
    loop = Loop(fmus, unzipped, "S")
    for k in range(100):
        loop.step(k)
    states = []
    for f in (loop.plant, loop.ctrl):
        s = f.getFMUstate()
        if serialize:
            blob = f.serializeFMUstate(s)
            f.freeFMUstate(s)
            s = f.deSerializeFMUstate(blob)
        states.append(s)
    first = []
    for k in range(100, 200):
        loop.step(k)
        first.append(loop.ctrl.getReal([loop.cv[n] for n in ("u1", "u2", "s1", "s2")]))
    for f, s in zip((loop.plant, loop.ctrl), states, strict=True):
        f.setFMUstate(s)
    loop.xs = []
    second = []
    for k in range(100, 200):
        loop.step(k)
        second.append(loop.ctrl.getReal([loop.cv[n] for n in ("u1", "u2", "s1", "s2")]))
    loop.close()
    assert first == second


def _rss_mb():
    import psutil

    return psutil.Process().memory_info().rss / 2**20


@pytest.mark.parametrize("model", ["CarPlant", "IsmcController"])
def test_repeated_lifecycles_do_not_leak(fmus, unzipped, model):
    path = fmus[model]
    md = read_model_description(str(path))

    def cycle():
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped(path), modelIdentifier=model, instanceName="cycle")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        for k in range(10):
            fmu.doStep(k * 1e-3, 1e-3)
        fmu.terminate()
        fmu.freeInstance()

    # A leak grows the process in every batch of lifecycles; a warm-up (the allocators' and Python's caches fill
    # in the first several hundred: 3.4 MB in the first 400 of the pythonfmu CarPlant, then less and less) stops.
    # After 400, some batch of 200 must grow it by at most 0.03 MB: 160 bytes a lifecycle, less than one
    # instance of either flavour would leak (the native one's struct alone is about 1 KB). Each reading follows a
    # full collection: fmpy's FMU2Slave leaves about 300 objects of cyclic garbage a lifecycle, which reach
    # Python's oldest generation while their FMU steps, collected seldom in a test worker with a large heap
    # (measured: with 3 million live objects in the process, 0.21 to 0.25 MB a batch without the collections, as
    # in a CI run that failed here, and 0 with them).
    for _ in range(400):
        cycle()
    growth = []
    while len(growth) < 8 and (not growth or growth[-1] > 0.03):
        gc.collect()
        before = _rss_mb()
        for _ in range(200):
            cycle()
        gc.collect()
        growth.append(_rss_mb() - before)
    assert growth[-1] <= 0.03, growth


BAD = [
    ("CarPlant", "L", 0.0), ("CarPlant", "L", -1.0), ("CarPlant", "x0", math.nan), ("CarPlant", "a1", math.inf),
    ("CarPlant", "phi0", 2.0), ("IsmcController", "L", 0.0), ("IsmcController", "tf", -1.0),
    ("IsmcController", "x_final", 0.0), ("IsmcController", "k1", -1.0), ("IsmcController", "M1", -5.0),
    ("IsmcController", "lambda2", math.nan), ("IsmcController", "boundary_layer", -0.1),
]


# values refused by the fmi2Set* call itself (outside the parameter's domain), and sets refused at initialization
# (conditions between parameters: tf > t0 with t0 = 0, x_final != x_start = 0)
CROSS = {("IsmcController", "tf", -1.0), ("IsmcController", "x_final", 0.0)}


@pytest.mark.parametrize("model,name,value", BAD)
def test_bad_parameter_is_refused_and_named(fmus, model, name, value):
    """fmi2Error (never fmi2Fatal) naming the variable and the value, and the instance stays usable."""
    s = open_slave("bad", Path(fmus[model]))
    try:
        s.instantiate()
        good = FMUS[model].defaults[name]
        if (model, name, value) in CROSS:
            s.set_parameters({name: value})
            with pytest.raises(SimulationError) as e:
                s.enter_initialization(0.0, 20.0)
            assert e.value.call == "fmi2EnterInitializationMode"
        else:
            with pytest.raises(SimulationError) as e:
                s.set_parameters({name: value})
            assert e.value.call == "fmi2SetReal"
        assert not s._fatal
        assert any("[ERROR]" in line and f"invalid parameter {name} = " in line for line in s.log), s.log
        s.set_parameters({name: good})  # usable: a good value, then a normal initialization
        s.enter_initialization(0.0, 20.0)
        s.exit_initialization()
    finally:
        s.close()


def test_non_finite_input_is_discarded_and_never_passed_on(fmus):
    s = open_slave("ctrl", Path(fmus["IsmcController"]))
    try:
        s.instantiate()
        s.enter_initialization(0.0, 20.0)
        s.exit_initialization()
        vr = {n: s.vr(n) for n in ("x", "y", "theta", "phi", "u1", "u2")}
        s.fmu.setReal([vr["x"], vr["y"]], [2.0, 2.0])
        good = s.fmu.getReal([vr["u1"], vr["u2"]])
        s.fmu.doStep(0.0, 1e-3)
        s.fmu.setReal([vr["x"]], [math.nan])
        out = s.fmu.getReal([vr["u1"], vr["u2"]])
        assert all(math.isfinite(v) for v in out)
        with pytest.raises(FMICallException) as e:
            s.fmu.doStep(1e-3, 1e-3)
        assert e.value.status == 2  # fmi2Discard
        assert any("x = nan" in line for line in s.log)
        assert good is not None
    finally:
        s.close()
    p = open_slave("plant", Path(fmus["CarPlant"]))
    try:
        p.instantiate()
        p.enter_initialization(0.0, 20.0)
        p.exit_initialization()
        p.fmu.setReal([p.vr("u1")], [math.inf])
        with pytest.raises(FMICallException):
            p.fmu.doStep(0.0, 1e-3)
        assert any("u1 = inf" in line for line in p.log)
        assert all(math.isfinite(v) for v in p.fmu.getReal([p.vr("x"), p.vr("y")]))
    finally:
        p.close()


def test_the_runtime_binary_is_the_same_from_any_checkout_folder(tmp_path, monkeypatch):
    """Two checkouts (or an editable and a wheel install) compile the same bytes: no path of theirs is in it."""
    import shutil

    from carcosim.fmu import runtime
    from carcosim.fmu.specs import find_fmu_src

    here = runtime.compile_python_runtime(tmp_path / "here.so")
    elsewhere = tmp_path / "another" / "checkout" / "fmu_src"
    shutil.copytree(find_fmu_src(), elsewhere)
    monkeypatch.setattr(runtime, "find_fmu_src", lambda: elsewhere)
    there = runtime.compile_python_runtime(tmp_path / "there.so")
    assert here.read_bytes() == there.read_bytes()
    assert str(find_fmu_src()).encode() not in here.read_bytes()


def test_the_pythonfmu_fmus_claim_no_platform_nothing_here_runs(built):
    for model in ("CarPlant", "IsmcController"):
        with zipfile.ZipFile(built[model]) as z:
            binaries = sorted(n for n in z.namelist() if n.startswith("binaries/"))
            readme = z.read("documentation/readme.md").decode()
        assert binaries == [f"binaries/linux64/{model}.so"], binaries
        assert "Windows hosts use the native FMUs" in readme


@pytest.mark.parametrize("model", ["CarPlant", "IsmcController"])
def test_pythonfmus_own_model_description_says_what_the_generated_one_says(built, model, tmp_path):
    """carcosim writes the model description from its declarations (fmu/descriptions.py) instead of patching
    pythonfmu's; what pythonfmu writes from the slave itself must agree with it wherever pythonfmu says anything:
    the FMU's name, author, description, experiment and capabilities, each variable's value reference, causality,
    variability, initial, type, description and start, and the log categories the slave declares. (pythonfmu says
    nothing of units, bounds or the model structure, and writes a Real's start to 16 digits only: those are why
    carcosim generates it.)"""
    import xml.etree.ElementTree as ET

    from carcosim.fmu.build import pythonfmu_archive

    with zipfile.ZipFile(pythonfmu_archive(FMUS[model], tmp_path)) as z:
        theirs = ET.fromstring(z.read("modelDescription.xml"))
    with zipfile.ZipFile(built[model]) as z:
        ours = ET.fromstring(z.read("modelDescription.xml"))
    for key in ("fmiVersion", "modelName", "author", "description", "variableNamingConvention"):
        assert theirs.get(key) == ours.get(key), key
    assert ours.get("generationTool").startswith("carcosim ") and "pythonfmu" in ours.get("generationTool")
    cs_theirs, cs_ours = theirs.find("CoSimulation"), ours.find("CoSimulation")
    assert dict(cs_theirs.attrib) == dict(cs_ours.attrib)
    assert theirs.find("DefaultExperiment").attrib == ours.find("DefaultExperiment").attrib
    assert [c.attrib for c in theirs.iter("Category")] == [c.attrib for c in ours.iter("Category")]
    their_vars = theirs.findall("ModelVariables/ScalarVariable")
    our_vars = ours.findall("ModelVariables/ScalarVariable")
    assert [v.get("name") for v in their_vars] == [v.get("name") for v in our_vars]
    for t, o in zip(their_vars, our_vars, strict=True):
        name = t.get("name")
        for key in ("valueReference", "causality", "variability", "initial", "description"):
            assert t.get(key) == o.get(key), (name, key)
        assert t[0].tag == o[0].tag, name
        if t[0].get("start") is not None:  # pythonfmu writes the attribute's value: the default as the slave has it
            theirs_start, ours_start = t[0].get("start"), o[0].get("start")
            if t[0].tag == "Real":  # to 16 significant digits (a double needs 17: why carcosim writes its own)
                assert float(theirs_start) == float(f"{float(ours_start):.16g}"), name
            else:
                assert theirs_start == ours_start, name
