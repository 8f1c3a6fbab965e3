"""Building CarPlant.fmu and IsmcController.fmu: pythonfmu for the slave's archive (its resources, its bundled
copy of itself), carcosim's runtime as the binary, carcosim's generated model description (:mod:`.descriptions`) in
place of pythonfmu's, and a reproducible archive (sorted entries, fixed timestamps, a GUID derived from the
content); their FMI 3.0 twins from the same."""

from __future__ import annotations

import hashlib
import html
import os
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from .. import __version__
from ..errors import CarcosimError
from ..io.archives import write_zip
from ..io.tempdirs import temp_prefix
from .descriptions import GUID_PLACEHOLDER, fmi2_model_description, fmi3_model_description
from .runtime import PythonRuntime, binary_requirements, compile_python_runtime
from .specs import FMUS, FmuSpec, find_fmu_src, stage_sources

__all__ = ["build_fmu", "build_fmus", "build_fmu3", "build_fmus3", "write_fmu_archive", "readme_html", "fmu_guid",
           "GUID_PLACEHOLDER", "GUID_FILES", "GENERATION_TOOL"]

GENERATION_TOOL = f"carcosim {__version__} (pythonfmu slave)"  # the pythonfmu flavour's generationTool

def readme_html(md_text: str, title: str) -> str:
    """An FMU's documentation/index.html.

    Parameters
    ----------
    md_text : str
        The readme.
    title : str
        The page's title.

    Returns
    -------
    str
        The readme, escaped, as preformatted text.
    """
    return (f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{html.escape(title)}</title></head>"
            f"<body><pre>{html.escape(md_text)}</pre></body></html>\n")


def _requirements_text(spec: FmuSpec, entries: dict, python: PythonRuntime, req: dict) -> str:
    lines = [
        "", "## Run-time requirements (measured from the binaries at build time)", "",
        f"- `binaries/linux64/{spec.model}.so`: carcosim's runtime {__version__} for Python slaves (not pythonfmu's "
        "C++ wrapper): no exit handler, the FMI state machine enforced, refused values as an error status.",
        f"- Python {python.version}, installed at `{python.home}`: the binary links "
        + (f"`{python.library.name}` from `{req['rpath']}` (found by the binary itself: nothing to preload, no "
           "environment variable); a C host needs that Python installed there, and no Python of its own in the "
           "process. " if python.library else "no libpython (that Python has none): it loads in Python hosts only. ")
        + "A Python host must run the same Python minor version.",
        f"- glibc >= {req['glibc']} (the highest symbol version the binary uses); "
        + (f"libstdc++ with GLIBCXX_{req['glibcxx']}" if req["glibcxx"] else "no libstdc++") + ".",
        f"- Libraries it loads: {', '.join(req['needed']) or 'unknown (no readelf at build time)'}.",
        "- At run time only the Python standard library: the slave, its equations and pythonfmu's slave classes "
        "are under `resources/`, with their bytecode for this Python (`__pycache__/*."
        f"{sys.implementation.cache_tag}.pyc`, checked against the hash of each source as it is imported, so an "
        "edited source is compiled afresh; another Python ignores them).",
    ]
    lines.append("- No other platform: pythonfmu's own win64 wrapper is left out (nothing here runs it, it lacks the "
                 "state machine and reports refused values as fmi2Fatal). Windows hosts use the native FMUs of "
                 "`carcosim build --native`; another Linux machine builds these with `carcosim build`.")
    return "\n".join(lines) + "\n"


def _rezip(built: Path, dest: Path, spec: FmuSpec, binary: Path, python: PythonRuntime) -> None:
    """Rewrite pythonfmu's archive reproducibly, with carcosim's runtime as the linux64 binary, carcosim's model
    description and the documentation."""
    with zipfile.ZipFile(built) as zin:
        entries = {i.filename: zin.read(i) for i in zin.infolist()
                   if not i.is_dir() and "__pycache__" not in i.filename
                   and not i.filename.startswith("binaries/")}  # carcosim's runtime only: a platform it runs
    entries.update(_bytecode(entries))
    entries[f"binaries/linux64/{spec.model}.so"] = binary.read_bytes()
    md_name = "modelDescription.xml"
    readme = (find_fmu_src() / spec.folder / "readme.md").read_text(encoding="utf-8")
    readme += _requirements_text(spec, entries, python, binary_requirements(binary))
    entries["documentation/readme.md"] = readme.encode("utf-8")
    entries["documentation/index.html"] = readme_html(readme, spec.model).encode("utf-8")
    # carcosim's own model description, generated from the declarations (pythonfmu's is compared with it by the
    # tests: tests/test_fmus.py), never pythonfmu's patched
    entries[md_name] = fmi2_model_description(spec, GENERATION_TOOL)
    entries["resources/guid.txt"] = (fmu_guid(entries) + "\n").encode()  # compared by the runtime at instantiation
    write_fmu_archive(dest, entries)


