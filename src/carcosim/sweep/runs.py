"""One run of a sweep: its co-simulation, metrics and checks as a row; a failure is a row, never a crash."""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import os
import re
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from ..analysis import CHECK_NAMES, METRIC_NAMES, checks, metrics
from ..analysis.anysystem import (SystemScenario, declared_checks, output_statistics, system_checks,
                                  tracking_metrics)
from ..cosim import kernel as _kernel
from ..cosim import run_scenario
from ..errors import CarcosimError, Diverged, log_line
from ..reference import ReferenceThread
from ..scenarios import apply_overrides, get_scenario, split_name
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


@dataclass(frozen=True)
class SystemBase:
    """The base of a sweep of a system other than CarIsmc, as its workers get it: the base run and what each row
    records (:class:`~carcosim.sweep.spec.SweepSpec`'s ``metrics`` and ``tracking``)."""

    scenario: SystemScenario  # step and stop applied
    metrics: tuple
    tracking: str | None


def base_of(spec: SweepSpec):
    """What a sweep's runs start from: the paper's base scenario (step and stop applied), or a
    :class:`SystemBase` for another system."""
    if spec.base_run is not None:  # a sweep of another system (load_spec gave it its base run)
        return SystemBase(spec.base_run, spec.metrics, spec.tracking)
    return get_scenario(spec.base).with_settings(step=spec.step, stop=spec.stop)


def run_one(run: Run, base, settings, ssp_path, ssp_bytes=None, overlap: bool = False) -> dict:
    """Co-simulate one run and evaluate it; never raises: a failure is a row with its message.

    ``base`` is the base :class:`~carcosim.scenarios.Scenario` (step and stop applied) or a :class:`SystemBase`,
    ``settings`` a :class:`~carcosim.cosim.RunSettings`. ``overlap``: a core is free beside this worker, so the
    run's C reference computes on a thread of its own while the FMUs step (with every core busy, the threads
    would only contend: measured slower).
    """
    row = {"run": run.run, "realization": run.realization, "mode": run.mode, "status": "ok", "error": ""}
    row.update(dict(run.values))
    t0 = time.perf_counter()
    try:
        overrides = [split_name(name) + (value,) for name, value in run.values]
        system = _system(_ssp_file(ssp_path, ssp_bytes))
        if isinstance(base, SystemBase):
            _system_row(row, base, list(run.mode_overrides) + overrides, settings, system)
        else:
            _paper_row(row, run, apply_overrides(base, list(run.mode_overrides) + overrides), settings, system,
                       overlap)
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


def _paper_row(row: dict, run: Run, sc, settings, system, overlap: bool) -> None:
    """A run of CarIsmc into ``row``: the paper's metrics and checks, the reference check on the runs the spec's
    ``reference_every`` picks (raises as the run does)."""
    k = _kernel.load() if run.reference else None
    if k is not None:  # the runs of a realization in its several modes step the same perturbation
        k.share_terms()
    threaded = k is not None and overlap
    with ReferenceThread(k, sc, settings.coupling) if threaded else contextlib.nullcontext() as ref:
        res = run_scenario(sc, system, None, settings)
        row["step_loop_s"] = res.loop_time
        reference = ref.result() if ref is not None else None
    cols = res.columns
    _put_metrics(row, metrics(cols))
    result = checks(cols, sc, settings.coupling, res.fmi_calls_ok, reference=reference,
                    with_reference=run.reference)
    if not run.reference:  # the spec's reference_every leaves this realization out: said, never a pass
        row["check_agrees_with_reference"] = "not run"
    _put_checks(row, result)


def _system_row(row: dict, base: SystemBase, overrides: list, settings, system) -> None:
    """A run of any other system into ``row``: the statistics of the variables it summarizes, the tracking
    metrics when IsmcController.fmu drives a plant in it, the checks of every system and the declared ones."""
    sc = base.scenario.with_values(overrides)
    res = run_scenario(sc, system, None, settings)
    row["step_loop_s"] = res.loop_time
    cols = res.columns or {}
    row.update(output_statistics(cols, base.metrics))
    if base.tracking is not None:
        _controller, figures, _note = tracking_metrics(system, cols, base.tracking)
        if figures is not None:
            _put_metrics(row, figures)
    _put_checks(row, system_checks(cols, sc, res.fmi_calls_ok) + declared_checks(cols, sc.checks))


def _put_metrics(row: dict, figures: dict) -> None:
    for key, value in figures.items():
        if isinstance(value, list):
            for i, x in enumerate(value, 1):
                row[f"{key}_{i}"] = x
        else:
            row[key] = value


def _put_checks(row: dict, result: list) -> None:
    for c in result:
        row[check_column(c["name"])] = "pass" if c["pass"] else "fail"
    row["checks_pass"] = all(c["pass"] for c in result)


def check_column(name: str) -> str:
    """The runs.csv column of the check ``name``: ``check_`` and the name, each run of other characters than
    letters, digits, '_' and '.' one '_' (``bounds ft.y (2)``: ``check_bounds_ft.y_2``)."""
    return "check_" + re.sub(r"[^A-Za-z0-9_.]+", "_", name).strip("_")


def columns_of(spec: SweepSpec) -> tuple:
    """The columns of runs.csv: the run's, the varied values, the metrics (the paper's; for another system the
    statistics of its ``metrics``, and the paper's when its controller drives it), the checks."""
    from ..analysis.anysystem import STATISTICS

    metric_cols: list[str] = []
    if spec.any_system:
        metric_cols += [f"{m}_{stat}" for m in spec.metrics for stat in STATISTICS]
    if not spec.any_system or spec.tracking is not None:
        for m in METRIC_NAMES:
            metric_cols += [f"{m}_1", f"{m}_2"] if m == "s_at_t0" else [m]
    names = spec.checks if spec.any_system else CHECK_NAMES
    return (FIXED_COLUMNS + tuple(v.name for v in spec.varied) + tuple(metric_cols)
            + tuple(check_column(c) for c in names) + ("checks_pass",))
