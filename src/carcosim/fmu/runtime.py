"""carcosim's FMI runtime for the Python slaves (fmu_src/python_runtime/python_model.c, the Python implementation of
the FMU contract, under the FMI 2.0 or the FMI 3.0 layer of fmu_src/contract): the Python it is compiled for,
compiling it, and what a compiled binary needs (measured from it)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import sysconfig
from dataclasses import dataclass
from pathlib import Path

from .. import __version__
from ..errors import CarcosimError
from .specs import find_fmu_src

__all__ = ["PythonRuntime", "compile_python_runtime", "binary_requirements", "c_compiler", "fmi_headers",
           "fmi3_headers"]


@dataclass(frozen=True)
class PythonRuntime:
    """The Python the FMUs' runtime is compiled for: its home, headers, and shared library (None if static)."""

    version: str
    home: str
    include: str
    library: Path | None

    @classmethod
    def current(cls) -> "PythonRuntime":
        include = sysconfig.get_paths()["include"]
        libdir, soname = sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("INSTSONAME")
        library = Path(libdir) / soname if libdir and soname and sysconfig.get_config_var("Py_ENABLE_SHARED") else None
        if library is not None and not library.is_file():
            library = None
        return cls(".".join(map(str, sys.version_info[:3])), sys.base_prefix,
                   include, library)


def _c_string(text: str) -> str:
    if any(ch in text for ch in '"\\\n') or not text.isprintable():
        raise CarcosimError(f"cannot compile the FMU runtime for a Python whose path contains quotes, backslashes "
                            f"or control characters: {text!r}")
    return f'"{text}"'


def c_compiler(what: str) -> str:
    """The machine's C compiler ($CC, cc or gcc); ``what`` says what needs it in the error when there is none."""
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise CarcosimError(f"building the FMUs needs a C compiler for {what} (install gcc, or set CC)")
    return cc


def fmi_headers() -> Path:
    """The FMI 2.0 standard's headers (fmu_src/fmi2_headers, a copy of the Modelica Association's, 2-clause BSD):
    what the FMUs' runtime, the native FMUs and the master's step kernel are compiled against."""
    return find_fmu_src() / "fmi2_headers"


def fmi3_headers() -> Path:
    """The FMI 3.0 standard's headers (fmu_src/fmi3_headers, a copy of the Modelica Association's as fmpy ships
    them, 2-clause BSD): what the native FMI 3.0 FMUs are compiled against."""
    return find_fmu_src() / "fmi3_headers"


def compile_python_runtime(dest: Path, python: PythonRuntime | None = None, fmi_version: str = "2.0") -> Path:
    """Compile carcosim's FMI runtime for Python slaves (fmu_src/python_runtime/python_model.c with the contract's
    core and the layer of ``fmi_version``) into the shared library ``dest``.

    It links the building Python's libpython by name (DT_NEEDED) and folder (DT_RPATH), so that a C host loads it
    with nothing preloaded; with a Python built without a shared library it links none and loads only in Python
    hosts (a warning says so). Raises :class:`CarcosimError` naming what is missing (a compiler, the headers).

    Parameters
    ----------
    dest : Path
        The library to write.
    python : PythonRuntime, optional
        The Python to compile for (default: this one).
    fmi_version : str, optional
        "2.0" (fmi2_layer.c, against fmu_src/fmi2_headers) or "3.0" (fmi3_layer.c, fmu_src/fmi3_headers).

    Returns
    -------
    Path
        ``dest``.

    Raises
    ------
    CarcosimError
        No C compiler, no Python headers, or the compiler's errors.
    """
    python = python or PythonRuntime.current()
    cc = c_compiler("their FMI runtime")
    if not (Path(python.include) / "Python.h").is_file():
        raise CarcosimError(f"building the FMUs needs the Python headers (no Python.h in {python.include}; install "
                            "the python3-dev package of this Python)")
    src = find_fmu_src()
    layer, headers = {"2.0": ("fmi2_layer.c", fmi_headers()), "3.0": ("fmi3_layer.c", fmi3_headers())}[fmi_version]
    sources = [src / "contract" / "cc_core.c", src / "python_runtime" / "python_model.c", src / "contract" / layer]
    library = str(python.library) if python.library else "none (symbols resolved against the host)"
    cmd = [cc, "-shared", "-fPIC", "-O2", "-std=gnu11", "-fvisibility=hidden", "-Wall", "-Wextra", "-s",
           f"-I{headers}", f"-I{src / 'contract'}", f"-I{python.include}",
           f"-DCARCOSIM_PYTHON_HOME={_c_string(python.home)}", f"-DCARCOSIM_PYTHON_LIBRARY={_c_string(library)}",
           f"-DCARCOSIM_RUNTIME_VERSION={_c_string(__version__)}",
           # the source's path as fmu_src/..., not this checkout's: builds from any folder give the same bytes
           f"-ffile-prefix-map={find_fmu_src()}=fmu_src",
           *map(str, sources), "-o", str(dest), "-Wl,-z,nodelete", "-lpthread", "-lm"]
    if python.library is not None:
        cmd += [f"-L{python.library.parent}", f"-l:{python.library.name}", "-Wl,--disable-new-dtags",
                f"-Wl,-rpath,{python.library.parent}", "-Wl,--no-undefined"]
    else:
        print(f"carcosim: warning: this Python ({python.home}) has no shared libpython; the FMUs will load in "
              "Python hosts only", file=sys.stderr)
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0 or proc.stderr.strip():
        raise CarcosimError(f"compiling the FMU runtime failed:\n{' '.join(cmd)}\n{proc.stdout}{proc.stderr}")
    return dest


def binary_requirements(path: Path) -> dict:
    """What a shared library needs, read from it: ``needed`` libraries, ``rpath``, the highest ``glibc`` and
    ``glibcxx`` symbol versions (None when it needs no libstdc++)."""
    data = Path(path).read_bytes()

    def highest(prefix: bytes):
        pattern = prefix + rb"_([0-9]+(?:\.[0-9]+)+)"
        found = {tuple(int(x) for x in m.group(1).split(b".")) for m in re.finditer(pattern, data)}
        return ".".join(map(str, max(found))) if found else None

    needed, rpath = [], None
    readelf = shutil.which("readelf")
    if readelf:
        out = subprocess.run([readelf, "-d", str(path)], capture_output=True, text=True).stdout
        needed = re.findall(r"\(NEEDED\)\s+Shared library: \[([^\]]+)\]", out)
        m = re.search(r"\((?:RPATH|RUNPATH)\)\s+Library r(?:un)?path: \[([^\]]*)\]", out)
        rpath = m.group(1) if m else None
    return {"needed": needed, "rpath": rpath, "glibc": highest(rb"GLIBC"), "glibcxx": highest(rb"GLIBCXX")}
