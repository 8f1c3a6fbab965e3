"""A slave written with pythonfmu's stock tooling (its own C++ wrapper as the binary), with outputs of every FMI 2.0
type: a validator must read each with the call of its type."""

from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real, String


class TypedOutputs(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.speed = 1.0
        self.distance = 0.0
        self.steps = 0
        self.moving = True
        self.state = "running"
        self.register_variable(Real("speed", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("distance", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))
        self.register_variable(Integer("steps", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
                                       initial=Fmi2Initial.exact))
        self.register_variable(Boolean("moving", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete, initial=Fmi2Initial.exact))
        self.register_variable(String("state", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
                                      initial=Fmi2Initial.exact))

    def do_step(self, current_time, step_size):
        self.distance += self.speed * step_size
        self.steps += 1
        self.state = f"step {self.steps}"
        return True
