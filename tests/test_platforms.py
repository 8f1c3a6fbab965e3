"""The native FMUs on other platforms, each binary run, not only built: the win64 DLL (cross-compiled with
mingw-w64) through a mingw-built C host under wine64, an aarch64 build of the FMU's own sources through a C host
under qemu-user. The closed loop paper-ismc gives the bits carcosim's master writes on linux64, and the FMI state
machine's refusals hold there too. .ci/run installs the tools; a machine without them says why it skips."""

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from fmpy import extract, read_model_description

from carcosim.fmu.native import COMPILE_FLAGS, SOURCE_FILES, dll_requirements, mingw_compiler
from carcosim.fmu.runtime import fmi_headers

HERE = Path(__file__).resolve().parent
HOSTS = HERE / "data" / "c_host"
FMPY_HEADERS = Path(__import__("fmpy").__file__).parent / "c-code"
WINE = next((p for p in ("/usr/lib/wine/wine64", shutil.which("wine64") or "") if p and os.access(p, os.X_OK)), None)
AARCH64_CC = shutil.which("aarch64-linux-gnu-gcc")
QEMU = shutil.which("qemu-aarch64")
AARCH64_SYSROOT = Path("/usr/aarch64-linux-gnu")

needs_wine = pytest.mark.skipif(mingw_compiler() is None or WINE is None,
                                reason="needs mingw-w64 and wine64 (apt-get install gcc-mingw-w64-x86-64 wine64)")
needs_qemu = pytest.mark.skipif(AARCH64_CC is None or QEMU is None,
                                reason="needs gcc-aarch64-linux-gnu and qemu-user (apt-get install ...)")


def _fmi2_functions(kinds=("common", "cs")) -> set:
    """The FMI 2.0 functions of the header, common and co-simulation ones (the model-exchange ones left out)."""
    text = (FMPY_HEADERS / "fmi2Functions.h").read_text()
    names = set(re.findall(r"FMI2_Export\s+fmi2\w+TYPE\s+(fmi2\w+);", text))
    me = {"fmi2EnterEventMode", "fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode", "fmi2CompletedIntegratorStep",
          "fmi2SetTime", "fmi2SetContinuousStates", "fmi2GetDerivatives", "fmi2GetEventIndicators",
          "fmi2GetContinuousStates", "fmi2GetNominalsOfContinuousStates"}
    return names - me


