"""The FMUs' runtime: processes that load them exit cleanly, a C host loads them with nothing preloaded, and
their model descriptions carry what strict importers use (InitialUnknowns dependencies, min/max)."""

import math
import os
import shutil
import subprocess
import sys
import textwrap
import zipfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from carcosim.core.params import (
    CONTROLLER_DOMAINS, CONTROLLER_VARIABLES, PLANT_DOMAINS, PLANT_INITIAL_DEPENDENCIES, PLANT_VARIABLES,
)
from carcosim.fmu import FMUS, PythonRuntime, binary_requirements, compile_python_runtime

HERE = Path(__file__).parent
FMI_HEADERS = Path(__file__).resolve().parents[1] / "fmu_src" / "fmi2_headers"  # the headers carcosim builds with
MALLOC_DEBUG = Path("/lib/x86_64-linux-gnu/libc_malloc_debug.so.0")


# --- processes that load the FMUs exit cleanly --------------------------------------------------------------------

GAIN_SLAVE = '''
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Real


class Gain(Fmi2Slave):
    """A third-party pythonfmu FMU, built with pythonfmu's own C++ wrapper: y = 2 u."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def do_step(self, t, h):
        self.y = 2.0 * self.u
        return True
'''

# one process of the stress test: the FMUs used the way the tests (fmpy), the master and a sweep worker use them
STRESS_PROCESS = '''
import sys
from pathlib import Path

import numpy, scipy.linalg  # libgfortran and OpenBLAS in the process, as in the test suite
from fmpy import simulate_fmu

from carcosim.cosim import RunSettings, run_scenario
from carcosim.cosim.slave import open_slave
from carcosim.scenarios import BUILTIN

plant, ctrl, gain, ssp, out = map(Path, sys.argv[1:6])
for fmu in (plant, ctrl):
    simulate_fmu(str(fmu), stop_time=0.02, output_interval=1e-3)
for k in range(3):
    slaves = [open_slave(f"{p.stem}{k}", p) for p in (plant, ctrl, gain)]
    for s in slaves:
        s.instantiate()
        s.enter_initialization(0.0, 1.0)
        s.exit_initialization()
    for n in range(20):
        for s in slaves:
            s.fmu.doStep(n * 1e-3, 1e-3)
    for s in slaves[:2]:  # FMU states the importer never frees: carcosim's runtime frees them with the instance
        s.fmu.getFMUstate()
        s.fmu.getFMUstate()
    for s in slaves:
        s.close()
for k in range(2):
    result = run_scenario(BUILTIN["paper-ismc"], ssp, out / f"run{k}", RunSettings(stop=0.05))
print("done")
'''


@pytest.fixture(scope="module")
def gain_fmu(tmp_path_factory):
    """A pythonfmu FMU built by pythonfmu itself (its C++ wrapper, with the exit-time defect)."""
    folder = tmp_path_factory.mktemp("gain")
    (folder / "Gain.py").write_text(GAIN_SLAVE)
    proc = subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", "Gain.py", "-d", "out"], cwd=folder,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return folder / "out" / "Gain.fmu"


def _stress_env():
    env = dict(os.environ)
    if MALLOC_DEBUG.is_file():  # glibc's malloc consistency checks: heap corruption aborts at once
        env.update(LD_PRELOAD=str(MALLOC_DEBUG), GLIBC_TUNABLES="glibc.malloc.check=3")
    return env


@pytest.mark.slow
def test_thirty_processes_that_load_the_fmus_all_exit_zero(built, gain_fmu, tmp_path):
    """Both FMUs (carcosim's runtime) and a pythonfmu-built FMU (pythonfmu's wrapper, guarded by carcosim) in 30
    fresh processes, with glibc's malloc checks on: every process exits 0. Before the runtime and the guard,
    about a third of such processes aborted at exit ("corrupted double-linked list", exit 134)."""
    script = tmp_path / "stress.py"
    script.write_text(STRESS_PROCESS)
    env = _stress_env()

    def one(k):
        out = tmp_path / f"p{k}"
        args = [sys.executable, str(script), str(built["CarPlant"]), str(built["IsmcController"]), str(gain_fmu),
                str(built["ssp"]), str(out)]
        proc = subprocess.run(args, env=env, capture_output=True, text=True, timeout=300)
        return proc.returncode, proc.stdout, proc.stderr[-2000:]

    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(one, range(30)))
    failed = [(k, rc, err) for k, (rc, out, err) in enumerate(results) if rc != 0 or "done" not in out]
    assert not failed, failed


