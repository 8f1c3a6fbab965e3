"""The main job, ``carcosim demo``, as a library call: the paper's scenarios end to end, with plots, the study, an
optional sweep and the report.

:func:`run_demo` co-simulates the five built-in scenarios of the paper (each with its monolithic reference computed
meanwhile, its checks and figures), compares v_c alone against ISMC, runs the study on the native FMUs, an
optional sweep, and writes report.md and report.html. It says what it does through ``say`` (one line a step);
the command line maps its arguments to this call and prints.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

__all__ = ["DEMO_SCENARIOS", "DemoResult", "run_demo", "study_lines"]

# the built-in scenarios the demo co-simulates, in the order of the report; compared pairwise (v_c alone, ISMC)
DEMO_SCENARIOS = ("paper-vc", "paper-ismc", "nominal", "matched-vc", "matched-ismc")


@dataclass
class DemoResult:
    """What :func:`run_demo` wrote: the run folders by scenario, whether every run's checks passed, the report's
    verdicts ``(claim, measured, verdict)``, and the report's two files."""

    runs: dict
    all_checks_passed: bool
    verdicts: list
    report_md: Path
    report_html: Path


def run_demo(out, ssp, native_ssp, sweep_spec=None, run_sweep_folder: Callable | None = None, progress=False,
             say: Callable[[str], None] = print) -> DemoResult:
    """Run the demo into ``out``.

    Parameters
    ----------
    out : path
        The output folder (one folder per scenario, ``study/``, the comparisons, the report).
    ssp : path
        The .ssp the scenarios run on.
    native_ssp : path
        The native FMUs' .ssp, which the study's many runs go through.
    sweep_spec : SweepSpec, optional
        A sweep to run into ``out/sweep-NAME/`` and summarize in the report.
    run_sweep_folder : callable, optional
        ``run_sweep_folder(spec, ssp, folder)`` -> SweepResult: how the sweep runs (the CLI passes its own, which
        says where it runs); default :func:`carcosim.sweep.run_sweep` with one worker.
    progress : bool, optional
        Progress bars for the runs and the study.
    say : callable, optional
        Receives one line for each step done (default: print).

    Returns
    -------
    DemoResult
        The folders, the checks' verdict and the report.
    """
    from .analysis import compare_runs, evaluate_run, plot_dir, write_report
    from .analysis.study import run_study
    from .cosim import RunSettings, run_scenario
    from .io.lock import output_lock
    from .reference import BackgroundReference
    from .scenarios import BUILTIN

    out = Path(out)
    runs, all_ok = {}, True
    with _Figures() as figures:  # drawn in a process of their own while the runs go on, where a core is free
        for name in DEMO_SCENARIOS:
            folder = out / name
            with output_lock(folder), BackgroundReference(BUILTIN[name]) as reference:  # the reference, meanwhile
                res = run_scenario(BUILTIN[name], ssp, folder, RunSettings(progress=progress))
                ok = all(c["pass"] for c in evaluate_run(folder, BUILTIN[name], fmi_calls_ok=res.fmi_calls_ok,
                                                         columns=res.columns, reference=reference.result()))
            figures.draw(plot_dir, folder, title=name)
            all_ok &= ok
            runs[name] = folder
            say(f"carcosim: {name}: {res.wall_time:.1f} s, checks {'pass' if ok else 'FAIL'}, files in {folder}/")
        sweep = None
        if sweep_spec is not None:
            folder = out / f"sweep-{sweep_spec.name}"
            if run_sweep_folder is None:
                from .sweep import run_sweep

                result = run_sweep(sweep_spec, ssp, folder, workers=1, progress=progress)
            else:
                result = run_sweep_folder(sweep_spec, ssp, folder)
            sweep = (folder, result.summary)
        comparisons = []
        for what in ("paper", "matched"):
            comparisons.append(out / f"compare-{what}.png")
            figures.draw(compare_runs, comparisons[-1], {"v_c alone": runs[f"{what}-vc"],
                                                         "ISMC": runs[f"{what}-ismc"]},
                         f"{what}: v_c alone against ISMC, with the reference")
        say(f"carcosim: study: each disturbance channel and the boundary layer, on {native_ssp}")
        study = run_study(native_ssp, out / "study", progress=progress)
        figures.wait()  # every figure written before the report names them
    for line in study_lines(study, out / "study"):
        say(line)
    md, html_path, rows = write_report(out, runs, sweep=sweep, study=(out / "study", study), comparisons=comparisons)
    for claim, _measured, verdict in rows:
        say(f"  {verdict:>15}  {claim}")
    say(f"carcosim: wrote {md} and {html_path}")
    return DemoResult(runs, all_ok, rows, md, html_path)


class _Figures:
    """Where the demo's figures are drawn: in one spawned process of their own while the runs and the study go on
    (drawing them took 27 of the demo's 44 s here, one after another in its own process), or in this process on a
    machine with one core. A figure that fails raises here (:meth:`wait`)."""

    def __init__(self):
        from .sweep.executors import SpawnedPool, spare_core

        self.pool = SpawnedPool(1) if spare_core(1) else None
        self.futures: list = []

    def __enter__(self) -> "_Figures":
        if self.pool is not None:
            self.pool.__enter__()
        return self

    def draw(self, fn, *args, **kwargs) -> None:
        """``fn(*args, **kwargs)``, a figure function of :mod:`carcosim.analysis`, now or in the drawing process."""
        if self.pool is None:
            fn(*args, **kwargs)
        else:
            self.futures.append(self.pool.submit(fn, *args, **kwargs))

    def wait(self) -> None:
        """Every figure drawn (the first failure raised; a drawing process that died is a CarcosimError)."""
        from concurrent.futures.process import BrokenProcessPool

        from .errors import CarcosimError

        for future in self.futures:
            try:
                future.result()
            except BrokenProcessPool:
                raise CarcosimError("the process drawing the demo's figures died (killed, or out of memory)") from None
        self.futures.clear()

    def __exit__(self, *exc) -> None:
        if self.pool is not None:
            self.pool.__exit__(*exc)


def study_lines(result: dict, out: Path) -> list:
    """The lines that say what a study found and wrote (``carcosim study`` and the demo print them).

    Parameters
    ----------
    result : dict
        :func:`~carcosim.analysis.study.run_study`'s result.
    out : path
        Its folder.

    Returns
    -------
    list of str
        The lines.
    """
    lines = [f"  {'holds' if holds else 'FAILS':>5}  prediction {name}: {statement}: {measured}"
             for name, statement, measured, holds in result["predictions"] + result.get("endpoint_predictions", [])]
    if result["width"] is not None:
        knees = ", ".join(f"{p} {b:g}" for p, b in result.get("knees", {}).items())
        lines.append(f"  boundary layer recommended by the declared rule (the narrower knee; knees: {knees}): "
                     f"{result['width']:g} 1/m")
    lines += [f"  {'met' if met else 'MISSED':>6}  target: {target}: {measured}"
              for target, measured, met in result.get("targets", [])]
    lines.append(f"carcosim: wrote {out / 'study.json'}, channels.csv, boundary_layer.csv, held.csv, ends.csv, "
                 "channels.png, boundary_layer.png, held.png, ends.png")
    return lines
