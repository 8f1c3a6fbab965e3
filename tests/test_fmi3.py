"""The FMI 3.0 co-simulation FMUs of both flavours: the native ones (build/native/fmi3/) and the pythonfmu ones
(build/fmi3/), each the FMI 3.0 layer over the same FMU contract as its FMI 2.0 twin. The model description generated
from the same tables, every binary run (x86_64-linux here; the native ones also x86_64-windows under wine64 and
aarch64-linux under qemu-user), the bits of the FMI 2.0 FMUs, carcosim's master running them in both engines and
couplings, fmpy and carcosim validating them, the FMI 3.0 calls checked as FMI 3.0 says, and a reproducible build."""

import ctypes
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave, fmi3LogMessageCallback
from fmpy.validation import validate_fmu

from carcosim.cosim import RunSettings, run_scenario
from carcosim.errors import SimulationError
from carcosim.fmu.native import aarch64_compiler, build_native_fmus3, dll_requirements, mingw_compiler
from carcosim.fmu.validate import check_fmu
from carcosim.scenarios import BUILTIN, apply_overrides
from carcosim.ssp.validate import check_ssp

from test_platforms import (AARCH64_SYSROOT, HOSTS, QEMU, WINE, _loop_args, _reference_final, needs_qemu, needs_wine,
                            wine_env)  # noqa: F401  (wine_env is a fixture)

HERE = Path(__file__).resolve().parent
FMI3_HEADERS = HERE.parent / "fmu_src" / "fmi3_headers"
MODELS = ("CarPlant", "IsmcController")
PLATFORMS = {"x86_64-linux": ".so", "x86_64-windows": ".dll", "aarch64-linux": ".so"}


def _fmi3(built):
    return built["native"]["fmi3"]


@pytest.fixture(params=["native", "python"])
def fmi3(request, built):
    """The FMI 3.0 FMUs and .ssp of one flavour, native (``build/native/fmi3``) or pythonfmu (``build/fmi3``): a test
    that takes this fixture runs on both, and asserts the same of each."""
    return built["native"]["fmi3"] if request.param == "native" else built["fmi3"]


def _twin2(built, fmi3):
    """The FMI 2.0 FMUs of the flavour of ``fmi3``."""
    return built["native"] if fmi3 == built["native"]["fmi3"] else built


def _header_functions() -> set:
    text = (FMI3_HEADERS / "fmi3Functions.h").read_text()
    return set(re.findall(r"FMI3_Export\s+fmi3\w+TYPE\s+(fmi3\w+);", text))


# --- what the build writes ------------------------------------------------------------------------------------------

def test_the_fmi3_fmus_carry_three_platforms_sources_and_a_build_description(built):
    for model in MODELS:
        with zipfile.ZipFile(_fmi3(built)[model]) as z:
            names = set(z.namelist())
            build_description = z.read("sources/buildDescription.xml").decode()
        # each platform whose compiler this machine has (.ci/run installs them all)
        present = {"x86_64-linux": True, "x86_64-windows": mingw_compiler() is not None,
                   "aarch64-linux": aarch64_compiler() is not None}
        carried = {n.split("/")[1] for n in names if n.startswith("binaries/")}
        assert carried == {p for p, there in present.items() if there}, carried
        for platform in carried:
            assert f"binaries/{platform}/{model}{PLATFORMS[platform]}" in names, (model, platform)
        listed = re.findall(r'<SourceFile name="([^"]+)"/>', build_description)
        assert listed == ["carcosim_core.c", "cc_core.c", "native_model.c", "model.c", "fmi3_layer.c"]
        assert all(f"sources/{n}" in names for n in listed)
        assert f'modelIdentifier="{model}"' in build_description


