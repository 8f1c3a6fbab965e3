"""The fmpy-driven master algorithm: an execution over the slaves of an SSP system, stepped at a fixed rate.

Vocabulary after libcosim: an :class:`Execution` holds :class:`Slave` objects (one FMU instance each, loaded and
instantiated with fmpy) and the connections between their variables, and reports each communication point to
its observers in blocks of rows (:class:`CsvObserver` streams them to results.csv, :class:`MemoryObserver` keeps
them in memory).

- The clock is ``t_n = t0 + n h`` (integer step count, never ``t += h``).
- Initialization: the outputs are propagated to the connected inputs in dependency order (direct feed-through read
  from each FMU's ModelStructure), so every FMU leaves initialization with consistent inputs.
- Coupling ``gauss-seidel`` (default): at each ``t_n`` the slaves are visited in dependency order, each one's
  inputs set from the outputs just computed; the feed-through controller is evaluated before the plant, giving the
  zero-delay sampled-data loop. ``jacobi``: every slave gets the values exchanged after the previous step (what
  libcosim and ecos do): a one-step delay through the controller's measurement.
- Value references are resolved by name; get/set are batched per FMU through the FMU library's own functions
  with preallocated arrays, which are views into the execution's current row (time, then each slave's outputs
  and inputs). One step is compiled into a plan (:meth:`Execution._plan`: copies within the row, fmi2SetReal,
  fmi2GetReal, fmi2DoStep), which the C step kernel (:mod:`carcosim.kernel`, an optional extension built at
  install) runs for chunks of :data:`_CHUNK` steps, calling the FMUs' function pointers directly; without the
  kernel (or with ``engine="python"``) a Python loop runs the same plan, to the same bits. The kernel keeps the
  Python lock across a chunk when every FMU runs Python (pythonfmu's do, and take the lock at every call), and
  releases it otherwise. Recording a communication point is one copy of the row into a block that observers
  receive every :data:`BLOCK_ROWS` rows. With ``timed=True`` every FMI call of the step loop is timed, per
  slave and per call.
- Any FMI status above warning, and any non-finite output, raises :class:`SimulationError` naming the instance,
  the call and the communication point of the values (a doStep: its start), with the FMU's log; the rows before
  it reach the observers. The FMUs are always terminated and freed; each .fmu is extracted once per process.
"""

from __future__ import annotations

import atexit
import ctypes
import hashlib
import itertools
import math
import shutil
import signal
import tempfile
import threading
import time as _time
from dataclasses import dataclass
from pathlib import Path

from . import kernel as _kernel
from .archives import extract_archive
from .errors import CarcosimError, OverrideError, SimulationError, SspError
from .fmus import binary_path, guard_pythonfmu_exit
from .kernel import COPY, GET, SET, STEP
from .options import Coupling, Engine, choice

__all__ = ["RunSettings", "Slave", "Execution", "CsvObserver", "MemoryObserver", "run_scenario", "COUPLINGS"]

COUPLINGS = tuple(Coupling)
ENGINES = tuple(Engine)  # the step loop in the C kernel, in Python, or in C when it is built
BLOCK_ROWS = 2048
_CHUNK = 512  # steps per call of the step loop: progress is reported (and Ctrl-C seen) at least this often
_CALLS = ("fmi2SetReal", "fmi2GetReal", "fmi2DoStep")


@dataclass(frozen=True)
class RunSettings:
    """How to run: coupling, step and stop time (None: the scenario's), progress bar."""

    coupling: Coupling = Coupling.GAUSS_SEIDEL
    step: float | None = None
    stop: float | None = None
    progress: bool = False
    timed: bool = False  # time every FMI call of the step loop (RunResult.call_times)
    engine: Engine = Engine.AUTO  # the step loop in C ("c", the default when built) or in Python ("python")

    def __post_init__(self):
        object.__setattr__(self, "coupling", choice(Coupling, self.coupling, "coupling"))
        object.__setattr__(self, "engine", choice(Engine, self.engine, "engine"))


