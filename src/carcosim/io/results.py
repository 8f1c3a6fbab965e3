"""Result files: the column layout shared by ``carcosim reference`` and ``carcosim run``, streaming writer, reader.

``results.csv`` has a ``time`` column and one column per connector, ``INSTANCE.VARIABLE``, one row per
communication point ``t_n = t0 + n h``. Floats are written with Python's shortest round-trip ``repr``, so a file
reads back bit-exactly and two identical runs write identical bytes (the master formats its rows in C, with the
same bytes: cosim.observers.format_rows).
"""

from __future__ import annotations

import contextlib
import json
import os
import warnings
from pathlib import Path

import numpy as np

from ..core.params import CONTROLLER_INPUT_VARIABLES, CONTROLLER_OUTPUT_VARIABLES, PLANT_OUTPUT_VARIABLES
from ..errors import ResultError
from ..interrupts import abandoned_with, result_complete
from .atomic import atomic_file, private_temp, publish
from .bounded import excerpt, read_json

__all__ = ["COLUMNS", "PLANT_OUTPUTS", "CONTROLLER_OUTPUTS", "ResultWriter", "repr_lines", "read_results",
           "write_json_atomic"]

PLANT_OUTPUTS = tuple(n for n, *_ in PLANT_OUTPUT_VARIABLES)
PLANT_INPUTS = ("u1", "u2")  # the connected ones; the disturbance inputs are not recorded
CONTROLLER_INPUTS = tuple(n for n, *_ in CONTROLLER_INPUT_VARIABLES)
CONTROLLER_OUTPUTS = tuple(n for n, *_ in CONTROLLER_OUTPUT_VARIABLES)

# per component: outputs, then inputs (the order in which the master records the connectors)
COLUMNS = (
    ("time",)
    + tuple("plant." + n for n in PLANT_OUTPUTS + PLANT_INPUTS)
    + tuple("controller." + n for n in CONTROLLER_OUTPUTS + CONTROLLER_INPUTS)
)

RESULTS_NAME = "results.csv"
INCOMPLETE_NAME = "results.incomplete.csv"


def repr_lines(rows) -> bytes:
    """The lines of results.csv for ``rows`` (sequences of floats): each value's ``repr``, joined by commas, each
    row ended by a newline, as ASCII.

    Parameters
    ----------
    rows : iterable
        The rows.

    Returns
    -------
    bytes
        The lines.
    """
    return "".join([",".join(map(repr, r)) + "\n" for r in rows]).encode("ascii")


