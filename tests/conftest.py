"""Shared fixtures: the FMUs and the SSP are built once per test run into a temporary folder, whatever the number
of pytest-xdist workers (the first worker builds, the others wait for it and read the same files).

The run's temporary directory (TMPDIR) is a folder of its own, for every test, every worker and every process they
start: what is left in it when the tests are done and their processes' exit handlers have run was left behind by a
test or by the code under test, and fails the run, with its names (pytest's own ``tmp_path`` folders are kept
apart, where pytest keeps them).
"""

import fcntl
import json
import os
import shutil
import tempfile
from pathlib import Path

import pytest

_SCRATCH = "CARCOSIM_TEST_TMPDIR"
_owned = []  # the folder, in the process that made it


def pytest_configure(config):
    if os.environ.get("PYTEST_XDIST_WORKER") or _SCRATCH in os.environ:
        return  # a worker (or a test run inside a test): the folder is its controller's
    os.environ.setdefault("PYTEST_DEBUG_TEMPROOT", tempfile.gettempdir())  # where pytest keeps its tmp_path folders
    scratch = tempfile.mkdtemp(prefix="carcosim-tests-")
    os.environ[_SCRATCH] = os.environ["TMPDIR"] = scratch
    tempfile.tempdir = None  # tempfile reads TMPDIR again
    _owned.append(scratch)


def pytest_sessionfinish(session, exitstatus):
    if not _owned:
        return
    scratch = _owned.pop()
    if not session.config.pluginmanager.has_plugin("dsession"):
        # the tests ran in this process (no xdist workers): what the code keeps until its process exits (the FMUs
        # extracted once per process, a sweep's systems read once per worker; atexit removes them, as it does when
        # a worker ends) goes as an exit would take it, before the folder is judged
        from carcosim._private import run_exit_handlers

        run_exit_handlers()
    left = sorted(os.listdir(scratch))
    shutil.rmtree(scratch, ignore_errors=True)
    if left and exitstatus in (pytest.ExitCode.OK, pytest.ExitCode.TESTS_FAILED):  # not after Ctrl-C
        reporter = session.config.pluginmanager.get_plugin("terminalreporter")
        message = (f"the tests left {len(left)} {'entry' if len(left) == 1 else 'entries'} in their temporary "
                   f"directory: {', '.join(left[:20])}{' ...' if len(left) > 20 else ''}")
        if reporter is not None:
            reporter.ensure_newline()
            reporter.write_line(f"FAILED (temporary files): {message}", red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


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