def _fmu_library_errors(valgrind_log: str) -> list:
    """valgrind's memory errors whose stack passes through an FMU's binary (binaries/linux64/*.so)."""
    errors, current = [], []
    for line in valgrind_log.splitlines():
        body = line.split("== ", 1)[-1] if line.startswith("==") else line
        if body.startswith(("Invalid ", "Conditional jump", "Use of uninitialised", "Mismatched free")):
            current = [body]
            errors.append(current)
        elif current and body.strip().startswith(("at ", "by ")):
            current.append(body)
        elif current and not body.strip():
            current = []
    return ["\n".join(e) for e in errors if any("/binaries/linux64/" in f for f in e)]


def _runtime_leaks(valgrind_log: str) -> list:
    """valgrind's blocks lost for good whose allocation passes through carcosim's runtime (CarPlant.so or
    IsmcController.so; pythonfmu's own wrapper and the interpreter are left aside)."""
    records, current = [], None
    for line in valgrind_log.splitlines():
        body = line.split("== ", 1)[-1] if line.startswith("==") else line
        if "definitely lost in loss record" in body:
            current = [body]
            records.append(current)
        elif current is not None and body.strip().startswith(("at ", "by ")):
            current.append(body)
        else:
            current = None
    return ["\n".join(r) for r in records
            if any("/binaries/linux64/CarPlant.so" in f or "/binaries/linux64/IsmcController.so" in f for f in r)]


@pytest.mark.slow
def test_no_memory_error_in_any_fmu_library_under_valgrind(built, gain_fmu, tmp_path):
    """The stress process once under valgrind: no memory error has an FMU's binary on its stack, and no block that
    carcosim's runtime allocated is lost (the FMU states left for fmi2FreeInstance included). With pythonfmu's
    wrapper alone each FMU gave an "Invalid read ... finalizePythonInterpreter" at exit (a block freed by the C++
    static destructors), the defect behind the aborts; this test is the deterministic form of the stress test."""
    valgrind = shutil.which("valgrind")
    assert valgrind, "valgrind is needed (apt-get install valgrind; .ci/run installs it)"
    script = tmp_path / "stress.py"
    script.write_text(STRESS_PROCESS)
    args = [valgrind, "--error-limit=no", "--leak-check=full", "--show-leak-kinds=definite", sys.executable,
            str(script), str(built["CarPlant"]),
            str(built["IsmcController"]), str(gain_fmu), str(built["ssp"]), str(tmp_path / "out")]
    proc = subprocess.run(args, env=dict(os.environ, PYTHONMALLOC="malloc"), capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0 and "done" in proc.stdout, proc.stderr[-3000:]
    assert "ERROR SUMMARY" in proc.stderr  # valgrind really ran
    assert _fmu_library_errors(proc.stderr) == []
    assert "LEAK SUMMARY" in proc.stderr or "no leaks are possible" in proc.stderr
    assert _runtime_leaks(proc.stderr) == []  # the states an instance still held went with it


INTEROP_PROCESS = '''
import sys
tool, ssp = sys.argv[1:3]
if tool == "libcosim":
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(ssp)
    assert ex.simulate_until(50_000_000)
else:
    from ecospy import EcosSimulation

    sim = EcosSimulation(step_size=0.001, ssp_path=ssp)
    sim.init(parameter_set="paper-ismc")
    sim.step_until(0.05)
    sim.terminate()
print("done")
'''


@pytest.mark.slow
@pytest.mark.parametrize("tool", ["libcosim", "ecos"])
def test_libcosim_and_ecos_processes_exit_zero(built, tool, tmp_path):
    pytest.importorskip("libcosimpy" if tool == "libcosim" else "ecospy")
    script = tmp_path / "interop.py"
    script.write_text(INTEROP_PROCESS)
    for _ in range(3):
        # TMPDIR: ecos extracts the .ssp into the temporary directory and leaves it there
        proc = subprocess.run([sys.executable, str(script), tool, str(built["ssp"])],
                              env={**_stress_env(), "TMPDIR": str(tmp_path)},
                              capture_output=True, text=True, timeout=300, cwd=tmp_path)
        assert proc.returncode == 0 and "done" in proc.stdout, proc.stderr[-3000:]


# --- a C host with no Python in the process -----------------------------------------------------------------------

@pytest.fixture(scope="module")
def c_host(tmp_path_factory):
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    assert cc, "a C compiler is needed (the FMUs' build needs one too)"
    exe = tmp_path_factory.mktemp("host") / "fmi2_host"
    proc = subprocess.run([cc, "-O1", "-Wall", "-Wextra", "-Werror", f"-I{FMI_HEADERS}", "-o", str(exe),
                           str(HERE / "data" / "c_host" / "fmi2_host.c"), "-ldl"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return exe


def scrubbed_env(tmp_path):
    """No LD_PRELOAD, no PYTHONHOME/PYTHONPATH, and a PATH on which no python can be found."""
    empty = tmp_path / "empty-path"
    empty.mkdir(exist_ok=True)
    return {"PATH": str(empty), "HOME": str(tmp_path), "LANG": "C"}


def run_c_host(c_host, fmu, tmp_path, steps, h, outputs, sets=(), script=None, wrapper=(), env=None):
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    folder = Path(extract(str(fmu), str(tmp_path / f"{md.modelName}-unzipped")))
    lib = folder / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    args = [*wrapper, str(c_host), str(lib), (folder / "resources").as_uri(), str(steps), repr(h),
            ",".join(str(vr[n]) for n in outputs)] + [f"{vr[n]}={v!r}" for n, v in sets]
    if script:
        args += ["--script", script]
    env = {**scrubbed_env(tmp_path), "FMU_GUID": md.guid, **(env or {})}
    if wrapper:  # the wrapper (valgrind) is found by its path; it needs its own libraries
        env["PATH"] = "/usr/bin:/bin"
    return subprocess.run(args, env=env, capture_output=True, text=True, timeout=600)


def run_fmpy(fmu, unzipdir, steps, h, outputs, sets=()):
    """``fmu`` extracted into ``unzipdir``, stepped ``steps`` times by fmpy: the final ``outputs``."""
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    f = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu), str(unzipdir)),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="fmpy")
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    if sets:
        f.setReal([vr[n] for n, _ in sets], [v for _, v in sets])
    f.enterInitializationMode()
    f.exitInitializationMode()
    for n in range(steps):
        f.doStep(n * h, h)
    values = f.getReal([vr[n] for n in outputs])
    f.terminate()
    f.freeInstance()
    return values


