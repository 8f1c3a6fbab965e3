"""Building and validating the two FMUs: CarPlant.fmu and IsmcController.fmu.

:func:`build_fmus` stages each slave of ``fmu_src/`` next to a copy of :mod:`carcosim.core` renamed to a package
unique to that FMU (``carplant_core``, ``ismccontroller_core``), runs ``pythonfmu build`` in a subprocess (so
this process never imports the staged modules), then post-processes the archive where pythonfmu falls short:
units, ``ModelStructure`` (Outputs and InitialUnknowns with their dependencies), min/max of the parameters whose
domain is an interval, exact start values, a GUID derived from the content, and a reproducible zip (sorted
entries, fixed timestamps). Building twice gives the same bytes.

The linux64 binary is not pythonfmu's C++ wrapper but carcosim's runtime (fmu_src/python_runtime/fmi2_python.c),
compiled here with the machine's C compiler against the FMI 2.0 headers that fmpy ships and this Python's headers:
it links this Python's libpython by name and path and starts that Python itself in a host without one (see the
runtime's readme). pythonfmu bundles its own package under ``resources/``, so the FMUs need no pythonfmu
installed where they run. The requirements of the binary (glibc symbol versions, libraries) are measured from it
and written into the FMU's documentation.
"""

from __future__ import annotations

import atexit
import hashlib
import html
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree as ET

from .core.params import (
    CONTROLLER_DOMAINS, CONTROLLER_INPUT_VARIABLES, CONTROLLER_OUTPUT_VARIABLES, CONTROLLER_VARIABLES, PLANT_DOMAINS,
    PLANT_INITIAL_DEPENDENCIES, PLANT_INPUT_VARIABLES, PLANT_OUTPUT_VARIABLES, PLANT_VARIABLES, ControllerParams,
    PlantParams, controller_params_to_values, plant_params_to_values,
)
from .errors import CarcosimError

__all__ = ["FmuSpec", "FMUS", "build_fmus", "stage_sources", "validate_fmu", "find_fmu_src", "UNITS",
           "guard_pythonfmu_exit", "compile_python_runtime", "binary_requirements", "PythonRuntime"]

PACKAGE_DIR = Path(__file__).resolve().parent
ZIP_DATE = (1980, 1, 1, 0, 0, 0)

# unit name -> SI base-unit exponents (FMI 2.0 BaseUnit attributes)
UNITS = {
    "m": {"m": "1"},
    "s": {"s": "1"},
    "rad": {"rad": "1"},
    "m/s": {"m": "1", "s": "-1"},
    "rad/s": {"rad": "1", "s": "-1"},
    "1/m": {"m": "-1"},
    "1/m2": {"m": "-2"},
    "1/m3": {"m": "-3"},
}


@dataclass(frozen=True)
class FmuSpec:
    """Where a slave's source lives, its model name, the name of its bundled core, and its variable tables.

    ``inputs`` and ``outputs`` are (name, unit, description) rows of :mod:`carcosim.core.params`;
    ``feedthrough``: every output depends directly on every input (else on none). ``domains``: the parameters'
    intervals (min/max). ``initial_dependencies``: what each output depends on at initialization (None: with
    feed-through, on every input and parameter).
    """

    folder: str
    model: str
    core_name: str
    parameters: tuple
    inputs: tuple
    outputs: tuple
    feedthrough: bool
    defaults: dict
    domains: dict
    initial_dependencies: dict | None = None


def _specs():
    return {
        "CarPlant": FmuSpec("car_plant", "CarPlant", "carplant_core", PLANT_VARIABLES, PLANT_INPUT_VARIABLES,
                            PLANT_OUTPUT_VARIABLES, False, plant_params_to_values(PlantParams()), PLANT_DOMAINS,
                            PLANT_INITIAL_DEPENDENCIES),
        "IsmcController": FmuSpec("ismc_controller", "IsmcController", "ismccontroller_core",
                                  CONTROLLER_VARIABLES, CONTROLLER_INPUT_VARIABLES, CONTROLLER_OUTPUT_VARIABLES, True,
                                  controller_params_to_values(ControllerParams()), CONTROLLER_DOMAINS),
    }


FMUS = _specs()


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
    import ctypes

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


