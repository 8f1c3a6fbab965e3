"""One FMU instance of an execution: the interface the master drives (:class:`Slave`) and its two implementations,
:class:`Fmi2Slave` and :class:`Fmi3Slave`, each speaking its standard's calls through fmpy's raw functions
(:func:`open_slave` picks one by the FMU's fmiVersion). What an execution loads is kept in a :class:`FmuCache`
passed in (each .fmu extracted and its model description parsed once, the wrappers of closed slaves lent again; a
process keeps one, :data:`PROCESS_CACHE`, unless a caller passes its own); the FMUs' messages reach their slave's
log through one process-wide logger per FMI version (the C callbacks must outlive any slave)."""

from __future__ import annotations

import atexit
import ctypes
import itertools
import math
import shutil
import tempfile
import time as _time
from typing import Any
from pathlib import Path

from .._private import blake2b, fmi_schema, fmpy_model_view, fmpy_wrapper_class, format_fmi2_messages
from ..io.archives import extract_archive
from ..io.atomic import file_stamp
from ..errors import OverrideError, SimulationError, SspError
from ..interrupts import HeldInterrupt, arm_exit_guard
from ..fmu import binary_path, guard_pythonfmu_exit
from ..fmu.library import platform_folder
from ..io.tempdirs import temp_prefix
from ..ssp.units import KINDS
from .kernel import GET, SET, STEP
from .kernel import load as load_kernel  # (the module's name is taken by a local)

__all__ = ["Slave", "Fmi2Slave", "Fmi3Slave", "FmuCache", "PROCESS_CACHE", "open_slave", "KIND_ORDER", "CALLS",
           "CALLS3"]

CALLS = ("fmi2SetReal", "fmi2GetReal", "fmi2DoStep")  # the step loop's calls, timed per slave (FMI 2.0)
CALLS3 = ("fmi3SetFloat64", "fmi3GetFloat64", "fmi3DoStep")  # the same for an FMI 3.0 slave


UNUSED_FOLDERS = ("sources", "documentation")  # an FMU's folders a run does not extract
class FmuCache:
    """The FMUs an execution loads, kept across the executions of a process (a sweep worker's runs load the same
    files): each .fmu, known by its bytes (BLAKE2b-256, computed once per file identity), extracted once into a
    private folder (removed by :meth:`remove`; the process's own cache at exit) with its model description parsed
    once; fmpy's wrapper and the step loop's functions of each (FMU, instance name, FMI version), returned by a
    closed slave and lent to the next (fmpy's wrapper resolves every FMI function: about 8 ms).

    Loading one library per FMU (not one per run) keeps a long-lived process from accumulating hundreds of copies of
    the same shared library and Python module state; parsing its model description once saves a run about 10 ms
    per FMU.
    """

    def __init__(self):
        self._extracted: dict[str, str] = {}  # digest -> folder
        self._descriptions: dict = {}  # digest -> fmpy ModelDescription
        self._wrappers: dict = {}  # (digest, instance name, FMI version) -> [wrapper and functions, free]
        self._digests: dict = {}  # (path, file_stamp) -> digest

    def digest(self, fmu_path) -> str:
        """The BLAKE2b-256 of an .fmu, computed once per file identity."""
        with open(fmu_path, "rb") as f:
            identity = (str(fmu_path), file_stamp(f.fileno()))
            digest = self._digests.get(identity)
            if digest is None:
                h = blake2b()
                while chunk := f.read(1 << 20):
                    h.update(chunk)
                digest = self._digests[identity] = h.hexdigest()
        return digest

    def extracted(self, fmu_path, name: str) -> tuple:
        """``(folder, model description, digest)`` of an .fmu, shared by every instance of the same bytes."""
        key = self.digest(fmu_path)
        folder = self._extracted.get(key)
        if folder is None or not Path(folder).is_dir():
            # a private folder, removed with the cache; the archive is checked member by member and streamed with
            # limits, and what running the FMU cannot need stays in it (_unused)
            with HeldInterrupt():
                folder = self._extracted[key] = tempfile.mkdtemp(prefix=temp_prefix("fmu"))
            extract_archive(fmu_path, folder, "an FMU", leave_out=_unused)
        md = self._descriptions.get(key)
        if md is None:
            md = self._descriptions[key] = _model_description(Path(folder), name, fmu_path)
        return folder, md, key

    def lend(self, key: tuple):
        """A wrapper a closed slave returned under ``key``, or None."""
        pooled = self._wrappers.get(key)
        return pooled.pop() if pooled else None

    def give_back(self, key: tuple, wrapper: tuple) -> None:
        """Keep ``wrapper`` (fmpy's wrapper and the step loop's functions) for the next slave of ``key``."""
        self._wrappers.setdefault(key, []).append(wrapper)

    def remove(self) -> None:
        """Remove the extracted folders (the libraries loaded from them stay loaded)."""
        for folder in self._extracted.values():
            shutil.rmtree(folder, ignore_errors=True)
        self._extracted.clear()


