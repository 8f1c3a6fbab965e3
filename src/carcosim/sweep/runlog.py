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


def _damaged(row: dict, columns) -> bool:
    """A row that is not a whole record of a finished run: missing or extra cells, an unknown status."""
    if None in row or any(row.get(c) is None for c in columns):
        return True
    if row["status"] not in ("ok", "failed", "diverged") or not row["realization"].isdigit():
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
            for n, row in enumerate(read_rows(self.path), start=2):
                if _damaged(row, columns):
                    print(f"carcosim: warning: {self.path} line {n} is damaged; its run will be done again",
                          file=sys.stderr)
                    continue
                self.done.setdefault(row["run"], row)
        else:
            write_text_atomic(self.path, header)
        self.fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_NOFOLLOW | os.O_CLOEXEC)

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
