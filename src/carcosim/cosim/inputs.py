"""A system's input table: values over time for inputs no connection drives (a CSV: ``time``, then one column per
input), read and checked once (:func:`read_input_table`), and sampled at each communication point
(:func:`sample_inputs`) into the values the step loop gives those inputs.

Sampling, at each ``t_n = start + n * step``: a Real is interpolated linearly between the rows around ``t_n``; an
Integer or a Boolean holds the value of the last row at or before ``t_n``. Two rows of one time are an event: from
that time on, the second row's value (right-continuous). Before the first row, the first row's values; after the
last, the last row's (held).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import OverrideError

__all__ = ["InputTable", "read_input_table", "check_input_table", "sample_inputs", "MAX_INPUT_VALUES"]

MAX_INPUT_VALUES = 50_000_000  # sampled values a run holds in memory (steps + 1 times inputs): 400 MB of doubles


@dataclass(frozen=True, eq=False)
class InputTable:
    """An input table as read: its file, its times (non-decreasing), its columns ``{name: values}`` in order."""

    path: str
    time: np.ndarray
    columns: dict


def read_input_table(path) -> InputTable:
    """Read and check an input table: the CSV reader of the validator's cross-check files
    (:func:`~carcosim.fmu.crosscheck.read_table`: a header of names, quoted or not, the time first; numbers and
    true/false; within its size limit).

    Parameters
    ----------
    path : path
        The file.

    Returns
    -------
    InputTable
        Its times and columns.

    Raises
    ------
    OverrideError
        Naming the file and what is wrong: missing or malformed, no ``time`` column first, a name twice, no row or
        no input column, a column of text, a time or a value that is not finite, times that go back.
    """
    from ..fmu.crosscheck import CrossCheckError, read_table

    try:
        names, data, text = read_table(path, "input table")
    except CrossCheckError as e:
        raise OverrideError(str(e)) from None
    where = f"input table {Path(path).name}"
    if text:
        raise OverrideError(f"{where}: {', '.join(text[:5])} holds text; inputs are numbers (and true/false)")
    if not names:
        raise OverrideError(f"{where} has no column besides time: name the inputs it gives")
    return InputTable(str(path), data[:, 0].copy(), {n: data[:, 1 + k].copy() for k, n in enumerate(names)})


def check_input_table(table: InputTable, pairs, n_steps: int) -> None:
    """Refuse a table whose values do not fit the inputs they drive, or that a run could not hold: before the run
    (what :func:`sample_inputs` samples).

    Parameters
    ----------
    table : InputTable
        As read.
    pairs : iterable of (str, str)
        ``(column, "Real" | "Integer" | "Boolean")``: each column and the type of the inputs it gives (a column
        that drives inputs of two types is sampled once for each).
    n_steps : int
        The run's steps.

    Raises
    ------
    OverrideError
        An Integer column with a value that is not a whole number of 32 bits, a Boolean one with a value other
        than 0 and 1, or more values, over every pair, than :data:`MAX_INPUT_VALUES`.
    """
    pairs = list(dict.fromkeys(pairs))
    if (n_steps + 1) * len(pairs) > MAX_INPUT_VALUES:
        raise OverrideError(f"input table {table.path!r}: {len(pairs)} inputs x {n_steps + 1} steps are more than the "
                            f"{MAX_INPUT_VALUES} values a run samples")
    for name, kind in pairs:
        _check_kind(table, name, kind)


def _check_kind(table: InputTable, name: str, kind: str) -> None:
    values = table.columns[name]
    if kind == "Boolean":
        bad = np.flatnonzero((values != 0.0) & (values != 1.0))
        what = "0 or 1 (a Boolean)"
    elif kind == "Integer":
        bad = np.flatnonzero((values != np.round(values)) | (np.abs(values) > 2**31 - 1))
        what = "a whole number of 32 bits (an Integer)"
    else:
        return
    if len(bad):
        raise OverrideError(f"input table {table.path!r}: {name} = {float(values[bad[0]])!r} in data row {bad[0] + 1} "
                            f"is not {what}")


def sample_inputs(table: InputTable, pairs, start: float, step: float, n_steps: int) -> dict:
    """The values of columns of ``table`` at the communication points ``start + n * step``, n = 0 .. n_steps.

    Parameters
    ----------
    table : InputTable
        As read.
    pairs : iterable of (str, str)
        ``(column, "Real" | "Integer" | "Boolean")``, as :func:`check_input_table` takes them.
    start, step : float
        The clock.
    n_steps : int
        The steps.

    Returns
    -------
    dict
        ``{(column, kind): array of n_steps + 1 doubles}``.

    Raises
    ------
    OverrideError
        As :func:`check_input_table`, which the caller has run before (a refusal before the run's folder).
    """
    pairs = list(dict.fromkeys(pairs))
    check_input_table(table, pairs, n_steps)
    t = start + np.arange(n_steps + 1, dtype=float) * step  # as the step loop computes t_n
    time = table.time
    last = np.searchsorted(time, t, side="right") - 1  # the last row at or before t_n (-1: before the first)
    held = np.clip(last, 0, len(time) - 1)
    nxt = np.clip(last + 1, 0, len(time) - 1)
    inside = (last >= 0) & (last < len(time) - 1)
    span = np.where(inside, time[nxt] - time[held], 1.0)  # > 0 inside: time[last + 1] > t_n >= time[last]
    w = np.where(inside, (t - time[held]) / span, 0.0)
    out = {}
    for name, kind in pairs:
        v = table.columns[name]
        out[name, kind] = v[held] + w * (v[nxt] - v[held]) if kind == "Real" else v[held].copy()
    return out
