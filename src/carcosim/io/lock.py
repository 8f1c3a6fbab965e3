"""One writer per output folder: a second command that would write into a folder in use refuses at once.

:func:`output_lock` takes an exclusive ``flock`` on ``FOLDER/.carcosim.lock`` (created private, never through a
symbolic link) for as long as a command writes there, and records who holds it (process id, command, start
time); the file is removed when the command ends. A second process asking for the same folder gets
:class:`~carcosim.errors.FolderBusy` naming the folder and the holder (``carcosim`` exits with status 2). The
kernel releases the lock when the holder's process ends, however it ends (a SIGKILL included, which leaves the
file), so a stale lock file never blocks anyone: only a live holder does. Within
one process the lock is re-entrant (``carcosim demo`` holds its folder while the library functions it calls take
their own), by the folder's resolved path.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import re
import stat
import sys
import time
from collections.abc import Iterator
from pathlib import Path

from ..errors import FolderBusy

__all__ = ["output_lock", "LOCK_NAME"]

LOCK_NAME = ".carcosim.lock"
_MAX_HOLDER_BYTES = 4096
_HELD: dict[str, int] = {}  # resolved folder -> how many holds of this process are open on it


def _holder(fd: int) -> str:
    """What the lock file says of its holder (bounded, one line)."""
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        text = os.read(fd, _MAX_HOLDER_BYTES).decode("utf-8", "replace").strip()
    except OSError:
        return "another process"
    return " ".join(text.split())[:300] or "another process"


_LEFTOVER = re.compile(r"\.[^/]+\.[A-Za-z0-9_]{8}\.part")  # carcosim.io.atomic.private_temp's names


def _remove_leftovers(folder: Path) -> None:
    """Remove the partial files a killed writer left in ``folder`` (a SIGKILL of a run left a hidden
    ``.results.csv.*.part`` of 125-150 MB that no later run removed): with the lock held no other writer has any,
    so every regular file of this process's user named as :func:`~carcosim.io.atomic.private_temp` names them is
    a leftover."""
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return
    uid = os.geteuid() if hasattr(os, "geteuid") else None
    for entry in entries:
        if not _LEFTOVER.fullmatch(entry.name):
            continue
        try:
            st = entry.stat(follow_symlinks=False)
            if stat.S_ISREG(st.st_mode) and (uid is None or st.st_uid == uid):
                os.unlink(entry.path)
        except OSError:
            pass


@contextlib.contextmanager
def output_lock(folder, what: str | None = None) -> Iterator[Path]:
    """Hold ``folder`` (created if missing) for one writer, this process, while the ``with`` block runs.

    Parameters
    ----------
    folder : path
        The output folder.
    what : str, optional
        The command, for the holder's record (default: this process's command line).

    Returns
    -------
    Path
        The folder.

    Raises
    ------
    FolderBusy
        Another process holds it.
    """
    folder = Path(folder)
    created = not folder.exists()
    folder.mkdir(parents=True, exist_ok=True)
    key = os.path.realpath(folder)
    if key in _HELD:
        _HELD[key] += 1
        try:
            yield folder
        finally:
            _HELD[key] -= 1
        return
    path = folder / LOCK_NAME
    try:
        fd = _acquire(path, folder)
        try:
            command = what or " ".join(["carcosim", *sys.argv[1:]])[:200]
            record = f"pid {os.getpid()}: {command} (since {time.strftime('%Y-%m-%d %H:%M:%S')})\n".encode()
            os.ftruncate(fd, 0)
            os.pwrite(fd, record, 0)
            _remove_leftovers(folder)
            _HELD[key] = 1
            try:
                yield folder
            finally:
                del _HELD[key]
                path.unlink(missing_ok=True)  # while still held: whoever opens the name next makes a new lock file
        finally:
            os.close(fd)  # releases the lock
    finally:
        if created:  # a folder made for a command that wrote nothing (refused input) does not stay behind
            try:
                folder.rmdir()
            except OSError:
                pass


def _acquire(path: Path, folder: Path) -> int:
    """The descriptor of ``path``, exclusively locked, and still the file at that name (a holder that removed it
    while this process waited for it would otherwise leave two holders)."""
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            raise FolderBusy(f"{folder} is in use by {holder}: one command writes into a folder at a time; "
                             "wait for it to finish or choose another --out") from None
        except BaseException:
            os.close(fd)
            raise
        try:
            same = os.stat(path, follow_symlinks=False).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)
