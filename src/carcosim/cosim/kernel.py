"""The master's C step kernel (``_steploop.c``, and ``_rowformat.cpp``, which formats the rows of results.csv), loaded
through ctypes, and the plan it executes.

A plan is what one communication step does, as two lists of operations ``(kind, slave index, a, b)`` on the
execution's row (time, then each slave's outputs and inputs): ``pre`` at ``t_n`` (copies ``row[a] = row[b]``, maps
``row[a] = row[b] * k + c`` for a connection that converts units or transforms its value, and the slaves'
fmi2SetReal / fmi2GetReal), then the row is recorded, then ``post`` over ``[t_n, t_n + h]`` (each
slave's fmi2DoStep, then the reads). :class:`~carcosim.cosim.Execution` runs a plan either here, in C, or in its
Python loop; both give the same results to the bit.

The kernel is an optional extension built by ``pip install`` (setup.py); without a C compiler it is absent and
:func:`load` returns None.
"""

from __future__ import annotations

import contextlib
import ctypes
import threading
import warnings
from pathlib import Path

__all__ = ["COPY", "SET", "GET", "STEP", "MAP", "TABLE", "INPUT", "ABI", "CSlave", "COp", "CResult", "CRun", "Kernel",
           "check_plan", "load", "source_digest", "unavailable"]

COPY, SET, GET, STEP, MAP, TABLE, INPUT = 0, 1, 2, 3, 4, 5, 6
VALUES = (COPY, MAP, TABLE, INPUT)  # the operations on the row alone, no FMI call (not timed)
ABI = 9  # the layout of the structures below, shared with _steploop.c (setup.py passes it to the compiler)

_i64 = ctypes.c_int64


class CSlave(ctypes.Structure):
    _fields_ = [("component", ctypes.c_void_p), ("set_real", ctypes.c_void_p), ("get_real", ctypes.c_void_p),
                ("do_step", ctypes.c_void_p), ("in_vr", ctypes.c_void_p), ("out_vr", ctypes.c_void_p),
                ("n_in", _i64), ("n_out", _i64), ("in_off", _i64), ("out_off", _i64), ("fmi_version", _i64),
                ("set_int", ctypes.c_void_p), ("get_int", ctypes.c_void_p), ("set_bool", ctypes.c_void_p),
                ("get_bool", ctypes.c_void_p), ("n_in_real", _i64), ("n_in_int", _i64), ("n_out_real", _i64),
                ("n_out_int", _i64), ("scratch", ctypes.c_void_p)]


class COp(ctypes.Structure):
    _fields_ = [("kind", _i64), ("slave", _i64), ("a", _i64), ("b", _i64)]


class CResult(ctypes.Structure):
    _fields_ = [("rows", _i64), ("n", _i64), ("op", _i64), ("status", _i64)]


class CRun(ctypes.Structure):
    """The arguments of a run, fixed across its chunks (``cc_run`` in _steploop.c)."""

    _fields_ = [("slaves", ctypes.c_void_p), ("n_slaves", _i64), ("pre", ctypes.c_void_p), ("n_pre", _i64),
                ("post", ctypes.c_void_p), ("n_post", _i64), ("row", ctypes.c_void_p), ("row_len", _i64),
                ("block", ctypes.c_void_p), ("block_rows", _i64), ("start", ctypes.c_double),
                ("step", ctypes.c_double), ("n_steps", _i64), ("op_time", ctypes.c_void_p),
                ("op_count", ctypes.c_void_p), ("maps", ctypes.c_void_p), ("tables", ctypes.c_void_p),
                ("inputs", ctypes.c_void_p), ("n_inputs", _i64)]


