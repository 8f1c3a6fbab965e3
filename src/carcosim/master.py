"""The fmpy-driven master algorithm: an execution over the slaves of an SSP system, stepped at a fixed rate.

Vocabulary after libcosim: an :class:`Execution` holds :class:`Slave` objects (one FMU instance each, loaded and
instantiated with fmpy) and the connections between their variables, and reports each communication point to
its observers (:class:`CsvObserver` streams every connector to results.csv as it is computed).

- The clock is ``t_n = t0 + n h`` (integer step count, never ``t += h``).
- Initialization: the outputs are propagated to the connected inputs in dependency order (direct feed-through read
  from each FMU's ModelStructure), so every FMU leaves initialization with consistent inputs.
- Coupling ``gauss-seidel`` (default): at each ``t_n`` the slaves are visited in dependency order, each one's
  inputs set from the outputs just computed; the feed-through controller is evaluated before the plant, giving the
  zero-delay sampled-data loop. ``jacobi``: every slave gets the values exchanged after the previous step (what
  libcosim and ecos do): a one-step delay through the controller's measurement.
- Value references are resolved by name; get/set are batched per FMU through fmpy's raw functions with
  preallocated arrays. Any FMI status above warning raises :class:`SimulationError` naming the instance, the
  call and the time, with the FMU's log. The FMUs are always terminated and freed.
"""

from __future__ import annotations

import ctypes
import math
import shutil
import time as _time
from dataclasses import dataclass
from pathlib import Path

from .errors import CarcosimError, OverrideError, SimulationError, SspError

__all__ = ["RunSettings", "Slave", "Execution", "CsvObserver", "run_scenario", "COUPLINGS"]

COUPLINGS = ("gauss-seidel", "jacobi")


@dataclass(frozen=True)
class RunSettings:
    """How to run: coupling, step and stop time (None: the scenario's), progress bar."""

    coupling: str = "gauss-seidel"
    step: float | None = None
    stop: float | None = None
    progress: bool = False

    def __post_init__(self):
        if self.coupling not in COUPLINGS:
            raise CarcosimError(f"unknown coupling {self.coupling!r}: expected one of {', '.join(COUPLINGS)}")


class Slave:
    """One FMU instance of an execution, driven through fmpy's raw FMI 2.0 functions."""

    def __init__(self, name: str, fmu_path: Path):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
        from fmpy.fmi1 import calloc, free

        self.name = name
        self.log = []
        self.time = 0.0
        try:
            self.md = read_model_description(str(fmu_path))
        except Exception as e:
            raise SspError(f"component {name!r}: cannot read the FMU {fmu_path.name}: {e}") from None
        if self.md.coSimulation is None:
            raise SspError(f"component {name!r}: {fmu_path.name} is not a co-simulation FMU")
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.unzipdir = extract(str(fmu_path))
        self._instantiated = False
        self._initialized = False
        self._fatal = False

        def logger(_component, _instance, status, category, message):
            label = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"][status] if 0 <= status <= 5 else "?"
            self.log.append(f"[{label}] {message.decode('utf-8', 'replace')}")

        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(self._callbacks))
        except Exception:  # formatting of printf-style messages is a convenience
            pass
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        f = self.fmu._functions
        self._set_real, self._get_real, self._do_step = f["fmi2SetReal"], f["fmi2GetReal"], f["fmi2DoStep"]

    # -- checked calls ------------------------------------------------------------------------------------------
    def _fail(self, call, detail="", status=None):
        if status == 4:  # fmi2Fatal: the FMU may no longer be called, not even to free it
            self._fatal = True
        raise SimulationError(self.name, call, self.time, detail, self.log)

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
        reals, ints, bools = ([], []), ([], []), ([], [])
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
    def bind(self, inputs, outputs):
        """Prepare batched access to the Real inputs and outputs that the execution exchanges and records."""
        from fmpy.fmi2 import fmi2Real, fmi2ValueReference

        self.in_names, self.out_names = list(inputs), list(outputs)
        self.n_in, self.n_out = len(self.in_names), len(self.out_names)
        self.in_vr = (fmi2ValueReference * max(1, self.n_in))(*[self.vr(n) for n in self.in_names])
        self.out_vr = (fmi2ValueReference * max(1, self.n_out))(*[self.vr(n) for n in self.out_names])
        self.in_val = (fmi2Real * max(1, self.n_in))()
        self.out_val = (fmi2Real * max(1, self.n_out))()
        self.component = self.fmu.component

    def push(self):
        if self.n_in:
            status = self._set_real(self.component, self.in_vr, self.n_in, self.in_val)
            if status > 1:
                self._fail("fmi2SetReal", f"status {status}", status)

    def pull(self):
        if self.n_out:
            status = self._get_real(self.component, self.out_vr, self.n_out, self.out_val)
            if status > 1:
                self._fail("fmi2GetReal", f"status {status}", status)
            for i in range(self.n_out):
                if not math.isfinite(self.out_val[i]):
                    self._fail("fmi2GetReal", f"output {self.out_names[i]} = {self.out_val[i]!r} is not finite")

    def step(self, t: float, h: float):
        self.time = t
        status = self._do_step(self.component, t, h, 1)
        if status > 1:
            self._fail("fmi2DoStep", f"status {status} over [{t!r}, {t + h!r}]", status)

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
        shutil.rmtree(self.unzipdir, ignore_errors=True)


