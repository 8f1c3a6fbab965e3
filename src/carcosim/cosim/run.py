"""One run of a scenario through an .ssp: :class:`RunSettings` in, :class:`RunResult` out (:func:`run_scenario`)."""

from __future__ import annotations

import time as _time
from dataclasses import dataclass
from pathlib import Path

from ..core.records import Record, record
from ..errors import CarcosimError, Diverged, SimulationError
from ..io.results import clear_run_files, mark_run_failed, write_run_record
from ..interrupts import abandoned_with
from ..io.lock import output_lock
from ..options import Coupling, Engine, choice
from ..ssp import System, read_system
from .execution import Execution
from .inputs import sample_inputs
from .observers import CsvObserver, MemoryObserver

__all__ = ["RunSettings", "RunResult", "run_scenario"]


@record(frozen=True, repr=False, eq=False)
class RunSettings(Record):
    """How to run: coupling, step and stop time (None: the scenario's), progress bar."""

    coupling: Coupling = Coupling.GAUSS_SEIDEL
    step: float | None = None
    stop: float | None = None
    progress: bool = False
    timed: bool = False  # time every FMI call of the step loop (RunResult.call_times)
    engine: Engine = Engine.AUTO  # the step loop in C ("c", the default when built) or in Python ("python")
    record: tuple | None = None  # the INSTANCE.VARIABLE columns recorded besides time (None: every one)

    def __post_init__(self):
        object.__setattr__(self, "coupling", choice(Coupling, self.coupling, "coupling"))
        object.__setattr__(self, "engine", choice(Engine, self.engine, "engine"))


@dataclass
class RunResult:
    """What a run did: its columns, where its results file is (if it wrote one) and how long it took.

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

    The scenario's full parameter set (user overrides included) is applied on top of the SSP's bindings.

    Parameters
    ----------
    scenario : Scenario
        Parameters of both FMUs, step and stop (``settings`` may replace the step and the stop).
    ssp_path : path or System
        The .ssp whose FMUs and connections are run, or a :class:`~carcosim.ssp.System` already read (a sweep's
        worker reads its .ssp once; the caller then closes it).
    out_dir : path, optional
        Write ``results.csv`` (``results.incomplete.csv`` if the run fails or is interrupted) and ``run.json``
        there. The rows are kept in memory as well (``RunResult.columns``).
    settings : RunSettings, optional
        Coupling, engine, step, stop, progress bar, timing.

    Returns
    -------
    RunResult
        Where the results are, the wall and step-loop times, the steps done, the engine that ran.

    Raises
    ------
    SimulationError
        A failed FMI call or a non-finite output, naming the instance, the call and the time (the rows computed so
        far are kept).
    """
    if out_dir is None:
        return _run(scenario, ssp_path, None, settings)
    with output_lock(out_dir):  # one writer per folder: a second command refuses at once
        return _run(scenario, ssp_path, out_dir, settings)


def _sampled_inputs(sc) -> dict:
    """``{(instance, input): values at each step}`` of the scenario's input table (a run of any system that has
    one), each column sampled once per kind of input it drives (:func:`~carcosim.cosim.inputs.sample_inputs`)."""
    table = getattr(sc, "input_table", None)
    if table is None:
        return {}
    sampled = sample_inputs(table, [(column, kind) for column, _i, _v, kind in sc.input_targets], sc.start, sc.step,
                            sc.n_steps)
    return {(inst, variable): sampled[column, kind] for column, inst, variable, kind in sc.input_targets}


def _run(scenario, ssp_path, out_dir, settings: RunSettings) -> RunResult:
    sc = scenario.with_settings(step=settings.step, stop=settings.stop)
    owned = not isinstance(ssp_path, System)
    system = read_system(ssp_path) if owned else ssp_path
    if out_dir is not None:  # the folder holds this run only: an earlier run's files go first
        clear_run_files(out_dir)
    ex = None

    def abandoned(reason):  # the process ended from under the run (an FMU's exit()): the folder says so (the time
        # is unknown: the step loop's count lags, a chunk at a time, in the C kernel)
        if out_dir is not None and Path(out_dir).is_dir():
            write_run_record(out_dir, sc, settings.coupling, False)
            mark_run_failed(out_dir, reason)

    abandon = abandoned_with(abandoned).__enter__()
    try:
        ex = Execution(system, settings.coupling, timed=settings.timed, engine=settings.engine,
                       record=settings.record, inputs=_sampled_inputs(sc))
        observer = MemoryObserver()  # the columns, also when results.csv is written: the analysis reads no file back
        if out_dir is not None:
            ex.add_observer(CsvObserver(out_dir))
        ex.add_observer(observer)
        bar = None
        if settings.progress:
            from tqdm import tqdm  # lazy: start-up time

            bar = tqdm(total=sc.n_steps, unit="step", desc=f"{sc.name} ({settings.coupling})", leave=False)
        t0 = _time.perf_counter()
        try:
            ex.run(sc.values(), sc.start, sc.step, sc.n_steps, progress=bar.update if bar else None)
        finally:
            if bar is not None:
                bar.close()
        wall = _time.perf_counter() - t0
    except (CarcosimError, KeyboardInterrupt) as e:
        diverged = Diverged.of(e) if isinstance(e, SimulationError) else None
        if out_dir is not None and Path(out_dir).is_dir():  # a failed run says so, why and when
            when = getattr(e, "time", None)
            if when is None and ex is not None:
                when = sc.start + ex.steps_done * sc.step
            reason = str(diverged or e) or ("interrupted" if isinstance(e, KeyboardInterrupt) else type(e).__name__)
            write_run_record(out_dir, sc, settings.coupling, False)
            mark_run_failed(out_dir, reason, when,
                            diverged=(diverged.time, diverged.reason) if diverged is not None else None)
        if diverged is not None:
            raise diverged from e
        raise
    finally:
        abandon.__exit__(None, None, None)
        if owned:
            system.close()
    if out_dir is not None:  # what 'carcosim check' needs to evaluate the folder again, however the run was made
        write_run_record(out_dir, sc, settings.coupling, ex.fmi_calls_ok,
                         units=ex.units if getattr(sc, "any_system", False) else None)
    return RunResult(sc, settings, Path(out_dir) / "results.csv" if out_dir is not None else None, wall,
                     ex.loop_time, ex.steps_done, ex.fmi_calls_ok, ex.call_times,
                     observer.columns(), ex.engine_used)
