"""One run of a sweep: its co-simulation, metrics and checks as a row; a failure is a row, never a crash."""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import os
import shutil
import tempfile
import time
from pathlib import Path

from ..analysis import CHECK_NAMES, METRIC_NAMES, checks, metrics
from ..cosim import kernel as _kernel
from ..cosim import run_scenario
from ..errors import CarcosimError, Diverged, log_line
from ..reference import ReferenceThread
from ..scenarios import apply_overrides, split_name
from ..io.tempdirs import temp_prefix
from .sampling import Run
from .spec import FIXED_COLUMNS, SweepSpec

_SHIPPED: dict[str, Path] = {}  # sha-256 of shipped .ssp bytes -> its file in this process's private folder
_SYSTEMS: dict = {}  # (.ssp path, its file_stamp) -> the System read from it, once per process


def _ssp_file(ssp_path, ssp_bytes):
    """The .ssp to load on this worker: the path when it exists here, else the shipped bytes, written once per
    process into a private folder (mkdtemp, mode 0700: no other user can plant or change the file) and removed
    at exit."""
    if ssp_bytes is None:
        return Path(ssp_path)
    digest = hashlib.sha256(ssp_bytes).hexdigest()
    cached = _SHIPPED.get(digest)
    if cached is None or not cached.is_file():
        folder = Path(tempfile.mkdtemp(prefix=temp_prefix("ssp")))
        atexit.register(shutil.rmtree, folder, True)
        cached = folder / "shipped.ssp"
        fd = os.open(cached, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "wb") as f:
            f.write(ssp_bytes)
        _SHIPPED[digest] = cached
    return cached


def _system(ssp_file: Path):
    """The :class:`~carcosim.ssp.System` of ``ssp_file``, read (checked, its FMUs extracted) once per process and
    the file's identity (a changed file is read again), closed at exit: a sweep's runs share it."""
    from ..io.atomic import file_identity
    from ..ssp import read_system

    key = file_identity(ssp_file)
    system = _SYSTEMS.get(key)
    if system is None:
        system = read_system(ssp_file)
        _SYSTEMS[key] = system
        atexit.register(system.close)
    return system


def run_one(run: Run, base, settings, ssp_path, ssp_bytes=None, overlap: bool = False) -> dict:
    """Co-simulate one run and evaluate it; never raises: a failure is a row with its message.

    ``base`` is the base :class:`~carcosim.scenarios.Scenario` (step and stop applied), ``settings`` a
    :class:`~carcosim.cosim.RunSettings`. ``overlap``: a core is free beside this worker, so the run's C
    reference computes on a thread of its own while the FMUs step (with every core busy, the threads would only
    contend: measured slower).
    """
    row = {"run": run.run, "realization": run.realization, "mode": run.mode, "status": "ok", "error": ""}
    row.update(dict(run.values))
    t0 = time.perf_counter()
    try:
        overrides = [split_name(name) + (value,) for name, value in run.values]
        sc = apply_overrides(base, list(run.mode_overrides) + overrides)
        system = _system(_ssp_file(ssp_path, ssp_bytes))
        k = _kernel.load() if run.reference else None
        if k is not None:  # the runs of a realization in its several modes step the same perturbation
            k.share_terms()
        threaded = k is not None and overlap
        with ReferenceThread(k, sc, settings.coupling) if threaded else contextlib.nullcontext() as ref:
            res = run_scenario(sc, system, None, settings)
            row["step_loop_s"] = res.loop_time
            reference = ref.result() if ref is not None else None
        cols = res.columns
        for key, value in metrics(cols).items():
            if isinstance(value, list):
                for i, x in enumerate(value, 1):
                    row[f"{key}_{i}"] = x
            else:
                row[key] = value
        result = checks(cols, sc, settings.coupling, res.fmi_calls_ok, reference=reference,
                        with_reference=run.reference)
        if not run.reference:  # the spec's reference_every leaves this realization out: said, never a pass
            row["check_agrees_with_reference"] = "not run"
        for c in result:
            row[f"check_{c['name']}"] = "pass" if c["pass"] else "fail"
        row["checks_pass"] = all(c["pass"] for c in result)
    except CarcosimError as e:
        error = str(e).splitlines()[0]
        log = getattr(e, "log", None)
        if log:  # the FMU's own last word says why (a refused step, a loss of control), at most MAX_LOG_LINE long
            error += f" | {log_line(log[-1])}"
        row.update(status="diverged" if isinstance(e, Diverged) else "failed", error=error)
    except Exception as e:  # noqa: BLE001 - a sweep records every failure instead of dying on it
        row.update(status="failed", error=f"{type(e).__name__}: {e}".splitlines()[0])
    row["wall_time_s"] = time.perf_counter() - t0
    return row


def columns_of(spec: SweepSpec) -> tuple:

    metric_cols = []
    for m in METRIC_NAMES:
        metric_cols += [f"{m}_1", f"{m}_2"] if m == "s_at_t0" else [m]
    return (FIXED_COLUMNS + tuple(v.name for v in spec.varied) + tuple(metric_cols)
            + tuple(f"check_{c}" for c in CHECK_NAMES) + ("checks_pass",))