class CsvObserver:
    """Streams every recorded variable to ``DIR/results.csv`` (partial while running, incomplete on failure)."""

    def __init__(self, out_dir):
        self.out_dir = out_dir
        self.writer = None

    def start(self, columns):
        from .results import ResultWriter

        self.writer = ResultWriter(self.out_dir, columns=columns)

    def record(self, row):
        self.writer.write(row)

    def finish(self, complete: bool):
        if self.writer is not None:
            self.path = self.writer.close(complete)


class Execution:
    """Slaves of an SSP system, their connections and a fixed-step loop with the chosen coupling."""

    def __init__(self, system, coupling="gauss-seidel"):
        self.system = system
        self.coupling = coupling
        self.slaves = []
        self.observers = []
        self.fmi_calls_ok = False
        self.steps_done = 0
        self.time_in_fmus = 0.0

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

    def run(self, parameters: dict, start: float, step: float, n_steps: int, progress=None):
        """Instantiate, initialize and step every slave ``n_steps`` times; observers see each ``t_n``."""
        system = self.system
        stop = start + n_steps * step
        complete = False
        try:
            for comp in system.components:
                self.slaves.append(Slave(comp.name, comp.fmu))
            by_name = {s.name: s for s in self.slaves}
            for name in parameters:
                if name not in by_name:
                    raise OverrideError(f"unknown instance {name!r}: the system has {', '.join(by_name)}")
            for s in self.slaves:
                s.instantiate()
                comp = system.component(s.name)
                s.set_parameters({**comp.parameters, **parameters.get(s.name, {})})
            # connections as (source slave, source index, target slave, target index)
            recorded = {c.name: ([n for n, k, _ in c.connectors if k == "input"],
                                 [n for n, k, _ in c.connectors if k == "output"]) for c in system.components}
            for s in self.slaves:
                s.bind(*recorded[s.name])
            links = []
            for src, sc, dst, dc in system.connections:
                a, b = by_name[src], by_name[dst]
                links.append((a, a.out_names.index(sc), b, b.in_names.index(dc)))
            order = self._order()
            incoming = {s.name: [(a, i, j) for a, i, b, j in links if b is s] for s in self.slaves}
            columns = ["time"]
            for s in self.slaves:
                for n in recorded[s.name][1]:
                    columns.append(f"{s.name}.{n}")
                for n in recorded[s.name][0]:
                    columns.append(f"{s.name}.{n}")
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
            for obs in self.observers:
                obs.start(columns)
            gs = self.coupling == "gauss-seidel"
            through = {s.name: s.feedthrough() for s in self.slaves}
            # after a step: in Gauss-Seidel a feed-through slave is read again once its new inputs are set
            after_step = [s for s in self.slaves if not (gs and through[s.name] and incoming[s.name])]
            rec = [(s.out_val, s.n_out, s.in_val, s.n_in) for s in self.slaves]
            clock = _time.perf_counter
            fmu_time = 0.0
            for n in range(n_steps + 1):
                t = start + n * step
                c0 = clock()
                if gs:
                    for s in order:
                        inc = incoming[s.name]
                        if inc:
                            iv = s.in_val
                            for a, i, j in inc:
                                iv[j] = a.out_val[i]
                            s.push()
                            if through[s.name]:
                                s.pull()
                else:
                    for a, i, b, j in links:  # all from the snapshot exchanged after the previous step
                        b.in_val[j] = a.out_val[i]
                    for s in self.slaves:
                        s.push()
                c1 = clock()
                row = [t]
                for ov, no, iv, ni in rec:
                    row.extend(ov[:no])
                    row.extend(iv[:ni])
                for obs in self.observers:
                    obs.record(row)
                if n == n_steps:
                    break
                c2 = clock()
                for s in self.slaves:
                    s.step(t, step)
                for s in after_step:
                    s.pull()
                fmu_time += (c1 - c0) + (clock() - c2)
                self.steps_done = n + 1
                if progress is not None and (n + 1) % 500 == 0:
                    progress(500)
            self.time_in_fmus = fmu_time
            self.fmi_calls_ok = True
            complete = True
        finally:
            for obs in self.observers:
                obs.finish(complete)
            for s in self.slaves:
                s.close()
        return self


@dataclass
class RunResult:
    scenario: object
    settings: RunSettings
    results_path: Path
    wall_time: float
    time_in_fmus: float
    steps: int
    fmi_calls_ok: bool


def run_scenario(scenario, ssp_path, out_dir, settings: RunSettings = RunSettings()) -> RunResult:
    """Run ``scenario`` on the FMUs of ``ssp_path`` with carcosim's master; write ``out_dir/results.csv``.

    The scenario's full parameter set (user overrides included) is applied on top of the SSP's bindings.
    """
    from .ssp import read_system

    sc = scenario.with_settings(step=settings.step, stop=settings.stop)
    system = read_system(ssp_path)
    try:
        ex = Execution(system, settings.coupling)
        ex.add_observer(CsvObserver(out_dir))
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
    return RunResult(sc, settings, Path(out_dir) / "results.csv", wall, ex.time_in_fmus, ex.steps_done,
                     ex.fmi_calls_ok)