class ResultWriter:
    """Stream rows to ``DIR/results.csv``: written to a partial file as computed, renamed when complete.

    On :meth:`close` with ``complete=False`` the rows computed so far are kept as ``results.incomplete.csv``.
    """

    def __init__(self, out_dir, columns=COLUMNS, name=RESULTS_NAME):
        self.dir = Path(out_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.final = self.dir / name
        fd, self.partial = private_temp(self.final)
        self.columns = tuple(columns)
        self._f = os.fdopen(fd, "wb")
        self._f.write((",".join(self.columns) + "\n").encode("ascii"))
        self.rows = 0
        # the process ended from under the command (an FMU's exit()): the rows so far kept, as for a failure
        self._abandon = abandoned_with(lambda _reason: self.close(complete=False))
        self._abandon.__enter__()

    def write(self, row) -> None:
        """Write one row (a sequence of floats)."""
        self.write_lines(repr_lines((row,)), 1)

    def write_lines(self, lines, rows: int) -> None:
        """Write ``rows`` rows already formatted (the bytes of :func:`repr_lines`); a failure names the file."""
        try:
            self._f.write(lines)
        except OSError as e:  # a file object's error names no file: a full disk, a file size limit
            raise OSError(e.errno, e.strerror, str(self.final)) from None
        self.rows += rows

    def close(self, complete: bool) -> Path:
        """Rename the rows to results.csv (``complete``) or results.incomplete.csv, then remove the other one."""
        self._abandon.__exit__(None, None, None)
        self._f.close()
        target, other = ((self.final, self.dir / INCOMPLETE_NAME) if complete
                         else (self.dir / INCOMPLETE_NAME, self.final))
        publish(self.partial, target)
        other.unlink(missing_ok=True)
        return target

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if not self._f.closed:
            self.close(complete=exc_type is None)
        return False


MAX_RESULTS_BYTES = 4 << 30  # 5,000,001 rows of 21 shortest-repr doubles fit; a larger file is no run of carcosim's
MAX_HEADER_BYTES = 64 << 10
_MAX_VALUE_CHARS = 32  # a double's repr is at most 24 characters; its comma and some slack


def read_results(path, required=(), min_rows: int = 0) -> dict:
    """Read a results.csv (or a folder holding one) into ``{column: numpy array}``; ``required`` names the columns
    it must have and ``min_rows`` the rows (what a check or a plot needs: a file without them is refused, naming
    what it lacks, rather than failing inside the analysis).

    Read as a file from outside: a regular file of at most :data:`MAX_RESULTS_BYTES`, a header line of at most
    64 KiB, each row at most 32 bytes a column, ASCII; anything else is refused at the first line that breaks
    the rule, with memory bounded by one row (a sparse file of zeros is refused at its first 64 KiB).

    Parameters
    ----------
    path : path
        results.csv, or the folder holding it.

    Returns
    -------
    dict
        ``{column name: 1-D float array}``, ``time`` first.

    Raises
    ------
    ResultError
        Missing, not a regular file, too large, or malformed (naming the line).
    """
    path = Path(path)
    if path.is_dir():
        path = path / RESULTS_NAME
    if not path.is_file():
        raise ResultError(f"no results file at {str(path)!r}")
    size = path.stat().st_size
    if size > MAX_RESULTS_BYTES:
        raise ResultError(f"{path}: {size} bytes, more than the {MAX_RESULTS_BYTES} a results file may have")
    with open(path, "rb") as f:
        raw = f.readline(MAX_HEADER_BYTES)
        if not raw.endswith(b"\n"):
            raise ResultError(f"{path}: no header line within its first {MAX_HEADER_BYTES} bytes: not a results file")
        try:
            header = raw.decode("ascii").strip().split(",")
        except UnicodeDecodeError:
            raise ResultError(f"{path}: the header line is not ASCII: not a results file") from None
        if not header or header[0] != "time":
            raise ResultError(f"{path}: the first column must be 'time', got {excerpt(header[0])}")
        twice = next((c for i, c in enumerate(header) if c in header[:i]), None)
        if twice is not None:  # a dict of columns would keep the last one alone
            raise ResultError(f"{path}: the column {excerpt(twice)} is named twice in the header")
        width = len(header) * _MAX_VALUE_CHARS

        def rows():
            for n, line in enumerate(iter(lambda: f.readline(width + 1), b""), start=2):
                if len(line) > width:
                    raise ResultError(f"{path}: line {n} is longer than {width} bytes ({len(header)} columns): "
                                      "not a row of results")
                try:
                    yield line.decode("ascii")
                except UnicodeDecodeError:
                    raise ResultError(f"{path}: line {n} is not ASCII: not a row of results") from None

        lacking = [c for c in required if c not in header]
        if lacking:
            raise ResultError(f"{path}: no column {', '.join(lacking[:5])}{' ...' if len(lacking) > 5 else ''}: "
                              "not the results of a carcosim run")
        try:
            with warnings.catch_warnings():  # a file without rows: said below, not as numpy's warning
                warnings.simplefilter("ignore", UserWarning)
                data = np.loadtxt(rows(), delimiter=",", ndmin=2)
        except ValueError as e:
            raise ResultError(f"{path}: malformed results file: {excerpt(str(e), 200)}") from None
    if data.size == 0:
        data = data.reshape(0, len(header))
    if data.shape[1] != len(header):
        raise ResultError(f"{path}: {data.shape[1]} values per row for {len(header)} columns")
    if len(data) < min_rows:
        raise ResultError(f"{path}: {len(data)} row{'' if len(data) == 1 else 's'} of results, at least {min_rows} "
                          "needed")
    return {name: data[:, i] for i, name in enumerate(header)}


# every file a run (and its evaluation) writes into its folder; a new run removes those of an earlier one first
RUN_RECORD_NAME, METRICS_NAME, CHECKS_NAME = "run.json", "metrics.json", "checks.json"
RUN_FILES = (RESULTS_NAME, INCOMPLETE_NAME, RUN_RECORD_NAME, METRICS_NAME, CHECKS_NAME)


def clear_run_files(out_dir) -> None:
    """Remove the files an earlier run left in ``out_dir`` (only those: anything else there is the user's)."""
    for name in RUN_FILES:
        (Path(out_dir) / name).unlink(missing_ok=True)


def write_run_record(out_dir, scenario, coupling, fmi_calls_ok: bool, kind: str | None = None,
                     units: dict | None = None) -> None:
    """``out_dir/run.json``: what a run was (scenario, coupling, step, stop, every parameter value), so that its
    folder can be checked again (``carcosim check``); ``kind`` marks a folder that is not a co-simulation (the
    reference); ``units`` gives the unit of each column (a run of any system)."""
    record = {"scenario": scenario.name, "coupling": str(coupling), "step": scenario.step,
              "stop": scenario.stop_time, "parameters": scenario.values(), "fmi_calls_ok": fmi_calls_ok}
    if getattr(scenario, "any_system", False):  # a system other than CarIsmc: its start, checked as any system
        record["kind"] = "system"
        record["start"] = scenario.start
        if scenario.checks:  # what its scenario file declares, for 'carcosim check' to evaluate again
            record["declared_checks"] = scenario.checks
        if scenario.input_table is not None:  # the input table and what each of its columns drives
            record["input_table"] = {"file": scenario.input_table.path,
                                     "drives": [f"{column} -> {inst}.{variable}"
                                                for column, inst, variable, _kind in scenario.input_targets]}
    if units is not None:  # {column: unit or None}
        record["units"] = units
    if kind is not None:
        record["kind"] = kind
    write_json_atomic(Path(out_dir) / RUN_RECORD_NAME, record)


@contextlib.contextmanager
def failed_if_interrupted(out_dir):
    """A command that writes the run folder ``out_dir``, interrupted (perhaps after its rows were complete): the
    folder must not look finished, so it is marked failed (:func:`mark_run_failed`, "interrupted") before the
    KeyboardInterrupt goes on. Once the block has completed, the folder holds the finished run: a later signal no
    longer stops the command (:func:`carcosim.interrupts.result_complete`), so its exit status agrees with the
    folder (a stop while the folder's lock was released exited 130 beside a finished folder)."""
    try:
        with abandoned_with(lambda reason: mark_run_failed(out_dir, reason)):  # an exit() from an FMU's code
            yield
    except KeyboardInterrupt:
        mark_run_failed(out_dir, "interrupted")
        raise
    result_complete()


def mark_run_failed(out_dir, error: str, time: float | None = None, diverged=None) -> None:
    """Make ``out_dir`` hold a failed run, never something that looks finished: metrics and checks removed,
    results.csv renamed results.incomplete.csv, and run.json (if the run wrote one) saying ``"status": "failed"``
    with ``failure = {"error", "time"}``. A record already marked failed keeps its first, more precise reason.

    ``diverged``: ``(time, reason)`` of a loss of control; the metrics then say so (``metrics.json`` holds
    ``diverged_at_s`` and ``diverged``, nothing else) and run.json's failure carries ``diverged_at_s``."""
    out_dir = Path(out_dir)
    for name in (METRICS_NAME, CHECKS_NAME):
        (out_dir / name).unlink(missing_ok=True)
    if diverged is not None:
        write_json_atomic(out_dir / METRICS_NAME, {"status": "diverged", "diverged_at_s": diverged[0],
                                                     "diverged": diverged[1]})
    if (out_dir / RESULTS_NAME).is_file():
        (out_dir / RESULTS_NAME).replace(out_dir / INCOMPLETE_NAME)
    path = out_dir / RUN_RECORD_NAME
    if path.is_file():
        try:
            record = read_json(path, "a run record (run.json)", ResultError)
        except ResultError:  # not a record this run wrote: it goes, so that nothing looks finished
            record = {"scenario": None}
        if not isinstance(record, dict):
            record = {"scenario": None}
        if record.get("status") != "failed":
            failure = {"error": error, "time": time}
            if diverged is not None:
                failure["diverged_at_s"] = diverged[0]
            record.update(status="failed", failure=failure)
            write_json_atomic(path, record)


def write_json_atomic(path, obj) -> None:
    """Write JSON to ``path`` through a temporary file, so a reader never sees half a file.

    Parameters
    ----------
    path : path
        The file.
    obj : object
        JSON-serialisable (NaN allowed).
    """
    with atomic_file(path, "w", encoding="utf-8") as f:
        f.write(json.dumps(obj, indent=2, sort_keys=True, allow_nan=True) + "\n")