# sha-256 of an .fmu -> its extraction folder: one copy of each FMU's library per process
_EXTRACTED: dict[str, str] = {}


def _extracted(fmu_path) -> str:
    """The folder an .fmu is extracted to, shared by every instance of the same FMU in this process.

    Loading one library per FMU (not one per run) keeps a long-lived process (a sweep worker) from accumulating
    hundreds of copies of the same shared library and Python module state.
    """
    with open(fmu_path, "rb") as f:
        key = hashlib.file_digest(f, "sha256").hexdigest()
    folder = _EXTRACTED.get(key)
    if folder is None or not Path(folder).is_dir():
        # a private folder; the archive is checked member by member and streamed with limits
        folder = tempfile.mkdtemp(prefix="carcosim-fmu-")
        extract_archive(fmu_path, folder, "an FMU")
        _EXTRACTED[key] = folder
    return folder


@atexit.register
def _remove_extracted():
    for folder in _EXTRACTED.values():
        shutil.rmtree(folder, ignore_errors=True)


_LOGS: dict[int, list[str]] = {}  # componentEnvironment of a slave's instance -> its log
_LOG_KEYS = itertools.count(1)
_LOGGER: list = []  # [the logger function pointer for fmi2CallbackFunctions], made once


def _dispatch_log(env, instance, status, category, message):
    label = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"][status] if 0 <= status <= 5 else "?"
    log = _LOGS.get(env or 0)
    if log is not None:
        log.append(f"[{label}] {message.decode('utf-8', 'replace')}")
    else:  # an instance that is not a slave's (fmpy's own default callbacks route here too): print, as fmpy does
        from fmpy.fmi2 import printLogMessage

        printLogMessage(env, instance, status, category, message)


def _logger_function():
    """The logger of every slave: one function for the process, which finds the slave by componentEnvironment.

    fmpy's printf-formatting proxy (``fmpy.logging.addLoggerProxy``) keeps a single process-wide pointer to the
    Python function it forwards to, replaced by each call. One logger per slave therefore sent every FMU's
    messages to the newest slave, and to freed memory once that slave was gone (a segfault at the next
    message). Here the proxy forwards to one function that lives as long as the process.
    """
    if not _LOGGER:
        from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

        template = fmi2CallbackFunctions()
        template._dispatch = fmi2CallbackLoggerTYPE(_dispatch_log)
        template.logger = template._dispatch
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(template))  # template.logger is now the formatting proxy
        except Exception:  # formatting of printf-style messages is a convenience
            pass
        _LOGGER.extend([template.logger, template])  # both kept for the life of the process
    return _LOGGER[0]


