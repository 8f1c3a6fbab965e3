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

__all__ = ["Scenario", "INSTANCES", "VARIABLE_TYPES", "MAX_STEPS"]

INSTANCES = ("controller", "plant")
VARIABLE_TYPES = {
    "plant": {n: t for n, t, *_ in PLANT_VARIABLES},
    "controller": {n: t for n, t, *_ in CONTROLLER_VARIABLES},
}


MAX_STEPS = 5_000_000  # communication points of one run (results.csv grows by about 300 bytes a step)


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
        for attr in ("step", "stop"):
            v = getattr(self, attr)
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InvalidParameter(attr, v, "must be a finite number")
        if not self.step > 0.0:
            raise InvalidParameter("step", self.step, "must be > 0")
        if self.stop is not None and not self.stop > self.start:
            raise InvalidParameter("stop", self.stop, f"must be > the start time {self.start!r}")
        n = (self.stop_time - self.start) / self.step
        if not math.isfinite(n) or n > MAX_STEPS + 0.5:
            raise InvalidParameter("step", self.step, f"gives more than {MAX_STEPS} steps over the run "
                                   f"[{self.start!r}, {self.stop_time!r}] s; use a larger step or a shorter run")
        if round(n) < 1:
            raise InvalidParameter("step", self.step, f"is longer than the run [{self.start!r}, {self.stop_time!r}] s")
        # whole steps: t0 + N h must land on the stop, to 1e-9 of a step beyond the rounding of the clock itself
        tolerance = max(1e-9 * self.step, 8 * math.ulp(max(abs(self.start), abs(self.stop_time))))
        if abs(self.start + round(n) * self.step - self.stop_time) > tolerance:
            raise InvalidParameter(
                "step", self.step, f"must divide the run [{self.start!r}, {self.stop_time!r}] s into whole steps")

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


