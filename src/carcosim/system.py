"""The system CarIsmc as carcosim ships it: both FMUs and the .ssp with the built-in scenarios' parameter sets.

The one place where the FMUs (:mod:`carcosim.fmu`), the SSP writer (:mod:`carcosim.ssp`, data in, files out) and
the scenarios (:mod:`carcosim.scenarios`) meet, so that none of the three imports another above it.
"""

from __future__ import annotations

from pathlib import Path

from .errors import SspError
from .fmu.build import build_fmus, build_fmus3
from .fmu.native import FMI3_FOLDER, NATIVE_FOLDER, build_native_fmus, build_native_fmus3
from .scenarios import BUILTIN, Scenario, apply_overrides
from .ssp import SYSTEM_NAME, read_system, require_carcosim_system, source_files, write_ssp

__all__ = ["parameter_sets", "build_system", "write_sources", "scenario_of_ssp"]


def parameter_sets() -> dict:
    """``{scenario name: {instance: {parameter: value}}}`` of the built-in scenarios, as the .ssp carries them."""
    return {name: sc.values() for name, sc in BUILTIN.items()}


def build_system(out_dir, native: bool = False) -> dict:
    """Build both FMUs and ``CarIsmc.ssp`` (bound to paper-ismc, with every built-in parameter set).

    Parameters
    ----------
    out_dir : path
        The folder to write ``CarPlant.fmu``, ``IsmcController.fmu`` and ``CarIsmc.ssp`` to, and their FMI 3.0
        twins with theirs to ``out_dir/fmi3/``.
    native : bool, optional
        Also build the native FMUs and their ``CarIsmc.ssp`` into ``out_dir/native/``, and their FMI 3.0 twins
        with theirs into ``out_dir/native/fmi3/``.

    Returns
    -------
    dict
        ``{"CarPlant": path, "IsmcController": path, "ssp": path}``, with ``"fmi3"``: the same for their FMI 3.0
        twins, and ``"native"``: the same for the native flavour when it was built, with its own ``"fmi3"``.
    """
    paths = build_fmus(out_dir)
    paths["ssp"] = write_ssp(Path(out_dir) / f"{SYSTEM_NAME}.ssp", paths, parameter_sets())
    place_references(paths)
    fmi3 = build_fmus3(paths, Path(out_dir) / FMI3_FOLDER)
    fmi3["ssp"] = write_ssp(Path(out_dir) / FMI3_FOLDER / f"{SYSTEM_NAME}.ssp", fmi3, parameter_sets())
    place_references(fmi3)
    paths["fmi3"] = fmi3
    if native:
        folder = Path(out_dir) / NATIVE_FOLDER
        nat = build_native_fmus(folder)
        nat["ssp"] = write_ssp(folder / f"{SYSTEM_NAME}.ssp", nat, parameter_sets())
        fmi3 = build_native_fmus3(folder / FMI3_FOLDER)
        fmi3["ssp"] = write_ssp(folder / FMI3_FOLDER / f"{SYSTEM_NAME}.ssp", fmi3, parameter_sets())
        nat["fmi3"] = fmi3
        paths["native"] = nat
        place_references(nat)
        place_references(fmi3)
    return paths


REFERENCE_FILES = ("_in.csv", "_ref.csv", "_ref.opt")  # the FMI cross-check files of each FMU (fmu_src/<folder>/)


def place_references(paths: dict) -> list:
    """Copy each FMU's cross-check files (``fmu_src/<folder>/<Model>_in.csv``, ``_ref.csv``, ``_ref.opt``: its
    regression references, every flavour held to the same bits) beside it, so that ``carcosim validate
    FMU`` checks its trajectory too.

    Parameters
    ----------
    paths : dict
        ``{model: the .fmu}`` as a build returns them (other keys ignored).

    Returns
    -------
    list of Path
        The files written.
    """
    import shutil

    from .fmu import FMUS, find_fmu_src

    src = find_fmu_src()
    written = []
    for model, spec in FMUS.items():
        fmu = paths.get(model)
        if fmu is None:
            continue
        for suffix in REFERENCE_FILES:
            source = src / spec.folder / f"{model}{suffix}"
            if source.is_file():
                target = Path(fmu).with_name(f"{model}{suffix}")
                shutil.copyfile(source, target)
                written.append(target)
    return written


def write_sources(folder) -> list:
    """Write ``ssp/`` (SystemStructure.ssd and parameters/*.ssv), the committed sources of the .ssp."""
    folder = Path(folder)
    written = []
    for rel, text in source_files(parameter_sets()).items():
        path = folder / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
        written.append(path)
    return written


def scenario_of_ssp(ssp_path) -> Scenario:
    """The scenario an .ssp describes by itself: the parameter values bound on its components (over the paper's
    defaults, for any value it does not bind), its default experiment's step and stop, named after the bound
    parameter set. ``carcosim run`` with no scenario runs this one."""
    system = read_system(ssp_path)
    try:
        require_carcosim_system(system, ssp_path)
        overrides = [(c.name, p, v) for c in system.components for p, v in c.parameters.items()]
        names = {c.parameter_set for c in system.components if c.parameter_set}
        name = names.pop() if len(names) == 1 else Path(ssp_path).stem
        sc = apply_overrides(BUILTIN["paper-ismc"], overrides, name=name)
        if system.start != sc.start:  # carcosim's runs start at the controller's t0: a startTime is not ignored
            raise SspError(f"{ssp_path}: its DefaultExperiment starts at startTime {system.start!r}, its controller's "
                           f"t0 at {sc.start!r}: carcosim's runs start at t0 (bind controller.t0 = "
                           f"{system.start!r} to start there), so it does not run this experiment")
        return sc.with_settings(step=system.step, stop=system.stop)
    finally:
        system.close()
