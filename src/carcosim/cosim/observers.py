"""Observers of an execution: each receives the recorded rows in blocks (:class:`CsvObserver` streams them to
results.csv, formatted by :func:`format_rows`; :class:`MemoryObserver` keeps them in memory)."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from ..io.results import ResultWriter, repr_lines
from . import kernel

__all__ = ["Observer", "CsvObserver", "MemoryObserver", "BLOCK_ROWS", "format_rows"]

BLOCK_ROWS = 2048  # rows an observer receives at a time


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


class CsvObserver:
    """Writes every recorded variable to ``DIR/results.csv`` (partial while running, incomplete on failure)."""

    def __init__(self, out_dir):
        self.out_dir = out_dir
        self.writer: ResultWriter | None = None
        self.path = None

    def start(self, columns):
        self.writer = ResultWriter(self.out_dir, columns=columns)

    def record(self, block):
        """``block``: a (rows, columns) array, valid during the call only."""
        if self.writer is None:
            raise RuntimeError("CsvObserver.record before start")
        self.writer.write_lines(format_rows(block), len(block))

    def finish(self, complete: bool):
        if self.writer is not None:
            self.path = self.writer.close(complete)


class MemoryObserver:
    """Keeps every recorded row in memory; :meth:`columns` gives ``{column: array}`` like :func:`read_results`."""

    def __init__(self):
        self.names: tuple[str, ...] = ()
        self.blocks: list = []
        self.complete = False

    def start(self, columns):
        self.names = tuple(columns)
        self.blocks = []

    def record(self, block):
        self.blocks.append(block.copy())

    def finish(self, complete: bool):
        self.complete = complete

    def columns(self) -> dict:
        data = np.concatenate(self.blocks) if self.blocks else np.zeros((0, len(self.names)))
        return {name: data[:, i] for i, name in enumerate(self.names)}
