"""Where the runs execute: this process, local worker processes (spawned) or a Dask cluster."""

from __future__ import annotations

import logging
import multiprocessing
import os
import shutil
import signal
import tempfile
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

from .._malloc import keep_freed_memory
from .._private import kill_pool_workers, release_scheduler_workdir
from ..errors import SweepError, WorkerDied
from ..interrupts import HeldInterrupt, multiprocessing_parent, set_up_child, starting_children
from ..io.bounded import excerpt
from ..io.tempdirs import temp_prefix
from .runs import run_one


def spare_core(workers: int) -> bool:
    """Whether this machine has a core beyond ``workers`` busy processes (for each run's reference thread)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        cores = os.cpu_count() or 1
    return workers < cores


def _local_results(todo, args, workers):
    base, settings, ssp_path = args
    overlap = spare_core(workers)
    if workers == 1:
        for run in todo:
            yield run_one(run, base, settings, ssp_path, overlap=overlap)
        return

    # in batches (a task pickles its arguments, the base scenario included, and passes two queues: measured,
    # paper-robustness on 2 workers, 63 runs/s steady with a task a run, 80 with these batches), of whole
    # realizations: a realization's modes run one after another in one worker, whose references share the
    # disturbance terms of the realization's perturbation (Kernel.share_terms)
    with SpawnedPool(workers) as pool:
        futures = [pool.submit(run_many, batch, base, settings, ssp_path, None, overlap)
                   for batch in realization_batches(todo, workers)]
        for fut in as_completed(futures):
            try:
                rows = fut.result()
            except BrokenProcessPool:
                raise WorkerDied("a worker process died (killed, or out of memory) while running a run; the "
                                 "finished runs are kept: run the same command again to resume") from None
            yield from rows


class SpawnedPool:
    """Local worker processes, spawned (a worker starts clean: no FMU, thread or lock inherited from the parent),
    with a private folder for their temporary files: a sweep's workers, the demo's figure drawer.

    The workers are spawned by the submissions: a signal meanwhile would interrupt a worker's start-up (a Ctrl-C
    reaches the whole process group) or leave it without its start-up data, and it would print a traceback; so
    they start with the signals blocked (:func:`~carcosim.interrupts.starting_children`) until
    :func:`_worker_init`, which leaves Ctrl-C to the parent and has them die with it. A block left by an exception
    (interrupted, terminated, a worker's failure, a generator closed) kills the workers now rather than after their
    tasks; either way the folder is removed."""

    def __init__(self, workers: int):
        self.workers = workers
        self.pool: ProcessPoolExecutor | None = None
        self.scratch: str | None = None

    def __enter__(self) -> "SpawnedPool":
        self.scratch = tempfile.mkdtemp(prefix=temp_prefix("workers"))
        try:  # (the pool's queues start multiprocessing's resource tracker, whose launch unblocks SIGINT and SIGTERM:
            # before any block of starting_children)
            self.pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=multiprocessing.get_context("spawn"),
                                            initializer=_worker_init, initargs=(self.scratch,))
        except BaseException:
            shutil.rmtree(self.scratch, ignore_errors=True)
            raise
        return self

    def submit(self, fn, *args, **kwargs):
        """``fn(*args, **kwargs)`` in a worker: its future."""
        assert self.pool is not None, "SpawnedPool.submit outside its with block"
        with starting_children():
            return self.pool.submit(fn, *args, **kwargs)

    def __exit__(self, exc_type, exc, tb) -> None:
        # the queued tasks are cancelled by shutdown(cancel_futures=True), in the pool's own thread: a future
        # cancelled from here could be one that thread is marking failed after the kill below (Python 3.11 then
        # prints an InvalidStateError traceback from that thread)
        try:
            if self.pool is not None:
                if exc_type is not None:  # interrupted, terminated or broken: the workers stop now
                    kill_pool_workers(self.pool)
                self.pool.shutdown(wait=True, cancel_futures=True)
        finally:
            if self.scratch is not None:
                shutil.rmtree(self.scratch, ignore_errors=True)


def _worker_init(scratch):
    """A local worker: Ctrl-C is the parent's to handle (it stops the workers), a SIGTERM ends it, and it dies with
    its parent (SIGKILL or SIGTERM of the parent no longer leaves workers running)."""
    set_up_child({signal.SIGINT: signal.SIG_IGN}, parent=multiprocessing_parent())
    tempfile.tempdir = scratch
    keep_freed_memory()  # run after run: freed rows are reused, not faulted in again


MAX_BATCH = 16  # runs per task at most
GUIDED = 4  # a batch takes about the runs left / (GUIDED x workers)


def realization_batches(todo, workers: int) -> list:
    """The runs ``todo`` (in run order) as the tasks of ``workers`` workers: consecutive batches of whole
    realizations (a realization's modes in one batch), guided: each takes about the runs left / (:data:`GUIDED`
    x workers), at most :data:`MAX_BATCH` runs, at least one realization. The first batches are large (a task's
    own cost, its pickling and scheduling, spread over many runs), the last small (no worker waits long at the end
    for another's last batch, and a stop loses little)."""
    groups: list = []
    for run in todo:
        if groups and groups[-1][-1].realization == run.realization:
            groups[-1].append(run)
        else:
            groups.append([run])
    batches, left, i = [], len(todo), 0
    while i < len(groups):
        size = max(1, min(MAX_BATCH, left // (GUIDED * max(1, workers))))
        batch = list(groups[i])
        i += 1
        while i < len(groups) and len(batch) + len(groups[i]) <= size:
            batch += groups[i]
            i += 1
        batches.append(batch)
        left -= len(batch)
    return batches


def run_many(runs, base, settings, ssp_path, ssp_bytes, overlap=False) -> list:
    """:func:`~carcosim.sweep.runs.run_one` of each run of a batch, in order (one task of the local pool or of
    Dask)."""
    return [run_one(run, base, settings, ssp_path, ssp_bytes, overlap) for run in runs]


def _scheduler_workers(client) -> int:
    """The workers an existing Dask scheduler has now (1 if it cannot say)."""
    try:
        return max(1, len(client.scheduler_info().get("workers", {})))
    except Exception:  # noqa: BLE001 - only a batch size depends on it
        return 1


SCHEDULER_TIMEOUT = 10.0  # s, to connect to a scheduler and exchange Dask's handshake with it


def probe_scheduler(address: str, timeout: float = SCHEDULER_TIMEOUT) -> None:
    """Connect to the Dask scheduler ``address`` and exchange Dask's handshake, within ``timeout`` seconds in all,
    then close the connection: what Dask's Client does first, but bounded. Dask bounds the connect and not the
    handshake, so a port that speaks another protocol (the dashboard's HTTP, printed under the scheduler's address)
    kept the sweep waiting for ever, holding its folder; an HTTP answer, read as Dask's frame lengths, asked for
    exabytes.

    Raises
    ------
    SweepError
        Naming the address and what it did.
    """
    import asyncio

    try:
        from distributed.comm import connect  # lazy: start-up time
    except ImportError:
        raise SweepError("Dask is not installed: pip install 'carcosim[dask]'") from None

    async def handshake():
        comm = await asyncio.wait_for(connect(address, timeout=timeout), timeout)
        await comm.close()

    try:
        asyncio.run(handshake())
    except (asyncio.TimeoutError, TimeoutError):
        raise SweepError(f"the Dask scheduler {excerpt(address)} did not answer Dask's handshake within "
                         f"{timeout:g} s: is it another service's port (the dashboard's, HTTP)? A scheduler's "
                         "address is the one it prints as 'Scheduler at: tcp://...'") from None
    except (OSError, ValueError, TypeError) as e:  # ValueError, TypeError: an address Dask cannot parse
        raise SweepError(f"cannot reach the Dask scheduler {excerpt(address)}: {excerpt(str(e), 200)}") from None
    except Exception as e:  # noqa: BLE001 - what it answered is no Dask message (MemoryError, a decoding error)
        raise SweepError(f"{excerpt(address)} does not speak Dask's protocol ({type(e).__name__}"
                         f"{': ' + excerpt(str(e), 120) if str(e) else ''}): is it a Dask scheduler's address?") \
            from None


def _dask_results(todo, args, workers, scheduler):
    try:
        from dask.distributed import Client, LocalCluster, as_completed  # lazy: start-up time
    except ImportError:
        raise SweepError("Dask is not installed: pip install 'carcosim[dask]'") from None
    base, settings, ssp_path = args
    cluster, scratch = None, None
    log = logging.getLogger("distributed")
    level = log.level
    try:
        if scheduler:  # (run_sweep probed it: probe_scheduler)
            try:
                client = Client(scheduler, timeout="10s")
            except (OSError, TimeoutError, ValueError, TypeError) as e:  # ValueError: an address Dask cannot parse
                raise SweepError(f"cannot reach the Dask scheduler {excerpt(scheduler)}: {excerpt(str(e), 200)}") \
                    from None
        else:
            from multiprocessing import resource_tracker

            resource_tracker.ensure_running()  # its launch unblocks SIGINT and SIGTERM: before the block below
            # the workers start with the signals blocked, until dask_worker.dask_setup has set their handlers; a
            # signal meanwhile is delivered here once the cluster exists (so that it is closed below)
            scratch = tempfile.mkdtemp(prefix=temp_prefix("dask"))  # the workers' files: private, removed at the end
            with starting_children():
                # (two workspaces: a starting worker purges what it takes for leftovers in its own)
                # no dashboard; the scheduler's own HTTP server (health, metrics) on a free port of the loopback:
                # on 8787, its default, a second cluster on this machine (a second sweep, a notebook's) made Dask
                # warn the user that the port was taken
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       dashboard_address=None, local_directory=os.path.join(scratch, "workers"),
                                       scheduler_kwargs={"local_directory": os.path.join(scratch, "scheduler"),
                                                         "dashboard_address": "127.0.0.1:0"},
                                       preload=["carcosim.sweep.dask_worker"])
            client = Client(cluster)
        try:
            # the workers may not see this machine's files: the .ssp travels once, by value. Dask's blocking calls
            # (scatter, result) are made with the signals held: interrupted inside one, Dask's own cancellation
            # fails on its event loop and prints a traceback (distributed's sync(), seen in the process-group test)
            with HeldInterrupt():
                ssp_bytes = client.scatter(Path(ssp_path).read_bytes(), broadcast=True)
            # runs go in batches (a Dask task costs its scheduler, in this process, about 15 ms of CPU: measured
            # by benchmarks/run.py), small enough that the workers stay busy and a stop loses little
            n_workers = workers if not scheduler else _scheduler_workers(client)
            # a LocalCluster on a machine with a core to spare: each run's reference on a thread of its own (the
            # cores of a remote scheduler's machines are unknown here: none is assumed spare)
            overlap = not scheduler and spare_core(workers)
            futures = [client.submit(run_many, batch, base, settings, str(ssp_path), ssp_bytes, overlap, pure=False)
                       for batch in realization_batches(todo, n_workers)]
            try:
                for fut in as_completed(futures):
                    with HeldInterrupt():
                        rows = fut.result()
                    yield from rows
            except BaseException:
                log.setLevel(logging.CRITICAL)  # see below
                raise
            finally:
                client.cancel(futures)
        finally:
            client.close()
    except BaseException:
        # stopped (Ctrl-C, SIGTERM, an error): Dask's complaints about the runs and workers it loses as the cluster
        # closes under them, and about its folders as it goes on cleaning up until the process exits (errors in
        # its log), are expected; the one line the CLI prints says what happened. The logger stays quiet.
        log.setLevel(logging.CRITICAL)
        raise
    else:
        log.setLevel(level)
    finally:
        try:
            if cluster is not None:
                cluster.close()
        finally:
            if scratch is not None:
                # Dask removes the scheduler's folder when the scheduler is collected, perhaps only as the
                # process exits, and logs an error if it is gone by then: release it now (Dask's WorkDir.release)
                if cluster is not None:
                    release_scheduler_workdir(cluster)
                shutil.rmtree(scratch, ignore_errors=True)