def binary_path(unzipdir, model_identifier):
    """The linux64 library of an extracted FMU, or a message (str) saying why there is none to load.

    The modelIdentifier names a file: a hostile one (``../../x``) would load a library from anywhere.
    """
    if not isinstance(model_identifier, str) or not _IDENTIFIER.fullmatch(model_identifier):
        return f"modelIdentifier {model_identifier!r} is not a C identifier (it names the FMU's library); refused"
    library = Path(unzipdir) / "binaries" / "linux64" / f"{model_identifier}.so"
    if not library.is_file():
        return (f"no binary for this platform (binaries/linux64/{model_identifier}.so is missing; a source-only "
                "FMU must be compiled first)")
    return library


def find_fmu_src() -> Path:
    """The ``fmu_src`` folder: next to the package in a source checkout, or shipped inside it."""
    for cand in (PACKAGE_DIR.parent.parent / "fmu_src", PACKAGE_DIR / "fmu_src"):
        if (cand / "car_plant").is_dir():
            return cand
    raise CarcosimError("cannot find the FMU sources (fmu_src/); run carcosim from a source checkout")


def stage_sources(spec: FmuSpec, dest: Path) -> Path:
    """Lay out a slave's run-time files in ``dest``: the script and the core renamed to ``spec.core_name``.

    Returns the script's path. The core has only relative imports, so the renamed copy runs unchanged.
    """
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    src = find_fmu_src() / spec.folder
    script = dest / f"{spec.model}.py"
    shutil.copyfile(src / f"{spec.model}.py", script)
    core_dest = dest / spec.core_name
    if core_dest.exists():
        shutil.rmtree(core_dest)
    core_dest.mkdir()
    for f in sorted((PACKAGE_DIR / "core").glob("*.py")):
        shutil.copyfile(f, core_dest / f.name)
    return script


def _fmt_start(kind: str, value) -> str:
    if kind == "Boolean":
        return "true" if value else "false"
    if kind == "Integer":
        return str(int(value))
    return repr(float(value))


def _postprocess_model_description(xml_bytes: bytes, spec: FmuSpec, guid: str) -> bytes:
    root = ET.fromstring(xml_bytes)
    root.set("guid", guid)
    root.attrib.pop("generationDateAndTime", None)
    root.set("version", _version())

    units_used = set()
    param_units = {n: u for n, _k, u, _d in spec.parameters}
    param_kinds = {n: k for n, k, _u, _d in spec.parameters}
    io_units = {n: u for n, u, *_ in spec.inputs + spec.outputs}
    index = {}
    variables = root.find("ModelVariables")
    if variables is None:
        raise CarcosimError(f"{spec.model}: pythonfmu wrote no ModelVariables")
    for i, sv in enumerate(variables.findall("ScalarVariable"), start=1):
        name = sv.get("name")
        index[name] = i
        causality = sv.get("causality")
        unit = param_units.get(name) if causality == "parameter" else io_units.get(name)
        typ = sv[0]
        if typ.tag == "Real" and unit:
            typ.set("unit", unit)
            units_used.add(unit)
        if causality == "parameter":
            typ.set("start", _fmt_start(param_kinds[name], spec.defaults[name]))
            domain = spec.domains.get(name)
            for attr, bound in (("min", domain.fmi_min), ("max", domain.fmi_max)) if domain else ():
                if bound is not None:
                    typ.set(attr, _fmt_start(param_kinds[name], bound))
        elif causality == "input":
            typ.set("start", "0.0")
        elif causality == "output":
            sv.set("initial", "calculated")
            typ.attrib.pop("start", None)
    # UnitDefinitions go before LogCategories/DefaultExperiment/ModelVariables (schema order)
    unit_defs = ET.Element("UnitDefinitions")
    for u in sorted(units_used):
        ue = ET.SubElement(unit_defs, "Unit", name=u)
        ET.SubElement(ue, "BaseUnit", UNITS[u])
    children = list(root)
    pos = next(i for i, c in enumerate(children) if c.tag not in ("CoSimulation", "ModelExchange"))
    root.insert(pos, unit_defs)

    structure = root.find("ModelStructure")
    if structure is None:
        structure = ET.SubElement(root, "ModelStructure")
    for child in list(structure):
        structure.remove(child)
    outputs = ET.SubElement(structure, "Outputs")
    deps = " ".join(str(index[n]) for n, *_ in spec.inputs) if spec.feedthrough else ""
    for name, *_ in spec.outputs:
        ET.SubElement(outputs, "Unknown", {"index": str(index[name]), "dependencies": deps})
    init = ET.SubElement(structure, "InitialUnknowns")
    everything = [n for n, *_ in spec.inputs] + [n for n, *_ in spec.parameters]
    for name, *_ in spec.outputs:
        knowns = spec.initial_dependencies[name] if spec.initial_dependencies is not None else everything
        deps = " ".join(str(i) for i in sorted(index[k] for k in knowns))
        ET.SubElement(init, "Unknown", {"index": str(index[name]), "dependencies": deps})
    ET.indent(root, space="  ")
    body = ET.tostring(root, encoding="UTF-8", xml_declaration=False)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + body + b"\n"


