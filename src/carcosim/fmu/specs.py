"""What each FMU is: its model name, the name of its bundled core, its variable tables and where its sources are."""

from __future__ import annotations

import shutil
from pathlib import Path

from ..core.records import Record, record
from ..core.params import (
    CONTROLLER_DOMAINS, CONTROLLER_FMU_DESCRIPTION, CONTROLLER_INPUT_VARIABLES, CONTROLLER_OUTPUT_VARIABLES,
    CONTROLLER_VARIABLES, PLANT_DOMAINS, PLANT_FMU_DESCRIPTION, PLANT_INITIAL_DEPENDENCIES, PLANT_INPUT_VARIABLES,
    PLANT_OUTPUT_VARIABLES, PLANT_VARIABLES, ControllerParams, PlantParams, controller_params_to_values,
    plant_params_to_values,
)
from ..errors import CarcosimError

__all__ = ["FmuSpec", "FMUS", "UNITS", "find_fmu_src", "stage_sources", "PACKAGE_DIR", "fmi_text"]

PACKAGE_DIR = Path(__file__).resolve().parent.parent  # the carcosim package

UNITS = {
    "m": {"m": "1"},
    "s": {"s": "1"},
    "rad": {"rad": "1"},
    "m/s": {"m": "1", "s": "-1"},
    "rad/s": {"rad": "1", "s": "-1"},
    "1/m": {"m": "-1"},
    "1/m2": {"m": "-2"},
    "1/m3": {"m": "-3"},
    "1": {},  # dimensionless (w1 = ds/dsigma, m per m)
}


@record(frozen=True, repr=False, eq=False)
class FmuSpec(Record):
    """Where a slave's source lives, its model name, the name of its bundled core, and its variable tables.

    ``inputs`` and ``outputs`` are (name, unit, description) rows of :mod:`carcosim.core.params`;
    ``feedthrough``: every output depends directly on every input (else on none). ``domains``: the parameters'
    intervals (min/max). ``initial_dependencies``: what each output depends on at initialization (None: with
    feed-through, on every input and parameter). ``params_type``: the dataclass its parameters make.
    ``description``: what its model description says it is (declared in :mod:`carcosim.core.params`).
    """

    folder: str
    model: str
    core_name: str
    parameters: tuple
    inputs: tuple
    outputs: tuple
    feedthrough: bool
    defaults: dict
    domains: dict
    initial_dependencies: dict | None = None
    params_type: type | None = None  # the dataclass its parameters build (carcosim.core.params)
    description: str = ""


def _specs():
    return {
        "CarPlant": FmuSpec("car_plant", "CarPlant", "carplant_core", PLANT_VARIABLES, PLANT_INPUT_VARIABLES,
                            PLANT_OUTPUT_VARIABLES, False, plant_params_to_values(PlantParams()), PLANT_DOMAINS,
                            PLANT_INITIAL_DEPENDENCIES, PlantParams, PLANT_FMU_DESCRIPTION),
        "IsmcController": FmuSpec("ismc_controller", "IsmcController", "ismccontroller_core",
                                  CONTROLLER_VARIABLES, CONTROLLER_INPUT_VARIABLES, CONTROLLER_OUTPUT_VARIABLES, True,
                                  controller_params_to_values(ControllerParams()), CONTROLLER_DOMAINS,
                                  params_type=ControllerParams, description=CONTROLLER_FMU_DESCRIPTION),
    }


FMUS = _specs()


def fmi_text(kind: str, value) -> str:
    """A value of the FMI type ``kind`` ("Real", "Integer", "Boolean") as the XML of a model description or an
    .ssv writes it: ``true``/``false``, a decimal integer, the shortest repr of the double.

    Parameters
    ----------
    kind : str
        "Real", "Integer" or "Boolean".
    value : object
        The value.

    Returns
    -------
    str
        Its XML text.
    """
    if kind == "Boolean":
        return "true" if value else "false"
    if kind == "Integer":
        return str(int(value))
    return repr(float(value))


def find_fmu_src() -> Path:
    """The ``fmu_src`` folder: next to the package in a source checkout, or shipped inside it."""
    for cand in (PACKAGE_DIR.parent.parent / "fmu_src", PACKAGE_DIR / "fmu_src"):
        if (cand / "car_plant").is_dir():
            return cand
    raise CarcosimError("cannot find the FMU sources (fmu_src/): neither in a source checkout nor in the installed "
                        "package; reinstall carcosim (its wheel ships them)")


def stage_sources(spec: FmuSpec, dest: Path) -> Path:
    """Lay out a slave's run-time files in ``dest``: the script and the core renamed to ``spec.core_name``.

    Returns the script's path. The core has only relative imports, so the renamed copy runs unchanged.

    Parameters
    ----------
    spec : FmuSpec
        The FMU.
    dest : Path
        The staging folder.

    Returns
    -------
    Path
        The slave's script.
    """
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    src = find_fmu_src() / spec.folder
    script = dest / f"{spec.model}.py"
    shutil.copyfile(src / f"{spec.model}.py", script)
    core_dest = dest / spec.core_name
    if core_dest.exists():
        shutil.rmtree(core_dest)
    core_dest.mkdir()
    for f in sorted((PACKAGE_DIR / "core").glob("*.py")):
        shutil.copyfile(f, core_dest / f.name)
    return script