def test_the_fmi3_model_description_declares_what_the_fmi2_one_does(built, fmi3):
    """Every variable with its value reference, causality, variability, unit, start and bounds, typed as FMI 3.0
    types it; the ModelStructure's dependencies the same variables; time the one independent variable."""
    types = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
    for model in MODELS:
        md2 = read_model_description(str(_twin2(built, fmi3)[model]))
        md3 = read_model_description(str(fmi3[model]))
        assert md3.fmiVersion == "3.0" and md3.coSimulation.modelIdentifier == model
        v3 = {v.name: v for v in md3.modelVariables}
        independent = [v for v in md3.modelVariables if v.causality == "independent"]
        assert [(v.name, v.type, v.unit) for v in independent] == [("time", "Float64", "s")]
        assert independent[0].valueReference == len(md2.modelVariables)
        for v in md2.modelVariables:
            w = v3[v.name]
            assert (w.type, w.valueReference, w.causality, w.variability, w.unit, w.start, w.min, w.max) == \
                (types[v.type], v.valueReference, v.causality, v.variability, v.unit, v.start, v.min, v.max), v.name
        deps2 = {u.variable.name: sorted(d.name for d in u.dependencies or []) for u in md2.outputs}
        deps3 = {u.variable.name: sorted(d.name for d in u.dependencies or []) for u in md3.outputs}
        assert deps3 == deps2 and deps2
        assert len(md3.initialUnknowns) == len(md2.initialUnknowns)


def test_fmpy_and_carcosim_validate_the_fmi3_fmus_and_their_ssp(built, fmi3):
    for model in MODELS:
        assert validate_fmu(str(fmi3[model])) == []
        failed = [c for c in check_fmu(fmi3[model]) if not c["pass"]]
        assert not failed, failed
    failed = [c for c in check_ssp(fmi3["ssp"]) if not c["pass"]]
    assert not failed, failed


@pytest.mark.slow
def test_the_fmi3_build_is_reproducible(built, tmp_path):
    again = build_native_fmus3(tmp_path)
    for model, path in again.items():
        assert path.read_bytes() == _fmi3(built)[model].read_bytes(), model