def check_plan(slaves, ops, row_len: int, n_maps: int = 0, tables=(), n_inputs: int = 0) -> None:
    """Refuse a plan the kernel could not run safely: every slave's inputs and outputs inside the row, every
    operation of a known kind on an existing slave, every copy between cells of the row (the kernel trusts these
    indices, so they are checked once here, before its first call).

    Parameters
    ----------
    slaves : sequence
        Per slave: where its inputs and outputs sit in the row.
    ops : sequence
        ``(kind, slave, a, b)`` of the step's operations (a map's ``slave`` indexes the maps).
    row_len : int
        The row's length.
    n_maps : int, optional
        The number of ``(factor, offset)`` pairs of the maps.
    tables : sequence of float, optional
        The tables of the TABLE operations (at each one's offset: its number of entries, then its pairs).
    n_inputs : int, optional
        The columns of the input table (its rows, one per step, are the caller's to size).

    Raises
    ------
    ValueError
        The first index that would read or write outside its array.
    """
    for i, s in enumerate(slaves):
        for what, at, n in (("inputs", s.in_off, s.n_in), ("outputs", s.out_off, s.n_out)):
            if not (1 <= at and n >= 0 and at + n <= row_len):
                raise ValueError(f"step plan: slave {i}'s {what} [{at}, {at + n}) lie outside the row of {row_len}")
    for j, (kind, slave, a, b) in enumerate(ops):
        if kind not in (COPY, SET, GET, STEP, MAP, TABLE, INPUT):
            raise ValueError(f"step plan: operation {j} has the unknown kind {kind}")
        if kind in (COPY, MAP, TABLE) and not (0 <= a < row_len and 0 <= b < row_len):
            raise ValueError(f"step plan: copy {j} row[{a}] = row[{b}] lies outside the row of {row_len}")
        if kind == INPUT and not (0 <= a < row_len and 0 <= slave < n_inputs):
            raise ValueError(f"step plan: input {j} row[{a}] = column {slave} lies outside the row of {row_len} or "
                             f"the input table's {n_inputs} columns")
        if kind == MAP and not 0 <= slave < n_maps:
            raise ValueError(f"step plan: map {j} names map {slave} of {n_maps}")
        if kind == TABLE and not (0 <= slave < len(tables)
                                  and slave + 1 + 2 * int(tables[slave]) <= len(tables)):
            raise ValueError(f"step plan: table {j} at {slave} lies outside the tables of {len(tables)}")
        if kind not in VALUES and not 0 <= slave < len(slaves):
            raise ValueError(f"step plan: operation {j} names slave {slave} of {len(slaves)}")


def comparable_columns(x, y) -> bool:
    """Whether :meth:`Kernel.reference_deviation` reads the arrays ``x`` and ``y`` as they are: 1-D float64 of one
    length (not 0), one positive stride of whole values (the columns of a run's rows are)."""
    import numpy as np

    return (x.ndim == 1 and x.shape == y.shape and len(x) > 0 and x.dtype == y.dtype == np.float64
            and x.dtype.isnative and x.strides == y.strides and x.strides[0] > 0 and x.strides[0] % 8 == 0)