PROCESS_CACHE = FmuCache()  # the cache of a process's executions unless they are given one
atexit.register(PROCESS_CACHE.remove)


def _unused(parts: tuple) -> bool:
    """Whether a run leaves the member ``parts`` (its path) of an FMU in the archive: the sources and documentation,
    and the binaries of other platforms (the binary finds its files through the resources folder: FMI 2.0 2.1.8,
    FMI 3.0 2.5)."""
    return bool(parts) and (parts[0] in UNUSED_FOLDERS or (
        parts[0] == "binaries" and len(parts) > 2 and parts[1] not in (platform_folder("2.0"),
                                                                        platform_folder("3.0"))))


def _model_description(folder: Path, name: str, fmu_path):
    """fmpy's ModelDescription of the FMU extracted in ``folder``, checked as ``read_model_description(fmu,
    validate=True)`` checks it (the FMI schema, then fmpy's checks of the content), with the schema parsed once per
    process (:func:`carcosim._private.fmi_schema`). The file was extracted within the limits of an XML member.

    carcosim's parser drops comments and processing instructions and reads no external entity or network; fmpy's
    reads the file from memory, written again without comments when it holds a hostile number of them
    (:func:`carcosim._private.without_comments`: a tree of the comments of a hostile file cost 1.4 GB for 60 MB of
    them, twice over when both parsers kept them)."""
    from fmpy import read_model_description  # lazy: start-up time
    from fmpy.model_description import ValidationError
    from fmpy.validation import validate_model_description
    from lxml import etree

    path = folder / "modelDescription.xml"
    if not path.is_file():
        raise SspError(f"component {name!r}: the FMU {Path(fmu_path).name} has no modelDescription.xml at the root "
                       "of its archive")
    try:
        data = path.read_bytes()
        parser = etree.XMLParser(remove_comments=True, remove_pis=True, resolve_entities="internal",
                                 no_network=True)
        root = etree.fromstring(data, parser)
        schema = fmi_schema(root.get("fmiVersion") or "")
        if schema is not None and not schema.validate(root):
            raise ValidationError([f"{e.level_name} (line {e.line}, column {e.column}): {e.message}"
                                   for e in schema.error_log])
        del root
        md = read_model_description(fmpy_model_view(data), validate=False)  # an unknown fmiVersion raises here
        problems = validate_model_description(md)
        if problems:
            raise ValidationError(problems)
    except Exception as e:
        raise SspError(f"component {name!r}: cannot read the FMU {Path(fmu_path).name}: {e}") from None
    return md


_LOGS: dict[int, list[str]] = {}  # componentEnvironment of a slave's instance -> its log
# ... -> the (category, message) pairs it logged under a category of carcosim's message catalogue (core.messages):
# how a refused step is classified, by its code, not by matching its text
_CODES: dict[int, list[tuple[str, str]]] = {}
CATALOGUE_PREFIX = "carcosim."
_LOG_KEYS = itertools.count(1)
_LOGGER: list = []  # [the logger function pointer for fmi2CallbackFunctions], made once
_LOGGER3: list = []  # [the fmi3LogMessageCallback], made once


def _status_label(status) -> str:
    return ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"][status] if 0 <= status <= 5 else "?"


def _keep_code(env, category, text: str) -> None:
    """A message logged under a category of carcosim's catalogue, kept with its category."""
    if category and category.startswith(CATALOGUE_PREFIX.encode()):
        codes = _CODES.get(env or 0)
        if codes is not None:
            codes.append((category.decode("utf-8", "replace"), text))


def _dispatch_log3(env, status, category, message):
    log = _LOGS.get(env or 0)
    if log is not None:
        text = (message or b"").decode("utf-8", "replace")
        log.append(f"[{_status_label(status)}] {text}")
        _keep_code(env, category, text)


def _logger3_function():
    """The logMessage of every FMI 3.0 slave: one function for the process, which finds the slave by its
    instanceEnvironment (FMI 3.0 messages are plain strings: no formatting proxy)."""
    if not _LOGGER3:
        from fmpy.fmi3 import fmi3LogMessageCallback  # lazy: start-up time

        _LOGGER3.append(fmi3LogMessageCallback(_dispatch_log3))  # kept for the life of the process
    return _LOGGER3[0]