# --- carcosim's master ----------------------------------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_carcosim_run_through_the_fmi3_ssp_writes_the_fmi2_bytes(built, fmi3, tmp_path, coupling):
    outs = {}
    for flavour, ssp in (("fmi2", built["native"]["ssp"]), ("fmi3", fmi3["ssp"])):
        outs[flavour] = tmp_path / flavour
        proc = subprocess.run([sys.executable, "-m", "carcosim.cli", "run", "paper-ismc", "--ssp", str(ssp),
                               "--coupling", coupling, "--out", str(outs[flavour]), "--quiet"],
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
    a, b = ((outs[f] / "results.csv").read_bytes() for f in ("fmi2", "fmi3"))
    assert a == b and a.count(b"\n") == 20002


@pytest.mark.parametrize("engine", ["c", "python"])
def test_both_engines_drive_the_fmi3_fmus_to_the_fmi2_bits(built, fmi3, engine):
    sc = BUILTIN["paper-vc"].with_settings(stop=2.0)
    runs = {f: run_scenario(sc, ssp, None, RunSettings(engine=engine))
            for f, ssp in (("fmi2", built["native"]["ssp"]), ("fmi3", fmi3["ssp"]))}
    assert runs["fmi3"].engine == engine
    for name, col in runs["fmi2"].columns.items():
        assert np.array_equal(col, runs["fmi3"].columns[name]), name


def test_a_timed_fmi3_run_names_the_fmi3_calls(built, fmi3):
    res = run_scenario(BUILTIN["paper-ismc"].with_settings(stop=0.1), fmi3["ssp"], None,
                       RunSettings(timed=True))
    assert {c for _i, c in res.call_times} == {"fmi3SetFloat64", "fmi3GetFloat64", "fmi3DoStep"}
    assert res.call_times[("plant", "fmi3DoStep")][1] == 100


@pytest.mark.parametrize("engine", ["c", "python"])
def test_a_refused_fmi3_step_stops_the_run_naming_fmi3DoStep(built, fmi3, engine):
    sc = apply_overrides(BUILTIN["paper-ismc"], [("plant", "a1", 1e250), ("plant", "f1", 1.0)])
    with pytest.raises(SimulationError) as err:
        run_scenario(sc.with_settings(stop=1.0), fmi3["ssp"], None, RunSettings(engine=engine))
    assert err.value.call in ("fmi3DoStep", "fmi3GetFloat64"), err.value
    assert "fmi2" not in str(err.value), err.value


# --- fmpy alone -----------------------------------------------------------------------------------------------------

BARE = '''
import importlib.util, sys
sys.path.append(sys.argv[2])  # site-packages, without its .pth files: fmpy and numpy, not carcosim's editable hook
if importlib.util.find_spec("carcosim") is not None:
    raise SystemExit("carcosim is importable")
from fmpy import simulate_fmu
r = simulate_fmu(sys.argv[1], stop_time=2.0, output_interval=1e-3, step_size=1e-3)
for row in r:
    print(" ".join(float(x).hex() for x in row))
'''


def test_fmpy_simulates_the_fmi3_fmus_in_a_python_without_carcosim_with_the_fmi2_bits(built, tmp_path):
    site = str(Path(np.__file__).resolve().parents[1])
    script = tmp_path / "bare.py"
    script.write_text(BARE)
    lines = {}
    for flavour, fmus in (("fmi2", built["native"]), ("fmi3", _fmi3(built)), ("python fmi3", built["fmi3"])):
        for model in MODELS:
            proc = subprocess.run([sys.executable, "-S", "-I", str(script), str(fmus[model]), site],
                                  capture_output=True, text=True, timeout=300, cwd=tmp_path)
            assert proc.returncode == 0, proc.stderr[-2000:]
            lines[flavour, model] = proc.stdout.splitlines()
    for model in MODELS:
        assert len(lines["fmi3", model]) == 2001
        assert lines["fmi3", model] == lines["fmi2", model], model
        assert lines["python fmi3", model] == lines["fmi2", model], model


# --- the FMI 3.0 calls ----------------------------------------------------------------------------------------------

class Fmu3:
    """One instance of a native FMI 3.0 FMU through fmpy's FMI 3.0 API, its messages kept."""

    def __init__(self, path, tmp_path, **instantiate):
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.log = []
        self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=extract(str(path), str(tmp_path / path.stem)),
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="x")
        self._cb = fmi3LogMessageCallback(lambda env, status, cat, msg: self.log.append((status, msg.decode())))
        self.fmu.instantiate(logMessage=self._cb, **instantiate)

    def raw(self, name, *args):
        fn = getattr(self.fmu.dll, name)
        fn.restype = ctypes.c_int
        return fn(ctypes.c_void_p(self.fmu.component), *args)

    def vrs(self, *names):
        return (ctypes.c_uint32 * len(names))(*[self.vr[n] for n in names])

    def last(self):
        return self.log[-1][1] if self.log else ""