class Kernel:
    """``carcosim_run_steps`` twice: holding the Python lock (for FMUs that run Python, as pythonfmu's do) and
    releasing it (for FMUs of compiled code, so other Python threads run while they step)."""

    def __init__(self, path: str):
        self.path = path
        lib = ctypes.CDLL(path)
        self.hold, self.release = self._function(ctypes.PyDLL(path)), self._function(lib)
        lib.carcosim_kernel_abi.restype = ctypes.c_int
        lib.carcosim_kernel_source.restype = ctypes.c_char_p
        self.abi = lib.carcosim_kernel_abi()
        self.source = lib.carcosim_kernel_source().decode("ascii")  # BLAKE2b-256 of the sources built
        self._format = lib.carcosim_format_rows  # _rowformat.cpp, called without the Python lock
        self._format.restype = _i64
        self._format.argtypes = (ctypes.c_void_p, _i64, _i64, ctypes.c_void_p, _i64)
        lib.carcosim_format_max_chars.restype = _i64
        self._chars = lib.carcosim_format_max_chars()  # per value, its comma or newline included
        self._reference = lib.carcosim_reference  # _reference.c, called without the Python lock
        self._reference.restype = ctypes.c_int
        self._reference.argtypes = (ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, _i64,
                                    ctypes.c_int, ctypes.c_void_p, ctypes.POINTER(_i64), ctypes.c_char_p, _i64,
                                    ctypes.POINTER(ctypes.c_int), ctypes.c_void_p)
        self._deviation = lib.carcosim_reference_deviation  # the same loop, compared row by row instead of kept
        self._deviation.restype = ctypes.c_int
        self._deviation.argtypes = (ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, _i64,
                                    ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, _i64, _i64,
                                    ctypes.POINTER(ctypes.c_double), ctypes.POINTER(_i64), ctypes.c_char_p, _i64,
                                    ctypes.c_void_p)
        self._tape_new = lib.carcosim_tape_new
        self._tape_new.restype = ctypes.c_void_p
        self._tape_new.argtypes = (_i64,)
        self._tape_counts = lib.carcosim_tape_counts
        self._tape_counts.restype = None
        self._tape_counts.argtypes = (ctypes.c_void_p, ctypes.POINTER(_i64))
        self.guard_exit = lib.carcosim_guard_exit  # the exit guard: carcosim.interrupts.arm_exit_guard
        self.guard_exit.restype = ctypes.c_int
        self.guard_exit.argtypes = (ctypes.c_void_p,)
        self._tape: int | None = None  # the process's tape of disturbance terms, once share_terms() made it
        self._tape_lock = threading.Lock()
        self._tape_wanted = False

    def share_terms(self) -> None:
        """From now on the references of this process share one tape of the disturbance terms they compute
        (_reference.c, ``CcTermsTape`` in carcosim_core.h): a reference of the same perturbation and actuator
        disturbance over the same times (a sweep's modes of one realization) reads them back instead of calling
        libm, the same bits. A sweep's worker asks for it; a single run has no second reference to share with
        (the tape would only cost its memory, :data:`TAPE_ENTRIES` entries of 56 bytes at most)."""
        self._tape_wanted = True

    @contextlib.contextmanager
    def _taken_tape(self):
        """The tape's address for one reference, or None: not asked for, out of memory, or in use by a
        reference on another thread (which then computes every term itself)."""
        if not self._tape_wanted or not self._tape_lock.acquire(blocking=False):
            yield None
            return
        try:
            if self._tape is None:
                self._tape = self._tape_new(TAPE_ENTRIES) or 0  # never freed: it lives as long as the process
            yield self._tape or None
        finally:
            self._tape_lock.release()

    def tape_counts(self) -> tuple | None:
        """``(read, computed, held)`` of the last reference that used the tape: the disturbance terms it read
        back and those it computed, and the entries the tape holds; None before any."""
        if not self._tape:
            return None
        out = (_i64 * 3)()
        with self._tape_lock:
            self._tape_counts(self._tape, out)
        return tuple(out)

    def reference(self, plant, controller, start: float, step: float, n_steps: int, jacobi: bool, cancel=None):
        """The monolithic reference (_reference.c) of the validated ``plant`` and ``controller`` parameters:
        :meth:`prepared_reference`'s call, made at once.

        Parameters
        ----------
        plant : PlantParams
        controller : ControllerParams
        start, step : float
            The first communication point and the step.
        n_steps : int
            Steps; the result has ``n_steps + 1`` rows.
        jacobi : bool
            Jacobi coupling (else Gauss-Seidel).
        cancel : ctypes.c_int, optional
            Looked at every 1024 steps: once another thread sets it non-zero, the call returns ``"cancelled"``
            (the call releases the Python lock, so it may run on a thread of its own).

        Returns
        -------
        tuple
            ``(status, rows, message)``: status ``"ok"``, ``"lost"`` (a loss of control after the rows returned;
            ``message`` its reason), ``"python"`` (a case only the Python reference reproduces; the rows before it
            are not a result) or ``"cancelled"``; rows a (k, 21) float64 array.
        """
        return self.prepared_reference(plant, controller, start, step, n_steps, jacobi, cancel)()

    def prepared_reference(self, plant, controller, start: float, step: float, n_steps: int, jacobi: bool,
                           cancel=None):
        """:meth:`reference`'s arguments converted and its rows allocated here, in the calling thread; the
        call without arguments that it returns computes it, and imports nothing, so it can run on a thread of its
        own. (A signal that lands in a thread while it imports can leave the interpreter's import lock held, since
        the lock's ``finally`` may come too late; another thread that imports then waits for ever, and the thread
        that stops it joins it for ever.)"""
        import numpy as np

        from ..core.params import ControllerParams, PlantParams
        from ..fmu.cparams import ctypes_params

        pp, cp = ctypes_params(PlantParams, plant), ctypes_params(ControllerParams, controller)
        rows = np.empty((n_steps + 1, REFERENCE_COLUMNS))
        done = _i64(0)
        msg = ctypes.create_string_buffer(1024)
        statuses = {0: "ok", 1: "lost", 2: "python", 3: "cancelled"}
        flag = None if cancel is None else ctypes.byref(cancel)

        def call() -> tuple:
            with self._taken_tape() as tape:
                rc = self._reference(ctypes.addressof(pp), ctypes.addressof(cp), start, step, n_steps, int(jacobi),
                                     rows.ctypes.data, ctypes.byref(done), msg, len(msg), flag, tape)
            return statuses[rc], rows[:done.value], msg.value.decode("utf-8", "replace")

        return call

    def reference_deviation(self, plant, controller, start: float, step: float, n_steps: int, jacobi: bool, x,
                            y) -> tuple:
        """What the check ``agrees_with_reference`` measures, without keeping the reference's rows: the
        reference of :meth:`reference`, each of its rows compared with the co-simulation's ``x`` and ``y`` (its
        plant.x and plant.y columns, 1-D float64 arrays of one length, views allowed) as it is computed.

        Returns
        -------
        tuple
            ``(status, rows, deviation, message)``: the statuses of :meth:`reference`; ``rows`` the reference's
            row count (``n_steps + 1`` when ``"ok"``); ``deviation`` the largest ``|x - x_ref|`` or ``|y - y_ref|``
            over the rows both have (NaN when one is NaN), to be trusted only with ``"ok"``.
        """
        import numpy as np

        from ..core.params import ControllerParams, PlantParams
        from ..fmu.cparams import ctypes_params

        x, y = np.asarray(x), np.asarray(y)
        if not comparable_columns(x, y):
            raise ValueError(f"reference_deviation: needs two float64 columns of one shape and stride, got "
                             f"{x.dtype} {x.shape} {x.strides} and {y.dtype} {y.shape} {y.strides}")
        pp, cp = ctypes_params(PlantParams, plant), ctypes_params(ControllerParams, controller)
        dev, done = ctypes.c_double(), _i64(0)
        msg = ctypes.create_string_buffer(1024)
        with self._taken_tape() as tape:
            rc = self._deviation(ctypes.addressof(pp), ctypes.addressof(cp), start, step, n_steps, int(jacobi),
                                 x.ctypes.data, y.ctypes.data, x.strides[0] // 8, len(x), ctypes.byref(dev),
                                 ctypes.byref(done), msg, len(msg), tape)
        status = {0: "ok", 1: "lost", 2: "python"}[rc]
        return status, done.value, dev.value, msg.value.decode("utf-8", "replace")

    def format_rows(self, block) -> memoryview:
        """The CSV lines of a (rows, columns) float64 array: the bytes ``",".join(map(repr, row)) + "\n"`` gives
        for each row (_rowformat.cpp).

        Parameters
        ----------
        block : numpy.ndarray
            Two-dimensional, float64, C-contiguous.

        Returns
        -------
        memoryview
            The ASCII bytes.
        """
        dtype = block.dtype
        if block.ndim != 2 or (dtype.kind, dtype.itemsize) != ("f", 8) or not dtype.isnative \
                or not block.flags.c_contiguous:
            raise ValueError(f"format_rows: needs a C-contiguous 2-d float64 array, got {block.dtype} {block.shape}")
        rows, cols = block.shape
        if rows == 0:
            return memoryview(b"")
        out = bytearray(rows * cols * self._chars)
        n = self._format(block.ctypes.data, rows, cols, (ctypes.c_char * len(out)).from_buffer(out), len(out))
        if n < 0:  # the capacity above is what it asks for: a defect if not
            raise AssertionError("format_rows: the row formatter refused its buffer")
        return memoryview(out)[:n]

    @staticmethod
    def _function(lib):
        fn = lib.carcosim_run_steps
        fn.restype = ctypes.c_int
        fn.argtypes = (ctypes.POINTER(CRun), _i64, _i64, ctypes.POINTER(CResult))
        return fn


