"""Robustness sweeps: Monte Carlo and grid studies of the FMUs, on local processes or a Dask cluster, resumable.

A sweep specification (TOML)::

    name = "paper-robustness"       # optional (default: the file's stem)
    base = "paper-ismc"             # a built-in scenario or a scenario file
    samples = 200                   # random draws (per grid point, if there are grids)
    seed = 2026
    step = 0.001                    # optional, s
    stop = 20.0                     # optional, s
    coupling = "gauss-seidel"       # optional

    [vary]                          # INSTANCE.PARAM = one distribution
    "plant.ph1" = { uniform = [0.0, 6.283185307179586] }
    "plant.a1" = { normal = [1.5, 0.3] }          # mean, standard deviation
    "plant.L" = { grid = [0.9, 1.0, 1.1] }        # every value (a product over all grids)

    [modes.vc]                      # optional: controller modes compared on the same samples
    "controller.ismc" = false
    [modes.ismc]
    "controller.ismc" = true

Realization ``r`` draws its values from ``numpy.random.default_rng([seed, r])``, in the order of ``[vary]``, so a
run's values depend on the spec and r only: never on the executor, the worker count or the order of completion.
Each run is a full co-simulation of the FMUs by carcosim's master (results kept in memory), then the metrics and
checks of ``carcosim run``. One row per run in ``DIR/runs.csv``; a run that fails (a sampled value outside the
FMU's domain, a failed FMU call) is a row with ``status = failed`` and its message.

Rows are appended as runs finish (one ``write`` of a whole line each); a re-run into the same folder skips the
runs already there, drops a torn last line, and refuses a folder holding a different sweep. When every run is
done, runs.csv is rewritten in run order (atomically), and the summary (``summary.md``, ``summary.json``,
``boxplots.png``, ``scatter.png``) is written next to it. Every column except the run's times (``wall_time_s``,
its whole time in its worker, and ``step_loop_s``, its co-simulation's step loop) is identical whatever the
executor. A runs.csv written before ``step_loop_s`` existed is resumed in its own columns.
"""

from __future__ import annotations

from .driver import SweepResult, run_sweep
from .runlog import RowLog, read_rows
from .runs import columns_of, run_one
from .sampling import Run, plan_runs, sample_values
from .spec import RUNS_FILE, SweepSpec, load_spec
from .summary import summarize

__all__ = ["SweepSpec", "Run", "RowLog", "SweepResult", "load_spec", "plan_runs", "sample_values", "run_one",
           "columns_of", "run_sweep", "read_rows", "summarize", "RUNS_FILE"]
