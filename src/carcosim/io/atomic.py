"""Writing a file so that a reader sees the old file or the whole new one, never half of it.

Every temporary file is created new and private (``O_CREAT | O_EXCL``, mode 0600, so a symbolic link or any file
planted at its name is never followed or reused), under a unique name in the folder it is renamed within
(``.NAME.XXXXXXXX.part``): two writers never share one, and the rename is atomic. Before the rename it gets the
mode a new file would have (0666 less the umask), so that results are as readable as any file the user makes.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from ..interrupts import abandoned_with

__all__ = ["atomic_file", "private_temp", "publish", "write_text_atomic", "save_figure", "file_stamp",
           "file_identity"]


def _default_mode() -> int:
    mask = os.umask(0o22)
    os.umask(mask)
    return 0o666 & ~mask


_MODE = _default_mode()


def private_temp(path) -> tuple[int, Path]:
    """A new private temporary file beside ``path``, for writing: ``(fd, its path)``.

    Parameters
    ----------
    path : path
        The file it will become (:func:`publish`).

    Returns
    -------
    tuple
        The open descriptor and the temporary file's path.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    return fd, Path(tmp)


def publish(tmp, path) -> None:
    """Give the temporary file ``tmp`` an ordinary file's mode and rename it to ``path`` atomically.

    Parameters
    ----------
    tmp : path
        From :func:`private_temp`.
    path : path
        Where it goes (a file or a symbolic link there is replaced, never followed).
    """
    os.chmod(tmp, _MODE)
    os.replace(tmp, path)


@contextlib.contextmanager
def atomic_file(path, mode: str = "w", **open_args) -> Iterator[IO]:
    """Open a private temporary file beside ``path``; on success it replaces ``path``, on any error it is removed.

    ``mode`` is "w" (text: pass ``encoding``/``newline``) or "wb"; ``zipfile.ZipFile`` can write into the binary
    file object.

    Parameters
    ----------
    path : path
        The file to write.
    mode : str, optional
        'w' or 'wb'.
    **open_args
        Passed to open (encoding, newline).

    Returns
    -------
    file object
        Written to a private temporary file beside ``path``, renamed over it on success, removed on failure.
    """
    path = Path(path)
    fd, tmp = private_temp(path)
    try:
        f = os.fdopen(fd, mode, **open_args)
    except BaseException:
        os.close(fd)
        tmp.unlink(missing_ok=True)
        raise
    try:
        with f, abandoned_with(lambda _reason: tmp.unlink(missing_ok=True)):  # ended by an FMU's exit(): removed too
            yield f
        publish(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text_atomic(path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` through :func:`atomic_file`.

    Parameters
    ----------
    path : path
        The file.
    text : str
        Its content.
    """
    with atomic_file(path, "w", encoding="utf-8") as f:
        f.write(text)


def save_figure(fig, path, **savefig_args) -> None:
    """``fig.savefig`` (a matplotlib figure) into ``path`` through :func:`atomic_file`, its format from the suffix.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : path
        The image file.
    **savefig_args
        Passed to savefig (dpi, ...).
    """
    path = Path(path)
    with atomic_file(path, "wb") as f:
        fig.savefig(f, format=path.suffix.lstrip(".") or "png", **savefig_args)


def file_stamp(file) -> str:
    """What identifies a file's content cheaply, for the caches of what was read from it (a sweep's summary of
    runs.csv, a System read from an .ssp, an FMU's digest): its size, modification and change times (ns), inode and
    device. A file rewritten here is renamed into place (a new inode), appended to (a new size and time) or
    touched, so a changed file has another stamp; a hash of 100 000 rows would cost a tenth of a second or more.

    Parameters
    ----------
    file : path or int
        The file, or a descriptor of it open.

    Returns
    -------
    str
        ``"size:mtime_ns:inode:device:ctime_ns"``.
    """
    st = os.stat(file)
    return f"{st.st_size}:{st.st_mtime_ns}:{st.st_ino}:{st.st_dev}:{st.st_ctime_ns}"


def file_identity(path) -> tuple:
    """``(real path, file_stamp)``: the key of a cache of what was read from the file at ``path`` in this process
    (a System read from an .ssp, an .ssp checked), the same file however it is named; raises OSError as
    :func:`os.stat` does."""
    return os.path.realpath(path), file_stamp(path)
