"""runs.csv: one whole line per finished run, resumed after a kill, damaged lines done again."""

from __future__ import annotations

import csv
import mmap
import os
import sys
from pathlib import Path
from typing import Any, Callable

from ..errors import SweepError
from ..io.atomic import atomic_file, file_stamp, write_text_atomic
from ..io.bounded import MAX_TABLE_BYTES, read_bounded
from .spec import ADDED_COLUMNS, RUNS_FILE


def _text(value) -> str:
    """A cell's text (unquoted): floats as repr, booleans as true/false, missing as empty, one line."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value).replace("\r", " ").replace("\n", " ")


def value_texts(spec, realization: int) -> list:
    """The texts runs.csv holds for the values a sweep draws for ``realization`` (:func:`~.sampling.sample_values`),
    as :meth:`RowLog.write` writes them (unquoted), in [vary] order."""
    from .sampling import sample_values

    if not 0 <= realization < spec.realizations:
        return [None] * len(spec.varied)  # no such realization: no text matches (the run is not planned either)
    return [_text(v) for _name, v in sample_values(spec, realization)]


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
    try:
        text = read_bounded(path, MAX_TABLE_BYTES, "a sweep's runs.csv", SweepError).decode("utf-8")
    except UnicodeDecodeError:
        raise SweepError(f"{path}: not UTF-8 text, so not a sweep's runs.csv") from None
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    return list(csv.DictReader(text.splitlines()))


_STATUSES = frozenset(("ok", "failed", "diverged", b"ok", b"failed", b"diverged"))  # as text, and as ASCII bytes
_CHUNK_BYTES = 4 << 20  # runs.csv is resumed this much at a time


class RowLog:
    """runs.csv, appended one whole line per ``write``; on open, resumes what an earlier (killed) run wrote.

    ``columns`` are the sweep's; a runs.csv written before the columns of ``spec.ADDED_COLUMNS`` existed is
    resumed in its own columns (:attr:`columns` then lacks them), so that its rows keep one header.

    ``done`` maps each finished run to where its line lies in the file (a byte range: a resumed sweep keeps no
    row in memory), from which :meth:`rewrite_in_order` writes the file in run order without formatting anything
    again, and nothing at all when the file already is in that order. ``digest`` identifies the file as read
    (:func:`~carcosim.io.atomic.file_stamp`), while nothing has been written or rewritten since (None after).

    ``values``: the names of the sampled columns and ``expected(realization)``, the texts of the values the sweep
    draws for a realization: a finished line whose cells differ (edited, or of another spec) is refused, naming
    it, not resumed."""

    def __init__(self, out_dir: Path, columns: tuple,
                 values: tuple[tuple, Callable[[int], list]] | None = None):
        self.path = out_dir / RUNS_FILE
        self.columns = columns
        self._values = values
        header = (",".join(columns) + "\n").encode("utf-8")
        self.done: dict[str, tuple[int, int]] = {}
        self._in_order: list[str] | None = []  # the file's runs while it holds each once, whole; None once not
        self.digest: str | None = None
        if self.path.is_symlink() or (self.path.exists() and not self.path.is_file()):
            raise SweepError(f"{self.path} is not a regular file (a symbolic link, a folder or a device); refused")
        if self.path.is_file():
            self._resume(header)
        else:
            write_text_atomic(self.path, header.decode("utf-8"))
        self.digest = file_stamp(self.path)
        self.size = self.path.stat().st_size
        self.fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_NOFOLLOW | os.O_CLOEXEC)

    def _resume(self, header: bytes) -> None:
        """Read the runs.csv an earlier sweep wrote, streaming (the memory does not grow with its rows): its header
        must be this sweep's; every whole line of a finished run goes into ``done``; a torn last line (killed
        mid-write) is cut off the file; a damaged line is reported, its run done again."""
        fd = os.open(self.path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
        with os.fdopen(fd, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            if size > MAX_TABLE_BYTES:  # as read_bounded refuses it
                raise SweepError(f"{self.path}: {size} bytes, more than the {MAX_TABLE_BYTES} that a sweep's "
                                 "runs.csv may have")
            first = f.readline()
            earlier = tuple(c for c in self.columns if c not in ADDED_COLUMNS)
            if first == (",".join(earlier) + "\n").encode("utf-8"):  # a runs.csv of before ADDED_COLUMNS
                self.columns, header = earlier, first  # goes on in its own columns: one header for all its rows
            if first != header and first.endswith(b"\n"):
                raise SweepError(f"{self.path} has other columns than this sweep; use another --out folder")
            torn = None if first == header else 0  # a torn header: the file starts again
            pos, line_no, tail = len(first), 2, b""
            scan = self._scanner()
            while torn is None:  # whole lines, a chunk of them at a time
                chunk = f.read(_CHUNK_BYTES)
                if not chunk:
                    if tail:  # the last line has no newline: torn
                        torn = pos
                    break
                data = tail + chunk
                cut = data.rfind(b"\n") + 1
                data, tail = data[:cut], data[cut:]
                if data:
                    pos, line_no = scan(data, pos, line_no)
        if torn == 0:
            write_text_atomic(self.path, header.decode("utf-8"))
        elif torn is not None:
            with os.fdopen(os.open(self.path, os.O_RDWR | os.O_NOFOLLOW), "r+b") as f:
                f.truncate(torn)

    def _scanner(self):
        """``scan(data, pos, line_no) -> (pos, line_no)``: the whole lines ``data`` (starting at byte ``pos`` of the
        file, line ``line_no``) into ``done``, each finished run with its byte range. A line without a double quote
        (nearly all) is split at its first commas only (the fixed columns come first); one with, as CSV."""
        columns, path = self.columns, self.path
        n_commas = len(columns) - 1
        at_run, at_status, at_real, at_wall = (columns.index(c) for c in ("run", "status", "realization",
                                                                          "wall_time_s"))
        names, expected = self._values if self._values is not None else ((), None)
        if not names:
            expected = None  # nothing varied: nothing to compare
        at_values = [columns.index(c) for c in names]
        first = max(at_run, at_status, at_real, at_wall, *at_values) + 1
        done = self.done
        drawn: dict[int, list] = {}  # the last realization's expected texts (its modes' lines come together)

        def check_values(cells, line_no: int, run: str) -> None:
            r = int(cells[at_real])
            assert expected is not None  # called only with one
            if r not in drawn:
                drawn.clear()
                drawn[r] = expected(r)
            for name, at, want in zip(names, at_values, drawn[r], strict=True):
                got = cells[at] if isinstance(cells[at], str) else cells[at].decode("ascii")
                if got != want:
                    raise SweepError(f"{path} line {line_no}: run {run} has {name} = {got[:40]} where this sweep "
                                     f"draws {want} for realization {r}: its rows were edited or belong to another "
                                     "sweep; use another --out folder (or remove the line: its run is done again)")

        def csv_cells(line: str):
            """A line with a double quote, as CSV (or None when it is not a whole record)."""
            cells = next(csv.reader([line]), [])
            return cells if len(cells) == n_commas + 1 else None

        def scan(data: bytes, pos: int, line_no: int) -> tuple[int, int]:
            # ASCII (nearly always): the lines as bytes, no decoding, and a line's characters are its bytes
            ascii_only = data.isascii()
            quote: Any
            comma: Any
            cells: Any
            if ascii_only:
                lines: list = data.split(b"\n")
                quote, comma = b'"', b","
            else:
                try:
                    lines = data.decode("utf-8").split("\n")
                except UnicodeDecodeError:
                    raise SweepError(f"{path}: not UTF-8 text, so not a sweep's runs.csv") from None
                quote, comma = '"', ","
            lines.pop()  # after the last newline
            in_order = self._in_order
            for line in lines:
                end = pos + 1 + (len(line) if ascii_only else len(line.encode("utf-8")))
                if quote not in line:
                    cells = line.split(comma, first) if line.count(comma) == n_commas else None
                else:
                    cells = csv_cells(line.decode("ascii") if ascii_only else line)
                damaged = cells is None or cells[at_status] not in _STATUSES or not cells[at_real].isdigit()
                if not damaged:
                    try:
                        float(cells[at_wall])
                    except ValueError:
                        damaged = True
                if damaged:  # not a whole record of a finished run: missing or extra cells, an unknown status
                    print(f"carcosim: warning: {path} line {line_no} is damaged; its run will be done again",
                          file=sys.stderr)
                    in_order = None
                else:
                    run = cells[at_run]
                    if not isinstance(run, str):
                        run = run.decode("ascii")
                    if run in done:  # the first line of a run counts, as a resume finds it
                        in_order = None
                    else:
                        if expected is not None:
                            check_values(cells, line_no, run)
                        done[run] = (pos, end)
                        if in_order is not None:
                            in_order.append(run)
                pos = end
                line_no += 1
            self._in_order = in_order
            return pos, line_no
        return scan

    def write(self, row: dict):
        data = _line(self.columns, row).encode("utf-8")
        os.write(self.fd, data)
        run = str(row["run"])
        self.done[run] = (self.size, self.size + len(data))
        self.size += len(data)
        if self._in_order is not None:
            self._in_order.append(run)
        self.digest = None

    def close(self):
        os.close(self.fd)

    def rewrite_in_order(self, names: list):
        """All runs done: rewrite runs.csv in the order of the run ``names`` (each run once), atomically, copying
        each run's line from the file; nothing to write when it already holds exactly that."""
        if self._in_order == names:
            return
        with open(self.path, "rb") as src, mmap.mmap(src.fileno(), 0, access=mmap.ACCESS_READ) as data, \
                atomic_file(self.path, "wb") as f:
            f.write((",".join(self.columns) + "\n").encode("utf-8"))
            for name in names:
                start, end = self.done[name]
                f.write(data[start:end])
        self.digest = None
