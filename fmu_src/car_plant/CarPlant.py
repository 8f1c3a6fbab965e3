"""CarPlant: the perturbed kinematic car-like robot (4), (36) as an FMI 2.0 co-simulation slave (pythonfmu).

A thin adapter: FMI variables map onto :class:`CarPlantModel` of carcosim's pure core, which the build bundles
into this FMU as the package ``carplant_core`` (a name no other FMU or host uses). Standard library only at run time.
"""

import math

from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from carplant_core.params import (
    FMU_AUTHOR, FMU_DEFAULT_EXPERIMENT, PLANT_DOMAINS, PLANT_FMU_DESCRIPTION, PLANT_INPUT_VARIABLES as INPUTS,
    PLANT_OUTPUT_VARIABLES as OUTPUTS, PLANT_VARIABLES, PlantParams, plant_params_from_values, plant_params_to_values,
)
from carplant_core.plant import CarPlantModel
from carplant_core.messages import INPUT_NOT_FINITE, STATE_NOT_FINITE
from carplant_core.slave_support import (
    SlaveBase, check_state, ensure_model, refuse_step, register_parameters, restore_state, save_state, state_reader,
    with_catalogue,
)

_KINDS = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
INPUT_NAMES = tuple(n for n, *_ in INPUTS)


class CarPlant(SlaveBase, Fmi2Slave):
    author = FMU_AUTHOR  # what the model description says of the FMU: declared in the core (params.py)
    description = PLANT_FMU_DESCRIPTION
    default_experiment = DefaultExperiment(*FMU_DEFAULT_EXPERIMENT)
    log_categories = with_catalogue(Fmi2Slave.log_categories)  # the message catalogue's categories declared too

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.model = None
        self.parameter_names = register_parameters(self, PLANT_VARIABLES, PLANT_DOMAINS,
                                                   plant_params_to_values(PlantParams()), _KINDS,
                                                   Fmi2Causality.parameter, Fmi2Variability.fixed)
        for name, _unit, desc in INPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.input, description=desc))
        for i, (name, _unit, desc) in enumerate(OUTPUTS):
            self.register_variable(Real(name, causality=Fmi2Causality.output, initial=Fmi2Initial.calculated,
                                        description=desc, getter=self._output_getter(i)))
        # the fast paths of get_real / set_real: value references resolved once
        self._output_vrs = self.value_references([n for n, *_ in OUTPUTS])
        self._u_vrs = self.value_references(["u1", "u2"])

    def _ensure_model(self):
        return ensure_model(self, self.parameter_names, plant_params_from_values, CarPlantModel)

    def _output_getter(self, i):
        def getter():
            return self._ensure_model().q[i]
        return getter

    def get_real(self, vrs):
        if vrs == self._output_vrs and self.model is not None:  # the master's batched read of the pose
            return list(self.model.q)
        return super().get_real(vrs)

    def set_real(self, vrs, values):
        if vrs == self._u_vrs:  # the master's batched write of the connected inputs
            self.u1, self.u2 = values
            return
        super().set_real(vrs, values)

    def do_step(self, current_time, step_size):
        model = self.current_model()
        u = (self.u1, self.u2)
        ext = (self.d_x, self.d_y, self.d_theta, self.d_phi)
        if not math.isfinite(u[0] + u[1] + ext[0] + ext[1] + ext[2] + ext[3]):  # a nan, an inf (or an overflow)
            for name, value in zip(INPUT_NAMES, u + ext, strict=True):
                if not math.isfinite(value):
                    return refuse_step(self, INPUT_NOT_FINITE, Fmi2Status.discard, name=name, value=repr(value),
                                       t=repr(current_time))
        previous = model.q
        model.u, model.ext = u, ext
        try:
            q = model.step(current_time, step_size)
        except ValueError:  # math.sin/cos of an overflowed stage value: the state cannot be finite
            q = (math.nan,) * 4
        if not (math.isfinite(q[0]) and math.isfinite(q[1]) and math.isfinite(q[2]) and math.isfinite(q[3])):
            model.q = previous
            return refuse_step(self, STATE_NOT_FINITE, Fmi2Status.discard, t=repr(current_time),
                               t_end=repr(current_time + step_size))
        return True

    # FMU state: parameters, inputs and the hidden integrator state
    def _get_fmu_state(self):
        return save_state(self, self.parameter_names + INPUT_NAMES)

    def _set_fmu_state(self, state):
        _check_state(state)  # whole, before any of it is applied
        restore_state(self, state, self.parameter_names + INPUT_NAMES, self._ensure_model)

    # a serialized state comes from outside: checked whole at fmi2DeSerializeFMUstate
    _fmu_state_from_bytes = staticmethod(state_reader(Fmi2Slave._fmu_state_from_bytes, lambda s: _check_state(s)))


def _check_state(state):
    check_state(state, PLANT_VARIABLES, PLANT_DOMAINS, INPUT_NAMES, plant_params_from_values,
                CarPlantModel.state_problem)
