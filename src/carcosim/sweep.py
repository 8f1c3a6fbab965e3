"""Robustness sweeps: Monte Carlo and grid studies of the FMUs, on local processes or a Dask cluster, resumable.

A sweep specification (TOML)::

    name = "paper-robustness"       # optional (default: the file's stem)
    base = "paper-ismc"             # a built-in scenario or a scenario file
    samples = 200                   # random draws (per grid point, if there are grids)
    seed = 2026
    step = 0.001                    # optional, s
    stop = 20.0                     # optional, s
    coupling = "gauss-seidel"       # optional

    [vary]                          # INSTANCE.PARAM = one distribution
    "plant.ph1" = { uniform = [0.0, 6.283185307179586] }
    "plant.a1" = { normal = [1.5, 0.3] }          # mean, standard deviation
    "plant.L" = { grid = [0.9, 1.0, 1.1] }        # every value (a product over all grids)

    [modes.vc]                      # optional: controller modes compared on the same samples
    "controller.ismc" = false
    [modes.ismc]
    "controller.ismc" = true

Realization ``r`` draws its values from ``numpy.random.default_rng([seed, r])``, in the order of ``[vary]``, so a
run's values depend on the spec and r only: never on the executor, the worker count or the order of completion.
Each run is a full co-simulation of the FMUs by carcosim's master (results kept in memory), then the metrics and
checks of ``carcosim run``. One row per run in ``DIR/runs.csv``; a run that fails (a sampled value outside the
FMU's domain, a failed FMU call) is a row with ``status = failed`` and its message.

Rows are appended as runs finish (one ``write`` of a whole line each); a re-run into the same folder skips the
runs already there, drops a torn last line, and refuses a folder holding a different sweep. When every run is
done, runs.csv is rewritten in run order (atomically), and the summary (``summary.md``, ``summary.json``,
``boxplots.png``, ``scatter.png``) is written next to it. Every column except ``wall_time_s`` is identical
whatever the executor.
"""

from __future__ import annotations

import atexit
import csv
import ctypes
import hashlib
import itertools
import json
import math
import multiprocessing
import os
import re
import shutil
import signal
import sys
import tempfile
import time
import tomllib
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .analysis import CHECK_NAMES, METRIC_NAMES, checks, metrics, summary_markdown
from .cosim import RunSettings, run_scenario
from .errors import CarcosimError, InvalidParameter, SweepError, WorkerDied
from .io.atomic import atomic_file
from .io.results import write_json_atomic
from .options import Coupling, choice
from .scenarios import BUILTIN, apply_overrides, check_name, get_scenario, split_name

__all__ = ["SweepSpec", "Run", "load_spec", "plan_runs", "run_one", "run_sweep", "read_rows", "summarize",
           "RUNS_FILE"]

RUNS_FILE = "runs.csv"
MAX_RUNS = 1_000_000  # runs one sweep may plan (each a row in memory and in runs.csv)
SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}")  # a sweep or mode name: a file name, never a path
DISTRIBUTIONS = ("uniform", "normal", "grid")
FIXED_COLUMNS = ("run", "realization", "mode", "status", "error", "wall_time_s")
SUMMARY_METRICS = ("rms_position_error_m", "peak_position_error_m", "chattering_u1_per_s", "chattering_u2_per_s")


@dataclass(frozen=True)
class Varied:
    """One varied parameter: ``kind`` in uniform / normal / grid and its arguments."""

    name: str  # INSTANCE.PARAM
    kind: str
    args: tuple


