"""Results against a reference, as the FMI cross-check rules lay them out: beside ``Model.fmu`` sit
``Model_ref.csv`` (the reference results), optionally ``Model_in.csv`` (inputs) and ``Model_ref.opt`` (``StartTime``,
``StopTime``, ``StepSize``, ``RelTol``). ``carcosim validate`` simulates the FMU in its isolated child with those
options and inputs, and compares every variable the reference names inside a tolerance tube
(:func:`compare_signal`, shared with a scenario's declared reference checks).

The tube, at each time of the reference inside the run (the run interpolated linearly between its rows):
``|run - reference| <= atol + rtol * scale``, ``scale`` the largest ``|reference|`` of that signal (so a signal
crossing zero is not held to nothing there), defaults :data:`DEFAULT_RTOL` and :data:`DEFAULT_ATOL`. Events: two
reference rows of one time are the values before and after an event. At an event time that is also a time of the
run, the run may show either; the reference's times strictly inside the run's steps around an event are not
compared (the run has no value there: its linear interpolation would cross the jump). A step in a reference without
duplicate rows (a co-simulation's results) is compared as written: an event one step late is outside the tube.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import CarcosimError

__all__ = ["Comparison", "compare_signal", "CrossCheck", "read_table", "read_opt", "crosscheck_files",
           "simulate", "DEFAULT_RTOL", "DEFAULT_ATOL", "MAX_TABLE_BYTES", "write_reference"]

DEFAULT_RTOL = 1e-3  # of the signal's largest magnitude
DEFAULT_ATOL = 1e-9
MAX_TABLE_BYTES = 256 << 20  # a reference or input table read whole
MAX_COLUMNS = 10_000


class CrossCheckError(CarcosimError):
    """A cross-check file that cannot be used (named, with why): a finding of the validator."""

    exit_status = 2


@dataclass(frozen=True)
class Comparison:
    """What :func:`compare_signal` found: ``passed``; ``first_outside`` the first reference time the signal leaves
    the band (None if never) and ``deviation_there`` by how much; ``max_deviation`` the largest deviation compared;
    ``points`` the reference times compared, ``skipped`` those left out beside events."""

    passed: bool
    first_outside: float | None
    max_deviation: float
    points: int
    skipped: int = 0
    deviation_there: float | None = None
    tolerance_there: float | None = None


def compare_signal(t, y, t_ref, y_ref, atol: float, rtol: float = 0.0, scale: float | None = None) -> Comparison:
    """Compare the signal ``y(t)`` of a run with ``y_ref(t_ref)`` inside a tolerance tube (module documentation).

    Parameters
    ----------
    t, y : array
        The run's times (increasing) and values.
    t_ref, y_ref : array
        The reference's times (non-decreasing; two equal times an event) and values; times outside
        ``[t[0], t[-1]]`` are not compared.
    atol, rtol : float
        The absolute and relative tolerances (>= 0).
    scale : float, optional
        What ``rtol`` multiplies: None, each reference value's magnitude (a scenario's declared check); the
        validator passes the signal's largest magnitude.

    Returns
    -------
    Comparison
        No reference time inside the run fails (``points`` 0).
    """
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    t_ref, y_ref = np.asarray(t_ref, dtype=float), np.asarray(y_ref, dtype=float)
    if len(t) == 0:
        return Comparison(False, None, math.inf, 0)
    inside = (t_ref >= t[0]) & (t_ref <= t[-1])
    t_ref, y_ref = t_ref[inside], y_ref[inside]
    if len(t_ref) == 0:
        return Comparison(False, None, math.inf, 0)
    run = np.interp(t_ref, t, y)
    deviation = np.abs(run - y_ref)
    band = atol + rtol * (np.abs(y_ref) if scale is None else scale)
    ok = deviation <= band  # a NaN is outside
    compared = np.ones(len(t_ref), dtype=bool)
    events = np.flatnonzero(np.diff(t_ref) == 0)
    for i in events:  # rows i and i + 1: before and after the event at t_e
        t_e = t_ref[i]
        k = int(np.searchsorted(t, t_e))  # t[k - 1] < t_e <= t[k] (t_e inside the run: k < len(t))
        if t[k] == t_e:  # the run has a row at the event: it may show either side there
            both = bool(ok[i] or ok[i + 1])
            ok[i] = ok[i + 1] = both
            deviation[i] = deviation[i + 1] = min(deviation[i], deviation[i + 1])
            lo, hi = (t[k - 1] if k > 0 else t_e), (t[k + 1] if k + 1 < len(t) else t_e)
            near = (t_ref > lo) & (t_ref < hi) & (t_ref != t_e)  # the run crosses the jump in one of these steps
        else:  # inside the run's step (t[k - 1], t[k]): the run has no value there
            near = (t_ref > t[k - 1]) & (t_ref < t[k])
        compared &= ~near
    outside = compared & ~ok
    first = int(np.argmax(outside)) if outside.any() else None
    worst = deviation[compared]
    max_dev = (float(np.max(worst)) if len(worst) and np.all(np.isfinite(worst)) else
               (math.inf if len(worst) else 0.0))
    return Comparison(first is None and bool(compared.any()), None if first is None else float(t_ref[first]),
                      max_dev, int(compared.sum()), int((~compared).sum()),
                      None if first is None else float(deviation[first]),
                      None if first is None else float(np.broadcast_to(band, deviation.shape)[first]))


def read_table(path, what: str) -> tuple[list, np.ndarray, list]:
    """A cross-check CSV (a reference or inputs): a header of column names (quoted or not; the first the time) and
    rows of numbers, read whole within :data:`MAX_TABLE_BYTES`.

    Parameters
    ----------
    path : path
        The file.
    what : str
        What it is, for messages ("the reference").

    Returns
    -------
    tuple
        ``(names without the time, array of rows x columns, names of the columns of text)``, the time in column
        0; the columns of text (a String or Binary variable's: their first cell is no number) are left out of
        the names and the array.

    Raises
    ------
    CrossCheckError
        Missing, too large, not text, no time column first, a name twice, a row of the wrong width or a cell
        that is no number, a time or value not finite, times that go back, no row.
    """
    from ..io.bounded import excerpt

    path = Path(path)
    if not path.is_file():
        raise CrossCheckError(f"{what} {str(path)!r} does not exist")
    size = path.stat().st_size
    if size > MAX_TABLE_BYTES:
        raise CrossCheckError(f"{what} {path.name}: {size} bytes, more than the {MAX_TABLE_BYTES} it may have")
    with open(path, "rb") as f:
        raw = f.read(MAX_TABLE_BYTES + 1)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise CrossCheckError(f"{what} {path.name} is not UTF-8 text") from None
    lines = text.splitlines()
    if not lines:
        raise CrossCheckError(f"{what} {path.name} is empty")
    header = [h.strip() for h in next(csv.reader([lines[0]]), [])]
    if not header or header[0].lower() != "time":
        raise CrossCheckError(f"{what} {path.name}: the first column must be time, got "
                              f"{excerpt(header[0] if header else '')}")
    if len(header) > MAX_COLUMNS:
        raise CrossCheckError(f"{what} {path.name}: {len(header)} columns, more than {MAX_COLUMNS}")
    twice = next((h for i, h in enumerate(header) if h in header[:i]), None)
    if twice is not None:
        raise CrossCheckError(f"{what} {path.name}: the column {excerpt(twice)} is named twice")
    rows = [ln for ln in lines[1:] if ln.strip()]
    if not rows:
        raise CrossCheckError(f"{what} {path.name} has no row")
    textual: set = set()
    try:
        data = np.loadtxt(io.StringIO("\n".join(rows)), delimiter=",", ndmin=2, dtype=float)
    except ValueError:
        data, textual = _cells(rows, header, f"{what} {path.name}")
    if data.shape[1] != len(header):
        raise CrossCheckError(f"{what} {path.name}: {data.shape[1]} values per row for {len(header)} columns")
    text_names = [header[j] for j in sorted(textual)]
    if textual:  # String and Binary columns: not compared
        keep = [j for j in range(len(header)) if j not in textual]
        header, data = [header[j] for j in keep], data[:, keep]
    bad = np.argwhere(~np.isfinite(data))
    if len(bad):
        r, c = bad[0]
        raise CrossCheckError(f"{what} {path.name}: {header[c]} is not finite in data row {r + 1}")
    back = np.flatnonzero(np.diff(data[:, 0]) < 0)
    if len(back):
        raise CrossCheckError(f"{what} {path.name}: time goes back in data row {back[0] + 2}")
    return header[1:], data, text_names


def _cells(rows: list, header: list, where: str) -> tuple[np.ndarray, set]:
    """The rows cell by cell, as CSV (quoted cells): numbers, ``true``/``false`` as 1 and 0 (a Boolean column); a
    column whose first cell is text (String, Binary) is such a column throughout, its index returned (its cells
    NaN) for :func:`read_table` to leave out. A cell of text in a column of numbers is refused, naming it."""
    from ..io.bounded import excerpt

    width = len(header)
    out = np.empty((len(rows), width))
    text: set = set()
    for r, cells in enumerate(csv.reader(rows)):
        if len(cells) != width:
            raise CrossCheckError(f"{where}: data row {r + 1} has {len(cells)} values for {width} columns")
        for j, cell in enumerate(cells):
            if j in text:
                out[r, j] = math.nan
                continue
            low = cell.strip().lower()
            if low in ("true", "false"):
                out[r, j] = 1.0 if low == "true" else 0.0
                continue
            try:
                out[r, j] = float(low)
            except ValueError:
                if j == 0 or r > 0:
                    raise CrossCheckError(f"{where}: not a table of numbers: {header[j]} is {excerpt(cell)} in "
                                          f"data row {r + 1}") from None
                text.add(j)
                out[r, j] = math.nan
    return out, text


_OPT_KEYS = {"starttime": "StartTime", "stoptime": "StopTime", "stepsize": "StepSize", "reltol": "RelTol"}


def read_opt(path) -> dict:
    """A cross-check ``_ref.opt``: lines ``Key, value`` of StartTime, StopTime, StepSize, RelTol (others ignored).

    Parameters
    ----------
    path : path
        The file.

    Returns
    -------
    dict
        ``{StartTime, StopTime, StepSize, RelTol}``, those it gives.

    Raises
    ------
    CrossCheckError
        Unreadable, a value that is no finite number, a step or tolerance not positive, a stop not after the start.
    """
    path = Path(path)
    try:
        if path.stat().st_size > 64 << 10:
            raise CrossCheckError(f"options {path.name}: larger than the 64 KiB an options file may have")
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as e:
        raise CrossCheckError(f"options {path.name} cannot be read: {e}") from None
    out: dict = {}
    for n, line in enumerate(text.splitlines(), 1):
        key, comma, value = line.partition(",")
        name = _OPT_KEYS.get(key.strip().lower())
        if not comma or name is None:
            continue
        try:
            number = float(value.strip())
        except ValueError:
            raise CrossCheckError(f"options {path.name} line {n}: {name} = {value.strip()[:40]!r} is no number") \
                from None
        if not math.isfinite(number):
            raise CrossCheckError(f"options {path.name} line {n}: {name} must be finite")
        out[name] = number
    for name in ("StepSize", "RelTol"):
        if name in out and out[name] <= 0:
            raise CrossCheckError(f"options {path.name}: {name} must be > 0, got {out[name]!r}")
    if "StartTime" in out and "StopTime" in out and out["StopTime"] <= out["StartTime"]:
        raise CrossCheckError(f"options {path.name}: StopTime {out['StopTime']!r} is not after StartTime "
                              f"{out['StartTime']!r}")
    return out


@dataclass
class CrossCheck:
    """What the reference check of one FMU uses: the files (None: not given), the tolerances, the options as given
    on the command line (they replace the .opt file's), where to draw the failing signals."""

    reference: Path | None = None
    inputs: Path | None = None
    opt: Path | None = None
    rtol: float = DEFAULT_RTOL
    atol: float = DEFAULT_ATOL
    plot_dir: Path | None = None
    given: dict = field(default_factory=dict)  # {StartTime, StopTime, StepSize, RelTol} from the command line


def crosscheck_files(fmu: Path) -> dict:
    """The cross-check files that sit beside ``fmu`` (``<stem>_ref.csv``, ``<stem>_in.csv``, ``<stem>_ref.opt``),
    those that exist: ``{"reference", "inputs", "opt"}``."""
    fmu = Path(fmu)
    found = {"reference": fmu.with_name(f"{fmu.stem}_ref.csv"), "inputs": fmu.with_name(f"{fmu.stem}_in.csv"),
             "opt": fmu.with_name(f"{fmu.stem}_ref.opt")}
    return {k: v for k, v in found.items() if v.is_file()}


def simulate(marker, unzipdir: str, md, interface: str, options: dict, names: list, inputs, out: str) -> dict:
    """In the isolated child: fmpy's simulation of the FMU over ``options`` (co-simulation at StepSize, or model
    exchange at RelTol, results every StepSize), recording ``names``, the inputs applied as fmpy applies them
    (continuous ones interpolated linearly, discrete ones held).

    Parameters
    ----------
    marker : callable
        Announces what runs (a crash or a hang is reported with it).
    unzipdir : str
        The extracted FMU.
    md : fmpy.model_description.ModelDescription or Description
        Its model description (a :class:`~carcosim.fmu.description.Description` is read here).
    interface : str
        ``"coSimulation"`` or ``"modelExchange"``.
    options : dict
        StartTime, StopTime, StepSize, RelTol.
    names : list of str
        The variables to record.
    inputs : numpy structured array or None
        ``time`` and the inputs' columns.
    out : str
        Where to write the results: a ``.npy`` of rows x (time, names...) (the answer through the pipe is JSON of
        at most 16 MiB; a long reference is more).

    Returns
    -------
    dict
        ``{"rows": n}``.
    """
    from fmpy import simulate_fmu

    from .description import loaded

    md = loaded(md, marker)
    marker(f"fmpy's {'co-simulation' if interface == 'coSimulation' else 'model-exchange'} run of the FMU from "
           f"t = {options['StartTime']!r} to {options['StopTime']!r} s")
    result = simulate_fmu(unzipdir, validate=False, model_description=md,
                          fmi_type="CoSimulation" if interface == "coSimulation" else "ModelExchange",
                          start_time=options["StartTime"], stop_time=options["StopTime"],
                          step_size=options["StepSize"] if interface == "coSimulation" else None,
                          output_interval=options["StepSize"], relative_tolerance=options.get("RelTol"),
                          output=names, input=inputs)
    table = np.column_stack([np.asarray(result["time"], dtype=float)]
                            + [np.asarray(result[n], dtype=float).reshape(-1) for n in names])
    np.save(out, table, allow_pickle=False)
    return {"rows": int(table.shape[0])}


def write_reference(path: Path, names: list, table) -> None:
    """Write ``table`` (rows x (time, names...), as :func:`simulate` saves it) as a cross-check reference CSV: the
    header quoted as the Reference FMUs write theirs, every value as Python's repr (the bits).

    Parameters
    ----------
    path : path
        The file (written atomically).
    names : list of str
        The variables, in the table's order after the time.
    table : array
        Rows x (1 + len(names)).
    """
    from ..io.atomic import atomic_file

    buf = io.StringIO()
    writer = csv.writer(buf, quoting=csv.QUOTE_ALL, lineterminator="\n")
    writer.writerow(["time", *names])
    for row in np.asarray(table, dtype=float):
        buf.write(",".join(repr(float(x)) for x in row) + "\n")
    with atomic_file(path, "w", encoding="utf-8", newline="") as f:
        f.write(buf.getvalue())
