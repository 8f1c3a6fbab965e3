"""The execution: the slaves of an SSP system, their connections and a fixed-step loop (the master algorithm).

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
- Any SSP system of co-simulation FMUs (FMI 2.0 and 3.0 in any mix); Real, Integer and Boolean connections, each
  judged by :func:`carcosim.ssp.units.connection_link` (the kinds of its ends; a unit conversion and a
  LinearTransformation become one map ``k x + c`` on a Real, a mapping transformation a table on an Integer or a
  Boolean). A cycle of direct feed-through is refused under Gauss-Seidel, naming it.
- Value references are resolved by name; get/set are batched per FMU through the FMU library's own functions
  with preallocated arrays, which are views into the execution's current row (time, then each slave's outputs
  and inputs: Reals, Integers, Booleans, all as doubles). One step is compiled into a plan
  (:meth:`Execution._plan`: copies, maps and table look-ups within the row, the sets, the gets, fmi2DoStep),
  which the C step kernel (:mod:`carcosim.cosim.kernel`, an optional extension built at
  install) runs for chunks of :data:`_CHUNK` steps, calling the FMUs' function pointers directly; without the
  kernel (or with ``engine="python"``) a Python loop runs the same plan, to the same bits. The kernel keeps the
  Python lock across a chunk when every FMU runs Python (pythonfmu's do, and take the lock at every call), and
  releases it otherwise. Recording a communication point is one copy of the row into a block that observers
  receive every :data:`BLOCK_ROWS` rows; the block is a window of the array a :class:`MemoryObserver` keeps
  (:meth:`MemoryObserver.reserve`) when one observes, so that keeping the rows copies nothing more. With
  ``timed=True`` every FMI call of the step loop is timed, per slave and per call.
- Any FMI status above warning, and any non-finite output, raises :class:`SimulationError` naming the instance,
  the call and the communication point of the values (a doStep: its start), with the FMU's log; the rows before
  it reach the observers. The FMUs are always terminated and freed; each .fmu is extracted once per process.
"""

from __future__ import annotations

import ctypes
import time as _time
from typing import Any

import numpy as np

from ..errors import CarcosimError, OverrideError, SspError
from ..interrupts import HeldInterrupt as _HeldInterrupt
from ..options import Coupling, Engine, choice
from ..ssp.read import require_applied
from ..ssp.units import IDENTITY, connection_link, variable_unit
from . import kernel as _kernel
from .kernel import COPY, GET, INPUT, MAP, SET, STEP, TABLE, VALUES
from .observers import BLOCK_ROWS
from .slave import KIND_ORDER, FmuCache, Slave, open_slave

__all__ = ["Execution"]

_CHUNK = 512  # steps per call of the step loop: progress is reported (and Ctrl-C seen) at least this often




def _algebraic_loop(deps: dict, done: set, through: dict) -> str:
    """The message of an algebraic loop among the slaves not ``done``: one cycle of feed-through connections,
    its components and variables in order."""
    left = {n: {d for d in ds if d not in done} for n, ds in deps.items() if n not in done}
    node = next(iter(sorted(left)))
    path: list[str] = []
    while node not in path:  # every slave left waits for another left: walking back finds a cycle
        path.append(node)
        node = sorted(left[node])[0]
    cycle = path[path.index(node):][::-1]  # sources before their targets
    hops = [through[(a, b)] for a, b in zip(cycle, cycle[1:] + cycle[:1], strict=True)]
    return ("the system has an algebraic loop (a cycle of outputs with direct feed-through): components "
            + ", ".join(cycle) + "; connections " + ", ".join(f"{s}.{sc} -> {e}.{ec}" for s, sc, e, ec in hops)
            + " (each output depends on the input its component reads); carcosim does not solve algebraic loops: "
            "break one with a component whose output does not depend on its input at the same time (a delay)")


def _finish(observers, complete: bool) -> None:
    """``finish(complete)`` of every observer, each one also when another fails (the first failure raised)."""
    failure = None
    for obs in observers:
        try:
            obs.finish(complete)
        except BaseException as e:  # noqa: BLE001 - raised below, once every observer is finished
            failure = failure or e
    if failure is not None:
        raise failure


