"""IsmcController: flatness planner + dynamic feedback linearization + ISMC as an FMI 2.0 co-simulation slave.

A thin adapter: FMI variables map onto :class:`IsmcControllerModel` of carcosim's pure core, which the build
bundles into this FMU as the package ``ismccontroller_core``. Standard library only at run time.

Outputs at a communication point are computed from the inputs last set (direct feed-through): after
initialization, from the pose set during initialization; after ``doStep(t, h)``, they belong to ``t + h`` but use
the pose of ``t`` until the master sets the pose of ``t + h``. Zero-delay sampled-data loop (Gauss-Seidel): set the
pose, get ``u``, give it to the plant, then step both. Jacobi: the plant gets the controller's output computed with
the pose of the previous communication point (a one-step delay in the measurement).
"""

import math

from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from ismccontroller_core.control import IsmcControllerModel, SingularControl, controller_outputs, loss_of_control
from ismccontroller_core.params import (
    CONTROLLER_DOMAINS, CONTROLLER_FMU_DESCRIPTION, CONTROLLER_INPUT_VARIABLES as INPUTS,
    CONTROLLER_OUTPUT_VARIABLES as OUTPUTS, CONTROLLER_VARIABLES, FMU_AUTHOR, FMU_DEFAULT_EXPERIMENT, ControllerParams,
    controller_params_from_values, controller_params_to_values,
)
from ismccontroller_core.messages import LAW_NOT_EVALUABLE, LOSS_OF_CONTROL, OUTPUT_NOT_FINITE, POSE_NOT_FINITE
from ismccontroller_core.slave_support import (
    SlaveBase, check_state, ensure_model, real_list, refuse_step, register_parameters, restore_state, save_state,
    state_reader, with_catalogue,
)

_KINDS = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
INPUT_NAMES = tuple(n for n, *_ in INPUTS)


class IsmcController(SlaveBase, Fmi2Slave):
    author = FMU_AUTHOR  # what the model description says of the FMU: declared in the core (params.py)
    description = CONTROLLER_FMU_DESCRIPTION
    default_experiment = DefaultExperiment(*FMU_DEFAULT_EXPERIMENT)
    log_categories = with_catalogue(Fmi2Slave.log_categories)  # the message catalogue's categories declared too

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.model = None
        defaults = controller_params_to_values(ControllerParams())
        self.parameter_names = register_parameters(self, CONTROLLER_VARIABLES, CONTROLLER_DOMAINS, defaults,
                                                   _KINDS, Fmi2Causality.parameter, Fmi2Variability.fixed)
        for name, _unit, desc in INPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.input, description=desc,
                                        setter=self._input_setter(name)))
        for i, (name, _unit, desc) in enumerate(OUTPUTS):
            self.register_variable(Real(name, causality=Fmi2Causality.output, initial=Fmi2Initial.calculated,
                                        description=desc, getter=self._output_getter(i)))
        # the fast paths of get_real / set_real: value references resolved once
        self._output_vrs = self.value_references([n for n, *_ in OUTPUTS])
        self._input_vrs = self.value_references(INPUT_NAMES)
        self.start_time = defaults["t0"]
        self.last_outputs = (0.0,) * len(OUTPUTS)
        self.input_error = None  # (the catalogue's message, its fields): why the outputs are stale
        self.fresh = False  # last_outputs belong to the current inputs and model state

    def _input_setter(self, name):
        def setter(value):
            setattr(self, name, value)
            self.fresh = False
        return setter

    def get_real(self, vrs):
        if vrs == self._output_vrs:  # the master's batched read of every output
            return list(self._outputs())
        return super().get_real(vrs)

    def set_real(self, vrs, values):
        if vrs == self._input_vrs:  # the master's batched write of the pose
            self.x, self.y, self.theta, self.phi = values
            self.fresh = False
            return
        super().set_real(vrs, values)

    def _ensure_model(self):
        if self.model is None:
            self.fresh = False  # a new model: the outputs must be evaluated again
        return ensure_model(self, self.parameter_names, controller_params_from_values,
                            lambda p: IsmcControllerModel(p, t0=self.start_time))

    def _output_getter(self, i):
        def getter():
            return self._outputs()[i]
        return getter

    def _outputs(self):
        """Outputs for the current inputs; on a non-finite input or a singular law, the last finite outputs."""
        model = self.current_model()
        if not self.fresh:
            q = (self.x, self.y, self.theta, self.phi)
            if not math.isfinite(q[0] + q[1] + q[2] + q[3]):  # a nan or an inf among them (or an overflowing sum)
                bad = [f"{n} = {v!r}" for n, v in zip(INPUT_NAMES, q, strict=True) if not math.isfinite(v)]
                if bad:
                    self.input_error = (POSE_NOT_FINITE, {"inputs": ", ".join(bad), "t": repr(model.time)})
                    return self.last_outputs
            model.set_pose(q)
            try:
                out = controller_outputs(model.evaluation(), q)
            except (SingularControl, ZeroDivisionError, OverflowError, ValueError) as e:
                self.input_error = (LAW_NOT_EVALUABLE, {"t": repr(model.time), "why": str(e)})
                return self.last_outputs
            if not math.isfinite(sum(out)) and not all(math.isfinite(v) for v in out):
                self.input_error = (OUTPUT_NOT_FINITE, {"t": repr(model.time)})
                return self.last_outputs
            self.input_error = None
            self.last_outputs = out
            self.fresh = True
        return self.last_outputs

    def setup_experiment(self, start_time, stop_time, tolerance):
        self.start_time = start_time
        self.model = None

    # -- stepping -------------------------------------------------------------------------------------------
    def do_step(self, current_time, step_size):
        model = self.current_model()
        if not self.fresh:
            self._outputs()
        if self.input_error is not None:
            message, fields = self.input_error
            return refuse_step(self, message, Fmi2Status.discard, **fields)
        lost = loss_of_control(model.q, model.w1, model.evaluation(), model.params)
        if lost is not None:
            return refuse_step(self, LOSS_OF_CONTROL, Fmi2Status.discard, t=repr(model.time), reason=lost)
        model.step(current_time, step_size)
        self.fresh = False
        return True

    # -- FMU state: parameters, inputs, the hidden controller states and the last finite outputs -------------
    def _get_fmu_state(self):
        state = save_state(self, self.parameter_names + INPUT_NAMES)
        state["__start__"] = self.start_time
        state["__last__"] = list(self.last_outputs)
        return state

    def _set_fmu_state(self, state):
        _check_state(state)  # whole, before any of it is applied
        self.start_time = state["__start__"]
        self.last_outputs = tuple(state["__last__"])
        restore_state(self, state, self.parameter_names + INPUT_NAMES, self._ensure_model)
        self.fresh = False

    # a serialized state comes from outside: checked whole at fmi2DeSerializeFMUstate
    _fmu_state_from_bytes = staticmethod(state_reader(Fmi2Slave._fmu_state_from_bytes, lambda s: _check_state(s)))


def _check_state(state):
    check_state(state, CONTROLLER_VARIABLES, CONTROLLER_DOMAINS, INPUT_NAMES, controller_params_from_values,
                IsmcControllerModel.state_problem,
                extra={"__start__": lambda v: not real_list([v], 1),
                       "__last__": lambda v: not real_list(v, len(OUTPUTS))})