class Slave:
    """One FMU instance of an execution, driven through fmpy's raw FMI 2.0 functions."""

    def __init__(self, name: str, fmu_path: Path):
        from fmpy import read_model_description
        from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions)
        from fmpy.fmi1 import calloc, free

        self.name = name
        self.log: list[str] = []
        self.time = 0.0
        try:
            self.md = read_model_description(str(fmu_path))
        except Exception as e:
            raise SspError(f"component {name!r}: cannot read the FMU {fmu_path.name}: {e}") from None
        if self.md.coSimulation is None:
            raise SspError(f"component {name!r}: {fmu_path.name} is not a co-simulation FMU")
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.unzipdir = _extracted(fmu_path)
        library = binary_path(self.unzipdir, self.md.coSimulation.modelIdentifier)
        if isinstance(library, str):
            raise SspError(f"component {name!r}: {fmu_path.name}: {library}")
        self._instantiated = False
        self._initialized = False
        self._fatal = False

        # the FMU's messages reach this slave's log through one process-wide logger (see _logger_function)
        self._log_key = next(_LOG_KEYS)
        _LOGS[self._log_key] = self.log
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = _logger_function()
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks.componentEnvironment = self._log_key
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        # the step loop's three calls: own function objects from the same library, arguments prepared in bind()
        # as ctypes objects (no per-call argument conversion)
        lib = ctypes.CDLL(self.fmu.dll._name)
        guard_pythonfmu_exit(lib)
        self._set_real, self._get_real, self._do_step = lib.fmi2SetReal, lib.fmi2GetReal, lib.fmi2DoStep
        for fn in (self._set_real, self._get_real, self._do_step):
            fn.restype = ctypes.c_int
        self._do_step.argtypes = (ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int)
        # the same three functions as addresses, for the C step kernel
        self.functions = tuple(ctypes.cast(fn, ctypes.c_void_p).value
                               for fn in (self._set_real, self._get_real, self._do_step))
        # an FMU whose code runs in this Python (pythonfmu's) needs the Python lock for all its work
        self.runs_python = (self.md.generationTool or "").startswith("PythonFMU")

    # -- checked calls ------------------------------------------------------------------------------------------
    def _fail(self, call, detail="", status=None, time=None):
        if status == 4:  # fmi2Fatal: the FMU may no longer be called, not even to free it
            self._fatal = True
        raise SimulationError(self.name, call, self.time if time is None else time, detail, self.log)

    def call(self, call: str, fn, *args):
        from fmpy.fmi1 import FMICallException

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
        self.call("fmi2Instantiate", self.fmu.instantiate, False, self._callbacks, True)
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
            bucket = {"Real": reals, "Integer": ints, "Boolean": bools}.get(v.type)
            if bucket is None:
                raise OverrideError(f"{self.name}.{name} has the unsupported type {v.type}")
            if v.type == "Boolean" and not isinstance(value, bool):
                raise OverrideError(f"{self.name}.{name} is a Boolean; got {value!r}")
            if v.type == "Integer" and (isinstance(value, bool) or int(value) != value):
                raise OverrideError(f"{self.name}.{name} is an Integer; got {value!r}")
            if v.type == "Real" and (isinstance(value, bool) or not isinstance(value, (int, float))):
                raise OverrideError(f"{self.name}.{name} is a Real; got {value!r}")
            bucket[0].append(v.valueReference)
            bucket[1].append(value)
        if reals[0]:
            self.call("fmi2SetReal", self.fmu.setReal, reals[0], [float(x) for x in reals[1]])
        if ints[0]:
            self.call("fmi2SetInteger", self.fmu.setInteger, ints[0], [int(x) for x in ints[1]])
        if bools[0]:
            self.call("fmi2SetBoolean", self.fmu.setBoolean, bools[0], bools[1])

    def enter_initialization(self, start: float, stop: float):
        self.time = start
        self.call("fmi2SetupExperiment", self.fmu.setupExperiment, None, start, stop)
        self.call("fmi2EnterInitializationMode", self.fmu.enterInitializationMode)

    def exit_initialization(self):
        self.call("fmi2ExitInitializationMode", self.fmu.exitInitializationMode)
        self._initialized = True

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
        """Prepare batched access to the Real inputs and outputs that the execution exchanges and records.

        With ``row`` (a ctypes double array), ``out_val`` and ``in_val`` are views into it: the outputs at
        ``row[at:]``, the inputs right after them.
        """
        from fmpy.fmi2 import fmi2Real, fmi2ValueReference

        self.in_names, self.out_names = list(inputs), list(outputs)
        self.n_in, self.n_out = len(self.in_names), len(self.out_names)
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
        self._set_args = (self._handle, self.in_vr, ctypes.c_size_t(self.n_in), self.in_val)
        self._get_args = (self._handle, self.out_vr, ctypes.c_size_t(self.n_out), self.out_val)

    def time_calls(self):
        """Time every later push, pull and step: ``self.call_time[call]`` (s) and ``self.call_count[call]``."""
        clock = _time.perf_counter
        self.call_time = dict.fromkeys(_CALLS, 0.0)
        self.call_count = dict.fromkeys(_CALLS, 0)

        def timed(call, fn):
            def run(*args):
                t0 = clock()
                status = fn(*args)
                self.call_time[call] += clock() - t0
                self.call_count[call] += 1
                return status
            return run

        self._set_real = timed("fmi2SetReal", self._set_real)
        self._get_real = timed("fmi2GetReal", self._get_real)
        self._do_step = timed("fmi2DoStep", self._do_step)

    # The three calls of the step loop. ``t`` is the communication point the values belong to (for a step, its
    # start); a failure raises SimulationError through failed(), which the C kernel's failures go through too.
    def push(self, t=None):
        if self.n_in:
            status = self._set_real(*self._set_args)
            if status > 1:
                self.failed(SET, status, t)

    def pull(self, t=None):
        if self.n_out:
            status = self._get_real(*self._get_args)
            if status > 1:
                self.failed(GET, status, t)
            if not math.isfinite(sum(self.out_val)):  # a nan or an inf among them (or an overflowing sum)
                self.failed(GET, -1, t)

    def step(self, t: float, h: float):
        status = self._do_step(self._handle, t, h, 1)
        if status > 1:
            self.failed(STEP, status, t, h)

    def failed(self, kind, status, t, h=None):
        """Raise the SimulationError of a failed call: a status above warning, or (``status == -1``, a read)
        a non-finite output; returns if every output is finite after all (their sum overflowed)."""
        if kind == SET:
            self._fail("fmi2SetReal", f"status {status}", status, t)
        if kind == STEP:
            self._fail("fmi2DoStep", f"status {status} over [{t!r}, {t + h!r}]", status, t)
        if status != -1:
            self._fail("fmi2GetReal", f"status {status}", status, t)
        for i in range(self.n_out):
            if not math.isfinite(self.out_val[i]):
                self._fail("fmi2GetReal", f"output {self.out_names[i]} = {self.out_val[i]!r} is not finite",
                           time=t)

    def close(self):
        """Terminate (if initialized) and free the instance; never raises.

        After fmi2Fatal nothing may be called (FMI 2.0, 2.1.3): the instance is abandoned, its library kept loaded.
        """
        try:
            if self._instantiated and not self._fatal:
                try:
                    if self._initialized:
                        self.fmu.terminate()
                finally:
                    self.fmu.freeInstance()
        except Exception:
            pass
        self._instantiated = self._initialized = False
        _LOGS.pop(self._log_key, None)


