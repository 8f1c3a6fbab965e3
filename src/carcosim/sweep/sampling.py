"""The runs of a sweep: realization r draws from ``numpy.random.default_rng([seed, r])``, grids and modes."""

from __future__ import annotations

from dataclasses import dataclass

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
    grid = spec.grid_point(r // spec.samples)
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
        Draw each run's values (about 60 us a realization). False: the runs with empty ``values``.

    Returns
    -------
    list of Run
    """
    return runs_to_do(spec, (), sampled)


def run_names(spec: SweepSpec) -> list:
    """The name of every run of the sweep, in run order, as :func:`plan_runs` names them (no Run made: a resume of
    100 000 runs needs the names only)."""
    width = _width(spec)
    modes = [mode for mode, _ov in spec.modes]
    return [f"{str(r).zfill(width)}-{mode}" for r in range(spec.realizations) for mode in modes]


def runs_to_do(spec: SweepSpec, done, sampled: bool = True) -> list:
    """The runs of the sweep whose names are not in ``done``, in run order, their values drawn (once per
    realization, as :func:`plan_runs` draws them) unless ``sampled`` is false."""
    runs = []
    width = _width(spec)
    for r in range(spec.realizations):
        values, number = None, str(r).zfill(width)  # r >= 0: as f"{r:0{width}d}"
        for mode, ov in spec.modes:
            name = f"{number}-{mode}"
            if name in done:
                continue
            if values is None:
                values = sample_values(spec, r) if sampled else ()
            runs.append(Run(name, r, mode, values, ov, r % spec.reference_every == 0))
    return runs


def _width(spec: SweepSpec) -> int:
    return max(4, len(str(spec.realizations - 1)))