def _version() -> str:
    from . import __version__

    return __version__


def _readme_html(md_text: str, title: str) -> str:
    return (f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{html.escape(title)}</title></head>"
            f"<body><pre>{html.escape(md_text)}</pre></body></html>\n")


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


def compile_python_runtime(dest: Path, python: PythonRuntime | None = None) -> Path:
    """Compile carcosim's FMI runtime (fmu_src/python_runtime/fmi2_python.c) into the shared library ``dest``.

    It links the building Python's libpython by name (DT_NEEDED) and folder (DT_RPATH), so that a C host loads it
    with nothing preloaded; with a Python built without a shared library it links none and loads only in Python
    hosts (a warning says so). Raises :class:`CarcosimError` naming what is missing (a compiler, the headers).
    """
    from fmpy import __file__ as fmpy_init

    python = python or PythonRuntime.current()
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise CarcosimError("building the FMUs needs a C compiler for their FMI runtime (install gcc, or set CC)")
    if not (Path(python.include) / "Python.h").is_file():
        raise CarcosimError(f"building the FMUs needs the Python headers (no Python.h in {python.include}; install "
                            "the python3-dev package of this Python)")
    source = find_fmu_src() / "python_runtime" / "fmi2_python.c"
    fmi_headers = Path(fmpy_init).parent / "c-code"
    library = str(python.library) if python.library else "none (symbols resolved against the host)"
    cmd = [cc, "-shared", "-fPIC", "-O2", "-std=gnu11", "-fvisibility=hidden", "-Wall", "-Wextra", "-s",
           f"-I{fmi_headers}", f"-I{python.include}",
           f"-DCARCOSIM_PYTHON_HOME={_c_string(python.home)}", f"-DCARCOSIM_PYTHON_LIBRARY={_c_string(library)}",
           f"-DCARCOSIM_RUNTIME_VERSION={_c_string(_version())}",
           str(source), "-o", str(dest), "-Wl,-z,nodelete", "-lpthread", "-lm"]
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


def _requirements_text(spec: FmuSpec, entries: dict, python: PythonRuntime, req: dict) -> str:
    lines = [
        "", "## Run-time requirements (measured from the binaries at build time)", "",
        f"- `binaries/linux64/{spec.model}.so`: carcosim's FMI 2.0 runtime {_version()} (not pythonfmu's C++ "
        "wrapper): no exit handler, the FMI state machine enforced, refused values as fmi2Error.",
        f"- Python {python.version}, installed at `{python.home}`: the binary links "
        + (f"`{python.library.name}` from `{req['rpath']}` (found by the binary itself: nothing to preload, no "
           "environment variable); a C host needs that Python installed there, and no Python of its own in the "
           "process. " if python.library else "no libpython (that Python has none): it loads in Python hosts only. ")
        + "A Python host must run the same Python minor version.",
        f"- glibc >= {req['glibc']} (the highest symbol version the binary uses); "
        + (f"libstdc++ with GLIBCXX_{req['glibcxx']}" if req["glibcxx"] else "no libstdc++") + ".",
        f"- Libraries it loads: {', '.join(req['needed']) or 'unknown (no readelf at build time)'}.",
        "- At run time only the Python standard library: the slave, its equations and pythonfmu's slave classes "
        "are under `resources/`.",
    ]
    if any(name.startswith("binaries/win64/") for name in entries):
        lines.append("- `binaries/win64`: pythonfmu 0.7.0's own wrapper, as pythonfmu ships it; carcosim does not "
                     "build or test it (it lacks the state machine and reports refused values as fmi2Fatal).")
    return "\n".join(lines) + "\n"


