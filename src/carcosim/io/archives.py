"""Reading the zip archives that come from outside (.ssp, .fmu) as hostile input.

Every member name is checked before anything is written (no absolute path, no ``..``, no backslash or drive,
no NUL), the number of members is bounded, and members are streamed with a byte limit that counts what is really
decompressed (a header that lies about the size changes nothing): a zip bomb is refused after at most the limit,
in bounded memory, and a folder being extracted into is removed again on any error. Errors are
:class:`~carcosim.errors.SspError` naming the archive and the member.
"""

from __future__ import annotations

import os
import shutil
import zipfile
from pathlib import Path

from ..interrupts import HeldInterrupt
from ..errors import SspError
from .atomic import atomic_file

__all__ = ["write_zip", "ZIP_DATE", "MAX_MEMBERS", "MAX_XML_BYTES", "MAX_MEMBER_BYTES", "MAX_TOTAL_BYTES",
           "open_archive", "read_member", "copy_member", "extract_archive", "check_member_name", "member_parts"]

MAX_MEMBERS = 10_000  # an .ssp or .fmu with more members is refused
MAX_XML_BYTES = 64 << 20  # SystemStructure.ssd, an .ssv, a modelDescription.xml
MAX_MEMBER_BYTES = 1 << 30  # any other member (an FMU inside an .ssp, a shared library)
MAX_TOTAL_BYTES = 4 << 30  # everything extracted from one archive
_CHUNK = 1 << 20
_ROOT_XML = ("modelDescription.xml", "SystemStructure.ssd")  # extracted with the limit of an XML member


def member_parts(name: str) -> tuple[str, ...]:
    """The components of the member name ``name`` (``/``-separated, empty and ``.`` components dropped), as
    :class:`pathlib.PurePosixPath` gives them for a relative name, at a tenth of its cost (every member of every
    archive is checked)."""
    return tuple(p for p in name.split("/") if p and p != ".")


def check_member_name(archive, name: str) -> str:
    """``name`` if it is a relative path that stays inside the archive's folder; else :class:`SspError`.

    Parameters
    ----------
    archive : path
        The archive, for messages.
    name : str
        A member's name.

    Returns
    -------
    str
        The name, if it stays inside the archive's folder.

    Raises
    ------
    SspError
        An absolute path, a drive, a backslash or a '..' component.
    """
    bad = (not name or "\0" in name or "\\" in name or name.startswith("/") or (len(name) > 1 and name[1] == ":")
           or ".." in member_parts(name))
    if bad:
        raise SspError(f"{archive}: member {name!r} is not a relative path inside the archive; refused")
    return name


def open_archive(path, what: str = "an archive") -> zipfile.ZipFile:
    """Open a zip archive after checking that it is one, its member count and every member's name.

    ``what`` names the kind of file in messages, with its article ("an SSP archive", "an FMU").

    Parameters
    ----------
    path : path
        The archive.
    what : str, optional
        What it is, for messages.

    Returns
    -------
    zipfile.ZipFile
        Open, its member count and names checked.

    Raises
    ------
    SspError
        Not a zip, too many members, a member name that would leave its folder, or a path that names two
        members (or a file and a folder).
    """
    path = Path(path)
    if not path.is_file():
        raise SspError(f"{path}: no such file ({what} was expected)")
    try:
        z = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as e:
        raise SspError(f"{path}: not {what} (not a readable zip archive: {e})") from None
    infos = z.infolist()
    if len(infos) > MAX_MEMBERS:
        z.close()
        raise SspError(f"{path}: {len(infos)} members, more than the {MAX_MEMBERS} allowed; refused")
    try:
        for info in infos:
            check_member_name(path, info.filename)
        _check_unambiguous(path, infos)
    except SspError:
        z.close()
        raise
    return z


def _check_unambiguous(archive, infos) -> None:
    """Refuse an archive in which one path names two members, or a file and a folder: readers disagree on which
    one counts (Python's zipfile takes the last, others the first), and extracting it fails half-way."""
    files: dict = {}
    folders: set = set()
    for info in infos:
        parts = member_parts(info.filename)
        folders.update(parts[:k] for k in range(1, len(parts)))
        if info.is_dir():
            folders.add(parts)
        elif parts in files:
            raise SspError(f"{archive}: member {'/'.join(parts)!r} is in the archive twice; refused (which one "
                           "counts is up to the reader)")
        else:
            files[parts] = info.filename
    both = sorted(files.keys() & folders)
    if both:
        raise SspError(f"{archive}: {'/'.join(both[0])!r} is both a file and a folder in the archive; refused")