class CsvObserver:
    """Writes every recorded variable to ``DIR/results.csv`` (partial while running, incomplete on failure)."""

    def __init__(self, out_dir):
        self.out_dir = out_dir
        self.writer = None
        self.path = None

    def start(self, columns):
        from .results import ResultWriter

        self.writer = ResultWriter(self.out_dir, columns=columns)

    def record(self, block):
        """``block``: a (rows, columns) array, valid during the call only."""
        self.writer.write_rows(block.tolist())

    def finish(self, complete: bool):
        if self.writer is not None:
            self.path = self.writer.close(complete)


class MemoryObserver:
    """Keeps every recorded row in memory; :meth:`columns` gives ``{column: array}`` like :func:`read_results`."""

    def __init__(self):
        self.names = ()
        self.blocks = []
        self.complete = False

    def start(self, columns):
        self.names = tuple(columns)
        self.blocks = []

    def record(self, block):
        self.blocks.append(block.copy())

    def finish(self, complete: bool):
        self.complete = complete

    def columns(self) -> dict:
        import numpy as np

        data = np.concatenate(self.blocks) if self.blocks else np.zeros((0, len(self.names)))
        return {name: data[:, i] for i, name in enumerate(self.names)}


_HELD_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class _HeldInterrupt:
    """Hold SIGINT and SIGTERM while the FMUs are loaded and running; deliver them between FMI calls.

    A signal handler's exception raised inside an FMU's Python code would abandon that FMU in the middle of a call
    (pythonfmu's wrapper even made it fmi2Fatal). In the main thread, an execution therefore only notes a signal
    during its FMU calls, and :meth:`deliver` hands it to the handler it replaced (Python's default raises
    KeyboardInterrupt, carcosim's CLI raises :class:`~carcosim.errors.Terminated` for SIGTERM) at a point where
    no FMU is running: between instantiations, after initialization and between chunks of steps. Nested holds
    hand the signal to the outermost one.
    """

    def __enter__(self):
        self.pending = None
        self.previous = {}
        # only the main thread may set handlers; None: a handler installed outside Python, left alone
        if threading.current_thread() is threading.main_thread():
            for signum in _HELD_SIGNALS:
                if signal.getsignal(signum) is not None:
                    self.previous[signum] = signal.signal(signum, self._note)
        return self

    def _note(self, signum, _frame):
        if self.pending is None:
            self.pending = signum

    def deliver(self):
        signum, self.pending = self.pending, None
        if signum is None or signum not in self.previous:
            return
        signal.signal(signum, self.previous[signum])
        try:
            signal.raise_signal(signum)  # the previous handler runs now (raises, ignores or terminates)
        finally:
            signal.signal(signum, self._note)

    def __exit__(self, *_exc):
        for signum, handler in self.previous.items():
            signal.signal(signum, handler)
        if self.pending is not None and self.pending in self.previous:  # arrived after the last delivery
            signal.raise_signal(self.pending)
        return False


