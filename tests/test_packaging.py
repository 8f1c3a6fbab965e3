"""The wheel carries everything build, demo and validate need: installed into a fresh venv outside the checkout,
the README's CI recipe runs (build the FMUs, validate them, run a scenario, check the result)."""

import os
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_the_wheel_builds_validates_and_runs_outside_the_checkout(tmp_path):
    dist = tmp_path / "dist"
    wheel = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(dist), str(ROOT)],
                           capture_output=True, text=True, timeout=600)
    assert wheel.returncode == 0, wheel.stderr[-3000:]
    (whl,) = dist.glob("carcosim-*.whl")
    names = zipfile.ZipFile(whl).namelist()
    assert "carcosim/fmu_src/python_runtime/fmi2_python.c" in names
    assert "carcosim/fmu_src/car_plant/CarPlant.py" in names and "carcosim/fmu_src/ismc_controller/readme.md" in names
    assert {"carcosim/fmu_src/native/carcosim_core.h", "carcosim/fmu_src/native/ismc_controller/model.h",
            "carcosim/fmu_src/native/car_plant/model.c"} <= set(names)
    # the C kernel, built, with the sources its staleness check hashes (cosim/kernel.py's SOURCES)
    assert {f"carcosim/cosim/{n}" for n in ("_steploop.c", "_rowformat.c", "_rowformat_tables.h")} <= set(names)
    assert any(n.startswith("carcosim/cosim/_steploop.") and n.endswith(".so") for n in names)
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    install = subprocess.run([str(py), "-m", "pip", "install", "-q", str(whl)], capture_output=True, text=True,
                             timeout=900)
    assert install.returncode == 0, install.stderr[-3000:]
    work = tmp_path / "elsewhere"  # no checkout here: the FMU sources must come from the installed package
    work.mkdir()
    carcosim = str(env_dir / "bin" / "carcosim")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    steps = [[carcosim, "--version"], [carcosim, "build", "--native", "--out", "b"],
             [carcosim, "validate", "b/CarPlant.fmu", "b/IsmcController.fmu", "b/CarIsmc.ssp"],
             [carcosim, "validate", "b/native/CarIsmc.ssp"],
             [carcosim, "run", "paper-ismc", "--ssp", "b/CarIsmc.ssp", "--stop", "2", "--out", "result", "--quiet"],
             [carcosim, "check", "result"]]
    for cmd in steps:
        proc = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, (cmd, proc.stdout[-2000:], proc.stderr[-2000:])
        if cmd[1] == "run":  # the installed kernel is the one its sources say (not stale, not missing)
            assert "step loop in C" in proc.stdout and "RuntimeWarning" not in proc.stderr, proc.stdout + proc.stderr
