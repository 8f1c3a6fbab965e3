"""Validating an FMU: fmpy's validation, then a short smoke run; problems as a list (empty: none)."""

from __future__ import annotations

import math
import shutil
import tempfile
import zipfile
from pathlib import Path

from ..interrupts import HeldInterrupt
from ..errors import SspError
from ..io.archives import extract_archive, open_archive
from .library import binary_path, guard_pythonfmu_exit, identifier_problem, missing_binary

__all__ = ["Checks", "check_fmu", "validate_fmu"]


class Checks(list):
    """The checks of a file, in order: ``{"check": name, "pass": bool, "detail": text}`` each."""

    def record(self, name: str, problems: list, ok_detail: str) -> bool:
        """Add the check ``name``: passed with ``ok_detail`` when ``problems`` is empty; returns whether it passed."""
        self.append({"check": name, "pass": not problems, "detail": "; ".join(problems) or ok_detail})
        return not problems


def check_fmu(path, smoke: bool = True) -> list:
    """Every check of an FMU, passed or not: ``[{"check": name, "pass": bool, "detail": text}, ...]``.

    The checks, in order (a failed one stops those that need it): the archive (a zip whose member names and sizes
    are within carcosim's limits), fmpy's validation (model description schema and semantics, ModelStructure),
    a co-simulation model with a linux64 binary named by a valid modelIdentifier, and, with ``smoke``, a smoke
    run (instantiate, initialize, 100 steps of 1 ms, every output finite).

    Parameters
    ----------
    path : path
        The .fmu.
    smoke : bool, optional
        Also instantiate it and run 100 steps.

    Returns
    -------
    list of dict
        ``{check, pass, detail}`` in order.
    """
    from fmpy import read_model_description  # lazy: start-up time
    from fmpy.validation import validate_fmu as fmpy_validate  # lazy: start-up time

    path = Path(path)
    out = Checks()
    record = out.record
    try:
        with open_archive(path, "an FMU") as z:
            n = len(z.infolist())
        archive_problems = []
    except SspError as e:
        archive_problems, n = [str(e)], 0
    if not record("archive", archive_problems, f"zip archive, {n} members within the limits"):
        return out
    try:
        fmpy_problems = list(fmpy_validate(str(path)))
    except Exception as e:  # noqa: BLE001 - fmpy raises plain exceptions on unreadable model descriptions
        fmpy_problems = [f"fmpy could not read it: {e}"]
    if not record("fmpy validation", fmpy_problems, "model description and structure valid"):
        return out
    md = read_model_description(str(path))
    mid = md.coSimulation.modelIdentifier if md.coSimulation else None
    binary = ([] if md.coSimulation else ["not a co-simulation FMU"])
    if not binary:
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
        problem = identifier_problem(mid)
        if problem is None and f"binaries/linux64/{mid}.so" not in names:
            problem = missing_binary(mid)
        binary = [problem] if problem else []
    if not record("co-simulation binary", binary, f"binaries/linux64/{mid}.so") or not smoke:
        return out
    record("smoke run", _smoke(path, md), "instantiated, initialized, 100 steps of 1 ms, outputs finite")
    return out


def validate_fmu(path, smoke: bool = True) -> list:
    """Problems found in an FMU by :func:`check_fmu` (fmpy's validation, the binary, a smoke run).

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
    path = Path(path)
    if not path.is_file():
        return [f"{path}: no such file"]
    return [f"{path.name}: {c['detail']}" for c in check_fmu(path, smoke) if not c["pass"]]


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
            return [library]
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
                problems.append(f"non-finite output {', '.join(bad)} at t = {t!r}")
                break
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            t = (n + 1) * h
        fmu.terminate()
    except Exception as e:
        problems.append(f"failed: {e}")
    finally:
        if fmu is not None:
            try:
                fmu.freeInstance()
            except Exception:
                pass
        with HeldInterrupt():  # a signal delivered inside rmtree would leave the folder half removed
            shutil.rmtree(unzipdir, ignore_errors=True)
    return problems