def _dispatch_log(env, instance, status, category, message):
    label = _status_label(status)
    log = _LOGS.get(env or 0)
    if log is not None:
        text = message.decode("utf-8", "replace")
        log.append(f"[{label}] {text}")
        _keep_code(env, category, text)
    else:  # an instance that is not a slave's (fmpy's own default callbacks route here too): print, as fmpy does
        from fmpy.fmi2 import printLogMessage  # lazy: start-up time

        printLogMessage(env, instance, status, category, message)


def _logger_function():
    """The logger of every slave: one function for the process, which finds the slave by componentEnvironment.

    fmpy's printf-formatting proxy (``fmpy.logging.addLoggerProxy``, reached through
    :func:`carcosim._private.format_fmi2_messages`) keeps a single process-wide pointer to the Python function it
    forwards to, replaced by each call. One logger per slave therefore sent every FMU's
    messages to the newest slave, and to freed memory once that slave was gone (a segfault at the next
    message). Here the proxy forwards to one function that lives as long as the process.
    """
    if not _LOGGER:
        from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE  # lazy: start-up time

        template = fmi2CallbackFunctions()
        template._dispatch = fmi2CallbackLoggerTYPE(_dispatch_log)
        template.logger = template._dispatch
        format_fmi2_messages(template)  # template.logger is now the formatting proxy (carcosim._private)
        _LOGGER.extend([template.logger, template])  # both kept for the life of the process
    return _LOGGER[0]


KIND_ORDER = ("Real", "Integer", "Boolean")  # a slave's inputs and outputs in the row: Reals, Integers, Booleans



def open_slave(name: str, fmu_path: Path, cache: FmuCache | None = None) -> "Slave":
    """The slave of the instance ``name`` of an .fmu: an :class:`Fmi2Slave` or an :class:`Fmi3Slave` by the FMU's
    fmiVersion, loaded through ``cache`` (default :data:`PROCESS_CACHE`).

    Parameters
    ----------
    name : str
        The instance.
    fmu_path : path
        The .fmu.
    cache : FmuCache, optional
        Where the FMU is extracted and its wrappers kept.

    Returns
    -------
    Slave
        Not yet instantiated.

    Raises
    ------
    SspError
        No readable model description, no co-simulation interface, no binary for this platform.
    """
    cache = cache if cache is not None else PROCESS_CACHE
    extracted = cache.extracted(fmu_path, name)
    cls = Fmi3Slave if str(extracted[1].fmiVersion).startswith("3") else Fmi2Slave
    return cls(name, Path(fmu_path), cache, extracted)