def _bytecode(entries: dict) -> dict:
    """The compiled bytecode of every ``resources/**/*.py`` of ``entries``, as ``{member name: bytes}`` beside each
    source (``__pycache__/NAME.<cache tag>.pyc``): an FMU instance imports its modules without compiling them.

    The pycs are hash-based and checked (PEP 552): the importer compares each with its source's hash, whatever the
    files' times after extraction, and compiles an edited source afresh. Compiled by a fresh, isolated
    interpreter (the bytes of a marshalled code object can depend on the compiling process's state), with
    tracebacks naming ``resources/...``, not the build's temporary folder: the same sources give the same bytes.
    """
    sources = {n: data for n, data in entries.items() if n.startswith("resources/") and n.endswith(".py")}
    with tempfile.TemporaryDirectory(prefix=temp_prefix("bytecode")) as tmp:
        root = Path(tmp) / "resources"
        for name, data in sources.items():
            path = Path(tmp, *name.split("/"))
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
        proc = subprocess.run([sys.executable, "-I", "-m", "compileall", "-q", "-d", "resources",
                               "--invalidation-mode", "checked-hash", str(root)], capture_output=True, text=True)
        if proc.returncode != 0:
            raise CarcosimError(f"compiling the FMU's Python sources failed:\n{proc.stdout}{proc.stderr}")
        return {path.relative_to(tmp).as_posix(): path.read_bytes() for path in sorted(root.rglob("*.pyc"))}


# the members that carry the GUID to the binary, which compares it with the importer's at fmi2Instantiate: the
# pythonfmu flavour's runtime reads resources/guid.txt, the native flavour compiles sources/guid.h in
GUID_FILES = ("resources/guid.txt", "sources/guid.h")


def fmu_guid(entries: dict) -> str:
    """The GUID of an FMU: a digest of what defines it, the model description (with :data:`GUID_PLACEHOLDER`), its
    sources and resources; not its binaries or documentation (made from those, and measured from the binary), nor
    the :data:`GUID_FILES` that carry it. Equal definitions, equal GUIDs, known before the binary is compiled.

    Parameters
    ----------
    entries : dict
        ``{member name: bytes}`` of the FMU.

    Returns
    -------
    str
        ``{xxxxxxxx-xxxx-xxxx-xxxx-xxxxxxxxxxxx}``.
    """
    digest = hashlib.sha256()
    for name in sorted(entries):
        if name.startswith(("binaries/", "documentation/")) or name in GUID_FILES:
            continue
        digest.update(name.encode() + b"\0" + entries[name] + b"\0")
    h = digest.hexdigest()
    return "{%s-%s-%s-%s-%s}" % (h[0:8], h[8:12], h[12:16], h[16:20], h[20:32])


def write_fmu_archive(dest: Path, entries: dict) -> None:
    """Write the FMU ``dest`` reproducibly from ``{name: bytes}``: the model description's
    :data:`GUID_PLACEHOLDER` becomes :func:`fmu_guid`, entries sorted, binaries executable.

    Parameters
    ----------
    dest : Path
        The .fmu to write.
    entries : dict
        ``{member name: bytes}``, the model description with :data:`GUID_PLACEHOLDER`.
    """
    md_name = "modelDescription.xml"
    guid = fmu_guid(entries)
    entries = dict(entries, **{md_name: entries[md_name].replace(GUID_PLACEHOLDER.encode(), guid.encode())})
    write_zip(dest, [(name, entries[name], 0o755 if name.startswith("binaries/") else 0o644)
                     for name in sorted(entries)])


def pythonfmu_archive(spec: FmuSpec, tmp: Path) -> Path:
    """pythonfmu's own archive of the slave ``spec.model`` (its resources, its bundled copy of itself, its model
    description), built in the private folder ``tmp`` by ``pythonfmu build`` in a subprocess (this process never
    imports the staged modules).

    Parameters
    ----------
    spec : FmuSpec
        The FMU.
    tmp : Path
        A private, empty folder.

    Returns
    -------
    Path
        pythonfmu's .fmu, inside ``tmp``.

    Raises
    ------
    CarcosimError
        pythonfmu failed (its output included).
    """
    stage = Path(tmp) / "stage"
    script = stage_sources(spec, stage)
    built_dir = Path(tmp) / "out"
    built_dir.mkdir()
    cmd = [sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(built_dir),
           "--handle-state", "--serialize-state", "--no-external-tool", str(stage / spec.core_name)]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    proc = subprocess.run(cmd, cwd=tmp, env=env, capture_output=True, text=True)
    built = built_dir / f"{spec.model}.fmu"
    if proc.returncode != 0 or not built.is_file():
        raise CarcosimError(f"pythonfmu could not build {spec.model}.fmu:\n{proc.stdout}{proc.stderr}")
    return built