def test_the_fmi3_layer_checks_types_counts_and_states_in_fmi3_words(built, fmi3, tmp_path):
    p = Fmu3(fmi3["CarPlant"], tmp_path)
    values = (ctypes.c_double * 2)()
    # a get before initialization: the state machine's refusal, naming the FMI 3.0 call and state
    assert p.raw("fmi3GetFloat64", p.vrs("x"), 1, values, 1) == 3
    assert p.last().startswith("fmi3GetFloat64: not allowed in state 'instantiated' (FMI 3.0 allows it in:"), p.log
    assert "fmi2" not in p.last() and "step mode" in p.last() and "step complete" not in p.last()
    # the wrong type, the wrong count, a type this FMU has none of
    ints = (ctypes.c_int32 * 1)()
    assert p.raw("fmi3SetInt32", p.vrs("L"), 1, ints, 1) == 3
    assert p.last() == f"fmi3SetInt32: L (value reference {p.vr['L']}) is a Float64 variable, not an Int32 one"
    assert p.raw("fmi3SetFloat64", p.vrs("L"), 1, values, 2) == 3
    assert "nValues = 2" in p.last()
    assert p.raw("fmi3GetUInt8", p.vrs("L"), 1, (ctypes.c_uint8 * 1)(), 1) == 3
    assert "is a Float64 variable, not an UInt8 one (this FMU has no UInt8 variables)" in p.last()
    # a parameter out of its domain: the inner layer's refusal, in the FMI 3.0 call's name
    values[0] = 0.0
    assert p.raw("fmi3SetFloat64", p.vrs("L"), 1, values, 1) == 3
    assert p.last().startswith("fmi3SetFloat64: invalid parameter L = 0.0"), p.last()
    # booleans are one byte in FMI 3.0
    flags = (ctypes.c_bool * 2)(True, False)
    assert p.raw("fmi3SetBoolean", p.vrs("perturbation", "on1"), 2, flags, 2) == 0
    p.fmu.enterInitializationMode(startTime=0.0, stopTime=1.0)
    got = (ctypes.c_bool * 2)()
    assert p.raw("fmi3GetBoolean", p.vrs("perturbation", "on1"), 2, got, 2) == 0
    assert list(got) == [True, False]
    p.fmu.exitInitializationMode()
    # time is the independent variable: read, never set
    t = (ctypes.c_double * 2)()
    assert p.raw("fmi3GetFloat64", (ctypes.c_uint32 * 2)(p.vr["time"], p.vr["x"]), 2, t, 2) == 0
    assert t[0] == 0.0 and t[1] == p.fmu.getFloat64([p.vr["x"]])[0]
    assert p.raw("fmi3SetFloat64", p.vrs("time"), 1, t, 1) == 3 and "independent variable" in p.last()
    # a step reports where it got; a step from the wrong time is refused and makes no progress
    assert p.fmu.doStep(0.0, 0.01) == (False, False, False, 0.01)
    with pytest.raises(FMICallException):
        p.fmu.doStep(0.5, 0.01)
    assert p.last().startswith("fmi3DoStep: currentCommunicationPoint = 0.5"), p.last()
    assert p.fmu.getFloat64([p.vr["time"]]) == [0.01]
    # FMI 3.0 offers what this FMU has not: refused by name
    assert p.raw("fmi3EnterEventMode") == 3 and "hasEventMode = false" in p.last()
    assert p.raw("fmi3EnterConfigurationMode") == 3 and "structural parameters" in p.last()
    p.fmu.terminate()
    p.fmu.freeInstance()


def test_fmi3_states_round_trip_through_serialization(built, fmi3, tmp_path):
    p = Fmu3(fmi3["CarPlant"], tmp_path)
    p.fmu.setFloat64([p.vr["u1"], p.vr["u2"]], [1.0, 0.2])
    p.fmu.enterInitializationMode(startTime=0.0)
    p.fmu.exitInitializationMode()
    for k in range(10):
        p.fmu.doStep(k * 0.01, 0.01)
    state = p.fmu.getFMUState()
    blob = p.fmu.serializeFMUState(state)
    pose = p.fmu.getFloat64([p.vr[n] for n in ("x", "y", "theta", "phi")])
    then = p.fmu.getFloat64([p.vr["time"]])
    for k in range(10, 20):
        p.fmu.doStep(k * 0.01, 0.01)
    assert p.fmu.getFloat64([p.vr["x"]]) != pose[:1]
    restored = p.fmu.deserializeFMUState(blob)
    p.fmu.setFMUState(restored)
    assert p.fmu.getFloat64([p.vr[n] for n in ("x", "y", "theta", "phi")]) == pose
    assert p.fmu.getFloat64([p.vr["time"]]) == then and abs(then[0] - 0.1) < 1e-12
    # a doctored blob is refused
    bad = bytes(blob[:8]) + b"\xff" * (len(blob) - 8)
    with pytest.raises(FMICallException):
        p.fmu.deserializeFMUState(bad)
    p.fmu.freeFMUState(state)
    p.fmu.freeFMUState(restored)
    p.fmu.terminate()
    p.fmu.freeInstance()