class Execution:
    """Slaves of an SSP system, their connections and a fixed-step loop with the chosen coupling."""

    def __init__(self, system, coupling=Coupling.GAUSS_SEIDEL, timed=False, engine=Engine.AUTO,
                 cache: FmuCache | None = None, record=None, inputs=None):
        engine = choice(Engine, engine, "engine")
        self.cache = cache  # where the FMUs are extracted and their wrappers kept (None: the process's)
        # the columns the observers get besides time (None: every one); the row holds them all, as the exchange needs
        self.record = None if record is None else tuple(record)
        self._keep: list[int] | None = None  # their indices in the row, time first (None: every one)
        # {(instance, input): its value at each step 0 .. n_steps} (an input table, sampled), set at every step
        self.inputs = dict(inputs or {})
        self._input_values = np.zeros((1, 1))  # their (n_steps + 1, inputs) array once bound, C-contiguous
        self._input_ops: dict[str, list] = {}  # slave name -> [(column, input index)] of the inputs it takes
        require_applied(system)
        self.system = system
        self.coupling = choice(Coupling, coupling, "coupling")
        self.timed = timed
        self.engine = engine
        self.engine_used: str | None = None  # "c" or "python" once the loop has started
        self.holds_python_lock: bool | None = None  # with the C kernel: whether it held the Python lock in chunks
        self._failed_rows = None
        self._interrupt: _HeldInterrupt | None = None  # the signal hold of a running run()
        self._op_times: tuple = ((), ())  # the C kernel's (op_time, op_count) in a timed run
        self.maps: list[tuple[float, float]] = []  # (k, c) of each connection that maps its value: k * x + c
        # the mapping transformations' tables, one after another: the number of entries, then (source, target) pairs
        self.tables: list[float] = []
        self.units: dict[str, str | None] = {"time": "s"}  # the unit of each recorded column, None for none
        self.slaves: list[Slave] = []
        self.observers: list = []
        self.fmi_calls_ok = False
        self.steps_done = 0
        self.loop_time = 0.0  # wall time of the step loop (s)
        self.call_times: dict = {}  # with timed=True: {(instance, call): (seconds, count)}

    def _held(self) -> _HeldInterrupt:
        """The signal hold of the running :meth:`run` (loading and stepping happen only inside it)."""
        if self._interrupt is None:
            raise RuntimeError("Execution: the FMUs are loaded and stepped inside run() only")
        return self._interrupt

    def add_observer(self, observer):
        self.observers.append(observer)

    def _load(self, parameters):
        """Instantiate every component's FMU and set its parameters: the .ssp's bindings, then ``parameters``."""
        system, interrupt = self.system, self._held()
        for comp in system.components:
            self.slaves.append(open_slave(comp.name, comp.fmu, self.cache))
        names = [s.name for s in self.slaves]
        for name in parameters:
            if name not in names:
                raise OverrideError(f"unknown instance {name!r}: the system has {', '.join(names)}")
        for s in self.slaves:
            s.instantiate()
            interrupt.deliver()
            comp = system.component(s.name)
            s.set_parameters({**comp.parameters, **parameters.get(s.name, {})})

    def _bind(self):
        """The row every slave reads and writes (time, then each slave's outputs and inputs: the recorded
        columns), and the connections as ``(source slave, output index, target slave, input index, map)``, ``map``
        ``(MAP, index in maps)`` for what a connection does to a Real (a unit conversion, a linear
        transformation), ``(TABLE, offset in tables)`` for an Integer or Boolean mapping transformation, None for a
        plain copy."""
        system = self.system
        recorded = {c.name: ([n for n, k, _ in c.connectors if k == "input"],
                             [n for n, k, _ in c.connectors if k == "output"]) for c in system.components}
        by_name = {s.name: s for s in self.slaves}
        for name, (ins, outs) in recorded.items():  # each slave's Reals, then Integers, then Booleans (Slave.bind)
            kind = by_name[name].kind
            recorded[name] = (sorted(ins, key=lambda n: KIND_ORDER.index(kind(n))),
                              sorted(outs, key=lambda n: KIND_ORDER.index(kind(n))))
        columns = ["time"]
        for s in self.slaves:
            ins, outs = recorded[s.name]
            columns += [f"{s.name}.{n}" for n in outs] + [f"{s.name}.{n}" for n in ins]
            for n in outs + ins:  # the unit of each column: its FMU variable's, else its connector's
                self.units[f"{s.name}.{n}"] = (variable_unit(s.variables[n])
                                               or system.connector_units.get((s.name, n)))
        row = (ctypes.c_double * len(columns))()
        at = 1
        for s in self.slaves:
            s.bind(*recorded[s.name], row=row, at=at)
            at += s.n_out + s.n_in
            if self.timed:
                s.time_calls()
        links = []
        for ends in system.connections:
            src, sc, dst, dc = ends
            a, b = by_name[src], by_name[dst]
            kind, how = connection_link(system, ends, a.md, b.md)
            m: tuple | None = None
            if kind == "Real" and how != IDENTITY:
                m = (MAP, len(self.maps))
                self.maps.append(how)
            elif kind != "Real" and how is not None:
                m = (TABLE, len(self.tables))
                self.tables += [float(len(how))] + [float(x) for pair in how.items() for x in pair]
            links.append((a, a.out_names.index(sc), b, b.in_names.index(dc), m))
        # an input no connection drives is set every step all the same (one plan for every input), to the value it
        # started with: its declared start or the value given to it, never a 0 of the row's
        driven = {(b.name, j) for _a, _i, b, j, _m in links}
        for s in self.slaves:
            for j, name in enumerate(s.in_names):
                if (s.name, j) not in driven:
                    s.in_val[j] = s.input_start(name)
        self._bind_inputs(by_name, driven)
        return row, columns, links

    def _bind_inputs(self, by_name: dict, driven: set) -> None:
        """The inputs an input table gives (:attr:`inputs`): each an input of a slave that no connection drives,
        started at its value of step 0; their values in one array, a column each."""
        if not self.inputs:
            return
        names = list(self.inputs)
        for column, (inst, variable) in enumerate(names):
            s = by_name.get(inst)
            if s is None or variable not in s.in_names:
                raise OverrideError(f"input table: {inst}.{variable} is no input connector of the system")
            j = s.in_names.index(variable)
            if (inst, j) in driven:
                raise OverrideError(f"input table: {inst}.{variable} is driven by a connection; the table gives "
                                    "inputs that nothing else drives")
            s.in_val[j] = float(self.inputs[inst, variable][0])
            self._input_ops.setdefault(inst, []).append((column, j))
        self._input_values = np.ascontiguousarray(np.column_stack([self.inputs[k] for k in names]), dtype=float)

    def _mapped(self, m, x: float) -> float:
        """The value ``x`` through the link's map ``m`` (see :meth:`_bind`), as the step loop computes it."""
        if m is None:
            return x
        kind, i = m
        if kind == MAP:
            return x * self.maps[i][0] + self.maps[i][1]
        return self._table(i).get(x, x)

    def _table(self, offset: int) -> dict:
        """The table at ``offset`` in :attr:`tables` as ``{source: target}`` (a value it does not list passes
        unchanged)."""
        n = int(self.tables[offset])
        pairs = self.tables[offset + 1:offset + 1 + 2 * n]
        return dict(zip(pairs[::2], pairs[1::2], strict=True))

    def _initialize(self, order, incoming, start, stop):
        """Initialization mode, the outputs propagated in dependency order, then out of it."""
        for s in self.slaves:
            s.enter_initialization(start, stop)
        for s in order:
            inc = incoming[s.name]
            for a in dict.fromkeys(a for a, _i, _j, _m in inc):  # each source read once
                a.pull()
            for a, i, j, m in inc:
                s.in_val[j] = self._mapped(m, a.out_val[i])
            s.push()
            s.pull()
        for s in self.slaves:
            s.exit_initialization()
        for s in self.slaves:
            s.pull()
        self._held().deliver()

    def _order(self):
        """Slaves in evaluation order: a slave after every slave that feeds it from an output with direct
        feed-through (ModelStructure: the output depends on an input).

        The outputs of a slave without direct feed-through are known at t_n once it has stepped; a feed-through
        output only once the slave's inputs of t_n are set, so its consumers must wait for it. A cycle of such
        connections is an algebraic loop: refused under Gauss-Seidel, naming its components and variables; Jacobi
        needs no order (every input from the previous step), and initializes such a cycle in the system's order.
        """
        by_name = {s.name: s for s in self.slaves}
        deps: dict[str, set[str]] = {s.name: set() for s in self.slaves}
        through: dict[tuple, tuple] = {}  # (source, target) -> the first feed-through connection between them
        for s, sc, e, ec in self.system.connections:
            if by_name[s].feeds_through(sc):
                deps[e].add(s)
                through.setdefault((s, e), (s, sc, e, ec))
        order: list[Slave] = []
        done: set[str] = set()
        while len(order) < len(self.slaves):
            ready = [s for s in self.slaves if s.name not in done and deps[s.name] <= done]
            if not ready and self.coupling is Coupling.JACOBI:  # each step reads the values of the previous one:
                # no order is needed but initialization's, which goes on in the system's order (as libcosim's)
                ready = [s for s in self.slaves if s.name not in done][:1]
            if not ready:
                raise SspError(_algebraic_loop(deps, done, through))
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

        def copy(a, i, b, j, m):  # output i of a -> input j of b, through m: (MAP or TABLE, index)
            if m is None:
                return (COPY, -1, b.in_at + j, a.out_at + i)
            return (m[0], m[1], b.in_at + j, a.out_at + i)

        def given(s):  # the input table's values of this step into the slave's inputs
            return [(INPUT, column, s.in_at + j, 0) for column, j in self._input_ops.get(s.name, ())]

        pre = []
        if gs:
            for s in order:
                if incoming[s.name] or s.name in self._input_ops:
                    pre += [copy(a, i, s, j, m) for a, i, j, m in incoming[s.name]] + given(s)
                    pre.append((SET, index[s.name], 0, 0))
                    if through[s.name] and s.n_out:
                        pre.append((GET, index[s.name], 0, 0))
        else:
            pre += [copy(*link) for link in links] + [op for s in self.slaves for op in given(s)]
            pre += [(SET, index[s.name], 0, 0) for s in self.slaves if s.n_in]
        read = {k for kind, k, _a, _b in pre if kind == GET}  # (a map's k indexes its maps or tables: no GET)
        post = [(STEP, k, 0, 0) for k in range(len(self.slaves))]
        post += [(GET, k, 0, 0) for k, s in enumerate(self.slaves) if k not in read and s.n_out]
        return pre, post

    def _loop(self, row, plan, start, step, n_steps, progress):
        """The fixed-step loop, in C or in Python; observers get a block every BLOCK_ROWS rows."""

        kernel = _kernel.load() if self.engine != "python" else None
        if kernel is None and self.engine == "c":
            raise CarcosimError(f"engine 'c': {_kernel.unavailable()}")
        self.engine_used = "c" if kernel is not None else "python"
        # the rows go straight into the array an observer keeps (MemoryObserver.reserve), a block of it at a time;
        # without one, into a block of their own that the observers copy
        keep = self._keep  # fewer columns recorded: the observers get a copy of those of each block
        keeper = next((obs for obs in self.observers if hasattr(obs, "reserve")), None) if keep is None else None
        store = keeper.reserve(n_steps + 1, len(row)) if keeper is not None else None
        at = 0  # the store's row the block starts at
        block = store[:BLOCK_ROWS] if store is not None else np.zeros((BLOCK_ROWS, len(row)))
        k = 0  # rows in the block
        run_chunk = self._chunk_c(kernel, row, plan, start, step, n_steps) if kernel is not None else \
            self._chunk_python(row, plan, start, step, n_steps)
        observers = self.observers
        clock = _time.perf_counter
        t_begin = clock()
        n = 0
        interrupt = self._held()  # held by run(): a signal is delivered between chunks
        try:
            while n <= n_steps:
                n_to = min(n + _CHUNK, n_steps + 1, n + len(block) - k)
                k = run_chunk(block, k, n, n_to)  # raises on failure, the rows so far in the block
                self.steps_done = min(n_to, n_steps)
                if progress is not None:
                    progress(self.steps_done - min(n, n_steps))
                n = n_to
                if k == len(block):
                    kept = block if keep is None else block[:, keep]
                    for obs in observers:
                        obs.record(kept)
                    k = 0
                    if store is not None:
                        at += len(block)
                        block = store[at:at + BLOCK_ROWS]
                interrupt.deliver()  # a Ctrl-C during the chunk: KeyboardInterrupt here, not in an FMU
        finally:
            self.loop_time = clock() - t_begin
            if self._failed_rows is not None:
                k, self._failed_rows = self._failed_rows, None
            if k:
                kept = block[:k] if keep is None else block[:k, keep]
                for obs in observers:
                    obs.record(kept)
            if self.timed:
                self.call_times = {(s.name, c): (s.call_time[c], s.call_count[c]) for s in self.slaves
                                   for c in s.calls}
                for (kind, i, _a, _b), seconds, count in zip(plan[0] + plan[1], *self._op_times, strict=False):
                    if kind not in VALUES:
                        key = (self.slaves[i].name, self.slaves[i].calls[kind - 1])
                        t, c = self.call_times[key]
                        self.call_times[key] = (t + seconds, c + count)

    def _chunk_python(self, row, plan, start, step, n_steps):
        """Steps n .. n_to - 1 of the plan in Python: ``run(block, k, n, n_to)`` -> rows in the block."""
        memmove = ctypes.memmove
        rowbytes = ctypes.sizeof(row)
        src = ctypes.addressof(row)
        slaves = self.slaves
        # the operations as (kind, slave, a, b) with the Slave object (a map's (k, c) in its place); the reads
        # after the step are at t + h
        maps = self.maps

        def operand(kind, i):
            if kind == MAP:
                return maps[i]
            if kind == TABLE:
                return self._table(i)
            if kind == INPUT:
                return self._input_values[:, i]
            return slaves[i] if i >= 0 else None

        pre: list[tuple[int, Any, int, int]] = [(kind, operand(kind, i), a, b) for kind, i, a, b in plan[0]]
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
                        elif kind == MAP:
                            row[a] = row[b] * s[0] + s[1]
                        elif kind == TABLE:
                            row[a] = s.get(row[b], row[b])
                        elif kind == INPUT:
                            row[a] = s[n]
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
                           s.n_in, s.n_out, s.in_at, s.out_at, s.fmi_version, *s.typed_functions, *s.in_split,
                           *s.out_split, ctypes.addressof(s.scratch)) for s in slaves])
        pre, post = ((_kernel.COp * max(1, len(ops)))(*[_kernel.COp(*op) for op in ops]) for ops in plan)
        n_pre, n_post = len(plan[0]), len(plan[1])
        ops = plan[0] + plan[1]
        maps = (ctypes.c_double * max(2, 2 * len(self.maps)))(*[x for k_c in self.maps for x in k_c])
        tables = (ctypes.c_double * max(1, len(self.tables)))(*self.tables)
        timers: tuple[int | None, int | None] = (None, None)
        if self.timed:
            op_time, op_count = (ctypes.c_double * len(ops))(), (ctypes.c_int64 * len(ops))()
            self._op_times = (op_time, op_count)
            timers = (ctypes.addressof(op_time), ctypes.addressof(op_count))
        # an FMU running Python takes the Python lock at every call: keep it across the chunk, unless some FMU
        # is compiled code that may run long without it
        self.holds_python_lock = all(s.runs_python for s in slaves)
        fn = kernel.hold if self.holds_python_lock else kernel.release
        res = _kernel.CResult()
        width = len(row)
        values = self._input_values
        n_inputs = values.shape[1] if self._input_ops else 0  # (its rows: one per step, checked by _run)
        _kernel.check_plan(c_slaves, ops, width, len(self.maps), self.tables, n_inputs)
        args = _kernel.CRun(ctypes.addressof(c_slaves), len(slaves), ctypes.addressof(pre), n_pre,
                            ctypes.addressof(post), n_post, ctypes.addressof(row), width, None, 0, start, step,
                            n_steps, *timers, ctypes.addressof(maps), ctypes.addressof(tables),
                            values.ctypes.data if n_inputs else None, n_inputs)
        args._arrays = (c_slaves, pre, post, row, maps, tables, values)  # what args points into, alive with it

        def run(block, k, n, n_to):
            args.block = block.ctypes.data + 8 * k * width
            args.block_rows = block.shape[0] - k
            failed = fn(ctypes.byref(args), n, n_to, ctypes.byref(res))
            if failed and res.status == -2:  # the callers keep n_to - n within the block: a defect if not
                raise AssertionError(f"step kernel: steps [{n}, {n_to}) do not fit the block of {args.block_rows}")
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
                try:
                    _finish(self.observers, complete)
                finally:
                    for s in self.slaves:
                        s.close()
                    self._interrupt = None
        return self

    def _run(self, parameters, start, step, n_steps, stop, progress):
        """:meth:`run` under its signal hold: load, bind, initialize, then the step loop."""
        self._load(parameters)
        row, columns, links = self._bind()
        if self._input_ops and self._input_values.shape[0] != n_steps + 1:  # the loop reads a row at each step
            raise ValueError(f"input table: {self._input_values.shape[0]} values for {n_steps + 1} steps")
        order = self._order()
        incoming = {s.name: [(a, i, j, m) for a, i, b, j, m in links if b is s] for s in self.slaves}
        self._initialize(order, incoming, start, stop)
        columns = self._recorded(columns)
        for obs in self.observers:
            obs.start(columns)
        self._loop(row, self._plan(order, links, incoming), start, step, n_steps, progress)
        self.fmi_calls_ok = True

    def _recorded(self, columns: list) -> list:
        """The columns the observers get (time, then :attr:`record` in the row's order), their indices kept in
        ``_keep``; :attr:`units` narrowed to them. A name the row does not hold is refused, naming it."""
        if self.record is None:
            return columns
        unknown = [c for c in self.record if c not in columns]
        if unknown:
            raise OverrideError(f"record: the system has no recorded column {unknown[0]!r}; it records "
                                f"{', '.join(columns[1:])}")
        chosen = set(self.record)
        self._keep = [0] + [i for i, c in enumerate(columns) if i and c in chosen]
        kept = [columns[i] for i in self._keep]
        self.units = {c: self.units[c] for c in kept}
        return kept
