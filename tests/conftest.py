"""Shared fixtures: the FMUs and the SSP are built once per test session into a temporary folder."""

import pytest


@pytest.fixture(scope="session")
def built(tmp_path_factory):
    """``{"CarPlant": path, "IsmcController": path, "ssp": path, "native": {the same, native}}`` built by
    carcosim's own build."""
    from carcosim.system import build_system

    return build_system(tmp_path_factory.mktemp("build"), native=True)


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
def demo_run(built, tmp_path_factory):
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