def test_an_fmi3_instance_refuses_what_it_does_not_offer_at_instantiation(built, fmi3, tmp_path):
    with pytest.raises(Exception, match="Failed to instantiate"):
        Fmu3(fmi3["CarPlant"], tmp_path, eventModeUsed=True)
    md = read_model_description(str(fmi3["CarPlant"]))
    slave = FMU3Slave(guid="{not-this-one}", unzipDirectory=extract(str(fmi3["CarPlant"]),
                                                                     str(tmp_path / "other")),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="x")
    log = []
    callback = fmi3LogMessageCallback(lambda env, status, cat, msg: log.append(msg.decode()))
    with pytest.raises(Exception, match="Failed to instantiate"):
        slave.instantiate(logMessage=callback)
    assert log and log[-1].startswith("fmi3InstantiateCoSimulation: the GUID {not-this-one} is not this FMU's"), log


# --- every platform's binary ----------------------------------------------------------------------------------------

def _extract3(fmus, tmp_path):
    """The FMI 3.0 FMUs ``fmus`` (``{model: path}``) extracted into ``tmp_path``."""
    return {m: Path(extract(str(fmus[m]), str(tmp_path / f"{m}3"))) for m in MODELS}


def _loop3_args(folders, platform):
    args = _loop_args(folders, {m: folders[m] / "binaries" / platform / f"{m}{PLATFORMS[platform]}" for m in MODELS})
    for i in (1, 4):  # FMI 3.0 passes the resources as a path, not a URI
        args[i] = str(Path(args[i - 1]).parents[2] / "resources") + "/"
    return args