class Execution:
    """Slaves of an SSP system, their connections and a fixed-step loop with the chosen coupling."""

    def __init__(self, system, coupling=Coupling.GAUSS_SEIDEL, timed=False, engine=Engine.AUTO):
        engine = choice(Engine, engine, "engine")
        self.system = system
        self.coupling = choice(Coupling, coupling, "coupling")
        self.timed = timed
        self.engine = engine
        self.engine_used = None  # "c" or "python" once the loop has started
        self.holds_python_lock = None  # with the C kernel: whether it kept the Python lock across its chunks
        self._failed_rows = None
        self._interrupt = None  # the signal hold of a running run()
        self._op_times = ((), ())  # the C kernel's (op_time, op_count) in a timed run
        self.slaves = []
        self.observers = []
        self.fmi_calls_ok = False
        self.steps_done = 0
        self.loop_time = 0.0  # wall time of the step loop (s)
        self.call_times = {}  # with timed=True: {(instance, call): (seconds, count)}

    def add_observer(self, observer):
        self.observers.append(observer)

    def _order(self):
        """Slaves in evaluation order: a slave after every feed-through slave that feeds it.

        The outputs of a slave without direct feed-through are known at t_n once it has stepped; those of a
        feed-through slave only once its inputs of t_n are set, so its consumers must wait for it.
        """
        by_name = {s.name: s for s in self.slaves}
        deps = {s.name: set() for s in self.slaves}
        for s, _sc, e, _ec in self.system.connections:
            if by_name[s].feedthrough():
                deps[e].add(s)
        order, done = [], set()
        while len(order) < len(self.slaves):
            ready = [s for s in self.slaves if s.name not in done and deps[s.name] <= done]
            if not ready:
                raise SspError("the system has an algebraic loop through direct feed-through: "
                               + ", ".join(sorted(set(deps) - done)))
            for s in ready:
                order.append(s)
                done.add(s.name)
        return order

    def _plan(self, order, links, incoming):
        """One communication step as ``(pre, post)``, lists of ``(kind, slave index, a, b)`` (see kernel.py).

        Gauss-Seidel, in evaluation order: a slave's inputs copied from the outputs just computed, set, and a
        feed-through slave read again once they are. Jacobi: every copy from the values of the previous step,
        then every set. After the step (``post``): every doStep, then a read of every slave not read in ``pre``.
        """
        gs = self.coupling is Coupling.GAUSS_SEIDEL
        index = {s.name: k for k, s in enumerate(self.slaves)}
        through = {s.name: s.feedthrough() for s in self.slaves}

        def copy(a, i, b, j):  # output i of a -> input j of b
            return (COPY, -1, b.in_at + j, a.out_at + i)

        pre = []
        if gs:
            for s in order:
                if incoming[s.name]:
                    pre += [copy(a, i, s, j) for a, i, j in incoming[s.name]]
                    pre.append((SET, index[s.name], 0, 0))
                    if through[s.name] and s.n_out:
                        pre.append((GET, index[s.name], 0, 0))
        else:
            pre += [copy(*link) for link in links]
            pre += [(SET, index[s.name], 0, 0) for s in self.slaves if s.n_in]
        read = {k for kind, k, _a, _b in pre if kind == GET}
        post = [(STEP, k, 0, 0) for k in range(len(self.slaves))]
        post += [(GET, k, 0, 0) for k, s in enumerate(self.slaves) if k not in read and s.n_out]
        return pre, post

    def _loop(self, row, plan, start, step, n_steps, progress):
        """The fixed-step loop, in C or in Python; observers get a block every BLOCK_ROWS rows."""
        import numpy as np

        kernel = _kernel.load() if self.engine != "python" else None
        if kernel is None and self.engine == "c":
            raise CarcosimError(f"engine 'c': {_kernel.unavailable()}")
        self.engine_used = "c" if kernel is not None else "python"
        block = np.zeros((BLOCK_ROWS, len(row)))
        k = 0  # rows in the block
        run_chunk = self._chunk_c(kernel, row, plan, start, step, n_steps) if kernel is not None else \
            self._chunk_python(row, plan, start, step, n_steps)
        observers = self.observers
        clock = _time.perf_counter
        t_begin = clock()
        n = 0
        interrupt = self._interrupt  # held by run(): a signal is delivered between chunks
        try:
            while n <= n_steps:
                n_to = min(n + _CHUNK, n_steps + 1, n + BLOCK_ROWS - k)
                k = run_chunk(block, k, n, n_to)  # raises on failure, the rows so far in the block
                self.steps_done = min(n_to, n_steps)
                if progress is not None:
                    progress(self.steps_done - min(n, n_steps))
                n = n_to
                if k == BLOCK_ROWS:
                    for obs in observers:
                        obs.record(block)
                    k = 0
                interrupt.deliver()  # a Ctrl-C during the chunk: KeyboardInterrupt here, not in an FMU
        finally:
            self.loop_time = clock() - t_begin
            if self._failed_rows is not None:
                k, self._failed_rows = self._failed_rows, None
            if k:
                for obs in observers:
                    obs.record(block[:k])
            if self.timed:
                self.call_times = {(s.name, c): (s.call_time[c], s.call_count[c]) for s in self.slaves
                                   for c in _CALLS}
                for (kind, i, _a, _b), seconds, count in zip(plan[0] + plan[1], *self._op_times, strict=False):
                    if kind != COPY:
                        key = (self.slaves[i].name, _CALLS[kind - 1])
                        t, c = self.call_times[key]
                        self.call_times[key] = (t + seconds, c + count)

    def _chunk_python(self, row, plan, start, step, n_steps):
        """Steps n .. n_to - 1 of the plan in Python: ``run(block, k, n, n_to)`` -> rows in the block."""
        memmove = ctypes.memmove
        rowbytes = ctypes.sizeof(row)
        src = ctypes.addressof(row)
        slaves = self.slaves
        # the operations as (kind, slave, a, b) with the Slave object; the reads after the step are at t + h
        pre = [(kind, slaves[i] if i >= 0 else None, a, b) for kind, i, a, b in plan[0]]
        post = [(kind, slaves[i], a, b) for kind, i, a, b in plan[1]]

        def run(block, k, n0, n_to):
            base = block.ctypes.data
            n = n0
            try:
                for n in range(n0, n_to):
                    t = start + n * step
                    row[0] = t
                    for kind, s, a, b in pre:
                        if kind == COPY:
                            row[a] = row[b]
                        elif kind == SET:
                            s.push(t)
                        else:
                            s.pull(t)
                    memmove(base + k * rowbytes, src, rowbytes)
                    k += 1
                    if n == n_steps:
                        break
                    for kind, s, _a, _b in post:
                        if kind == STEP:
                            s.step(t, step)
                        else:
                            s.pull(t + step)
            except BaseException:
                self._failed_rows, self.steps_done = k, n
                raise
            return k
        return run

    def _chunk_c(self, kernel, row, plan, start, step, n_steps):
        """Steps n .. n_to - 1 of the plan in the C kernel: ``run(block, k, n, n_to)`` -> rows in the block."""
        slaves = self.slaves
        c_slaves = (_kernel.CSlave * len(slaves))(*[
            _kernel.CSlave(s.component, *s.functions, ctypes.addressof(s.in_vr), ctypes.addressof(s.out_vr),
                   s.n_in, s.n_out, s.in_at, s.out_at) for s in slaves])
        pre, post = ((_kernel.COp * max(1, len(ops)))(*[_kernel.COp(*op) for op in ops]) for ops in plan)
        n_pre, n_post = len(plan[0]), len(plan[1])
        ops = plan[0] + plan[1]
        if self.timed:
            op_time, op_count = (ctypes.c_double * len(ops))(), (ctypes.c_int64 * len(ops))()
            self._op_times = (op_time, op_count)
            timers = (ctypes.addressof(op_time), ctypes.addressof(op_count))
        else:
            timers = (None, None)
        # an FMU running Python takes the Python lock at every call: keep it across the chunk, unless some FMU
        # is compiled code that may run long without it
        self.holds_python_lock = all(s.runs_python for s in slaves)
        fn = kernel.hold if self.holds_python_lock else kernel.release
        res = _kernel.CResult()
        keep = (c_slaves, pre, post)  # referenced by the closure: alive as long as it is
        row_address, width = ctypes.addressof(row), len(row)

        def run(block, k, n, n_to):
            base = block.ctypes.data + 8 * k * width
            failed = fn(keep[0], keep[1], n_pre, keep[2], n_post, row_address, width, base, start, step, n, n_to,
                        n_steps, *timers, ctypes.byref(res))
            if failed:
                self._failed_rows, self.steps_done = k + res.rows, res.n
                kind, i = ops[res.op][:2]
                t = start + res.n * step
                slaves[i].failed(kind, res.status, t + step if res.op >= n_pre and kind == GET else t, step)
                raise AssertionError("the step kernel reported a failure that is none")  # never reached
            return k + res.rows
        return run

    def run(self, parameters: dict, start: float, step: float, n_steps: int, progress=None):
        """Instantiate, initialize and step every slave ``n_steps`` times; observers see each ``t_n``.

        SIGINT and SIGTERM are held for the whole run and delivered between FMI calls (:class:`_HeldInterrupt`);
        the observers are finished and the slaves freed whatever happens."""
        stop = start + n_steps * step
        complete = False
        with _HeldInterrupt() as self._interrupt:
            try:
                self._run(parameters, start, step, n_steps, stop, progress)
                complete = True
            finally:
                for obs in self.observers:
                    obs.finish(complete)
                for s in self.slaves:
                    s.close()
                self._interrupt = None
        return self

    def _run(self, parameters, start, step, n_steps, stop, progress):
        """:meth:`run` under its signal hold: load, bind, initialize, then the step loop."""
        system = self.system
        interrupt = self._interrupt
        for comp in system.components:
            self.slaves.append(Slave(comp.name, comp.fmu))
        by_name = {s.name: s for s in self.slaves}
        for name in parameters:
            if name not in by_name:
                raise OverrideError(f"unknown instance {name!r}: the system has {', '.join(by_name)}")
        for s in self.slaves:
            s.instantiate()
            interrupt.deliver()
            comp = system.component(s.name)
            s.set_parameters({**comp.parameters, **parameters.get(s.name, {})})
        # connections as (source slave, source index, target slave, target index)
        recorded = {c.name: ([n for n, k, _ in c.connectors if k == "input"],
                             [n for n, k, _ in c.connectors if k == "output"]) for c in system.components}
        # the current row: time, then each slave's outputs and inputs (the recorded columns)
        columns = ["time"]
        for s in self.slaves:
            ins, outs = recorded[s.name]
            columns += [f"{s.name}.{n}" for n in outs] + [f"{s.name}.{n}" for n in ins]
        row = (ctypes.c_double * len(columns))()
        at = 1
        for s in self.slaves:
            s.bind(*recorded[s.name], row=row, at=at)
            at += s.n_out + s.n_in
            if self.timed:
                s.time_calls()
        links = []
        for src, sc, dst, dc in system.connections:
            a, b = by_name[src], by_name[dst]
            links.append((a, a.out_names.index(sc), b, b.in_names.index(dc)))
        order = self._order()
        incoming = {s.name: [(a, i, j) for a, i, b, j in links if b is s] for s in self.slaves}
        # initialization, outputs propagated in dependency order
        for s in self.slaves:
            s.enter_initialization(start, stop)
        for s in order:
            inc = incoming[s.name]
            for a in dict.fromkeys(a for a, _i, _j in inc):  # each source read once
                a.pull()
            for a, i, j in inc:
                s.in_val[j] = a.out_val[i]
            s.push()
            s.pull()
        for s in self.slaves:
            s.exit_initialization()
        for s in self.slaves:
            s.pull()
        interrupt.deliver()
        for obs in self.observers:
            obs.start(columns)
        self._loop(row, self._plan(order, links, incoming), start, step, n_steps, progress)
        self.fmi_calls_ok = True


