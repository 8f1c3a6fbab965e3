"""The runs of a sweep: realization r draws from ``numpy.random.default_rng([seed, r])``, grids and modes."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .spec import SweepSpec


@dataclass(frozen=True)
class Run:
    """One co-simulation of a sweep: realization ``r`` in ``mode``, with the sampled ``values``."""

    run: str
    realization: int
    mode: str
    values: tuple  # ((INSTANCE.PARAM, value), ...) in [vary] order
    mode_overrides: tuple
    reference: bool = True  # check it against the monolithic reference (every reference_every-th realization)


def sample_values(spec: SweepSpec, r: int) -> tuple:
    """The varied values of realization ``r``: deterministic in (spec, r)."""

    rng = np.random.default_rng([spec.seed, r])
    grid = spec.grid_points[r // spec.samples]
    out = []
    for v in spec.varied:
        if v.kind == "grid":
            out.append((v.name, grid[v.name]))
        elif v.kind == "uniform":
            out.append((v.name, float(rng.uniform(v.args[0], v.args[1]))))
        else:
            out.append((v.name, float(rng.normal(v.args[0], v.args[1]))))
    return tuple(out)


def plan_runs(spec: SweepSpec, sampled: bool = True) -> list:
    """Every run of the sweep, in run order (realization, then mode in spec order).

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    sampled : bool, optional
        Draw each run's values (about 60 us a realization). False: the runs with empty ``values``, for a resume
        that samples only the runs still to do (:func:`with_values`).

    Returns
    -------
    list of Run
    """
    runs = []
    width = max(4, len(str(spec.realizations - 1)))
    for r in range(spec.realizations):
        values = sample_values(spec, r) if sampled else ()
        for mode, ov in spec.modes:
            runs.append(Run(f"{r:0{width}d}-{mode}", r, mode, values, ov, r % spec.reference_every == 0))
    return runs


def with_values(spec: SweepSpec, runs: list) -> list:
    """``runs`` with their values drawn (once per realization), as :func:`plan_runs` would have drawn them."""
    drawn: dict = {}
    out = []
    for run in runs:
        if run.realization not in drawn:
            drawn[run.realization] = sample_values(spec, run.realization)
        out.append(replace(run, values=drawn[run.realization]))
    return out
