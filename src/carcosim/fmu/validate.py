"""Validating an FMU: fmpy's validation, then a short smoke run; problems as a list (empty: none)."""

from __future__ import annotations

import math
import shutil
import tempfile
import zipfile
from pathlib import Path

from ..io.archives import extract_archive
from .library import binary_path, guard_pythonfmu_exit

__all__ = ["validate_fmu"]


def validate_fmu(path, smoke: bool = True) -> list:
    """Problems found in an FMU: fmpy's validation, then a short smoke simulation.

    Parameters
    ----------
    path : path
        The .fmu file.
    smoke : bool, optional
        Also instantiate it and run 100 steps of 1 ms.

    Returns
    -------
    list of str
        One line per problem; empty when there is none.
    """
    from fmpy import read_model_description  # lazy: start-up time
    from fmpy.validation import validate_fmu as fmpy_validate  # lazy: start-up time

    path = Path(path)
    if not path.is_file():
        return [f"{path}: no such file"]
    if not zipfile.is_zipfile(path):
        return [f"{path}: not an FMU (not a zip archive)"]
    try:
        problems = [f"{path.name}: {p}" for p in fmpy_validate(str(path))]
    except Exception as e:  # fmpy raises on unreadable model descriptions
        return [f"{path.name}: fmpy could not read it: {e}"]
    if problems or not smoke:
        return problems
    try:
        md = read_model_description(str(path))
    except Exception as e:
        return [f"{path.name}: fmpy could not read it: {e}"]
    problems.extend(_smoke(path, md))
    return problems


def _smoke(path: Path, md) -> list:
    """Instantiate, initialize and step the FMU 100 times by itself; every output must stay finite."""
    from fmpy.fmi2 import FMU2Slave  # lazy: start-up time

    problems = []
    unzipdir = tempfile.mkdtemp(prefix="carcosim-validate-")
    fmu = None
    try:
        extract_archive(path, unzipdir)
        library = binary_path(unzipdir, md.coSimulation.modelIdentifier if md.coSimulation else None)
        if isinstance(library, str):
            return [f"{path.name}: {library}"]
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName="smoke")
        guard_pythonfmu_exit(fmu.dll)
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        outs = [v for v in md.modelVariables if v.causality == "output"]
        vrs = [v.valueReference for v in outs]
        t, h = 0.0, 1e-3
        for n in range(100):
            values = fmu.getReal(vrs)
            bad = [f"{v.name} = {x!r}" for v, x in zip(outs, values, strict=True) if not math.isfinite(x)]
            if bad:
                problems.append(f"{path.name}: smoke run: non-finite output {', '.join(bad)} at t = {t!r}")
                break
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            t = (n + 1) * h
        fmu.terminate()
    except Exception as e:
        problems.append(f"{path.name}: smoke run failed: {e}")
    finally:
        if fmu is not None:
            try:
                fmu.freeInstance()
            except Exception:
                pass
        shutil.rmtree(unzipdir, ignore_errors=True)
    return problems