class Slave:
    """One FMU instance of an execution: what the master does with it (parameters, the exchange of its inputs and
    outputs through the execution's row, steps, failures named), in the calls of its FMI version, which each
    implementation gives (:class:`Fmi2Slave`, :class:`Fmi3Slave`: instantiation, initialization, a step, the set
    of start values, freeing, the types of its calls). Made by :func:`open_slave`."""

    fmi_version = 0
    calls: tuple = ()  # the step loop's three calls: set and get of Reals, doStep
    typed_calls: tuple = ()  # set and get of Integers, then of Booleans
    boolean_bytes = 4  # the size of the FMI version's Boolean
    _wrapper_class = ""  # fmpy's wrapper: module and class
    _step_argtypes: tuple = ()

    def __init__(self, name: str, fmu_path: Path, cache: FmuCache, extracted: tuple):
        self.name = name
        self.log: list[str] = []
        self.codes: list[tuple[str, str]] = []  # (category, message) of the catalogue's messages it logged
        self.time = 0.0
        self._cache = cache
        self.unzipdir, self.md, digest = extracted
        if self.md.coSimulation is None:
            raise SspError(f"component {name!r}: {fmu_path.name} is not a co-simulation FMU")
        self.variables = {v.name: v for v in self.md.modelVariables}
        self._inputs_set: dict[str, float] = {}  # inputs given a value by set_parameters
        library = binary_path(self.unzipdir, self.md.coSimulation.modelIdentifier, self.md.fmiVersion)
        if isinstance(library, str):
            raise SspError(f"component {name!r}: {fmu_path.name}: {library}")
        self._instantiated = False
        self._initialized = False
        self._fatal = False

        # the FMU's messages reach this slave's log through one process-wide logger (see _logger_function)
        self._log_key = next(_LOG_KEYS)
        _LOGS[self._log_key] = self.log
        _CODES[self._log_key] = self.codes
        self._prepare()
        # fmpy's wrapper and the step loop's functions of this FMU and instance name: lent by the cache (a closed
        # slave returned them), else made now. Each run still instantiates afresh.
        self._pool_key: tuple | None = (digest, name, self.fmi_version)
        pooled = cache.lend(self._pool_key)
        if pooled is None:
            pooled = self._load_wrapper(library)
        self.fmu, self._set_real, self._get_real, self._do_step, self._typed = pooled
        self._raw_calls = (self._set_real, self._get_real, self._do_step)  # time_calls() may wrap these
        # the same three functions as addresses, for the C step kernel, and the typed ones (set and get of Integer
        # and Boolean: Int32 and Boolean in FMI 3.0; None where the binary does not export one)
        self.functions = tuple(ctypes.cast(fn, ctypes.c_void_p).value
                               for fn in (self._set_real, self._get_real, self._do_step))
        self.typed_functions = tuple(ctypes.cast(fn, ctypes.c_void_p).value if fn is not None else None
                                     for fn in self._typed)
        # an FMU whose code runs in this Python needs the Python lock for all its work: one of pythonfmu's slave
        # protocol (its resources name the slave's module: pythonfmu's own wrapper, and carcosim's runtime for
        # Python slaves, whatever the model description's generationTool says)
        self.runs_python = (Path(self.unzipdir) / "resources" / "slavemodule.txt").is_file()

    _exit_call = ""  # fmi2ExitInitializationMode or fmi3ExitInitializationMode

    # -- what each FMI version does in its own calls (Fmi2Slave, Fmi3Slave) ---------------------------------------
    def _prepare(self) -> None:
        """What this FMI version's calls need before the wrapper is loaded (FMI 2.0: the callbacks)."""

    def _instantiate(self) -> None:
        raise NotImplementedError

    def _setters(self) -> tuple:
        """``((call, fmpy's setter), ...)`` of Reals, Integers and Booleans."""
        raise NotImplementedError

    def _enter_initialization(self, start: float, stop: float) -> None:
        raise NotImplementedError

    @staticmethod
    def _value_counts(n: int) -> tuple:
        """The arguments a set or get of ``n`` values takes after the values (FMI 3.0: nValues)."""
        raise NotImplementedError

    def _step(self, t: float, h: float) -> int:
        """One doStep over ``[t, t + h]``, its status."""
        raise NotImplementedError

    def _free(self, component) -> None:
        raise NotImplementedError

    def _load_wrapper(self, library) -> tuple:
        """fmpy's wrapper of this FMU for this instance name (its FMI functions typed from the process's table:
        :func:`carcosim._private.fmpy_wrapper_class`), and the step loop's three calls: own function objects from
        the same library (arguments prepared in bind() as ctypes objects, no per-call conversion)."""
        import importlib

        module, cls = self._wrapper_class.rsplit(".", 1)
        wrapper = getattr(importlib.import_module(module), cls)  # lazy: start-up time
        fmu: Any = fmpy_wrapper_class(wrapper)(guid=self.md.guid, unzipDirectory=self.unzipdir,
                                               modelIdentifier=self.md.coSimulation.modelIdentifier,
                                               instanceName=self.name)
        lib = ctypes.CDLL(str(library))  # the file fmpy loaded: the same library handle
        guard_pythonfmu_exit(lib)
        kernel = load_kernel()
        if kernel is not None:  # in a command: an exit() from the FMU's code fails it (carcosim.interrupts)
            arm_exit_guard(kernel.guard_exit)
        set_real, get_real, do_step = (getattr(lib, call) for call in self.calls)
        for fn in (set_real, get_real, do_step):
            fn.restype = ctypes.c_int
        typed = []  # set and get of Integer, then of Boolean (a binary may lack them: refused once they are needed)
        for call in self.typed_calls:
            fn = getattr(lib, call, None)
            if fn is not None:
                fn.restype = ctypes.c_int
            typed.append(fn)
        do_step.argtypes = self._step_argtypes
        return fmu, set_real, get_real, do_step, tuple(typed)

    # -- checked calls ------------------------------------------------------------------------------------------
    def _fail(self, call, detail="", status=None, time=None):
        if status == 4:  # fmi2Fatal: the FMU may no longer be called, not even to free it
            self._fatal = True
        raise SimulationError(self.name, call, self.time if time is None else time, detail, self.log, self.codes)

    def call(self, call: str, fn, *args):
        from fmpy.fmi1 import FMICallException  # lazy: start-up time

        try:
            return fn(*args)
        except FMICallException as e:
            self._fail(call, str(e), e.status)
        except SimulationError:
            raise
        except Exception as e:
            self._fail(call, f"{type(e).__name__}: {e}")

    def vr(self, name: str) -> int:
        v = self.variables.get(name)
        if v is None:
            raise OverrideError(f"{self.name} has no variable {name!r}")
        return v.valueReference

    def instantiate(self):
        self._instantiate()
        self._instantiated = True

    def set_parameters(self, values: dict):
        """Set start values by name, type-checked against the model description."""
        reals: tuple[list, list] = ([], [])
        ints: tuple[list, list] = ([], [])
        bools: tuple[list, list] = ([], [])
        for name, value in values.items():
            v = self.variables.get(name)
            if v is None:
                raise OverrideError(f"{self.name} has no variable {name!r}")
            if v.causality not in ("parameter", "input"):
                raise OverrideError(f"{self.name}.{name} is an {v.causality}, not a parameter")
            kind = KINDS.get(v.type)
            bucket = {"Real": reals, "Integer": ints, "Boolean": bools}.get(kind or "")
            if bucket is None:
                raise OverrideError(f"{self.name}.{name} has the unsupported type {v.type}")
            if kind == "Boolean" and not isinstance(value, bool):
                raise OverrideError(f"{self.name}.{name} is a Boolean; got {value!r}")
            if kind == "Integer" and (isinstance(value, bool) or int(value) != value):
                raise OverrideError(f"{self.name}.{name} is an {v.type}; got {value!r}")
            if kind == "Real" and (isinstance(value, bool) or not isinstance(value, (int, float))):
                raise OverrideError(f"{self.name}.{name} is a {v.type}; got {value!r}")
            bucket[0].append(v.valueReference)
            bucket[1].append(value)
        calls = self._setters()
        for (call, fn), (vrs, vals), convert in zip(calls, (reals, ints, bools), (float, int, bool), strict=True):
            if vrs:
                self.call(call, fn, vrs, [convert(x) for x in vals])
        self._inputs_set.update((n, float(x)) for n, x in values.items() if self.variables[n].causality == "input")

    def input_start(self, name: str) -> float:
        """The value an exchanged Real input holds before the master sets it: the one :meth:`set_parameters` gave
        it, else its declared start, else 0. An input that no connection drives keeps this value for the whole
        run, as the FMU holds it when nothing sets it."""
        if name in self._inputs_set:
            return self._inputs_set[name]
        start = getattr(self.variables.get(name), "start", None)
        if isinstance(start, str) and start.strip().lower() in ("true", "false"):  # a Boolean's, as the row holds it
            return 1.0 if start.strip().lower() == "true" else 0.0
        try:
            return float(start) if start is not None else 0.0
        except ValueError:  # no number: 0, as the row holds
            return 0.0

    def enter_initialization(self, start: float, stop: float):
        self.time = start
        self._enter_initialization(start, stop)

    def exit_initialization(self):
        self.call(self._exit_call, self.fmu.exitInitializationMode)
        self._initialized = True

    def kind(self, name: str) -> str:
        """The exchange type of the variable ``name``: ``Real``, ``Integer`` or ``Boolean`` (FMI 3.0's Float64, Int32
        and Boolean are those); refuses any other (a String, an Enumeration, FMI 3.0's other sizes).

        Parameters
        ----------
        name : str
            A variable the execution exchanges or records.

        Returns
        -------
        str
            Its kind.

        Raises
        ------
        SspError
            No such variable, or one of a type the master does not exchange.
        """
        v = self.variables.get(name)
        if v is None:
            raise SspError(f"component {self.name!r}: its FMU has no variable {name!r} (a connector of the system "
                           "names it)")
        kind = KINDS.get(v.type)
        if kind is None:
            raise SspError(f"{self.name}.{name} is an FMI {v.type}: carcosim's master exchanges Real (Float64), "
                           "Integer (Int32) and Boolean inputs and outputs; remove its connector")
        if kind != "Real":
            at = 2 * (KIND_ORDER.index(kind) - 1)
            calls = self.typed_calls[at:at + 2]
            missing = [c for c, fn in zip(calls, self._typed[at:at + 2], strict=True) if fn is None]
            if missing:
                raise SspError(f"{self.name}.{name} is an FMI {v.type}, and the FMU's binary does not export "
                               f"{' and '.join(missing)}")
        return kind

    def feeds_through(self, output: str) -> bool:
        """Whether the output ``output`` depends directly on some input (ModelStructure/Outputs: its dependencies,
        all inputs when it lists none; FMI 3.0 alike)."""
        inputs = any(v.causality == "input" for v in self.md.modelVariables)
        for unknown in self.md.outputs:
            if unknown.variable.name == output:
                deps = unknown.dependencies
                if deps is None:  # no attribute: may depend on everything
                    return inputs
                return any(d.causality == "input" for d in deps)
        return inputs  # not listed (an invalid model description): assume the worst

    def feedthrough(self) -> bool:
        """True when some output depends directly on an input (ModelStructure/Outputs dependencies)."""
        for unknown in self.md.outputs:
            deps = unknown.dependencies
            if deps is None:  # no attribute: may depend on everything
                return any(v.causality == "input" for v in self.md.modelVariables)
            if any(d.causality == "input" for d in deps):
                return True
        return False

    # -- the hot path: preallocated arrays, raw functions ----------------------------------------------------------
    def bind(self, inputs, outputs, row=None, at=0):
        """Prepare batched access to the inputs and outputs that the execution exchanges and records, each list
        Reals first, then Integers, then Booleans (:meth:`kind`; the row holds every value as a double: an Integer
        exactly, a Boolean as 0 or 1).

        With ``row`` (a ctypes double array), ``out_val`` and ``in_val`` are views into it: the outputs at
        ``row[at:]``, the inputs right after them.
        """
        from fmpy.fmi2 import fmi2Real, fmi2ValueReference  # lazy: start-up time

        self.in_names, self.out_names = list(inputs), list(outputs)
        self.n_in, self.n_out = len(self.in_names), len(self.out_names)
        in_kinds, out_kinds = [self.kind(n) for n in self.in_names], [self.kind(n) for n in self.out_names]
        for kinds, names in ((in_kinds, self.in_names), (out_kinds, self.out_names)):
            if kinds != sorted(kinds, key=KIND_ORDER.index):
                raise ValueError(f"Slave.bind: {self.name}'s {names} are not in the order Real, Integer, Boolean")
        # (Reals, Integers) of the inputs and of the outputs; the Booleans are the rest
        self.in_split = (in_kinds.count("Real"), in_kinds.count("Integer"))
        self.out_split = (out_kinds.count("Real"), out_kinds.count("Integer"))
        self.in_vr = (fmi2ValueReference * max(1, self.n_in))(*[self.vr(n) for n in self.in_names])
        self.out_vr = (fmi2ValueReference * max(1, self.n_out))(*[self.vr(n) for n in self.out_names])

        def view(n, offset):
            if row is None or n == 0:
                return (fmi2Real * max(1, n))()
            return (fmi2Real * n).from_buffer(row, ctypes.sizeof(fmi2Real) * offset)

        self.out_at, self.in_at = at, at + self.n_out
        self.out_val = view(self.n_out, self.out_at)
        self.in_val = view(self.n_in, self.in_at)
        self.component = self.fmu.component
        self._handle = ctypes.c_void_p(self.component)
        # the Integers' and Booleans' values on their way to or from the FMU (4 bytes each: an fmi2Integer, an
        # fmi2Boolean, an fmi3Int32 or, in its first byte, an fmi3Boolean)
        self.scratch = (ctypes.c_int32 * max(1, self.n_in, self.n_out))()
        n_real_in, n_real_out = self.in_split[0], self.out_split[0]
        self._set_args = (self._handle, self.in_vr, ctypes.c_size_t(n_real_in), self.in_val,
                          *self._value_counts(n_real_in))
        self._get_args = (self._handle, self.out_vr, ctypes.c_size_t(n_real_out), self.out_val,
                          *self._value_counts(n_real_out))
        self._typed_in = self._typed_parts(self.in_split, self.n_in, self.in_vr, 0)
        self._typed_out = self._typed_parts(self.out_split, self.n_out, self.out_vr, 1)

    def _typed_parts(self, split, n, vrs, getter: int) -> list:
        """``[(first, count, function, converts to Boolean, arguments)]`` of the Integer and Boolean parts of the
        inputs (``getter`` 0) or outputs (1): the calls :meth:`push` and :meth:`pull` make after the Reals'."""
        parts = []
        n_real, n_int = split
        for k, (first, count) in enumerate(((n_real, n_int), (n_real + n_int, n - n_real - n_int))):
            if count:
                fn = self._typed[2 * k + getter]
                addr = ctypes.addressof(vrs) + 4 * first
                args = (self._handle, ctypes.c_void_p(addr), ctypes.c_size_t(count), self.scratch,
                        *self._value_counts(count))
                parts.append((first, count, fn, k == 1, args))
        return parts

    def time_calls(self):
        """Time every later push, pull and step: ``self.call_time[call]`` (s) and ``self.call_count[call]``."""
        clock = _time.perf_counter
        self.call_time = dict.fromkeys(self.calls, 0.0)
        self.call_count = dict.fromkeys(self.calls, 0)

        def timed(call, fn):
            def run(*args):
                t0 = clock()
                status = fn(*args)
                self.call_time[call] += clock() - t0
                self.call_count[call] += 1
                return status
            return run

        self._set_real = timed(self.calls[0], self._set_real)
        self._get_real = timed(self.calls[1], self._get_real)
        self._do_step = timed(self.calls[2], self._do_step)

    # The three calls of the step loop. ``t`` is the communication point the values belong to (for a step, its
    # start); a failure raises SimulationError through failed(), which the C kernel's failures go through too.
    def push(self, t=None):
        if self.in_split[0]:
            status = self._set_real(*self._set_args)
            if status > 1:
                self.failed(SET, status, t)
        for first, count, fn, boolean, args in self._typed_in:  # as the C kernel converts them
            scratch, values = self.scratch, self.in_val
            if boolean and self.boolean_bytes == 1:  # fmi3Boolean: one byte each
                flags = (ctypes.c_bool * count).from_buffer(scratch)
                for i in range(count):
                    flags[i] = values[first + i] != 0.0
            else:
                for i in range(count):
                    scratch[i] = int(values[first + i] != 0.0) if boolean else int(values[first + i])
            status = fn(*args)
            if status > 1:
                self.failed(SET, status, t)

    def pull(self, t=None):
        if self.out_split[0]:
            status = self._get_real(*self._get_args)
            if status > 1:
                self.failed(GET, status, t)
            if not math.isfinite(sum(self.out_val)):  # a nan or an inf among them (or an overflowing sum)
                self.failed(GET, -1, t)
        for first, count, fn, boolean, args in self._typed_out:
            status = fn(*args)
            if status > 1:
                self.failed(GET, status, t)
            scratch, values = self.scratch, self.out_val
            if boolean and self.boolean_bytes == 1:
                flags = (ctypes.c_bool * count).from_buffer(scratch)
                for i in range(count):
                    values[first + i] = 1.0 if flags[i] else 0.0
            else:
                for i in range(count):
                    values[first + i] = (1.0 if scratch[i] else 0.0) if boolean else float(scratch[i])

    def step(self, t: float, h: float):
        status = self._step(t, h)
        if status > 1:
            self.failed(STEP, status, t, h)

    def failed(self, kind, status, t, h=None):
        """Raise the SimulationError of a failed call: a status above warning, ``status == -1`` (a read) a
        non-finite output, ``status == -3`` (an FMI 3.0 step) terminateSimulation; returns if every output is
        finite after all (their sum overflowed)."""
        set_call, get_call, step_call = self.calls
        typed = self.typed_calls
        if getattr(self, "_typed_in", None):  # the set of several types: any of its calls
            set_call = "/".join([set_call] * bool(self.in_split[0]) + [typed[0 if part[3] is False else 2]
                                                                        for part in self._typed_in])
        if getattr(self, "_typed_out", None):
            get_call = "/".join([get_call] * bool(self.out_split[0]) + [typed[1 if part[3] is False else 3]
                                                                        for part in self._typed_out])
        if kind == SET:
            self._fail(set_call, f"status {status}", status, t)
        if kind == STEP and status == -3:
            self._fail(step_call, f"the FMU asked to terminate the simulation (terminateSimulation) over "
                       f"[{t!r}, {t + h!r}]", None, t)
        if kind == STEP:
            self._fail(step_call, f"status {status} over [{t!r}, {t + h!r}]", status, t)
        if status != -1:
            self._fail(get_call, f"status {status}", status, t)
        for i in range(self.n_out):
            if not math.isfinite(self.out_val[i]):
                self._fail(get_call, f"output {self.out_names[i]} = {self.out_val[i]!r} is not finite", time=t)

    def close(self):
        """Terminate (if initialized) and free the instance; never raises.

        After fmi2Fatal (fmi3Fatal) nothing may be called (FMI 2.0, 2.1.3): the instance is abandoned, its library
        kept loaded.
        """
        reusable = not self._fatal
        try:
            if self._instantiated and not self._fatal:
                try:
                    if self._initialized:
                        self.fmu.terminate()
                finally:
                    # fmpy's freeInstance would also unload the library; the wrapper goes back to the pool instead
                    self._free(self.fmu.component)
                    self.fmu.component = None
        except Exception:
            reusable = False
        key = getattr(self, "_pool_key", None)
        if reusable and key is not None:
            self._cache.give_back(key, (self.fmu, *self._raw_calls, self._typed))
            self._pool_key = None  # returned once
        self._instantiated = self._initialized = False
        _LOGS.pop(self._log_key, None)
        _CODES.pop(self._log_key, None)


