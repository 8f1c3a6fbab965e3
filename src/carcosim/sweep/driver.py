"""A whole sweep: its record (sweep.json, what its rows depend on), the runs not yet done, the summary."""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass
from pathlib import Path

from ..cosim import RunSettings
from ..errors import SweepError
from ..io.atomic import file_stamp
from ..io.bounded import read_json
from ..io.lock import output_lock
from ..io.results import write_json_atomic
from ..scenarios import BUILTIN
from ..ssp import check_system
from .executors import _dask_results, _local_results, probe_scheduler
from .runlog import RowLog, value_texts
from .runs import base_of, columns_of
from .sampling import run_names, runs_to_do
from .spec import RUNS_FILE, SweepSpec
from .summary import summarize, summary_if_current


@dataclass
class SweepResult:
    out_dir: Path
    runs: int
    ran: int
    skipped: int
    failed: int
    wall_time: float  # of the runs (not the summary), the workers' or the cluster's start included
    summary: dict
    quarter_time: float = 0.0  # when a quarter of the runs to do had their rows (s after the start)
    cpu_time: float = 0.0  # this process's CPU time over the runs (s): scheduling, results, runs.csv
    quarter_cpu: float = 0.0  # of which before a quarter of the runs had their rows (the start of the workers)
    run_time: float = 0.0  # the runs' own time in their workers (s, summed over the rows' wall_time_s)
    loop_time: float = 0.0  # of which their co-simulations' step loops (s, summed over the rows' step_loop_s)
    steady_loop_time: float = 0.0  # of which in the rows after the first quarter (the steady part)

    @property
    def steady_runs(self) -> int:
        """The runs after the first quarter (the steady part), 0 for fewer than 4 runs (no steady part)."""
        return self.ran - self.ran // 4 if self.ran >= 4 else 0

    @property
    def steady_rate(self) -> float:
        """Runs per second once a quarter of them are done: the throughput without the start of the workers or
        the cluster, and without the first batches' latency (NaN for fewer than 4 runs)."""
        span = self.wall_time - self.quarter_time
        return self.steady_runs / span if self.steady_runs and span > 0 else float("nan")

    @property
    def steady_cpu_per_run(self) -> float:
        """This process's CPU time per run once a quarter of them are done (s): its serial share of a run."""
        return (self.cpu_time - self.quarter_cpu) / self.steady_runs if self.steady_runs else float("nan")

    @property
    def steady_loop_per_run(self) -> float:
        """The mean step loop of a run in the steady part (s): ``steady_rate`` times it, over the workers, is the
        share of the workers' time that the co-simulations stepped (NaN for fewer than 4 runs)."""
        return self.steady_loop_time / self.steady_runs if self.steady_runs else float("nan")


def _file_digest(path) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def _input_digests(spec: SweepSpec, ssp_path) -> dict:
    """What a sweep's rows depend on besides its spec: the .ssp (the FMUs), a base scenario file's content and the
    input table it names."""
    inputs = {"SSP file": _file_digest(ssp_path)}
    if spec.base and spec.base not in BUILTIN:
        inputs["base scenario file"] = _file_digest(spec.base)
    table = getattr(spec.base_run, "input_table", None)
    if table is not None:  # the values it gives each run
        inputs["input table"] = _file_digest(table.path)
    return inputs


def run_sweep(spec: SweepSpec, ssp_path, out_dir, workers: int = 1, scheduler: str | None = None,
              dask_local: bool = False, progress: bool = True) -> SweepResult:
    """Run every run of ``spec`` not already in ``out_dir``, then write runs.csv in order and the summary.

    Parameters
    ----------
    spec : SweepSpec
        From :func:`load_spec`.
    ssp_path : path
        The system the runs co-simulate.
    out_dir : path
        The sweep's folder; a folder holding this sweep made with the same .ssp and base scenario is resumed.
    workers : int, optional
        Local worker processes (or Dask workers with ``dask_local``).
    scheduler : str, optional
        The address of an existing Dask scheduler.
    dask_local : bool, optional
        Run on a Dask LocalCluster.
    progress : bool, optional
        A progress bar.

    Returns
    -------
    SweepResult
        Counts (planned, ran, skipped, failed), wall time and the summary.
    """
    if not isinstance(workers, int) or workers < 1:
        raise SweepError(f"--workers must be >= 1, got {workers!r}")
    if scheduler and dask_local:
        raise SweepError("--scheduler and --dask-local exclude each other")
    ssp_path = Path(ssp_path)
    if not ssp_path.is_file():
        raise SweepError(f"{ssp_path} does not exist: run 'carcosim build' first, or pass --ssp FILE")
    # a broken .ssp (or a foreign one for a sweep of CarIsmc) is one refusal here, not a table of failed runs
    check_system(ssp_path, carcosim=not spec.any_system)
    if scheduler:  # a scheduler that does not answer as one is refused before the folder is made
        probe_scheduler(scheduler)
    with output_lock(out_dir):  # one writer per folder: a second sweep (or resume) refuses at once
        return _run_sweep(spec, ssp_path, Path(out_dir), workers, scheduler, dask_local, progress)


