"""The built-in scenarios: the paper's three cases and the matched-disturbance pair."""

from __future__ import annotations

from dataclasses import replace

from ..core.params import ActuatorDisturbance, ControllerParams, PlantParams, Perturbation
from .model import Scenario

__all__ = ["BUILTIN", "MATCHED_DISTURBANCE"]

# The matched disturbance of the matched-* scenarios: delta2 = 1 rad/s sin(2 rad/s t) on the steering rate u2 (a
# moderate actuator disturbance, slower than the path). It enters where the control input W of (14) does, so ISMC
# can reject it; the car starts on the reference and (36) is off, so that nothing else disturbs it.
MATCHED_DISTURBANCE = ActuatorDisturbance(a_u2=1.0, f_u2=2.0)


def _builtin():
    paper = PlantParams()
    nominal_plant = PlantParams(x0=0.0, y0=0.0, theta0=0.0, phi0=0.0, perturbation=Perturbation(enabled=False))
    matched_plant = replace(nominal_plant, actuator=MATCHED_DISTURBANCE)
    return {
        "paper-ismc": Scenario("paper-ismc", paper, ControllerParams(ismc=True)),
        "paper-vc": Scenario("paper-vc", paper, ControllerParams(ismc=False)),
        "nominal": Scenario("nominal", nominal_plant, ControllerParams(ismc=True)),
        "matched-ismc": Scenario("matched-ismc", matched_plant, ControllerParams(ismc=True)),
        "matched-vc": Scenario("matched-vc", matched_plant, ControllerParams(ismc=False)),
    }


BUILTIN = _builtin()


