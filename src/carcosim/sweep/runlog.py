"""runs.csv: one whole line per finished run, resumed after a kill, damaged lines done again."""

from __future__ import annotations

import csv
import os
import sys
from pathlib import Path

from ..errors import SweepError
from ..io.atomic import atomic_file, write_text_atomic
from ..io.bounded import MAX_TABLE_BYTES, read_bounded
from .spec import RUNS_FILE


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
    try:
        text = read_bounded(path, MAX_TABLE_BYTES, "a sweep's runs.csv", SweepError).decode("utf-8")
    except UnicodeDecodeError:
        raise SweepError(f"{path}: not UTF-8 text, so not a sweep's runs.csv") from None
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    return list(csv.DictReader(text.splitlines()))


def _damaged(cells: list, columns) -> bool:
    """A line that is not a whole record of a finished run: missing or extra cells, an unknown status."""
    if len(cells) != len(columns):
        return True
    row = dict(zip(columns, cells, strict=True))
    if row["status"] not in ("ok", "failed", "diverged") or not row["realization"].isdigit():
        return True
    try:
        float(row["wall_time_s"])
    except ValueError:
        return True
    return False


class RowLog:
    """runs.csv, appended one whole line per ``write``; on open, resumes what an earlier (killed) run wrote.

    ``done`` maps each finished run to its line as the file holds it (a resumed sweep keeps one line of text per
    run, not a parsed row), from which :meth:`rewrite_in_order` writes the file in run order without formatting
    anything again, and nothing at all when the file already is in that order."""

    def __init__(self, out_dir: Path, columns: tuple):
        self.path = out_dir / RUNS_FILE
        self.columns = columns
        header = ",".join(columns) + "\n"
        self.done: dict[str, str] = {}
        self._lines: list[str] | None = []  # the file's lines while they are its every run once; None once not
        if self.path.is_symlink() or (self.path.exists() and not self.path.is_file()):
            raise SweepError(f"{self.path} is not a regular file (a symbolic link, a folder or a device); refused")
        if self.path.is_file():
            raw = read_bounded(self.path, MAX_TABLE_BYTES, "a sweep's runs.csv", SweepError)
            keep = raw[: raw.rfind(b"\n") + 1]  # a torn last line (killed mid-write) is dropped
            if keep and not keep.startswith(header.encode()):
                raise SweepError(f"{self.path} has other columns than this sweep; use another --out folder")
            if len(keep) != len(raw):
                with os.fdopen(os.open(self.path, os.O_RDWR | os.O_NOFOLLOW), "r+b") as f:
                    f.truncate(len(keep))
            if not keep:
                write_text_atomic(self.path, header)
            try:
                lines = keep.decode("utf-8").splitlines()[1:]
            except UnicodeDecodeError:
                raise SweepError(f"{self.path}: not UTF-8 text, so not a sweep's runs.csv") from None
            at_run = columns.index("run")
            for n, line in enumerate(lines, start=2):
                cells = next(csv.reader([line]), [])
                if _damaged(cells, columns):
                    print(f"carcosim: warning: {self.path} line {n} is damaged; its run will be done again",
                          file=sys.stderr)
                    self._lines = None
                    continue
                run = cells[at_run]
                if run in self.done:  # the first line of a run counts, as a resume finds it
                    self._lines = None
                    continue
                self.done[run] = line
                if self._lines is not None:
                    self._lines.append(line)
        else:
            write_text_atomic(self.path, header)
        self.fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_NOFOLLOW | os.O_CLOEXEC)

    def write(self, row: dict):
        line = _line(self.columns, row)
        os.write(self.fd, line.encode("utf-8"))
        self.done[str(row["run"])] = line[:-1]
        if self._lines is not None:
            self._lines.append(line[:-1])

    def close(self):
        os.close(self.fd)

    def rewrite_in_order(self, runs):
        """All runs done: rewrite runs.csv in run order (each run once), atomically; nothing to write when it
        already holds exactly that."""
        ordered = [self.done[r.run] for r in runs]
        if self._lines == ordered:
            return
        with atomic_file(self.path, "w", encoding="utf-8", newline="\n") as f:
            f.write(",".join(self.columns) + "\n")
            f.write("".join(line + "\n" for line in ordered))
