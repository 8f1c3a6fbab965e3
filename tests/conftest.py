"""Shared fixtures: the FMUs and the SSP are built once per test session into a temporary folder."""

import pytest


@pytest.fixture(scope="session")
def built(tmp_path_factory):
    """``{"CarPlant": path, "IsmcController": path, "ssp": path}`` built by carcosim's own build."""
    from carcosim.fmus import build_fmus
    from carcosim.ssp import write_ssp

    out = tmp_path_factory.mktemp("build")
    paths = build_fmus(out)
    paths["ssp"] = write_ssp(out / "CarIsmc.ssp", paths)
    return paths
