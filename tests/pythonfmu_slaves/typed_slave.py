"""A PythonFMU (FMI 2.0) slave with Integer, Boolean and String inputs and outputs, for the type tests.

Each step: count += step_in, flag_out = not flag_in, label_out = "<label_in>#<count>".
"""
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String


class typed_slave(Fmi2Slave):
    author = "exo-cosim tests"
    description = "Integer, Boolean and String variables through PythonFMU"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.step_in = 0
        self.flag_in = False
        self.label_in = ""
        self.count = 0
        self.flag_out = True
        self.label_out = "none"
        self.gain = 2.0
        self.scaled = 0.0
        self.register_variable(Integer("step_in", causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        self.register_variable(Boolean("flag_in", causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        self.register_variable(String("label_in", causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        self.register_variable(Real("gain", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Integer("count", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete))
        self.register_variable(Boolean("flag_out", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(String("label_out", causality=Fmi2Causality.output,
                                      variability=Fmi2Variability.discrete))
        self.register_variable(Real("scaled", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        self.count += self.step_in
        self.flag_out = not self.flag_in
        self.label_out = f"{self.label_in}#{self.count}"
        self.scaled = self.gain * self.count
        return True