REFERENCE_COLUMNS = 21  # _reference.c's ROW_COLUMNS: io/results.py's COLUMNS
# the tape's entries (56 bytes each, 14 MB at most, written only as far as used): a reference computes about 2.3
# entries a step with one RK4 substep, so a tape covers 100 000 steps; the terms beyond it are computed each time
TAPE_ENTRIES = 1 << 18
_KERNEL: list = []  # [Kernel or None, why not] once loaded


def load() -> Kernel | None:
    """The kernel, or None if it was not built (or was built from another version of its sources): see
    :func:`unavailable`. A stale kernel is reported once as a warning."""
    if not _KERNEL:
        kernel, why = None, None
        stale = None
        try:
            from . import _steploop  # type: ignore[attr-defined]  # the optional extension

            kernel = Kernel(_steploop.__file__)
            if kernel.abi != ABI or kernel.source not in (source_digest(), None):
                stale = (f"ABI {kernel.abi}, expected {ABI}; source {(kernel.source or '')[:12]}, "
                         f"here {(source_digest() or '')[:12]}")
        except (ImportError, OSError) as e:
            why = f"carcosim's C step kernel is not built ({type(e).__name__}: {e}); reinstall with a C compiler"
        except AttributeError as e:  # built, but lacks a function this module calls
            stale = str(e)
        if stale is not None:
            why = (f"carcosim's C step kernel was built from another version of its sources ({stale}); "
                   "run 'pip install -e .' again")
            kernel = None

            warnings.warn(why + "; the master steps in Python meanwhile", RuntimeWarning, stacklevel=2)
        _KERNEL[:] = [kernel, why]
    return _KERNEL[0]


SOURCES = ("_steploop.c", "_rowformat.cpp", "_reference.c")  # what the extension is compiled from, beside this module
# and what it shares with the native FMUs, in fmu_src/: their equations and headers (setup.py compiles the .c)
SHARED = ("native/carcosim_core.c", "native/carcosim_core.h", "native/carcosim_params.h",
          "contract/carcosim_messages.h", "native/repr_layout.h")


def source_digest() -> str | None:
    """BLAKE2b-256 of the kernel's sources, :data:`SOURCES` then :data:`SHARED`, as setup.py computes it (None if
    they are not installed)."""
    from .._private import blake2b
    from ..errors import CarcosimError
    from ..fmu.specs import find_fmu_src

    here = Path(__file__).parent
    try:
        files = [here / name for name in SOURCES] + [find_fmu_src() / name for name in SHARED]
    except CarcosimError:
        return None
    if not all(f.is_file() for f in files):
        return None
    return blake2b(b"".join(f.read_bytes() for f in files)).hexdigest()


def unavailable() -> str | None:
    """Why :func:`load` returns None (None when the kernel is loaded)."""
    load()
    return _KERNEL[1]
