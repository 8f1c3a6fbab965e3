"""The wheel carries everything build, demo and validate need: installed into a fresh venv outside the checkout,
the README's CI recipes run (build the FMUs, validate them, run a scenario, check the result): the commands of its
GitHub Actions and GitLab snippets, as written, and the pre-commit hook this repository defines."""

import os
import re
import shutil
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest
import yaml
from xml.etree import ElementTree as ET

from carcosim.cosim import kernel

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_the_wheel_builds_validates_and_runs_outside_the_checkout(tmp_path):
    dist = tmp_path / "dist"
    wheel = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(dist), str(ROOT)],
                           capture_output=True, text=True, timeout=600)
    assert wheel.returncode == 0, wheel.stderr[-3000:]
    (whl,) = dist.glob("carcosim-*.whl")
    names = zipfile.ZipFile(whl).namelist()
    assert {"carcosim/fmu_src/python_runtime/python_model.c", "carcosim/fmu_src/contract/cc_core.c",
            "carcosim/fmu_src/contract/fmi2_layer.c", "carcosim/fmu_src/contract/fmi3_layer.c"} <= set(names)
    assert "carcosim/fmu_src/car_plant/CarPlant.py" in names and "carcosim/fmu_src/ismc_controller/readme.md" in names
    assert {"carcosim/fmu_src/native/carcosim_core.h", "carcosim/fmu_src/native/ismc_controller/model.h",
            "carcosim/fmu_src/native/car_plant/model.c"} <= set(names)
    # the C kernel, built, with the sources its staleness check hashes (cosim/kernel.py's SOURCES and SHARED)
    assert {f"carcosim/cosim/{n}" for n in kernel.SOURCES} | {f"carcosim/fmu_src/{n}" for n in kernel.SHARED} \
        <= set(names)
    assert any(n.startswith("carcosim/cosim/_steploop.") and n.endswith(".so") for n in names)
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    # no PYTHONPATH of the caller's: a carcosim found through it would leave pip nothing to install
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    _see_the_dependencies_of_this_environment(py)
    install = subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", str(whl)], capture_output=True,
                             text=True, timeout=900, env=env)
    assert install.returncode == 0, install.stderr[-3000:]
    # the wheel's declared dependencies are what the new environment has (pip check reads its Requires-Dist), and
    # its carcosim is the wheel's, not the checkout's
    check = subprocess.run([str(py), "-m", "pip", "check"], capture_output=True, text=True, timeout=300, env=env)
    assert check.returncode == 0, check.stdout[-3000:] + check.stderr[-3000:]
    where = subprocess.run([str(py), "-c", "import carcosim; print(carcosim.__file__)"], capture_output=True,
                           text=True, timeout=60, env=env, cwd=tmp_path)
    assert where.stdout.strip().startswith(str(env_dir)), where.stdout + where.stderr
    work = tmp_path / "elsewhere"  # no checkout here: the FMU sources must come from the installed package
    work.mkdir()
    carcosim = str(env_dir / "bin" / "carcosim")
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
    _readme_ci_snippets_run(work, env, env_dir / "bin")


def _see_the_dependencies_of_this_environment(py: Path) -> None:
    """Let the fresh venv of ``py`` import the dependencies installed here (numpy, scipy, fmpy, ...: a .pth line
    naming this environment's site-packages, after its own), so that installing the wheel builds and fetches nothing
    but the wheel (the dependencies' install is what CI's own ``pip install -e .[all]`` proves; downloading them
    again cost this test half its minute). A path line of a .pth file is not itself a site folder: the .pth files
    there (this checkout's editable carcosim) are not run, so the wheel's carcosim is the only one."""
    import site

    lib = next((env_dir for env_dir in py.parent.parent.glob("lib/python*/site-packages")), None)
    assert lib is not None
    (lib / "zz-outer-dependencies.pth").write_text("".join(f"{d}\n" for d in site.getsitepackages()))


def readme_ci_commands() -> dict:
    """The shell commands of the README's CI snippets: ``{"github": [...], "gitlab": [...]}``."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text[text.index("## Validating FMUs in your CI"):]
    blocks = [yaml.safe_load(b) for b in re.findall(r"```yaml\n(.*?)```", section, re.S)]
    github = next(b for b in blocks if isinstance(b, dict) and "jobs" in b)
    gitlab = next(b for b in blocks if isinstance(b, dict) and "validate-fmus" in b)
    return {"github": [s["run"] for job in github["jobs"].values() for s in job["steps"] if "run" in s],
            "gitlab": list(gitlab["validate-fmus"]["script"])}


def test_the_readme_ci_snippets_validate_and_report(tmp_path):
    """What the snippets ask of a CI service holds: the JUnit report is where the GitLab artifact and the GitHub
    report action look for it."""
    commands = readme_ci_commands()
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "report_paths: validate.xml" in text and "junit: validate.xml" in text
    for name in ("github", "gitlab"):
        assert commands[name][0] == "pip install carcosim"
        assert any("--junit validate.xml" in c for c in commands[name]), commands


def _readme_ci_snippets_run(work, env, bin_dir):
    env = {**env, "PATH": f"{bin_dir}{os.pathsep}{env.get('PATH', '')}"}  # the venv's pip and carcosim first
    for name, commands in readme_ci_commands().items():
        repo = work / f"ci-{name}"  # a repository holding the three files, as the snippets assume
        repo.mkdir()
        for f in ("CarPlant.fmu", "IsmcController.fmu", "CarIsmc.ssp"):
            shutil.copy(work / "b" / f, repo / f)
        for command in commands:  # 'pip install carcosim' finds it installed (this wheel) and fetches nothing
            proc = subprocess.run(command, shell=True, cwd=repo, env=env, capture_output=True, text=True,
                                  timeout=600)
            assert proc.returncode == 0, (name, command, proc.stdout[-2000:], proc.stderr[-2000:])
        report = ET.parse(repo / "validate.xml").getroot()
        assert [s.get("name") for s in report.findall("testsuite")] == ["CarPlant.fmu", "IsmcController.fmu",
                                                                       "CarIsmc.ssp"]
        assert report.get("failures") == "0" and int(report.get("tests")) == len(report.findall(".//testcase")) > 15
    hooks = yaml.safe_load((ROOT / ".pre-commit-hooks.yaml").read_text())
    hook = next(h for h in hooks if h["id"] == "carcosim-validate")
    files = [f for f in ("b/CarPlant.fmu", "b/CarIsmc.ssp", "b/native/CarPlant.fmu") if re.search(hook["files"], f)]
    assert len(files) == 3
    proc = subprocess.run(hook["entry"].split() + files, cwd=work, env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
