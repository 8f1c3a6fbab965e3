"""Observers of an execution: each receives the recorded rows in blocks (:class:`CsvObserver` streams them to
results.csv, formatted by :func:`format_rows`; :class:`MemoryObserver` keeps them in memory)."""

from __future__ import annotations

import collections
import os
import queue
import threading
from typing import Protocol

import numpy as np

from ..io.results import ResultWriter, repr_lines
from . import kernel

__all__ = ["Observer", "CsvObserver", "MemoryObserver", "Columns", "BLOCK_ROWS", "FORMATTERS", "QUEUED_BLOCKS",
           "format_rows"]

BLOCK_ROWS = 2048  # rows an observer receives at a time
QUEUED_BLOCKS = 4  # blocks a CsvObserver may have on their way to its file before it waits for the oldest
FORMATTERS = min(2, os.cpu_count() or 1)  # a CsvObserver's formatter threads


def format_rows(block) -> bytes | memoryview:
    """The lines of results.csv for ``block``: the bytes of :func:`~carcosim.io.results.repr_lines`, formatted by
    the C kernel when it is built (cosim/_rowformat.cpp, a fifth of repr's time), else by repr.

    Parameters
    ----------
    block : array_like
        A (rows, columns) array of floats.

    Returns
    -------
    bytes or memoryview
        ASCII.
    """
    block = np.ascontiguousarray(block, dtype=np.float64)
    k = kernel.load()
    if k is not None and block.ndim == 2:
        return k.format_rows(block)
    return repr_lines(block.tolist())


class Observer(Protocol):
    """What an execution calls: ``start(columns)``, ``record(block)`` per block of rows, ``finish(complete)``."""

    def start(self, columns) -> None: ...

    def record(self, block) -> None: ...

    def finish(self, complete: bool) -> None: ...


class _FormatJob:
    """One block on its way to results.csv: formatted by a formatter thread, written by the observer's caller."""

    __slots__ = ("block", "rows", "lines", "error", "done")

    def __init__(self, block):
        self.block, self.rows, self.lines, self.error = block, len(block), None, None
        self.done = threading.Event()


def _format_jobs(jobs: queue.SimpleQueue) -> None:
    """A formatter thread: format each job's block until None (the kernel's formatter releases the Python lock)."""
    while (job := jobs.get()) is not None:
        try:
            job.lines = format_rows(job.block)
        except BaseException as e:  # noqa: BLE001 - raised by the thread that writes the job
            job.error = e
        finally:
            job.block = None
            job.done.set()


