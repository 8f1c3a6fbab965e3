"""Shared fixtures: the FMUs and the SSP are built once per test session into a temporary folder."""

import pytest


@pytest.fixture(scope="session")
def built(tmp_path_factory):
    """``{"CarPlant": path, "IsmcController": path, "ssp": path}`` built by carcosim's own build."""
    from carcosim.system import build_system

    return build_system(tmp_path_factory.mktemp("build"))