@dataclass
class RunResult:
    """What a run did: where its results are (or the columns, for a run kept in memory) and how long it took.

    ``wall_time`` covers loading, initialization, the step loop and writing; ``loop_time`` the step loop only;
    ``call_times`` (with ``RunSettings(timed=True)``) maps ``(instance, call)`` to ``(seconds, calls)``;
    ``engine`` says which step loop ran ("c" or "python").
    """

    scenario: object
    settings: RunSettings
    results_path: Path | None
    wall_time: float
    loop_time: float
    steps: int
    fmi_calls_ok: bool
    call_times: dict
    columns: dict | None = None
    engine: str | None = None  # the step loop that ran: "c" or "python"

    @property
    def time_in_fmus(self) -> float | None:
        """Seconds spent inside FMI calls of the step loop (timed runs only)."""
        return sum(t for t, _n in self.call_times.values()) if self.call_times else None


def run_scenario(scenario, ssp_path, out_dir=None, settings: RunSettings = RunSettings()) -> RunResult:
    """Run ``scenario`` on the FMUs of ``ssp_path`` with carcosim's master.

    With ``out_dir`` the results go to ``out_dir/results.csv``; without, they are kept in memory
    (``RunResult.columns``). The scenario's full parameter set (user overrides included) is applied on top of
    the SSP's bindings.
    """
    from .ssp import read_system

    sc = scenario.with_settings(step=settings.step, stop=settings.stop)
    system = read_system(ssp_path)
    try:
        ex = Execution(system, settings.coupling, timed=settings.timed, engine=settings.engine)
        observer: CsvObserver | MemoryObserver = CsvObserver(out_dir) if out_dir is not None else MemoryObserver()
        ex.add_observer(observer)
        bar = None
        if settings.progress:
            from tqdm import tqdm

            bar = tqdm(total=sc.n_steps, unit="step", desc=f"{sc.name} ({settings.coupling})", leave=False)
        t0 = _time.perf_counter()
        try:
            ex.run(sc.values(), sc.start, sc.step, sc.n_steps, progress=bar.update if bar else None)
        finally:
            if bar is not None:
                bar.close()
        wall = _time.perf_counter() - t0
    finally:
        system.close()
    return RunResult(sc, settings, Path(out_dir) / "results.csv" if out_dir is not None else None, wall,
                     ex.loop_time, ex.steps_done, ex.fmi_calls_ok, ex.call_times,
                     observer.columns() if isinstance(observer, MemoryObserver) else None, ex.engine_used)