class Fmi2Slave(Slave):
    """A slave of an FMI 2.0 co-simulation FMU."""

    fmi_version = 2
    calls = CALLS
    typed_calls = ("fmi2SetInteger", "fmi2GetInteger", "fmi2SetBoolean", "fmi2GetBoolean")
    boolean_bytes = 4  # fmi2Boolean is an int
    _wrapper_class = "fmpy.fmi2.FMU2Slave"
    _step_argtypes = (ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int)
    _exit_call = "fmi2ExitInitializationMode"

    def _prepare(self) -> None:
        # the C library's calloc and free as fmpy loaded them at its import, argument and result types set (finding
        # the C library again would run ldconfig in a subprocess: about 3 ms of a run's start)
        from fmpy import calloc, free
        from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions)  # lazy: start-up time

        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = _logger_function()
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks.componentEnvironment = self._log_key

    def _instantiate(self) -> None:
        self.call("fmi2Instantiate", self.fmu.instantiate, False, self._callbacks, True)

    def _setters(self) -> tuple:
        f = self.fmu
        return (("fmi2SetReal", f.setReal), ("fmi2SetInteger", f.setInteger), ("fmi2SetBoolean", f.setBoolean))

    def _enter_initialization(self, start: float, stop: float) -> None:
        self.call("fmi2SetupExperiment", self.fmu.setupExperiment, None, start, stop)
        self.call("fmi2EnterInitializationMode", self.fmu.enterInitializationMode)

    @staticmethod
    def _value_counts(n: int) -> tuple:
        return ()

    def _step(self, t: float, h: float) -> int:
        return self._do_step(self._handle, t, h, 1)

    def _free(self, component) -> None:
        self.fmu.fmi2FreeInstance(component)


