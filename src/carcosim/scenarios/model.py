"""A scenario: the complete, validated description of one closed-loop run, and the FMUs' variable tables by
instance."""

from __future__ import annotations

import math
from dataclasses import field, replace

from ..core.records import Record, record
from ..core.params import (
    CONTROLLER_VARIABLES, PLANT_VARIABLES, ControllerParams, InvalidParameter, PlantParams,
    controller_params_to_values, plant_params_to_values,
)

__all__ = ["Scenario", "INSTANCES", "VARIABLE_TYPES", "MAX_STEPS", "check_clock"]

INSTANCES = ("controller", "plant")
VARIABLE_TYPES = {
    "plant": {n: t for n, t, *_ in PLANT_VARIABLES},
    "controller": {n: t for n, t, *_ in CONTROLLER_VARIABLES},
}


MAX_STEPS = 5_000_000  # communication points of one run (results.csv grows by about 300 bytes a step)


def check_clock(start: float, stop: float, step: float) -> int:
    """The number of steps of the run ``[start, stop]`` at ``step``: finite numbers, ``step > 0``, ``stop > start``,
    whole steps (``start + N step`` lands on ``stop`` to 1e-9 of a step beyond the clock's own rounding), at most
    :data:`MAX_STEPS`; else :class:`~carcosim.core.params.InvalidParameter` naming ``step`` or ``stop``.

    Parameters
    ----------
    start, stop, step : float
        The clock.

    Returns
    -------
    int
        The steps.

    Raises
    ------
    InvalidParameter
        Naming ``step``, ``stop`` or ``start``.
    """
    for name, v in (("step", step), ("stop", stop), ("start", start)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise InvalidParameter(name, v, "must be a finite number")
    if not step > 0.0:
        raise InvalidParameter("step", step, "must be > 0")
    if not stop > start:
        raise InvalidParameter("stop", stop, f"must be > the start time {start!r}")
    n = (stop - start) / step
    if not math.isfinite(n) or n > MAX_STEPS + 0.5:
        raise InvalidParameter("step", step, f"gives more than {MAX_STEPS} steps over the run [{start!r}, {stop!r}] "
                               "s; use a larger step or a shorter run")
    if round(n) < 1:
        raise InvalidParameter("step", step, f"is longer than the run [{start!r}, {stop!r}] s")
    tolerance = max(1e-9 * step, 8 * math.ulp(max(abs(start), abs(stop))))
    if abs(start + round(n) * step - stop) > tolerance:
        raise InvalidParameter("step", step, f"must divide the run [{start!r}, {stop!r}] s into whole steps")
    return int(round(n))


@record(frozen=True, repr=False, eq=False)
class Scenario(Record):
    """One closed-loop run: parameters of both blocks, the communication step ``step`` and the stop time.

    ``start`` is the controller's t0; ``stop`` defaults to its tf.
    """

    name: str
    plant: PlantParams = field(default_factory=PlantParams)
    controller: ControllerParams = field(default_factory=ControllerParams)
    step: float = 1e-3
    stop: float | None = None

    def __post_init__(self):
        check_clock(self.start, self.stop_time, self.step)

    @property
    def start(self) -> float:
        return self.controller.path.t0

    @property
    def stop_time(self) -> float:
        return self.controller.path.tf if self.stop is None else self.stop

    @property
    def n_steps(self) -> int:
        return int(round((self.stop_time - self.start) / self.step))

    def values(self) -> dict:
        """All FMU parameter values, ``{"plant": {...}, "controller": {...}}``."""
        return {"plant": plant_params_to_values(self.plant),
                "controller": controller_params_to_values(self.controller)}

    def with_settings(self, step=None, stop=None, name=None) -> "Scenario":
        return replace(self, step=self.step if step is None else step,
                       stop=self.stop if stop is None else stop, name=self.name if name is None else name)