def build_fmu(spec: FmuSpec, out_dir: Path) -> Path:
    """Build one FMU: pythonfmu, carcosim's runtime as its binary, carcosim's model description.

    Parameters
    ----------
    spec : FmuSpec
        The FMU (:data:`FMUS`).
    out_dir : path
        The folder to write ``<model>.fmu`` to.

    Returns
    -------
    Path
        The FMU.

    Raises
    ------
    CarcosimError
        pythonfmu or the compiler failed (their output included).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    dest = out_dir / f"{spec.model}.fmu"
    python = PythonRuntime.current()
    with tempfile.TemporaryDirectory(prefix=temp_prefix("build")) as tmp:
        built = pythonfmu_archive(spec, Path(tmp))
        binary = compile_python_runtime(Path(tmp) / f"{spec.model}.so", python)
        _rezip(built, dest, spec, binary, python)
    return dest


def build_fmu3(spec: FmuSpec, fmi2_fmu: Path, out_dir: Path) -> Path:
    """Build the FMI 3.0 twin of the pythonfmu FMU ``fmi2_fmu`` into ``out_dir``: the same slave, core and pythonfmu
    under ``resources/``, carcosim's runtime for Python slaves compiled with the FMI 3.0 layer as
    ``binaries/x86_64-linux``, and the FMI 3.0 model description of the same variables (typed Float64, Int32,
    Boolean; the independent variable ``time`` after them).

    Parameters
    ----------
    spec : FmuSpec
        The FMU (:data:`FMUS`).
    fmi2_fmu : path
        Its FMI 2.0 pythonfmu FMU (:func:`build_fmu`).
    out_dir : path
        The folder to write ``<model>.fmu`` to.

    Returns
    -------
    Path
        The FMU.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    python = PythonRuntime.current()
    with zipfile.ZipFile(fmi2_fmu) as z:
        entries = {i.filename: z.read(i) for i in z.infolist()
                   if not i.filename.startswith(("binaries/", "documentation/")) and i.filename not in GUID_FILES}
    entries["modelDescription.xml"] = fmi3_model_description(spec, GENERATION_TOOL)
    with tempfile.TemporaryDirectory(prefix=temp_prefix("build")) as tmp:
        binary = compile_python_runtime(Path(tmp) / f"{spec.model}.so", python, fmi_version="3.0")
        entries[f"binaries/x86_64-linux/{spec.model}.so"] = binary.read_bytes()
        readme = (find_fmu_src() / spec.folder / "readme.md").read_text(encoding="utf-8")
        readme += _requirements_text(spec, entries, python, binary_requirements(binary)).replace(
            "binaries/linux64/", "binaries/x86_64-linux/")
        readme += ("\n## This is the FMI 3.0 flavour\n\n- The same slave, core and runtime as the FMI 2.0 FMU, "
                   "under the FMI 3.0 layer (`fmi3_layer.c`, beside the FMI 2.0 one over carcosim's FMU contract): "
                   "the same variables (Float64, Int32, Boolean), defaults, refusals, messages and bits; no event "
                   "mode, clocks or intermediate updates.\n")
    entries["documentation/readme.md"] = readme.encode("utf-8")
    entries["documentation/index.html"] = readme_html(readme, f"{spec.model} (FMI 3.0)").encode("utf-8")
    entries["resources/guid.txt"] = (fmu_guid(entries) + "\n").encode()  # the instantiation token, compared
    dest = out_dir / f"{spec.model}.fmu"
    write_fmu_archive(dest, entries)
    return dest


def build_fmus3(fmus: dict, out_dir) -> dict:
    """Build both FMI 3.0 pythonfmu FMUs into ``out_dir`` (``build/fmi3`` in carcosim's layout).

    Parameters
    ----------
    fmus : dict
        ``{model: path}`` of the FMI 2.0 pythonfmu FMUs (:func:`build_fmus`).
    out_dir : path
        Where to write them.

    Returns
    -------
    dict
        ``{model: path}``.
    """
    return {name: build_fmu3(spec, Path(fmus[name]), Path(out_dir)) for name, spec in FMUS.items()}


def build_fmus(out_dir="build") -> dict:
    """Build both FMUs into ``out_dir``.

    Parameters
    ----------
    out_dir : path, optional
        The folder to write ``CarPlant.fmu`` and ``IsmcController.fmu`` to.

    Returns
    -------
    dict
        ``{model name: path}``.
    """
    return {name: build_fmu(spec, Path(out_dir)) for name, spec in FMUS.items()}