def _summarized_as_is(out_dir: Path) -> bool:
    """Whether runs.csv is, to its stamp, the file this sweep's summary.json was made from (the rows it wrote, or
    resumed and checked, and nothing changed since)."""
    runs, record = out_dir / RUNS_FILE, out_dir / "summary.json"
    if not runs.is_file() or not record.is_file():
        return False
    try:
        summary = read_json(record, "a sweep summary (summary.json)", SweepError)
    except SweepError:
        return False
    return isinstance(summary, dict) and summary.get("runs_csv") == file_stamp(runs)


def _run_sweep(spec, ssp_path, out_dir, workers, scheduler, dask_local, progress) -> SweepResult:
    inputs = _input_digests(spec, ssp_path)
    record = {"spec": spec.source, "fingerprint": spec.fingerprint(), "name": spec.name, "inputs": inputs}
    record_path = out_dir / "sweep.json"
    if record_path.is_file():
        old = read_json(record_path, "a sweep record (sweep.json)", SweepError)  # refused, with why, if unreadable
        old = old if isinstance(old, dict) else {}
        if old.get("fingerprint") != record["fingerprint"]:
            raise SweepError(f"{out_dir} holds another sweep ({old.get('name', '?')}); use another --out folder")
        changed = [k for k, v in inputs.items() if (old.get("inputs") or {}).get(k) != v]
        if changed:
            raise SweepError(f"{out_dir} holds runs of this sweep made with another {' and '.join(changed)} "
                             "(changed since, or not recorded); its rows would mix two models: use another --out "
                             "folder, or remove it to start again")
    else:

        write_json_atomic(record_path, record)
    names = run_names(spec)  # names only: a resume draws the values of the runs still to do
    base = base_of(spec)
    settings = RunSettings(coupling=spec.coupling)
    # a resumed line holds the values this spec draws for its realization (edited rows, or another spec's, are
    # refused), unless runs.csv is the file this sweep last summarized, unchanged (its stamp in summary.json): drawing
    # them again costs about 0.1 ms a realization, 6 s for 100 000 runs
    trusted = _summarized_as_is(out_dir)
    log = RowLog(out_dir, columns_of(spec),
                 None if trusted else (tuple(v.name for v in spec.varied), lambda r: value_texts(spec, r)))
    planned = set(names)
    todo = runs_to_do(spec, log.done)
    skipped = len(names) - len(todo)
    stray = set(log.done) - planned
    if stray:
        log.close()
        raise SweepError(f"{log.path} holds runs this sweep does not plan ({sorted(stray)[:3]}...)")
    failed = 0
    bar = None
    t0, cpu0 = time.perf_counter(), time.process_time()
    quarter, quarter_cpu, logged = 0.0, 0.0, 0
    run_time, loops, quarter_loops = 0.0, 0.0, 0.0
    if progress and todo:
        from tqdm import tqdm  # lazy: start-up time

        bar = tqdm(total=len(todo), unit="run", desc=spec.name)
        if skipped:
            bar.write(f"carcosim: {skipped} of {len(names)} runs already in {log.path}; running the other {len(todo)}")
    args = (base, settings, ssp_path)
    try:
        results = (_dask_results(todo, args, workers, scheduler) if (scheduler or dask_local)
                   else _local_results(todo, args, workers))
        for row in results:
            log.write(row)
            failed += row["status"] != "ok"
            run_time += row["wall_time_s"]  # run_one sets it on every row, failed ones included
            loops += row.get("step_loop_s") or 0.0  # none: failed before its loop, or an older carcosim's worker
            logged += 1
            if logged == len(todo) // 4:
                quarter, quarter_cpu = time.perf_counter() - t0, time.process_time() - cpu0
                quarter_loops = loops
            if bar is not None:
                bar.update(1)
                bar.set_postfix(failed=failed, refresh=False)
    finally:
        if bar is not None:
            bar.close()
        log.close()
    wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    log.rewrite_in_order(names)
    summary = summary_if_current(out_dir, log.digest) if not todo else None
    if summary is None:  # new rows (or no summary of these): summarize them
        summary = summarize(out_dir, spec)
    return SweepResult(out_dir, len(names), len(todo), skipped, failed, wall, summary, quarter, cpu, quarter_cpu,
                       run_time, loops, loops - quarter_loops)