def _host(cc, dest, *extra):
    proc = subprocess.run([cc, "-std=gnu99", "-O1", "-Wall", "-Wextra", "-Werror", f"-I{FMI3_HEADERS}", f"-I{HOSTS}",
                           "-o", str(dest), str(HOSTS / "closed_loop3.c"), *extra], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return dest


@pytest.mark.slow
def test_the_closed_loop_in_a_c_host_on_x86_64_linux_gives_carcosims_bits(built, fmi3, tmp_path):
    folders = _extract3(fmi3, tmp_path)
    host = _host("cc", tmp_path / "closed_loop3", "-ldl")
    # a C host with a scrubbed environment (no PYTHONHOME, PYTHONPATH, LD_*): the pythonfmu flavour's runtime starts
    # the Python it was built for by itself
    proc = subprocess.run([str(host), *_loop3_args(folders, "x86_64-linux")], capture_output=True, text=True,
                          timeout=600, env={"PATH": "/usr/bin:/bin"})
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert [float.fromhex(v) for v in proc.stdout.split()] == _reference_final(built, tmp_path)


@needs_wine
def test_the_fmi3_dll_exports_the_fmi3_functions_and_imports_only_windows(built, tmp_path):
    for model, folder in _extract3(_fmi3(built), tmp_path).items():
        req = dll_requirements(folder / "binaries" / "x86_64-windows" / f"{model}.dll")
        assert set(req["exports"]) == _header_functions(), set(req["exports"]) ^ _header_functions()
        assert set(req["dlls"]) <= {"KERNEL32.dll", "msvcrt.dll", "api-ms-win-crt-runtime-l1-1-0.dll"}, req


def test_the_fmi3_linux_library_exports_the_fmi3_functions(built, fmi3, tmp_path):
    for model, folder in _extract3(fmi3, tmp_path).items():
        out = subprocess.run(["nm", "-D", "--defined-only", str(folder / "binaries" / "x86_64-linux" / f"{model}.so")],
                             capture_output=True, text=True, check=True).stdout
        exported = {line.split()[-1] for line in out.splitlines()}
        assert exported - {"carcosim_runtime_info"} == _header_functions(), exported ^ _header_functions()


@pytest.mark.slow
@needs_wine
def test_the_fmi3_closed_loop_on_x86_64_windows_under_wine_gives_the_linux_bits(built, tmp_path, wine_env):  # noqa: F811
    folders = _extract3(_fmi3(built), tmp_path)
    exe = _host(mingw_compiler(), tmp_path / "closed_loop3.exe", "-D__USE_MINGW_ANSI_STDIO=1")
    proc = subprocess.run([WINE, str(exe), *_loop3_args(folders, "x86_64-windows")], capture_output=True, text=True,
                          env=wine_env, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert [float.fromhex(v) for v in proc.stdout.split()] == _reference_final(built, tmp_path)


@pytest.mark.slow
@needs_qemu
def test_the_fmi3_closed_loop_on_aarch64_linux_under_qemu_gives_the_linux_bits(built, tmp_path):
    from test_platforms import AARCH64_CC

    folders = _extract3(_fmi3(built), tmp_path)
    host = _host(AARCH64_CC, tmp_path / "closed_loop3-aarch64", "-ldl")
    proc = subprocess.run([QEMU, "-L", str(AARCH64_SYSROOT), str(host), *_loop3_args(folders, "aarch64-linux")],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert [float.fromhex(v) for v in proc.stdout.split()] == _reference_final(built, tmp_path)


@pytest.mark.slow
def test_the_fmi3_closed_loop_is_clean_under_valgrind(built, tmp_path):
    """2 000 steps of the closed loop through the FMI 3.0 layer: no invalid access, nothing leaked."""
    import shutil

    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.fail("valgrind is not installed (.ci/run installs it)")
    folders = _extract3(_fmi3(built), tmp_path)
    host = _host("cc", tmp_path / "closed_loop3", "-ldl")
    args = _loop3_args(folders, "x86_64-linux")
    args[6] = "2000"
    proc = subprocess.run([valgrind, "--error-exitcode=99", "--leak-check=full",
                           "--errors-for-leak-kinds=definite,indirect", "-q", str(host), *args],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert len(proc.stdout.split()) == 6


# the FMI 3.0 counterparts of test_fmi_contract.C_SCRIPTS (0 OK, 3 error; "instantiate" prints 0 when an instance
# was made): a step before initialization ends, calls in the wrong mode, a step from the wrong time or of negative
# size, the fixed parameter L set after initialization, an unknown value reference, a step after fmi3Terminate,
# fmi3Reset and a second life; states left to fmi3FreeInstance, a state freed twice, an instance freed twice
FMI3_SCRIPTS = [
    ("instantiate,step,get,exit,terminate,enter,step,step,free", "0 3 3 3 3 0 3 3 0"),
    ("instantiate,enter,exit,step,back_step,negative_step,step,set_param,set_bad_vr,get,free",
     "0 0 0 0 3 3 0 3 3 0 0"),
    ("instantiate,enter,exit,step,terminate,step,terminate,reset,enter,exit,step,free", "0 0 0 0 0 3 3 0 0 0 0 0"),
    ("instantiate,enter,exit,keep_states,state_free_again,step,free,free_again", "0 0 0 0 3 0 0 0"),
]


def _script_runs(fmus, tmp_path, platform, host, wrapper=(), env=None, models=MODELS):
    from test_fmi_contract import _OUTPUTS

    for model, folder in _extract3(fmus, tmp_path).items():
        if model not in models:
            continue
        md = read_model_description(str(folder))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        lib = folder / "binaries" / platform / f"{model}{PLATFORMS[platform]}"
        for calls, expected in FMI3_SCRIPTS:
            proc = subprocess.run([*wrapper, str(host), str(lib), str(folder / "resources") + "/", "0.001",
                                   ",".join(str(vr[n]) for n in _OUTPUTS[model]), f"{vr['L']}=2.0", calls],
                                  capture_output=True, text=True, timeout=600,
                                  env={**(env or {"PATH": "/usr/bin:/bin"}), "FMU_TOKEN": md.guid})
            assert proc.returncode == 0, proc.stderr[-2000:]
            assert " ".join(proc.stdout.split()[1::2]) == expected, (model, calls, proc.stdout + proc.stderr)
            assert "fmi2" not in proc.stderr, proc.stderr  # the messages name FMI 3.0's calls


def _script_host(cc, dest, *extra):
    proc = subprocess.run([cc, "-std=gnu99", "-O1", "-Wall", "-Wextra", "-Werror", f"-I{FMI3_HEADERS}", f"-I{HOSTS}",
                           "-o", str(dest), str(HOSTS / "fmi3_host.c"), *extra], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return dest


def test_the_fmi3_state_machine_holds_on_x86_64_linux(built, fmi3, tmp_path):
    _script_runs(fmi3, tmp_path, "x86_64-linux", _script_host("cc", tmp_path / "fmi3_host", "-ldl"))


@pytest.mark.slow
def test_the_fmi3_misuses_are_clean_under_valgrind(built, fmi3, tmp_path):
    import shutil

    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.fail("valgrind is not installed (.ci/run installs it)")
    # the pythonfmu flavour: one model (its C, the core, the Python implementation and the FMI 3.0 layer, is the
    # same for both; only the slave's Python differs): an interpreter under valgrind takes 6 s a script
    models = MODELS if fmi3 == built["native"]["fmi3"] else ("IsmcController",)
    _script_runs(fmi3, tmp_path, "x86_64-linux", _script_host("cc", tmp_path / "fmi3_host", "-ldl"),
                 wrapper=(valgrind, "--error-exitcode=99", "--leak-check=full",
                          "--errors-for-leak-kinds=definite,indirect", "-q"), models=models)


@pytest.mark.slow
@needs_wine
def test_the_fmi3_state_machine_holds_on_x86_64_windows_under_wine(built, tmp_path, wine_env):  # noqa: F811
    host = _script_host(mingw_compiler(), tmp_path / "fmi3_host.exe", "-D__USE_MINGW_ANSI_STDIO=1")
    _script_runs(_fmi3(built), tmp_path, "x86_64-windows", host, wrapper=(WINE,), env=wine_env)


@pytest.mark.slow
@needs_qemu
def test_the_fmi3_state_machine_holds_on_aarch64_linux_under_qemu(built, tmp_path):
    from test_platforms import AARCH64_CC

    host = _script_host(AARCH64_CC, tmp_path / "fmi3_host-aarch64", "-ldl")
    _script_runs(_fmi3(built), tmp_path, "aarch64-linux", host, wrapper=(QEMU, "-L", str(AARCH64_SYSROOT)))


@pytest.mark.parametrize("engine", ["c", "python"])
def test_an_fmi3_fmu_that_asks_to_terminate_stops_the_run_in_both_engines(tmp_path, engine):
    """An FMU carcosim did not write sets terminateSimulation from its 5th step on: the run stops there, naming
    fmi3DoStep and the request, in the C kernel as in the Python loop (no later step is made)."""
    import foreign_fmus

    from carcosim.cosim import Execution
    from carcosim.ssp import read_system

    fmu = foreign_fmus.build(tmp_path, "Ends", fmi=3, defines=("TERMINATE_AFTER=5",),
                             edit=foreign_fmus.outputs_on_states_only)
    system = read_system(foreign_fmus.ssp(tmp_path, "ends", fmu))
    try:
        with pytest.raises(SimulationError) as err:
            Execution(system, engine=engine).run({}, 0.0, 1e-3, 50)
    finally:
        system.close()
    assert err.value.call == "fmi3DoStep" and "terminateSimulation" in str(err.value), err.value
    assert abs(err.value.time - 4e-3) < 1e-12, err.value.time  # the 5th step, from t = 4 ms


# --- one contract: the pythonfmu flavour's FMI 3.0 FMUs answer as the native ones -------------------------------

def _f64(*values):
    return (ctypes.c_double * len(values))(*values)


FMI3_ACTIONS = {  # FMI 3.0 calls on a fresh CarPlant or IsmcController instance: (model, action(Fmu3) -> statuses)
    "L = 0": ("CarPlant", lambda p: [p.raw("fmi3SetFloat64", p.vrs("L"), 1, _f64(0.0), 1)]),
    "x0 = nan": ("CarPlant", lambda p: [p.raw("fmi3SetFloat64", p.vrs("x0"), 1, _f64(float("nan")), 1)]),
    "substeps = 0": ("CarPlant", lambda p: [p.raw("fmi3SetInt32", p.vrs("substeps"), 1, (ctypes.c_int32 * 1)(0), 1)]),
    "remedy = 4": ("IsmcController", lambda p: [p.raw("fmi3SetInt32", p.vrs("remedy"), 1, (ctypes.c_int32 * 1)(4),
                                                      1)]),
    "k3 not Hurwitz": ("IsmcController", lambda p: [p.raw("fmi3SetFloat64", p.vrs("k3"), 1, _f64(1e4), 1),
                                                    p.raw("fmi3EnterInitializationMode", False, ctypes.c_double(0.0),
                                                          ctypes.c_double(0.0), False, ctypes.c_double(0.0))]),
    "a step before initialization": ("IsmcController", lambda p: [p.raw(
        "fmi3DoStep", ctypes.c_double(0.0), ctypes.c_double(1e-3), True, ctypes.byref(ctypes.c_bool()),
        ctypes.byref(ctypes.c_bool()), ctypes.byref(ctypes.c_bool()), ctypes.byref(ctypes.c_double()))]),
    "a nan pose, then a step": ("IsmcController", lambda p: [
        p.raw("fmi3EnterInitializationMode", False, ctypes.c_double(0.0), ctypes.c_double(0.0), False,
              ctypes.c_double(0.0)),
        p.raw("fmi3ExitInitializationMode"), p.raw("fmi3SetFloat64", p.vrs("x"), 1, _f64(float("nan")), 1),
        p.raw("fmi3GetFloat64", p.vrs("u1"), 1, _f64(0.0), 1),
        p.raw("fmi3DoStep", ctypes.c_double(0.0), ctypes.c_double(1e-3), True, ctypes.byref(ctypes.c_bool()),
              ctypes.byref(ctypes.c_bool()), ctypes.byref(ctypes.c_bool()), ctypes.byref(ctypes.c_double()))]),
    "a fixed parameter after initialization": ("CarPlant", lambda p: [
        p.raw("fmi3EnterInitializationMode", False, ctypes.c_double(0.0), ctypes.c_double(0.0), False,
              ctypes.c_double(0.0)),
        p.raw("fmi3ExitInitializationMode"), p.raw("fmi3SetFloat64", p.vrs("L"), 1, _f64(2.0), 1)]),
    "a Float64 read as Int32": ("CarPlant", lambda p: [p.raw("fmi3GetInt32", p.vrs("x"), 1,
                                                             (ctypes.c_int32 * 1)(), 1)]),
    "bytes that are no state": ("CarPlant", lambda p: [p.raw(
        "fmi3DeserializeFMUState", (ctypes.c_ubyte * 44).from_buffer_copy(b"CCS1" + bytes(40)), ctypes.c_size_t(44),
        ctypes.byref(ctypes.c_void_p()))]),
}


@pytest.mark.parametrize("case", list(FMI3_ACTIONS))
def test_each_fmi3_refusal_gives_the_same_status_and_message_in_both_flavours(built, tmp_path, case):
    """The pythonfmu flavour's FMI 3.0 FMU is the Python implementation under the same FMI 3.0 layer: every refusal
    the same status and the same message as the native FMI 3.0 FMU's, in FMI 3.0's words."""
    model, action = FMI3_ACTIONS[case]
    said = {}
    for flavour, fmus in (("native", _fmi3(built)), ("python", built["fmi3"])):
        p = Fmu3(fmus[model], tmp_path / flavour)
        try:
            statuses = action(p)
        finally:
            p.fmu.freeInstance()
        said[flavour] = (statuses, [m for st, m in p.log if st > 0])
    assert said["python"] == said["native"], said
    statuses, messages = said["native"]
    assert statuses[-1] in (2, 3) and messages, said  # discard or error, never fatal; and said so
    assert not [m for m in messages if "fmi2" in m or "FMI 2.0" in m], messages
