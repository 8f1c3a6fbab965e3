"""Writing a file so that a reader sees the old file or the whole new one, never half of it."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path
from typing import IO

__all__ = ["atomic_file"]


@contextlib.contextmanager
def atomic_file(path, mode: str = "w", **open_args) -> Iterator[IO]:
    """Open ``PATH.part`` for writing; on success it replaces ``path``, on any error it is removed.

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
    tmp = path.with_name(path.name + ".part")
    f = open(tmp, mode, **open_args)
    try:
        with f:
            yield f
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