def _reference_final(built, tmp_path):
    """carcosim's own run of paper-ismc on the native FMUs (linux64): the final pose and the last u applied."""
    import sys

    from carcosim.io.results import read_results

    out = tmp_path / "carcosim-run"
    proc = subprocess.run([sys.executable, "-m", "carcosim.cli", "run", "paper-ismc", "--ssp",
                           str(built["native"]["ssp"]), "--out", str(out), "--quiet"], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    r = read_results(out)
    return [float(r[c][-1]) for c in ("plant.x", "plant.y", "plant.theta", "plant.phi")] + \
        [float(r[c][-2]) for c in ("controller.u1", "controller.u2")]


def _loop_args(folders, libs):
    """closed_loop's arguments for the extracted native FMUs ``folders`` with the libraries ``libs``."""
    mds = {m: read_model_description(str(folders[m])) for m in folders}
    vr = {m: {v.name: v.valueReference for v in mds[m].modelVariables} for m in mds}
    outs = [v.valueReference for v in mds["IsmcController"].modelVariables if v.causality == "output"]
    pose = ("x", "y", "theta", "phi")
    return [str(libs["CarPlant"]), (folders["CarPlant"] / "resources").as_uri(), mds["CarPlant"].guid,
            str(libs["IsmcController"]), (folders["IsmcController"] / "resources").as_uri(), mds["IsmcController"].guid,
            "20000", "0.001", "20.0", ",".join(str(vr["CarPlant"][n]) for n in pose),
            ",".join(str(vr["IsmcController"][n]) for n in pose),
            f"{vr['IsmcController']['u1']},{vr['IsmcController']['u2']}",
            f"{vr['CarPlant']['u1']},{vr['CarPlant']['u2']}",
            ",".join(map(str, outs))]


def _extract(built, tmp_path):
    return {m: Path(extract(str(built["native"][m]), str(tmp_path / m))) for m in ("CarPlant", "IsmcController")}


# --- Windows ------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def wine_env(tmp_path_factory):
    prefix = tmp_path_factory.mktemp("wineprefix")
    # TMPDIR: the wineserver keeps its socket folder there, and leaves it
    return {**os.environ, "WINEDEBUG": "-all", "WINEPREFIX": str(prefix),
            "TMPDIR": str(tmp_path_factory.mktemp("winetmp"))}


def _mingw_exe(source, dest):
    cc = mingw_compiler()
    proc = subprocess.run([cc, "-O1", "-Wall", "-Wextra", "-Werror", "-D__USE_MINGW_ANSI_STDIO=1", f"-I{FMPY_HEADERS}",
                           f"-I{HOSTS}", "-o", str(dest), str(source)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return dest


@needs_wine
def test_the_win64_dll_exports_the_fmi_functions_and_imports_only_windows(built, tmp_path):
    fmi = _fmi2_functions()
    for model in ("CarPlant", "IsmcController"):
        folder = Path(extract(str(built["native"][model]), str(tmp_path / model)))
        dll = folder / "binaries" / "win64" / f"{model}.dll"
        req = dll_requirements(dll)
        assert set(req["exports"]) == fmi, set(req["exports"]) ^ fmi
        assert set(req["dlls"]) <= {"KERNEL32.dll", "msvcrt.dll", "api-ms-win-crt-runtime-l1-1-0.dll"}, req
        readme = (folder / "documentation" / "readme.md").read_text()
        assert f"imports only Windows' own {', '.join(req['dlls'])}" in readme


@pytest.mark.slow
@needs_wine
def test_the_closed_loop_on_win64_under_wine_gives_the_linux64_bits(built, tmp_path, wine_env):
    folders = _extract(built, tmp_path)
    libs = {m: folders[m] / "binaries" / "win64" / f"{m}.dll" for m in folders}
    exe = _mingw_exe(HOSTS / "closed_loop.c", tmp_path / "closed_loop.exe")
    proc = subprocess.run([WINE, str(exe), *_loop_args(folders, libs)], capture_output=True, text=True,
                          env=wine_env, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert [float.fromhex(v) for v in proc.stdout.split()] == _reference_final(built, tmp_path)


@pytest.mark.slow
@needs_wine
@pytest.mark.parametrize("model", ["CarPlant", "IsmcController"])
def test_the_state_machine_holds_in_the_win64_dll(built, tmp_path, wine_env, model):
    from test_fmi_contract import C_SCRIPTS, _OUTPUTS

    folder = Path(extract(str(built["native"][model]), str(tmp_path / model)))
    md = read_model_description(str(built["native"][model]))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    exe = _mingw_exe(HOSTS / "fmi2_host.c", tmp_path / "fmi2_host.exe")
    for calls, expected in C_SCRIPTS:
        proc = subprocess.run([WINE, str(exe), str(folder / "binaries" / "win64" / f"{model}.dll"),
                               (folder / "resources").as_uri(), "1", "0.001",
                               ",".join(str(vr[n]) for n in _OUTPUTS[model]), f"{vr['L']}=2.0", "--script", calls],
                              capture_output=True, text=True, env={**wine_env, "FMU_GUID": md.guid}, timeout=600)
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert " ".join(proc.stdout.split()[1::2]) == expected, proc.stdout + proc.stderr


# --- aarch64 Linux ----------------------------------------------------------------------------------------------

def _aarch64_library(folder, model, dest):
    """The FMU's own sources/ compiled for aarch64 with the flags of the linux64 build (C99, no fused multiply-add)."""
    proc = subprocess.run([AARCH64_CC, *COMPILE_FLAGS, "-shared", "-I.", f"-I{fmi_headers()}", *SOURCE_FILES,
                           "-o", str(dest), "-lm"],
                          cwd=folder / "sources", capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return dest


@pytest.mark.slow
@needs_qemu
def test_the_closed_loop_on_aarch64_under_qemu_gives_the_linux64_bits(built, tmp_path):
    folders = _extract(built, tmp_path)
    libs = {m: _aarch64_library(folders[m], m, tmp_path / f"{m}-aarch64.so") for m in folders}
    host = tmp_path / "closed_loop-aarch64"
    proc = subprocess.run([AARCH64_CC, "-std=gnu99", "-O1", "-Wall", "-Wextra", "-Werror", f"-I{FMPY_HEADERS}",
                           f"-I{HOSTS}", "-o", str(host), str(HOSTS / "closed_loop.c"), "-ldl"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    proc = subprocess.run([QEMU, "-L", str(AARCH64_SYSROOT), str(host), *_loop_args(folders, libs)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert [float.fromhex(v) for v in proc.stdout.split()] == _reference_final(built, tmp_path)


@pytest.mark.slow
@needs_qemu
@pytest.mark.parametrize("model", ["CarPlant", "IsmcController"])
def test_the_state_machine_holds_on_aarch64(built, tmp_path, model):
    from test_fmi_contract import C_SCRIPTS, _OUTPUTS

    folder = Path(extract(str(built["native"][model]), str(tmp_path / model)))
    lib = _aarch64_library(folder, model, tmp_path / f"{model}.so")
    md = read_model_description(str(built["native"][model]))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    host = tmp_path / "fmi2_host-aarch64"
    proc = subprocess.run([AARCH64_CC, "-std=gnu99", "-O1", "-Wall", "-Wextra", "-Werror", f"-I{FMPY_HEADERS}",
                           f"-I{HOSTS}", "-o", str(host), str(HOSTS / "fmi2_host.c"), "-ldl"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    for calls, expected in C_SCRIPTS:
        proc = subprocess.run([QEMU, "-L", str(AARCH64_SYSROOT), str(host), str(lib), (folder / "resources").as_uri(),
                               "1", "0.001", ",".join(str(vr[n]) for n in _OUTPUTS[model]), f"{vr['L']}=2.0",
                               "--script", calls], capture_output=True, text=True, timeout=600,
                              env={"FMU_GUID": md.guid, "PATH": "/usr/bin:/bin"})
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert " ".join(proc.stdout.split()[1::2]) == expected, proc.stdout + proc.stderr
