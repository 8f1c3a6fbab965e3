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

from ..errors import FolderBusy, ResultError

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
def output_lock(folder, what: str | None = None, shared: bool = False) -> Iterator[Path]:
    """Hold ``folder`` (created if missing) for one writer, this process, while the ``with`` block runs; with
    ``shared``, for one of any number of readers (``carcosim check``: two checks of one folder refused each other),
    which no writer can hold at the same time. A folder nobody may write (a read-only result) is read without a
    lock: nobody can be writing it either.

    Parameters
    ----------
    folder : path
        The output folder.
    what : str, optional
        The command, for the holder's record (default: this process's command line).
    shared : bool, optional
        A reader's hold.

    Returns
    -------
    Path
        The folder.

    Raises
    ------
    FolderBusy
        Another process holds it (a writer, or readers while this one would write).
    ResultError
        ``folder`` is a file, a dangling link, or cannot be made.
    """
    folder = Path(folder)
    created = not folder.exists()
    if created and folder.is_symlink():
        raise ResultError(f"{folder} is a link to {os.readlink(folder)!r}, which does not exist: not a folder")
    if not created and not folder.is_dir():
        raise ResultError(f"{folder} is a file, not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ResultError(f"cannot make the folder {folder}: {e.strerror or type(e).__name__}") from None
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
        try:
            fd = _acquire(path, folder, shared)
        except PermissionError:
            if not (shared and not os.access(folder, os.W_OK)):
                raise
            fd = -1  # read-only: no writer either, so no lock is needed (nor can one be made)
        if fd < 0:
            yield folder
            return
        try:
            if not shared:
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
                if not shared or _last_reader(fd):
                    # while still held: whoever opens the name next makes a new lock file
                    path.unlink(missing_ok=True)
        finally:
            os.close(fd)  # releases the lock
    finally:
        if created:  # a folder made for a command that wrote nothing (refused input) does not stay behind
            try:
                folder.rmdir()
            except OSError:
                pass


def _last_reader(fd: int) -> bool:
    """Whether this reader holds the folder alone (its hold made exclusive, without waiting): then it removes the
    lock file as a writer does; else the last reader will."""
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    return True


def _acquire(path: Path, folder: Path, shared: bool = False) -> int:
    """The descriptor of ``path``, locked (exclusively, or ``shared``), and still the file at that name (a holder
    that removed it while this process waited for it would otherwise leave two holders)."""
    tries = 0
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o600)
        try:
            fcntl.flock(fd, (fcntl.LOCK_SH if shared else fcntl.LOCK_EX) | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            tries += 1
            if shared and not holder.startswith("pid ") and tries < 50:
                time.sleep(0.005)  # a reader's record is empty: the last reader removing the file; once more
                continue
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
