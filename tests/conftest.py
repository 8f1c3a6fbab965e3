"""Shared fixtures: the FMUs and the SSP are built once per test run into a temporary folder, whatever the number
of pytest-xdist workers (the first worker builds, the others wait for it and read the same files)."""

import fcntl
import json
import os
from pathlib import Path

import pytest


def _paths(tree):
    """A build's ``{name: path or {...}}`` with every path as a Path (from its JSON form) or as a str (to it)."""
    if isinstance(tree, dict):
        return {k: _paths(v) for k, v in tree.items()}
    return Path(tree) if isinstance(tree, str) else str(tree)


def _once_per_run(tmp_path_factory, name, make):
    """``make(folder)`` once for the whole test run, its JSON-able result shared by every xdist worker: the base
    temporary folder of the run is the parent of the workers' ones, and a lock on a file there makes the others
    wait until the first has finished (its result recorded only when ``make`` returned)."""
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent
    folder, record = base / name, base / f"{name}.json"
    with open(base / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not record.is_file():
            folder.mkdir(exist_ok=True)
            result = make(folder)
            record.write_text(json.dumps(result))
        return json.loads(record.read_text())


@pytest.fixture(scope="session")
def built(tmp_path_factory):
    """``{"CarPlant": path, "IsmcController": path, "ssp": path, "native": {the same, native, "fmi3": {the same,
    FMI 3.0}}}`` built by carcosim's own build, once per test run."""
    from carcosim.system import build_system

    return _paths(_once_per_run(tmp_path_factory, "build",
                                lambda folder: _paths(build_system(folder, native=True))))


@pytest.fixture(scope="session")
def unzipped(tmp_path_factory):
    """``unzipped(fmu)``: the folder that FMU is extracted to, once per worker, inside the test run's temporary
    folder (fmpy's ``extract(fmu)`` alone makes a folder in the system's temporary directory and never removes it)."""
    from fmpy import extract

    folders = {}

    def get(fmu):
        key = str(fmu)
        if key not in folders:
            folders[key] = extract(key, str(tmp_path_factory.mktemp("unzipped")))
        return folders[key]

    return get


@pytest.fixture(scope="session", params=["python", "native"])
def fmus(request, built):
    """The FMUs and .ssp of one flavour, pythonfmu (``built``) or native C (``built["native"]``): a test that takes
    this fixture runs on both, and asserts the same of each."""
    return built if request.param == "python" else built["native"]


@pytest.fixture
def open_system(built):
    """``open_system()`` reads the built .ssp (as many times as a test needs); each System is closed afterwards,
    whatever the test does."""
    from carcosim.ssp import read_system

    systems = []

    def make():
        systems.append(read_system(built["ssp"]))
        return systems[-1]

    yield make
    for s in systems:
        s.close()


@pytest.fixture(scope="session")
def demo_run(built, tmp_path_factory):  # its tests share one xdist worker: @pytest.mark.xdist_group("demo")
    """``carcosim demo`` once, with a tiny sweep, on a copy of the built FMUs: ``(its output folder, the process)``.
    The tests of its report, figures and files share it (one demo costs about a minute)."""
    import subprocess
    import sys

    tmp = tmp_path_factory.mktemp("demo")
    build = tmp / "build"
    build.mkdir()
    for k in ("CarPlant", "IsmcController", "ssp"):
        (build / built[k].name).write_bytes(built[k].read_bytes())
    native = build / "native"
    native.mkdir()
    for k in ("CarPlant", "IsmcController", "ssp"):
        (native / built["native"][k].name).write_bytes(built["native"][k].read_bytes())
    spec = tmp / "tiny.toml"
    spec.write_text('name = "tiny"\nstop = 1.0\n[vary]\n"plant.a1" = { grid = [1.0, 2.0] }\n'
                    '[modes.vc]\n"controller.ismc" = false\n[modes.ismc]\n"controller.ismc" = true\n')
    proc = subprocess.run([sys.executable, "-m", "carcosim.cli", "demo", "--out", str(tmp / "demo"), "--build",
                           str(build), "--quiet", "--sweep", str(spec)], capture_output=True, text=True, timeout=900)
    return tmp / "demo", proc
