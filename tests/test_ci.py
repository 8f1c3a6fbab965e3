"""What CI runs with: the configurations of .ci/pins.py, the locks in .ci/constraints/, pyproject.toml's floors and
pins, its classifiers, and the README's table of the versions CI proves, held to one another."""

import importlib.util
import re
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("ci_pins", ROOT / ".ci" / "pins.py")
pins = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(pins)
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
CONFIGURATIONS = [name for name, _minor, _tier in pins.MATRIX]


def _readme_table() -> dict:
    section = (ROOT / "README.md").read_text(encoding="utf-8").split("### The versions CI proves", 1)[1]
    rows = [line for line in section.splitlines() if line.startswith("|")]
    header = [c.strip() for c in rows[0].strip("|").split("|")]
    table = {}
    for row in rows[2:]:
        cells = [c.strip() for c in row.strip("|").split("|")]
        table[cells[0]] = dict(zip(header, cells, strict=True))
    return table


def test_ci_runs_every_python_the_classifiers_claim_and_requires_python_starts_at_the_first():
    minors = [minor for _name, minor, _tier in pins.MATRIX]
    assert sorted(set(minors)) == pins.claimed_pythons() == sorted(minors)
    assert PYPROJECT["requires-python"] == f">={pins.claimed_pythons()[0]}"
    assert pins.MATRIX[0][2] == "full", "the first configuration runs the demo and the full suite"


@pytest.mark.parametrize("name", CONFIGURATIONS)
def test_each_lock_pins_the_tools_of_the_test_extra_at_their_pins(name):
    lock = pins.read_lock(name)
    for spec in PYPROJECT["optional-dependencies"]["test"]:
        package, _extras, version = pins.requirement(spec)
        assert version.startswith("=="), f"{spec}: the tools that judge the code are pinned exactly"
        assert lock.get(pins.normalize(package)) == version[2:], f"{name}: {package}"
    for spec in pins.runtime_requirements():  # and every runtime dependency inside its range
        package, _extras, version = pins.requirement(spec)
        locked = lock.get(pins.normalize(package))
        assert locked is not None, f"{name} does not lock {package}"
        floor = version.removeprefix(">=").removeprefix("==")
        assert _version(locked) >= _version(floor), f"{name}: {package} {locked} below {version}"
        if version.startswith("=="):
            assert locked == floor
    assert {"pip", "setuptools"} <= lock.keys(), "the installer and the build backend are locked too"


def test_the_lowest_configuration_has_every_runtime_dependency_at_its_declared_floor():
    lowest = [name for name in CONFIGURATIONS if name.startswith("lowest")]
    assert lowest, "CI proves the lower end of the ranges"
    lock = pins.read_lock(lowest[0])
    for pin in pins.floors():
        package, version = pin.split("==")
        assert lock[pins.normalize(package)] == version, pin


def test_the_readme_table_is_the_locks():
    table = _readme_table()
    assert list(table) == CONFIGURATIONS
    columns = {"fmpy": "fmpy", "pythonfmu": "pythonfmu", "numpy": "numpy", "scipy": "scipy", "Dask": "dask",
               "lxml": "lxml", "matplotlib": "matplotlib", "tqdm": "tqdm"}
    for name, minor, tier in pins.MATRIX:
        row, lock = table[name], pins.read_lock(name)
        assert row["Python"] == minor
        assert ("all tests" in row["what runs"]) == (tier == "full"), row["what runs"]
        for column, package in columns.items():
            assert row[column] == lock[package], f"README, {name}, {column}"
        assert lock["distributed"] == lock["dask"]


def test_the_readme_commands_are_what_ci_runs():
    demo, tests = pins.readme_commands()
    assert demo.endswith("carcosim demo --out demo-out") and tests.endswith("python -m pytest -q")
    assert "#" not in demo + tests


def _version(text: str) -> tuple:
    return tuple(int(part) for part in re.findall(r"\d+", text))


def test_a_warning_that_carcosims_code_raises_fails_the_test_that_meets_it():
    """pyproject's filterwarnings: a deprecation met in carcosim's code (Python's, a dependency's, ours) is an error
    in the tests, the day it appears; the same warning from elsewhere stays a warning."""
    import warnings

    with pytest.raises(DeprecationWarning, match="next release"):
        warnings.warn_explicit("gone in the next release", DeprecationWarning, "native.py", 1,
                               module="carcosim.fmu.native")
    with pytest.warns(DeprecationWarning, match="next release"):
        warnings.warn_explicit("gone in the next release", DeprecationWarning, "other.py", 1, module="other")


def test_ci_finds_base_interpreters_and_says_when_a_python_is_missing():
    """The Pythons CI runs are base interpreters (an environment made from another environment's python would
    carry it along), found on PATH, in pyenv or /usr/bin; a minor version the machine lacks is None, which
    .ci/run reports as NOT RUN."""
    import subprocess
    import sys

    minor = f"{sys.version_info.major}.{sys.version_info.minor}"
    found = pins.find_python(minor)  # this test runs in a virtual environment: the base behind it is found
    assert found is not None
    code = "import sys; print(sys.prefix == sys.base_prefix, '%d.%d' % sys.version_info[:2])"
    out = subprocess.run([found, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["True", minor]
    assert pins.find_python("3.99") is None