class CsvObserver:
    """Writes every recorded variable to ``DIR/results.csv`` (partial while running, incomplete on failure).

    With the C kernel built, the blocks are formatted on :data:`FORMATTERS` threads of the observer's own while the
    FMUs step (the kernel's formatter releases the Python lock): :meth:`record` hands over a copy of the block and
    writes, in order, the blocks already formatted, waiting for the oldest when :data:`QUEUED_BLOCKS` are on their
    way; :meth:`finish` writes the rest. Every write happens in the caller's thread, so a failure to write is
    raised where it was before, by :meth:`record` or :meth:`finish`."""

    def __init__(self, out_dir):
        self.out_dir = out_dir
        self.writer: ResultWriter | None = None
        self.path = None
        self._jobs: queue.SimpleQueue | None = None
        self._threads: list[threading.Thread] = []
        self._pending: collections.deque = collections.deque()  # _FormatJob, oldest first
        self._broken = False  # a write failed: nothing more is written

    def start(self, columns):
        self.writer = ResultWriter(self.out_dir, columns=columns)
        self._pending.clear()
        self._broken = False
        if kernel.load() is not None:  # without the kernel, repr formats in Python: a thread would gain nothing
            self._jobs = queue.SimpleQueue()
            self._threads = [threading.Thread(target=_format_jobs, args=(self._jobs,), name="carcosim-format",
                                              daemon=True) for _ in range(FORMATTERS)]
            for t in self._threads:
                t.start()

    def record(self, block):
        """``block``: a (rows, columns) array, valid during the call only."""
        if self.writer is None:
            raise RuntimeError("CsvObserver.record before start")
        if self._jobs is None:
            self.writer.write_lines(format_rows(block), len(block))
            return
        job = _FormatJob(np.array(block, dtype=np.float64, order="C"))  # a copy: the caller reuses the block
        self._pending.append(job)
        self._jobs.put(job)
        self._write(keep=QUEUED_BLOCKS)

    def _write(self, keep: int) -> None:
        """Write the formatted blocks in order: those ready, and more, waiting for each, until at most ``keep`` are
        on their way. After a failure nothing more is written (the file would miss the rows of the block that
        failed)."""
        writer, pending = self.writer, self._pending
        if writer is None:
            raise RuntimeError("CsvObserver: no file before start")
        while pending and (pending[0].done.is_set() or len(pending) > keep):
            job = pending.popleft()
            job.done.wait()
            if self._broken:
                continue
            try:
                if job.error is not None:
                    raise job.error
                writer.write_lines(job.lines, job.rows)
            except BaseException:
                self._broken = True
                raise

    def finish(self, complete: bool):
        """Write what is on its way, then results.csv (``complete``) or results.incomplete.csv. A failure to write
        keeps the rows written before it as results.incomplete.csv, and is raised when the run was complete (a
        failed run keeps its own error)."""
        if self.writer is None:
            return
        failure = None
        try:
            self._write(keep=0)
        except BaseException as e:  # noqa: BLE001 - raised below, once the file is closed
            failure = e
        finally:
            self._stop_formatters()
        self.path = self.writer.close(complete and failure is None)
        if failure is not None and complete:
            raise failure

    def _stop_formatters(self) -> None:
        if self._jobs is not None:
            for _ in self._threads:
                self._jobs.put(None)
            for t in self._threads:
                t.join()
            self._jobs, self._threads = None, []
        self._pending.clear()


class MemoryObserver:
    """Keeps every recorded row in memory; :meth:`columns` gives ``{column: array}`` like :func:`read_results`.

    An execution that knows its number of rows asks :meth:`reserve` for the array of them and records straight
    into it, so that keeping the rows costs no copy; blocks from elsewhere are copied in."""

    def __init__(self):
        self.names: tuple[str, ...] = ()
        self._data = np.zeros((0, 0))
        self._rows = 0  # rows of _data recorded
        self.complete = False

    def start(self, columns):
        self.names = tuple(columns)
        self._data, self._rows = np.zeros((0, len(self.names))), 0  # a new array: earlier columns stay as they were

    def reserve(self, rows: int, width: int) -> np.ndarray:
        """The (rows, width) array an execution may record into, block after block (each block then passed to
        :meth:`record`, which copies nothing)."""
        self._data, self._rows = np.empty((rows, width)), 0
        return self._data

    def record(self, block):
        n, data = len(block), self._data
        if self._rows + n > len(data):  # more rows than reserved: grow (a caller that reserved nothing)
            grown = np.empty((max(2 * len(data), self._rows + n, 1024), len(self.names)))
            grown[:self._rows] = data[:self._rows]
            self._data = data = grown
        into = data[self._rows:self._rows + n]
        if into.__array_interface__["data"][0] != block.__array_interface__["data"][0]:
            into[...] = block  # not recorded in place
        self._rows += n

    def finish(self, complete: bool):
        self.complete = complete

    def columns(self) -> "Columns":
        """``{column: array}`` (views of the rows kept), which also keeps the rows as one 2-D array."""
        return Columns(self.names, self._data[:self._rows])


class Columns(dict):
    """``{column: 1-D array}``, the columns of ``rows``, a (rows, columns) array kept as :attr:`rows`: whoever
    needs every value (the finiteness check) reads it in one pass instead of one strided pass per column."""

    def __init__(self, names, rows):
        super().__init__((name, rows[:, i]) for i, name in enumerate(names))
        self.rows = rows