class Fmi3Slave(Slave):
    """A slave of an FMI 3.0 co-simulation FMU, driven in the same calls as an FMI 2.0 one:
    fmi3EnterInitializationMode does what fmi2SetupExperiment and fmi2EnterInitializationMode do, Float64, Int32 and
    Boolean are Real, Integer and Boolean, and fmi3DoStep's extra results are read after each step
    (terminateSimulation ends the run as a failed step; no event mode is used)."""

    fmi_version = 3
    calls = CALLS3
    typed_calls = ("fmi3SetInt32", "fmi3GetInt32", "fmi3SetBoolean", "fmi3GetBoolean")
    boolean_bytes = 1  # fmi3Boolean is a C bool
    _wrapper_class = "fmpy.fmi3.FMU3Slave"
    _step_argtypes = (ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_bool, *[ctypes.c_void_p] * 4)
    _exit_call = "fmi3ExitInitializationMode"

    def _prepare(self) -> None:
        # fmi3DoStep's four results: eventHandlingNeeded, terminateSimulation, earlyReturn, lastSuccessfulTime
        self._step_flags = (ctypes.c_bool * 3)()
        self._last_time = ctypes.c_double()
        self._step_out = tuple(ctypes.addressof(self._step_flags) + k for k in range(3)) + (
            ctypes.addressof(self._last_time),)

    def _instantiate(self) -> None:
        from fmpy.fmi3 import fmi3IntermediateUpdateCallback, fmi3ValueReference  # lazy: start-up time

        def instantiate3():
            self.fmu.component = self.fmu.fmi3InstantiateCoSimulation(
                self.name.encode("utf-8"), self.md.guid.encode("utf-8"),
                (Path(self.unzipdir) / "resources").as_posix().encode("utf-8") + b"/", False, True, False,
                False, (fmi3ValueReference * 0)(), 0, ctypes.c_void_p(self._log_key), _logger3_function(),
                fmi3IntermediateUpdateCallback())
            if not self.fmu.component:
                raise SimulationError(self.name, "fmi3InstantiateCoSimulation", self.time, "returned NULL",
                                      self.log)

        self.call("fmi3InstantiateCoSimulation", instantiate3)

    def _setters(self) -> tuple:
        f = self.fmu
        return (("fmi3SetFloat64", f.setFloat64), ("fmi3SetInt32", f.setInt32), ("fmi3SetBoolean", f.setBoolean))

    def _enter_initialization(self, start: float, stop: float) -> None:
        self.call("fmi3EnterInitializationMode", self.fmu.enterInitializationMode, None, start, stop)

    @staticmethod
    def _value_counts(n: int) -> tuple:
        return (ctypes.c_size_t(n),)  # set and get take nValues after the values (= the count: all scalars)

    def _step(self, t: float, h: float) -> int:
        status = self._do_step(self._handle, t, h, True, *self._step_out)
        if status <= 1 and self._step_flags[1]:  # terminateSimulation: the FMU cannot go on
            self.failed(STEP, -3, t, h)
        return status

    def _free(self, component) -> None:
        self.fmu.fmi3FreeInstance(component)
