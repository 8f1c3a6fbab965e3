"""CarPlant: the perturbed kinematic car-like robot (4), (36) as an FMI 2.0 co-simulation slave (pythonfmu).

A thin adapter: FMI variables map onto :class:`CarPlantModel` of carcosim's pure core, which the build bundles
into this FMU as the package ``carplant_core`` (a name no other FMU or host uses). Standard library only at run time.
"""

import math

from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from carplant_core.params import PLANT_VARIABLES, InvalidParameter, PlantParams, plant_params_from_values, plant_params_to_values
from carplant_core.plant import CarPlantModel

_KINDS = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
INPUTS = (
    ("u1", "m/s", "rear-axle speed u1 (held over the step)"),
    ("u2", "rad/s", "steering rate u2 (held over the step)"),
    ("d_x", "m/s", "external additive disturbance on dx/dt (default 0)"),
    ("d_y", "m/s", "external additive disturbance on dy/dt (default 0)"),
    ("d_theta", "rad/s", "external additive disturbance on dtheta/dt (default 0)"),
    ("d_phi", "rad/s", "external additive disturbance on dphi/dt (default 0)"),
)
OUTPUTS = (
    ("x", "m", "x of the rear-axle midpoint"),
    ("y", "m", "y of the rear-axle midpoint"),
    ("theta", "rad", "heading"),
    ("phi", "rad", "steering angle"),
)
PARAMETER_NAMES = tuple(n for n, *_ in PLANT_VARIABLES)


class CarPlant(Fmi2Slave):
    author = "carcosim"
    description = "Perturbed kinematic car-like robot (3)-(4) with the perturbation (36); RK4, input held over a step"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=20.0, step_size=0.001)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        defaults = plant_params_to_values(PlantParams())
        for name, kind, _unit, desc in PLANT_VARIABLES:
            setattr(self, name, defaults[name])
            self.register_variable(_KINDS[kind](name, causality=Fmi2Causality.parameter,
                                                variability=Fmi2Variability.fixed, description=desc,
                                                setter=self._param_setter(name)))
        for name, _unit, desc in INPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.input, description=desc))
        for i, (name, _unit, desc) in enumerate(OUTPUTS):
            self.register_variable(Real(name, causality=Fmi2Causality.output, initial=Fmi2Initial.calculated,
                                        description=desc, getter=self._output_getter(i)))
        self.model = None
        self.error = None

    # -- parameters -> model --------------------------------------------------------------------------------
    def _param_setter(self, name):
        def setter(value):
            setattr(self, name, value)
            self.model = None  # rebuilt (and validated) before it is next used
        return setter

    def _output_getter(self, i):
        def getter():
            model = self._ensure_model()
            return model.q[i] if model is not None else math.nan
        return getter

    def _ensure_model(self):
        if self.model is None:
            try:
                params = plant_params_from_values({n: getattr(self, n) for n in PARAMETER_NAMES})
            except InvalidParameter as e:
                self.error = f"invalid parameter {e.name.split('.')[-1]} = {e.value!r}: {e}"
                self.log(self.error, Fmi2Status.error)
                return None
            self.model = CarPlantModel(params)
            self.error = None
        return self.model

    def enter_initialization_mode(self):
        if self._ensure_model() is None:
            raise ValueError(self.error)

    def exit_initialization_mode(self):
        if self._ensure_model() is None:
            raise ValueError(self.error)

    # -- stepping -------------------------------------------------------------------------------------------
    def do_step(self, current_time, step_size):
        model = self._ensure_model()
        if model is None:
            return False
        u = (self.u1, self.u2)
        ext = (self.d_x, self.d_y, self.d_theta, self.d_phi)
        for (name, *_), value in zip(INPUTS, u + ext):
            if not math.isfinite(value):
                self.log(f"input {name} = {value!r} is not finite at t = {current_time!r}; step refused",
                         Fmi2Status.discard)
                return False
        previous = model.q
        model.u, model.ext = u, ext
        q = model.step(current_time, step_size)
        if not all(math.isfinite(v) for v in q):
            model.q = previous
            self.log(f"the state became non-finite over [{current_time!r}, {current_time + step_size!r}]; "
                     "step refused", Fmi2Status.discard)
            return False
        return True

    # -- FMU state: parameters, inputs and the hidden integrator state ----------------------------------------
    def _get_fmu_state(self):
        state = {name: getattr(self, name) for name in PARAMETER_NAMES + tuple(n for n, *_ in INPUTS)}
        state["__model__"] = self.model.get_state() if self.model is not None else None
        return state

    def _set_fmu_state(self, state):
        for name in PARAMETER_NAMES + tuple(n for n, *_ in INPUTS):
            setattr(self, name, state[name])
        self.model = None
        if state["__model__"] is not None:
            self._ensure_model().set_state(state["__model__"])