CASES = {
    "CarPlant": ([("u1", 1.0), ("u2", 0.1), ("d_y", 0.05)], ["x", "y", "theta", "phi"]),
    "IsmcController": ([("x", 2.1), ("y", 1.9), ("theta", 0.2), ("phi", 0.01)],
                       ["u1", "u2", "x_r", "y_r", "s1", "s2"]),
}


@pytest.mark.parametrize("model", ["CarPlant", "IsmcController"])
def test_c_host_runs_the_fmu_with_nothing_preloaded_and_matches_fmpy_to_the_bit(fmus, c_host, model, tmp_path):
    sets, outputs = CASES[model]
    proc = run_c_host(c_host, fmus[model], tmp_path, 1000, 1e-3, outputs, sets)
    assert proc.returncode == 0, proc.stderr
    got = [float.fromhex(x) for x in proc.stdout.split()]
    expected = run_fmpy(fmus[model], tmp_path / "fmpy", 1000, 1e-3, outputs, sets)
    assert got == expected  # the same bits
    assert all(math.isfinite(v) for v in got)


def test_c_host_without_the_fmus_python_is_told_which_python_is_needed(built, c_host, tmp_path):
    """Where the Python the FMU was built with is missing, the failure names that Python. Here the runtime is
    compiled for a Python home that does not exist (its libpython is found, its standard library is not, as when a
    Python was removed but its library left behind)."""
    folder = Path(extract(str(built["CarPlant"]), str(tmp_path / "unzipped")))
    lib = folder / "binaries" / "linux64" / "CarPlant.so"
    current = PythonRuntime.current()
    compile_python_runtime(lib, replace(current, home=str(tmp_path / "gone" / "python")))
    args = [str(c_host), str(lib), (folder / "resources").as_uri(), "1", "0.001", "0"]
    guid = read_model_description(str(built["CarPlant"])).guid
    proc = subprocess.run(args, env={**scrubbed_env(tmp_path), "FMU_GUID": guid}, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode != 0
    assert f"runs on Python {current.version} installed at {tmp_path / 'gone' / 'python'}" in proc.stderr
    assert "standard library is missing" in proc.stderr, proc.stderr


def test_binary_names_its_python_and_needs_no_libstdcxx(built, tmp_path):
    for model in ("CarPlant", "IsmcController"):
        folder = Path(extract(str(built[model]), str(tmp_path / model)))
        req = binary_requirements(folder / "binaries" / "linux64" / f"{model}.so")
        libpython = Path(sys.base_prefix) / "lib"
        assert any(n.startswith("libpython3") for n in req["needed"]), req
        assert req["rpath"] and Path(req["rpath"]).samefile(libpython), req
        assert req["glibcxx"] is None and req["glibc"] is not None
        readme = (folder / "documentation" / "readme.md").read_text()
        assert f"glibc >= {req['glibc']}" in readme and "no libstdc++" in readme and sys.base_prefix in readme


# --- metadata that strict importers use ---------------------------------------------------------------------------

def test_initial_unknowns_list_their_real_dependencies(fmus):
    plant = read_model_description(str(fmus["CarPlant"]))
    deps = {u.variable.name: sorted(v.name for v in u.dependencies) for u in plant.initialUnknowns}
    assert deps == {k: sorted(v) for k, v in PLANT_INITIAL_DEPENDENCIES.items()}  # no loop through u1, u2
    ctrl = read_model_description(str(fmus["IsmcController"]))
    expected = sorted(["x", "y", "theta", "phi"] + [n for n, *_ in CONTROLLER_VARIABLES])
    for u in ctrl.initialUnknowns:
        assert sorted(v.name for v in u.dependencies) == expected


@pytest.mark.parametrize("model,table,domains", [("CarPlant", PLANT_VARIABLES, PLANT_DOMAINS),
                                                 ("IsmcController", CONTROLLER_VARIABLES, CONTROLLER_DOMAINS)])
def test_parameter_min_max_are_the_core_domains(fmus, model, table, domains):
    md = read_model_description(str(fmus[model]))
    variables = {v.name: v for v in md.modelVariables}
    for name, kind, *_ in table:
        v = variables[name]
        domain = domains.get(name)
        cast = int if kind == "Integer" else float
        lo = None if v.min is None else cast(v.min)
        hi = None if v.max is None else cast(v.max)
        assert (lo, hi) == ((domain.fmi_min, domain.fmi_max) if domain else (None, None)), name
        if domain is not None:  # the bounds are the extreme values the core accepts
            for bound in (lo, hi):
                if bound is not None:
                    domain.check(name, bound)
            if domain.lo_open:
                with pytest.raises(ValueError):
                    domain.check(name, domain.lo)


def test_ssp_carries_omsimulators_annotation(built):
    from lxml import etree

    with zipfile.ZipFile(built["ssp"]) as z:
        root = etree.fromstring(z.read("SystemStructure.ssd"))
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
          "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"}
    master = root.findall("ssd:System/ssd:Annotations/ssc:Annotation[@type='org.openmodelica']/oms:Annotations/"
                          "oms:SimulationInformation/oms:FixedStepMaster", ns)
    assert len(master) == 1 and float(master[0].get("stepSize")) == 1e-3


def test_runtime_is_carcosims_not_pythonfmus(built):
    for model in FMUS:
        with zipfile.ZipFile(built[model]) as z:
            binary = z.read(f"binaries/linux64/{model}.so")
        assert b"carcosim Python model runtime" in binary
        assert b"finalizePythonInterpreter" not in binary


STANDALONE = textwrap.dedent('''
    import sys
    from fmpy import simulate_fmu
    for path in sys.argv[1:]:
        result = simulate_fmu(path, stop_time=0.05, output_interval=1e-3)
        assert len(result) == 51
    print("done")
''')


@pytest.mark.slow
def test_plain_fmpy_scripts_exit_zero(built, tmp_path):
    script = tmp_path / "plain.py"
    script.write_text(STANDALONE)
    for _ in range(5):
        proc = subprocess.run([sys.executable, str(script), str(built["CarPlant"]), str(built["IsmcController"])],
                              env=_stress_env(), capture_output=True, text=True, timeout=120, cwd=tmp_path)
        assert proc.returncode == 0 and "done" in proc.stdout, proc.stderr[-3000:]