def _rezip(built: Path, dest: Path, spec: FmuSpec, binary: Path, python: PythonRuntime) -> None:
    """Rewrite pythonfmu's archive reproducibly, with carcosim's runtime as the linux64 binary, the post-processed
    model description and the documentation."""
    with zipfile.ZipFile(built) as zin:
        entries = {i.filename: zin.read(i) for i in zin.infolist()
                   if not i.is_dir() and "__pycache__" not in i.filename
                   and not i.filename.startswith("binaries/linux")}
    entries[f"binaries/linux64/{spec.model}.so"] = binary.read_bytes()
    md_name = "modelDescription.xml"
    readme = (find_fmu_src() / spec.folder / "readme.md").read_text(encoding="utf-8")
    readme += _requirements_text(spec, entries, python, binary_requirements(binary))
    entries["documentation/readme.md"] = readme.encode("utf-8")
    entries["documentation/index.html"] = _readme_html(readme, spec.model).encode("utf-8")
    placeholder = "{00000000-0000-0000-0000-000000000000}"
    entries[md_name] = _postprocess_model_description(entries[md_name], spec, placeholder)
    digest = hashlib.sha256()  # the GUID is a digest of the whole content, so equal builds get equal GUIDs
    for name in sorted(entries):
        digest.update(name.encode() + b"\0" + entries[name] + b"\0")
    h = digest.hexdigest()
    guid = "{%s-%s-%s-%s-%s}" % (h[0:8], h[8:12], h[12:16], h[16:20], h[20:32])
    entries[md_name] = entries[md_name].replace(placeholder.encode(), guid.encode())
    tmp = dest.with_suffix(".fmu.part")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zout:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o755 if name.startswith("binaries/") else 0o644) << 16
            zout.writestr(info, entries[name])
    os.replace(tmp, dest)


def build_fmu(spec: FmuSpec, out_dir: Path) -> Path:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    dest = out_dir / f"{spec.model}.fmu"
    python = PythonRuntime.current()
    with tempfile.TemporaryDirectory(prefix="carcosim-build-") as tmp:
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
        binary = compile_python_runtime(Path(tmp) / f"{spec.model}.so", python)
        _rezip(built, dest, spec, binary, python)
    return dest


def build_fmus(out_dir="build") -> dict:
    """Build both FMUs into ``out_dir``; returns ``{model name: path}``."""
    return {name: build_fmu(spec, Path(out_dir)) for name, spec in FMUS.items()}


def validate_fmu(path, smoke: bool = True) -> list:
    """Problems found in an FMU: fmpy's validation, then a short smoke simulation. An empty list means none."""
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu as fmpy_validate

    path = Path(path)
    if not path.is_file():
        return [f"{path}: no such file"]
    if not zipfile.is_zipfile(path):
        return [f"{path}: not an FMU (not a zip archive)"]
    try:
        problems = [f"{path.name}: {p}" for p in fmpy_validate(str(path))]
    except Exception as e:  # fmpy raises on unreadable model descriptions
        return [f"{path.name}: fmpy could not read it: {e}"]
    if problems or not smoke:
        return problems
    try:
        md = read_model_description(str(path))
    except Exception as e:
        return [f"{path.name}: fmpy could not read it: {e}"]
    problems.extend(_smoke(path, md))
    return problems


def _smoke(path: Path, md) -> list:
    """Instantiate, initialize and step the FMU 100 times by itself; every output must stay finite."""
    import math

    from fmpy.fmi2 import FMU2Slave

    from .archives import extract_archive

    problems = []
    unzipdir = tempfile.mkdtemp(prefix="carcosim-validate-")
    fmu = None
    try:
        extract_archive(path, unzipdir)
        library = binary_path(unzipdir, md.coSimulation.modelIdentifier if md.coSimulation else None)
        if isinstance(library, str):
            return [f"{path.name}: {library}"]
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName="smoke")
        guard_pythonfmu_exit(fmu.dll)
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        outs = [v for v in md.modelVariables if v.causality == "output"]
        vrs = [v.valueReference for v in outs]
        t, h = 0.0, 1e-3
        for n in range(100):
            values = fmu.getReal(vrs)
            bad = [f"{v.name} = {x!r}" for v, x in zip(outs, values, strict=True) if not math.isfinite(x)]
            if bad:
                problems.append(f"{path.name}: smoke run: non-finite output {', '.join(bad)} at t = {t!r}")
                break
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            t = (n + 1) * h
        fmu.terminate()
    except Exception as e:
        problems.append(f"{path.name}: smoke run failed: {e}")
    finally:
        if fmu is not None:
            try:
                fmu.freeInstance()
            except Exception:
                pass
        shutil.rmtree(unzipdir, ignore_errors=True)
    return problems
