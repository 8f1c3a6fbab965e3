"""Co-simulation: carcosim's fmpy-driven master algorithm over the slaves of an SSP system, at a fixed rate.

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
  fmi2GetReal, fmi2DoStep), which the C step kernel (:mod:`carcosim.cosim.kernel`, an optional extension built at
  install) runs for chunks of :data:`_CHUNK` steps, calling the FMUs' function pointers directly; without the
  kernel (or with ``engine="python"``) a Python loop runs the same plan, to the same bits. The kernel keeps the
  Python lock across a chunk when every FMU runs Python (pythonfmu's do, and take the lock at every call), and
  releases it otherwise. Recording a communication point is one copy of the row into a block that observers
  receive every :data:`BLOCK_ROWS` rows. With ``timed=True`` every FMI call of the step loop is timed, per
  slave and per call.
- Any FMI status above warning, and any non-finite output, raises :class:`SimulationError` naming the instance,
  the call and the communication point of the values (a doStep: its start), with the FMU's log; the rows before
  it reach the observers. The FMUs are always terminated and freed; each .fmu is extracted once per process.

Modules: :mod:`~carcosim.cosim.slave` (one FMU instance), :mod:`~carcosim.cosim.observers` (where rows go),
:mod:`~carcosim.cosim.execution` (load, bind, initialize, step, close), :mod:`~carcosim.cosim.kernel` (the C step
loop), :mod:`~carcosim.cosim.run` (settings, result, :func:`run_scenario`).
"""

from ..options import Coupling, Engine
from .execution import Execution
from .observers import CsvObserver, MemoryObserver, Observer
from .run import RunResult, RunSettings, run_scenario
from .slave import Slave

__all__ = ["Coupling", "Engine", "Execution", "CsvObserver", "MemoryObserver", "Observer", "RunResult", "RunSettings",
           "Slave", "run_scenario", "COUPLINGS", "ENGINES"]

COUPLINGS = tuple(Coupling)
ENGINES = tuple(Engine)
