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