@dataclass(frozen=True)
class SweepSpec:
    name: str
    base: str
    samples: int
    seed: int
    varied: tuple
    modes: tuple = (("base", ()),)  # (mode name, ((instance, param, value), ...)) in spec order
    step: float | None = None
    stop: float | None = None
    coupling: Coupling = Coupling.GAUSS_SEIDEL
    source: dict = field(default_factory=dict, compare=False)  # the parsed TOML, for the folder's record

    @property
    def grid_points(self) -> list:
        grids = [v for v in self.varied if v.kind == "grid"]
        names = [g.name for g in grids]
        return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*(g.args for g in grids))]

    @property
    def realizations(self) -> int:
        return self.samples * len(self.grid_points)

    def fingerprint(self) -> str:
        text = json.dumps(self.source, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def _number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def load_spec(path) -> SweepSpec:
    """Read and check a sweep specification (TOML).

    Parameters
    ----------
    path : path
        The specification file.

    Returns
    -------
    SweepSpec
        The validated spec: every varied name exists, every mode's values are applied to the base scenario once.

    Raises
    ------
    SweepError
        Naming the file and the key.
    """
    path = Path(path)
    if not path.is_file():
        raise SweepError(f"sweep specification {str(path)!r} does not exist")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise SweepError(f"{path}: not a valid TOML sweep specification: {e}") from None
    allowed = {"name", "base", "samples", "seed", "step", "stop", "coupling", "vary", "modes"}
    unknown = set(data) - allowed
    if unknown:
        raise SweepError(f"{path}: unknown key(s) {', '.join(sorted(unknown))}; expected {', '.join(sorted(allowed))}")

    def bad(msg):
        return SweepError(f"{path}: {msg}")

    base = data.get("base", "paper-ismc")
    try:
        base_scenario = get_scenario(base)
    except CarcosimError as e:
        raise bad(f"base: {e}") from None
    samples = data.get("samples", 1)
    if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
        raise bad(f"samples must be an integer >= 1, got {samples!r}")
    seed = data.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise bad(f"seed must be an integer >= 0, got {seed!r}")
    for key in ("step", "stop"):
        if key in data and not (_number(data[key]) and data[key] > 0):
            raise bad(f"{key} must be a positive number, got {data[key]!r}")
    try:
        coupling = choice(Coupling, data.get("coupling", Coupling.GAUSS_SEIDEL.value), "coupling")
    except CarcosimError as e:
        raise bad(str(e)) from None
    vary = data.get("vary", {})
    if not isinstance(vary, dict):
        raise bad('[vary] must be a table of "INSTANCE.PARAM" = { uniform | normal | grid = [...] }')
    varied = []
    for name, dist in vary.items():
        try:
            check_name(*split_name(name))
        except CarcosimError as e:
            raise bad(f"vary: {e}") from None
        if not isinstance(dist, dict) or len(dist) != 1 or next(iter(dist)) not in DISTRIBUTIONS:
            raise bad(f"vary.{name} must be exactly one of {{ uniform = [lo, hi] }}, {{ normal = [mean, sd] }}, "
                      f"{{ grid = [v1, v2, ...] }}; got {dist!r}")
        kind, args = next(iter(dist.items()))
        if not isinstance(args, list) or not all(_number(a) for a in args):
            raise bad(f"vary.{name}.{kind} must be a list of finite numbers, got {args!r}")
        if kind == "uniform" and not (len(args) == 2 and args[0] <= args[1]):
            raise bad(f"vary.{name}.uniform must be [lo, hi] with lo <= hi, got {args!r}")
        if kind == "normal" and not (len(args) == 2 and args[1] >= 0):
            raise bad(f"vary.{name}.normal must be [mean, sd] with sd >= 0, got {args!r}")
        if kind == "grid" and not args:
            raise bad(f"vary.{name}.grid must not be empty")
        varied.append(Varied(name, kind, tuple(args)))
    if not varied and samples > 1:
        raise bad("samples > 1 with nothing in [vary]: every run would be the same")
    modes_table = data.get("modes")
    modes: tuple = (("base", ()),)
    if modes_table is not None:
        if not isinstance(modes_table, dict) or not modes_table:
            raise bad('[modes] must hold one table per mode, e.g. [modes.ismc] "controller.ismc" = true')
        listed = []
        for mode, table in modes_table.items():
            if not isinstance(table, dict):
                raise bad(f"modes.{mode} must be a table of \"INSTANCE.PARAM\" = value")
            ov = []
            for key, value in table.items():
                try:
                    inst, param = split_name(key)
                    check_name(inst, param)
                except CarcosimError as e:
                    raise bad(f"modes.{mode}: {e}") from None
                ov.append((inst, param, value))
            try:  # a value of the wrong kind or outside its domain is the spec's fault, not a failed run
                apply_overrides(base_scenario, ov)
            except CarcosimError as e:
                raise bad(f"modes.{mode}: {e}") from None
            listed.append((mode, tuple(ov)))
        modes = tuple(listed)
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not SAFE_NAME.fullmatch(name):
        raise bad(f"name must be 1-100 letters, digits, '_', '-' or '.', starting with a letter or digit (it names the "
                  f"output folder sweep-NAME); got {name!r}")
    for mode, _ov in modes:
        if not SAFE_NAME.fullmatch(str(mode)):
            raise bad(f"mode name {mode!r} must be 1-100 letters, digits, '_', '-' or '.' (it names runs)")
    n_grid = math.prod(len(v.args) for v in varied if v.kind == "grid")
    if samples * n_grid * len(modes) > MAX_RUNS:
        raise bad(f"{samples} samples x {n_grid} grid points x {len(modes)} modes = {samples * n_grid * len(modes)} "
                  f"runs, more than the {MAX_RUNS} a sweep may plan")
    spec = SweepSpec(name=name, base=str(base), samples=samples, seed=seed,
                     varied=tuple(varied), modes=modes, step=data.get("step"), stop=data.get("stop"),
                     coupling=coupling, source=data)
    # the fixed part must be valid: a bad step or stop is the spec's fault, not a failed run
    try:
        base_scenario.with_settings(step=spec.step, stop=spec.stop)
    except InvalidParameter as e:
        raise bad(str(e)) from None
    return spec


# --- the runs ---------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Run:
    """One co-simulation of a sweep: realization ``r`` in ``mode``, with the sampled ``values``."""

    run: str
    realization: int
    mode: str
    values: tuple  # ((INSTANCE.PARAM, value), ...) in [vary] order
    mode_overrides: tuple


def sample_values(spec: SweepSpec, r: int) -> tuple:
    """The varied values of realization ``r``: deterministic in (spec, r)."""

    rng = np.random.default_rng([spec.seed, r])
    grid = spec.grid_points[r // spec.samples]
    out = []
    for v in spec.varied:
        if v.kind == "grid":
            out.append((v.name, grid[v.name]))
        elif v.kind == "uniform":
            out.append((v.name, float(rng.uniform(v.args[0], v.args[1]))))
        else:
            out.append((v.name, float(rng.normal(v.args[0], v.args[1]))))
    return tuple(out)


def plan_runs(spec: SweepSpec) -> list:
    """Every run of the sweep, in run order (realization, then mode in spec order)."""
    runs = []
    width = max(4, len(str(spec.realizations - 1)))
    for r in range(spec.realizations):
        values = sample_values(spec, r)
        for mode, ov in spec.modes:
            runs.append(Run(f"{r:0{width}d}-{mode}", r, mode, values, ov))
    return runs


_SHIPPED: dict[str, Path] = {}  # sha-256 of shipped .ssp bytes -> its file in this process's private folder


def _ssp_file(ssp_path, ssp_bytes):
    """The .ssp to load on this worker: the path when it exists here, else the shipped bytes, written once per
    process into a private folder (mkdtemp, mode 0700: no other user can plant or change the file) and removed
    at exit."""
    if ssp_bytes is None:
        return Path(ssp_path)
    digest = hashlib.sha256(ssp_bytes).hexdigest()
    cached = _SHIPPED.get(digest)
    if cached is None or not cached.is_file():
        folder = Path(tempfile.mkdtemp(prefix="carcosim-ssp-"))
        atexit.register(shutil.rmtree, folder, True)
        cached = folder / "shipped.ssp"
        fd = os.open(cached, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "wb") as f:
            f.write(ssp_bytes)
        _SHIPPED[digest] = cached
    return cached


def run_one(run: Run, base, settings, ssp_path, ssp_bytes=None) -> dict:
    """Co-simulate one run and evaluate it; never raises: a failure is a row with its message.

    ``base`` is the base :class:`~carcosim.scenarios.Scenario` (step and stop applied), ``settings`` a
    :class:`~carcosim.cosim.RunSettings`.
    """
    row = {"run": run.run, "realization": run.realization, "mode": run.mode, "status": "ok", "error": ""}
    row.update(dict(run.values))
    t0 = time.perf_counter()
    try:
        overrides = [split_name(name) + (value,) for name, value in run.values]
        sc = apply_overrides(base, list(run.mode_overrides) + overrides)
        res = run_scenario(sc, _ssp_file(ssp_path, ssp_bytes), None, settings)
        cols = res.columns
        for key, value in metrics(cols).items():
            if isinstance(value, list):
                for i, x in enumerate(value, 1):
                    row[f"{key}_{i}"] = x
            else:
                row[key] = value
        result = checks(cols, sc, settings.coupling, res.fmi_calls_ok)
        for c in result:
            row[f"check_{c['name']}"] = "pass" if c["pass"] else "fail"
        row["checks_pass"] = all(c["pass"] for c in result)
    except CarcosimError as e:
        row.update(status="failed", error=str(e).splitlines()[0])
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


def _text(value) -> str:
    """A cell's text (unquoted): floats as repr, booleans as true/false, missing as empty, one line."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value).replace("\r", " ").replace("\n", " ")


def _quote(text: str) -> str:
    if any(ch in text for ch in ',"'):
        return '"' + text.replace('"', '""') + '"'
    return text


def _cell(value) -> str:
    return _quote(_text(value))


def _line(columns, row) -> str:
    return ",".join(_cell(row.get(c)) for c in columns) + "\n"


def read_rows(path) -> list:
    """The rows of a runs.csv as dicts of strings (a torn last line is ignored)."""

    path = Path(path)
    if path.is_dir():
        path = path / RUNS_FILE
    if not path.is_file():
        raise SweepError(f"no sweep rows at {str(path)!r}")
    text = path.read_text(encoding="utf-8")
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    return list(csv.DictReader(text.splitlines()))


def _damaged(row: dict, columns) -> bool:
    """A row that is not a whole record of a finished run: missing or extra cells, an unknown status."""
    if None in row or any(row.get(c) is None for c in columns):
        return True
    if row["status"] not in ("ok", "failed") or not row["realization"].isdigit():
        return True
    try:
        float(row["wall_time_s"])
    except ValueError:
        return True
    return False


class RowLog:
    """runs.csv, appended one whole line per ``write``; on open, resumes what an earlier (killed) run wrote."""

    def __init__(self, out_dir: Path, columns: tuple):
        self.path = out_dir / RUNS_FILE
        self.columns = columns
        header = ",".join(columns) + "\n"
        self.done: dict[str, dict] = {}
        if self.path.is_file():
            raw = self.path.read_bytes()
            keep = raw[: raw.rfind(b"\n") + 1]  # a torn last line (killed mid-write) is dropped
            if keep and not keep.startswith(header.encode()):
                raise SweepError(f"{self.path} has other columns than this sweep; use another --out folder")
            if len(keep) != len(raw):
                with open(self.path, "r+b") as f:
                    f.truncate(len(keep))
            if not keep:
                self.path.write_text(header, encoding="utf-8")
            for n, row in enumerate(read_rows(self.path), start=2):
                if _damaged(row, columns):
                    print(f"carcosim: warning: {self.path} line {n} is damaged; its run will be done again",
                          file=sys.stderr)
                    continue
                self.done.setdefault(row["run"], row)
        else:
            self.path.write_text(header, encoding="utf-8")
        self.fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)

    def write(self, row: dict):
        os.write(self.fd, _line(self.columns, row).encode("utf-8"))
        self.done[row["run"]] = {c: _text(row.get(c)) for c in self.columns}

    def close(self):
        os.close(self.fd)

    def rewrite_in_order(self, runs):
        """All runs done: rewrite runs.csv in run order (each run once), atomically."""
        with atomic_file(self.path, "w", encoding="utf-8", newline="\n") as f:
            f.write(",".join(self.columns) + "\n")
            for r in runs:
                f.write(",".join(_quote(self.done[r.run].get(c, "")) for c in self.columns) + "\n")


# --- executors ----------------------------------------------------------------------------------------------------

def _local_results(todo, args, workers):
    if workers == 1:
        for run in todo:
            yield run_one(run, *args)
        return


    # spawn: a worker starts clean (no FMU, thread or lock inherited from the parent)
    scratch, pool, futures, finished = None, None, [], False
    try:
        scratch = tempfile.mkdtemp(prefix="carcosim-workers-")  # the workers' temporary files, removed at the end
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_worker_init, initargs=(scratch,))
        futures = [pool.submit(run_one, run, *args) for run in todo]
        for fut in as_completed(futures):
            try:
                row = fut.result()
            except BrokenProcessPool:
                raise WorkerDied("a worker process died (killed, or out of memory) while running a run; the "
                                 "finished runs are kept: run the same command again to resume") from None
            yield row
        finished = True
    finally:
        for fut in futures:
            fut.cancel()
        try:
            if pool is not None:
                if not finished:  # interrupted, terminated or broken: the workers stop now, not after their runs
                    for proc in list((getattr(pool, "_processes", None) or {}).values()):
                        proc.kill()
                pool.shutdown(wait=True, cancel_futures=True)
        finally:
            if scratch is not None:
                shutil.rmtree(scratch, ignore_errors=True)


def _worker_init(scratch):
    """A local worker: Ctrl-C is the parent's to handle (it stops the workers), and a worker dies with its parent
    (SIGKILL or SIGTERM of the parent no longer leaves workers running)."""

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    tempfile.tempdir = scratch
    try:

        PR_SET_PDEATHSIG = 1
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):  # not Linux: the parent's clean-up still stops the workers
        pass
    if os.getppid() == 1:  # the parent died before the line above
        os._exit(1)


def _dask_results(todo, args, workers, scheduler):
    try:
        from dask.distributed import Client, LocalCluster, as_completed  # lazy: start-up time
    except ImportError:
        raise SweepError("Dask is not installed: pip install 'carcosim[dask]'") from None
    base, settings, ssp_path = args
    cluster = None
    try:
        if scheduler:
            try:
                client = Client(scheduler, timeout="10s")
            except (OSError, TimeoutError) as e:
                raise SweepError(f"cannot reach the Dask scheduler {scheduler!r}: {e}") from None
        else:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
            client = Client(cluster)
        try:
            # the workers may not see this machine's files: the .ssp travels once, by value
            ssp_bytes = client.scatter(Path(ssp_path).read_bytes(), broadcast=True)
            futures = [client.submit(run_one, run, base, settings, str(ssp_path), ssp_bytes, pure=False)
                       for run in todo]
            try:
                for fut in as_completed(futures):
                    yield fut.result()
            finally:
                client.cancel(futures)
        finally:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()


@dataclass
class SweepResult:
    out_dir: Path
    runs: int
    ran: int
    skipped: int
    failed: int
    wall_time: float  # of the runs (not the summary)
    summary: dict


def _file_digest(path) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def _input_digests(spec: SweepSpec, ssp_path) -> dict:
    """What a sweep's rows depend on besides its spec: the .ssp (the FMUs) and a base scenario file's content."""
    inputs = {"SSP file": _file_digest(ssp_path)}
    if spec.base not in BUILTIN:
        inputs["base scenario file"] = _file_digest(spec.base)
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
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    inputs = _input_digests(spec, ssp_path)
    record = {"spec": spec.source, "fingerprint": spec.fingerprint(), "name": spec.name, "inputs": inputs}
    record_path = out_dir / "sweep.json"
    if record_path.is_file():
        try:
            old = json.loads(record_path.read_text())
        except ValueError:
            old = {}
        if old.get("fingerprint") != record["fingerprint"]:
            raise SweepError(f"{out_dir} holds another sweep ({old.get('name', '?')}); use another --out folder")
        changed = [k for k, v in inputs.items() if (old.get("inputs") or {}).get(k) != v]
        if changed:
            raise SweepError(f"{out_dir} holds runs of this sweep made with another {' and '.join(changed)} "
                             "(changed since, or not recorded); its rows would mix two models: use another --out "
                             "folder, or remove it to start again")
    else:

        write_json_atomic(record_path, record)
    runs = plan_runs(spec)
    base = get_scenario(spec.base).with_settings(step=spec.step, stop=spec.stop)
    settings = RunSettings(coupling=spec.coupling)
    log = RowLog(out_dir, columns_of(spec))
    planned = {r.run for r in runs}
    todo = [r for r in runs if r.run not in log.done]
    skipped = len(runs) - len(todo)
    stray = set(log.done) - planned
    if stray:
        log.close()
        raise SweepError(f"{log.path} holds runs this sweep does not plan ({sorted(stray)[:3]}...)")
    failed = 0
    bar = None
    t0 = time.perf_counter()
    if progress and todo:
        from tqdm import tqdm  # lazy: start-up time

        bar = tqdm(total=len(todo), unit="run", desc=spec.name)
        if skipped:
            bar.write(f"carcosim: {skipped} of {len(runs)} runs already in {log.path}; running the other {len(todo)}")
    args = (base, settings, ssp_path)
    try:
        results = (_dask_results(todo, args, workers, scheduler) if (scheduler or dask_local)
                   else _local_results(todo, args, workers))
        for row in results:
            log.write(row)
            failed += row["status"] != "ok"
            if bar is not None:
                bar.update(1)
                bar.set_postfix(failed=failed, refresh=False)
    finally:
        if bar is not None:
            bar.close()
        log.close()
    wall = time.perf_counter() - t0
    log.rewrite_in_order(runs)
    summary = summarize(out_dir, spec)
    return SweepResult(out_dir, len(runs), len(todo), skipped, failed, wall, summary)


# --- the summary ------------------------------------------------------------------------------------------------

def _float(text):
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


def summarize(out_dir, spec: SweepSpec) -> dict:
    """Per mode: counts and the distribution of the errors and chattering; the most influential parameter.

    Influence of a varied parameter: the largest |Spearman rank correlation| between it and the RMS position
    error over the successful runs of any mode. Writes summary.json, summary.md, boxplots.png, scatter.png.
    """

    out_dir = Path(out_dir)
    rows = read_rows(out_dir)
    modes = [m for m, _ in spec.modes]
    summary: dict = {"sweep": spec.name, "runs": len(rows), "modes": {}, "influence": {}}
    ok = {m: [r for r in rows if r["mode"] == m and r["status"] == "ok"] for m in modes}
    for m in modes:
        mine = [r for r in rows if r["mode"] == m]
        entry = {"runs": len(mine), "ok": len(ok[m]), "failed": len(mine) - len(ok[m]),
                 "checks_pass": sum(r.get("checks_pass") == "true" for r in ok[m])}
        for key in SUMMARY_METRICS:
            x = np.array([_float(r[key]) for r in ok[m]])
            x = x[np.isfinite(x)]
            entry[key] = ({"min": float(x.min()), "p5": float(np.percentile(x, 5)),
                           "median": float(np.median(x)), "mean": float(x.mean()),
                           "p95": float(np.percentile(x, 95)), "max": float(x.max())} if len(x) else None)
        summary["modes"][m] = entry
    for v in spec.varied:
        best = 0.0
        for m in modes:
            pv = np.array([_float(r[v.name]) for r in ok[m]])
            ev = np.array([_float(r["rms_position_error_m"]) for r in ok[m]])
            good = np.isfinite(pv) & np.isfinite(ev)
            if good.sum() >= 3 and np.ptp(pv[good]) > 0 and np.ptp(ev[good]) > 0:
                best = max(best, abs(_spearman(pv[good], ev[good])))
        summary["influence"][v.name] = best
    summary["most_influential"] = (max(summary["influence"], key=summary["influence"].get)
                                   if summary["influence"] else None)

    write_json_atomic(out_dir / "summary.json", summary)
    _plots(out_dir, spec, ok, summary)
    (out_dir / "summary.md").write_text(summary_markdown(summary), encoding="utf-8")
    return summary


def _spearman(a, b) -> float:

    ra = np.argsort(np.argsort(a)).astype(float)
    rb = np.argsort(np.argsort(b)).astype(float)
    return float(np.corrcoef(ra, rb)[0, 1])


def _plots(out_dir, spec, ok, summary):
    import matplotlib  # lazy: start-up time

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: start-up time

    modes = list(ok)
    labels = {"rms_position_error_m": "RMS position error [m]", "peak_position_error_m": "peak position error [m]",
              "chattering_u1_per_s": "chattering u1 [m/s^2]", "chattering_u2_per_s": "chattering u2 [rad/s^2]"}
    fig, axes = plt.subplots(1, len(SUMMARY_METRICS), figsize=(4 * len(SUMMARY_METRICS), 4))
    for ax, key in zip(axes, SUMMARY_METRICS, strict=True):
        data = [np.array([_float(r[key]) for r in ok[m]]) for m in modes]
        data = [d[np.isfinite(d)] if len(d) else np.array([np.nan]) for d in data]
        ax.boxplot(data)
        ax.set_xticks(range(1, len(modes) + 1), modes)
        ax.set(title=labels[key], ylabel=labels[key])
    fig.suptitle(f"sweep {spec.name}: steady window (t >= 8 s), successful runs")
    fig.tight_layout()
    fig.savefig(out_dir / "boxplots.png", dpi=100)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    p = summary["most_influential"]
    for m in modes:
        if p is not None:
            ax.plot([_float(r[p]) for r in ok[m]], [_float(r["rms_position_error_m"]) for r in ok[m]], "o",
                    ms=3, label=m)
    ax.set(xlabel=p or "(nothing varied)", ylabel="RMS position error [m]",
           title=f"sweep {spec.name}: RMS error against the most influential parameter")
    if modes and p is not None:
        ax.legend()
    fig.tight_layout()
    fig.savefig(out_dir / "scatter.png", dpi=100)
    plt.close(fig)
