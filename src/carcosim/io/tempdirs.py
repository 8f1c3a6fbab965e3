"""carcosim's folders in the temporary directory, and what a killed process left of them.

A process that makes one (an extracted FMU, a system's work folder, a validator's or a sweep's scratch) first takes
a lease: a file ``carcosim-lease-ID`` in the temporary directory, locked (``flock``) for as long as the process
lives, and names its folders ``carcosim-KIND-ID-XXXXXXXX`` (:func:`temp_prefix`). Its own clean-up removes them
and the lease as ever. A SIGKILL runs no clean-up: the folders stayed in TMPDIR for good (an extracted FMU is
megabytes). The lock goes with the process, though, whatever ends it: the next process that takes a lease in the
same directory locks every other lease it finds there, and a lease it can lock belongs to no living process, so it
removes that lease's folders and the lease. A lock is the test, not a pid: a pid can be reused, and one in another
pid namespace that shares the directory names another process; a lock on the file is the same lock in every
namespace. Only the user's own entries with these names are touched, and only regular files and folders.
"""

from __future__ import annotations

import atexit
import fcntl
import os
import re
import secrets
import shutil
import stat
import tempfile

__all__ = ["temp_prefix", "LEASE_PREFIX"]

LEASE_PREFIX = "carcosim-lease-"
_LEASE: dict = {}  # temporary directory -> (lease id, descriptor) of this process
_ID = re.compile(r"[0-9a-f]{16}")


def temp_prefix(kind: str) -> str:
    """The prefix of a folder of ``kind`` for :func:`tempfile.mkdtemp` or :class:`tempfile.TemporaryDirectory` in
    the temporary directory: ``carcosim-KIND-ID-``, ``ID`` this process's lease there (taken on first use, when
    what killed processes left is removed)."""
    return f"carcosim-{kind}-{_lease(tempfile.gettempdir())}-"


def _lease(folder: str) -> str:
    held = _LEASE.get(folder)
    if held is not None and held[2] == os.getpid():
        return held[0]
    lease_id = secrets.token_hex(8)
    path = os.path.join(folder, LEASE_PREFIX + lease_id)
    fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC, 0o600)
    fcntl.flock(fd, fcntl.LOCK_EX)  # new and ours: never waits
    _LEASE[folder] = (lease_id, fd, os.getpid())
    atexit.register(_release, folder, path, fd)
    _remove_abandoned(folder, lease_id)
    return lease_id


def _release(folder: str, path: str, fd: int) -> None:
    """At exit: the lease goes (the process's folders went with their own clean-up, registered before)."""
    if _LEASE.get(folder, (None, None, None))[2] != os.getpid():
        return  # a forked child: the lease is its parent's
    _LEASE.pop(folder, None)
    try:
        os.unlink(path)
    except OSError:
        pass
    try:
        os.close(fd)
    except OSError:
        pass


def _remove_abandoned(folder: str, own: str) -> None:
    """Remove the leases in ``folder`` that no living process holds, and their folders."""
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return
    uid = os.geteuid()
    leases = {e.name[len(LEASE_PREFIX):]: e for e in entries
              if e.name.startswith(LEASE_PREFIX) and _ID.fullmatch(e.name[len(LEASE_PREFIX):])
              and e.name[len(LEASE_PREFIX):] != own}
    for lease_id, entry in leases.items():
        try:
            st = entry.stat(follow_symlinks=False)
            if not stat.S_ISREG(st.st_mode) or st.st_uid != uid:
                continue
            fd = os.open(entry.path, os.O_RDWR | os.O_NOFOLLOW | os.O_CLOEXEC)
        except OSError:
            continue
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                continue  # a living process holds it
            marker = f"-{lease_id}-"
            for e in entries:
                if e.name.startswith("carcosim-") and marker in e.name:
                    try:
                        if e.is_dir(follow_symlinks=False) and e.stat(follow_symlinks=False).st_uid == uid:
                            shutil.rmtree(e.path, ignore_errors=True)
                    except OSError:
                        pass
            try:
                os.unlink(entry.path)  # while locked: a process that opens it now finds no file to trust
            except OSError:
                pass
        finally:
            os.close(fd)
