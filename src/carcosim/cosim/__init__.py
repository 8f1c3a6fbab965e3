"""Co-simulation: carcosim's fmpy-driven master algorithm over the slaves of an SSP system, at a fixed rate.

Vocabulary after libcosim: an :class:`Execution` (how a run goes, in its module's docstring: clock, initialization,
couplings, the plan and its two engines, errors) holds :class:`Slave` objects and reports each communication point
to its observers. Modules: :mod:`~carcosim.cosim.slave` (one FMU instance), :mod:`~carcosim.cosim.observers`
(where rows go), :mod:`~carcosim.cosim.execution` (load, bind, initialize, step, close),
:mod:`~carcosim.cosim.kernel` (the C step loop), :mod:`~carcosim.cosim.run` (settings, result,
:func:`run_scenario`).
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