def _stream(z: zipfile.ZipFile, name: str, limit: int, archive, sink) -> int:
    try:
        info = z.getinfo(name)
    except KeyError:
        raise SspError(f"{archive}: no member {name!r}") from None
    if info.file_size > limit:
        raise SspError(f"{archive}: member {name!r} is {info.file_size} bytes, more than the {limit} allowed")
    total = 0
    try:
        with z.open(info) as f:
            while True:
                chunk = f.read(_CHUNK)
                if not chunk:
                    return total
                total += len(chunk)
                if total > limit:
                    raise SspError(f"{archive}: member {name!r} decompresses to more than the {limit} bytes "
                                   "allowed; refused")
                sink(chunk)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, NotImplementedError) as e:
        raise SspError(f"{archive}: member {name!r} cannot be read: {e}") from None


def read_member(z: zipfile.ZipFile, name: str, archive, limit: int = MAX_XML_BYTES) -> bytes:
    """The bytes of member ``name``, read with at most ``limit`` bytes in memory.

    Parameters
    ----------
    z : zipfile.ZipFile
        The open archive.
    name : str
        The member.
    archive : path
        The archive, for messages.
    limit : int, optional
        The most bytes to decompress.

    Returns
    -------
    bytes
        The member's content.

    Raises
    ------
    SspError
        Missing, or larger than ``limit`` once decompressed.
    """
    parts: list[bytes] = []
    _stream(z, name, limit, archive, parts.append)
    return b"".join(parts)


def copy_member(z: zipfile.ZipFile, name: str, dest: Path, archive, limit: int = MAX_MEMBER_BYTES) -> int:
    """Stream member ``name`` into the new file ``dest`` (created exclusively, private); returns its size.

    Parameters
    ----------
    z : zipfile.ZipFile
        The open archive.
    name : str
        The member.
    dest : Path
        The file to write.
    archive : path
        The archive, for messages.
    limit : int, optional
        The most bytes to decompress.

    Returns
    -------
    int
        The bytes written.
    """
    fd = os.open(dest, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        with os.fdopen(fd, "wb") as out:
            return _stream(z, name, limit, archive, out.write)
    except BaseException:
        Path(dest).unlink(missing_ok=True)
        raise


ZIP_DATE = (1980, 1, 1, 0, 0, 0)  # every member's timestamp in the archives carcosim writes


def write_zip(path, members) -> Path:
    """Write a reproducible zip archive atomically: ``members`` are ``(name, bytes, mode)`` in archive order, each
    deflated with the fixed timestamp :data:`ZIP_DATE` and the Unix mode given; equal input, equal bytes.

    Parameters
    ----------
    path : path
        The archive to write (atomically).
    members : iterable
        ``(name, bytes, mode)`` in the order to write.

    Returns
    -------
    Path
        ``path``.
    """
    with atomic_file(path, "wb") as raw, zipfile.ZipFile(raw, "w", compression=zipfile.ZIP_DEFLATED) as z:
        for name, data, mode in members:
            info = zipfile.ZipInfo(name, date_time=ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = mode << 16
            z.writestr(info, data)
    return Path(path)


def extract_archive(path, dest, what: str = "an FMU", leave_out=None) -> Path:
    """Extract every member of ``path`` into ``dest`` (an empty folder, made private if new, such as one from
    :func:`tempfile.mkdtemp`) with the limits above (a modelDescription.xml or SystemStructure.ssd at the root: that
    of an XML member); returns ``dest``, removed again on any error.

    Parameters
    ----------
    path : path
        The archive.
    dest : path
        The folder to extract into (private, created by the caller).
    what : str, optional
        What it is, for messages.
    leave_out : callable, optional
        Of a member's path (a tuple of its parts): true for a member not to extract (its name is checked all the
        same).

    Returns
    -------
    Path
        ``dest``; on failure nothing is left in it.
    """
    dest = Path(dest)
    dest.mkdir(mode=0o700, exist_ok=True)
    if any(dest.iterdir()):
        raise SspError(f"{dest}: not an empty folder to extract {path} into")
    try:
        with open_archive(path, what) as z:
            total = 0
            for info in z.infolist():
                parts = member_parts(info.filename)
                if leave_out is not None and leave_out(parts):
                    continue
                target = dest.joinpath(*parts)
                if info.is_dir():
                    target.mkdir(parents=True, exist_ok=True)
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                limit = MAX_XML_BYTES if info.filename in _ROOT_XML else MAX_MEMBER_BYTES
                total += copy_member(z, info.filename, target, path, min(limit, MAX_TOTAL_BYTES - total))
                if info.external_attr >> 16 & 0o111:
                    target.chmod(0o700)
    except BaseException:
        with HeldInterrupt():  # a second signal must not leave the folder half removed
            shutil.rmtree(dest, ignore_errors=True)
        raise
    return dest
