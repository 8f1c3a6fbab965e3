"""Reading the files that come from outside with a limit, as the archives are read: every reader states how large
its file may be, refuses anything that is not a regular file (a FIFO would block, a device would never end) or is
larger, and never holds more than the limit in memory. Messages quote at most a short excerpt of what they refuse.
"""

from __future__ import annotations

import os
import stat

from ..errors import CarcosimError

__all__ = ["read_bounded", "read_json", "read_toml", "excerpt", "MAX_JSON_BYTES", "MAX_TOML_BYTES", "MAX_TABLE_BYTES"]

MAX_JSON_BYTES = 16 << 20  # run.json, metrics.json, checks.json, sweep.json, study.json
MAX_TOML_BYTES = 4 << 20  # a scenario file, a sweep specification
MAX_TABLE_BYTES = 2 << 30  # runs.csv (a million runs of a few hundred bytes each fit many times over)


def excerpt(text, limit: int = 60) -> str:
    """``repr`` of ``text`` shortened to about ``limit`` characters, saying how long it was.

    Parameters
    ----------
    text : object
        What to quote (its ``str`` if it is no string).
    limit : int, optional
        Characters kept.

    Returns
    -------
    str
        The quotation.
    """
    text = text if isinstance(text, str) else str(text)
    if len(text) <= limit:
        return repr(text)
    return f"{text[:limit]!r}... ({len(text)} characters)"


def read_bounded(path, limit: int, what: str, error=CarcosimError) -> bytes:
    """The bytes of the regular file ``path``, at most ``limit`` of them.

    Parameters
    ----------
    path : path
        The file.
    limit : int
        Bytes it may hold.
    what : str
        What it is, for messages ("a sweep specification").
    error : type, optional
        The :class:`CarcosimError` subclass raised.

    Returns
    -------
    bytes
        Its content.

    Raises
    ------
    CarcosimError
        (``error``) Missing, not a regular file, or larger than ``limit``.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    except OSError as e:
        raise error(f"{path}: cannot be read ({e.strerror})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise error(f"{path}: not a regular file (a folder, FIFO or device), so not {what}")
        if st.st_size > limit:
            raise error(f"{path}: {st.st_size} bytes, more than the {limit} that {what} may have")
        chunks, size = [], 0
        while True:
            chunk = os.read(fd, min(1 << 20, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
            if size > limit:
                raise error(f"{path}: more than the {limit} bytes that {what} may have")
        return b"".join(chunks)
    finally:
        os.close(fd)


def read_json(path, what: str, error=CarcosimError, limit: int = MAX_JSON_BYTES):
    """The JSON document of the file ``path`` (:func:`read_bounded` with ``limit``), parsed.

    Parameters
    ----------
    path : path
        The file.
    what : str
        What it is, for messages ("a run record").
    error : type, optional
        The :class:`CarcosimError` subclass raised.
    limit : int, optional
        Bytes it may hold.

    Returns
    -------
    object
        The parsed document.

    Raises
    ------
    CarcosimError
        (``error``) Unreadable, too large, not UTF-8 or not JSON (nested too deeply included).
    """
    import json

    data = read_bounded(path, limit, what, error)
    try:
        return json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as e:
        raise error(f"{path}: not {what} (malformed JSON: {excerpt(str(e), 120)})") from None


def read_toml(path, what: str, error=CarcosimError, limit: int = MAX_TOML_BYTES) -> dict:
    """The TOML document of the file ``path`` (:func:`read_bounded` with ``limit``), parsed.

    Parameters
    ----------
    path : path
        The file.
    what : str
        What it is, for messages ("a sweep specification").
    error : type, optional
        The :class:`CarcosimError` subclass raised.
    limit : int, optional
        Bytes it may hold.

    Returns
    -------
    dict
        The parsed document.

    Raises
    ------
    CarcosimError
        (``error``) Unreadable, too large, not UTF-8, not TOML, or nested deeper than the parser can go.
    """
    import tomllib

    data = read_bounded(path, limit, what, error)
    try:
        return tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise error(f"{path}: not {what}: not UTF-8 text") from None
    except tomllib.TOMLDecodeError as e:
        raise error(f"{path}: not {what}: {excerpt(str(e), 200)}") from None
    except RecursionError:
        raise error(f"{path}: not {what}: its tables or arrays are nested too deeply to parse") from None
