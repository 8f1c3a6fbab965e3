"""Loading an FMU's library safely: the file its modelIdentifier names, and pythonfmu's exit-time defect."""

from __future__ import annotations

import atexit
import ctypes
import os
import re
from pathlib import Path

__all__ = ["binary_path", "platform_folder", "identifier_problem", "missing_binary", "guard_pythonfmu_exit"]

_PYTHONFMU_WRAPPERS: dict = {}  # library path -> ctypes handle of a pythonfmu 0.7 C++ wrapper loaded in this process


def guard_pythonfmu_exit(library) -> None:
    """Make a process that loaded a third-party pythonfmu FMU exit cleanly.

    pythonfmu 0.7.0's C++ wrapper keeps its interpreter state in a global ``std::shared_ptr`` and resets it from an
    ``__attribute__((destructor))``. At ``exit()`` the C++ static destructors run first and free it, then
    ``_dl_fini`` runs that destructor on freed memory: heap corruption, and an abort at exit ("corrupted
    double-linked list") in about a third of long-lived processes. The wrapper exports the same reset as
    ``finalizePythonInterpreter``; calling it from an :mod:`atexit` handler, while everything is still whole,
    releases the state in the safe order, and the two exit-time destructors then find nothing to release.
    ``library`` is the ctypes handle (or path) of a loaded FMU library; libraries without that symbol (carcosim's
    own runtime, C FMUs) are left alone. Carcosim's master and ``validate`` call this for every FMU they load.
    """
    lib = ctypes.CDLL(os.fspath(library)) if isinstance(library, (str, os.PathLike)) else library
    try:
        _ = lib.finalizePythonInterpreter  # the symbol of pythonfmu's wrapper
    except AttributeError:
        return
    _PYTHONFMU_WRAPPERS.setdefault(lib._name, lib)


@atexit.register
def _finalize_pythonfmu_wrappers() -> None:
    for lib in _PYTHONFMU_WRAPPERS.values():
        lib.finalizePythonInterpreter()
    _PYTHONFMU_WRAPPERS.clear()


_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def identifier_problem(model_identifier) -> str | None:
    """Why ``model_identifier`` may not name a library (None when it may). It names a file: a hostile one
    (``../../x``) would load a library from anywhere."""
    if not isinstance(model_identifier, str) or not _IDENTIFIER.fullmatch(model_identifier):
        return f"modelIdentifier {model_identifier!r} is not a C identifier (it names the FMU's library); refused"
    return None


def platform_folder(fmi_version="2.0") -> str:
    """The folder under ``binaries/`` of this platform for an FMU of ``fmi_version``: FMI 2.0's platform name
    (``linux64``, ``win64``, ``darwin64``) or FMI 3.0's platform tuple (``x86_64-linux``, ``aarch64-linux``, ...),
    as fmpy names them."""
    import fmpy  # lazy: start-up time (the callers import it anyway)

    return fmpy.platform_tuple if str(fmi_version).startswith("3") else fmpy.platform


def missing_binary(model_identifier, fmi_version="2.0") -> str:
    """The message for an FMU without a binary for this platform.

    Parameters
    ----------
    model_identifier : str
        From its model description.
    fmi_version : str, optional
        Its FMI version (the binaries' folder differs).

    Returns
    -------
    str
        The message.
    """
    import fmpy  # lazy: start-up time

    return (f"no binary for this platform (binaries/{platform_folder(fmi_version)}/{model_identifier}"
            f"{fmpy.sharedLibraryExtension} is missing; a source-only FMU must be compiled first)")


def binary_path(unzipdir, model_identifier, fmi_version="2.0"):
    """The library of an extracted FMU for this platform, or a message (str) saying why there is none to load.

    Parameters
    ----------
    unzipdir : path
        An extracted FMU.
    model_identifier : str
        From its model description.
    fmi_version : str, optional
        Its FMI version: FMI 3.0 FMUs keep their binaries under platform tuples.

    Returns
    -------
    Path or str
        ``binaries/<platform>/<identifier><suffix>``, or why there is none: an identifier that is no C
        identifier, or no binary for this platform.
    """
    import fmpy  # lazy: start-up time

    problem = identifier_problem(model_identifier)
    if problem is not None:
        return problem
    library = (Path(unzipdir) / "binaries" / platform_folder(fmi_version)
               / f"{model_identifier}{fmpy.sharedLibraryExtension}")
    return library if library.is_file() else missing_binary(model_identifier, fmi_version)
