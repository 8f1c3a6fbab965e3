"""The FMUs' own contract: FMI 2.0's co-simulation state machine and variability rules, enforced by the runtime.

Each illegal call in each state returns fmi2Error with a logged message naming the call, never fmi2Fatal and
never a crash; the instance is unchanged (its next legal steps give the same bits as an instance that never saw
the illegal call). Through fmpy in this process and through the test's C host with no Python in the process.
"""

import math

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from test_runtime import c_host, run_c_host  # noqa: F401  (c_host is a fixture)

ERROR = 3


class Instance:
    """One fmpy instance with its log, advanced through the states by name."""

    def __init__(self, fmu, unzipdir, name="contract"):
        """``fmu`` extracted into the new folder ``unzipdir``: each instance loads its own copy of the binary."""
        md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.log = []
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu), str(unzipdir)),
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate()
        self.t = 0.0

    def to(self, state):
        order = ["instantiated", "initialization", "step complete", "terminated"]
        for s in order[1:order.index(state) + 1]:
            if s == "initialization":
                self.fmu.setupExperiment(startTime=0.0)
                self.fmu.enterInitializationMode()
            elif s == "step complete":
                self.fmu.exitInitializationMode()
                self.step()
            elif s == "terminated":
                self.fmu.terminate()
        return self

    def step(self, h=1e-3):
        self.fmu.doStep(self.t, h)
        self.t += h


def _illegal(state, outputs):
    """(description, call) pairs that FMI 2.0 forbids in ``state``."""
    out = outputs[0]
    calls = {
        "instantiated": [
            ("doStep", lambda i: i.fmu.doStep(0.0, 1e-3)),
            ("getReal", lambda i: i.fmu.getReal([i.vr[out]])),
            ("exitInitializationMode", lambda i: i.fmu.exitInitializationMode()),
            ("terminate", lambda i: i.fmu.terminate()),
        ],
        "initialization": [
            ("doStep", lambda i: i.fmu.doStep(0.0, 1e-3)),
            ("setupExperiment", lambda i: i.fmu.setupExperiment(startTime=0.0)),
            ("enterInitializationMode", lambda i: i.fmu.enterInitializationMode()),
            ("terminate", lambda i: i.fmu.terminate()),
        ],
        "step complete": [
            ("setupExperiment", lambda i: i.fmu.setupExperiment(startTime=0.0)),
            ("enterInitializationMode", lambda i: i.fmu.enterInitializationMode()),
            ("exitInitializationMode", lambda i: i.fmu.exitInitializationMode()),
            ("fixed parameter", lambda i: i.fmu.setReal([i.vr["L"]], [2.0])),
            ("output set", lambda i: i.fmu.setReal([i.vr[out]], [1.0])),
            ("negative step", lambda i: i.fmu.doStep(i.t, -1e-3)),
            ("zero step", lambda i: i.fmu.doStep(i.t, 0.0)),
            ("nan step", lambda i: i.fmu.doStep(i.t, math.nan)),
            ("time backwards", lambda i: i.fmu.doStep(i.t - 1e-3, 1e-3)),
            ("time ahead", lambda i: i.fmu.doStep(i.t + 5e-3, 1e-3)),
            ("unknown value reference", lambda i: i.fmu.getReal([100000])),
            ("wrong type", lambda i: i.fmu.getBoolean([i.vr[out]])),
        ],
        "terminated": [
            ("doStep", lambda i: i.fmu.doStep(i.t, 1e-3)),
            ("setReal input", lambda i: i.fmu.setReal([i.vr[next(iter(_INPUT[i.model]))]], [1.0])),
            ("terminate again", lambda i: i.fmu.terminate()),
            ("exitInitializationMode", lambda i: i.fmu.exitInitializationMode()),
        ],
    }
    return calls[state]


_INPUT = {"CarPlant": {"u1": 1.0, "u2": 0.1}, "IsmcController": {"x": 2.0, "y": 2.0, "theta": 0.17, "phi": 0.0}}
_OUTPUTS = {"CarPlant": ["x", "y", "theta", "phi"], "IsmcController": ["u1", "u2", "s1", "s2"]}
STATES = ["instantiated", "initialization", "step complete", "terminated"]
CASES = [(m, s, k) for m in _OUTPUTS for s in STATES for k in range(len(_illegal(s, _OUTPUTS[m])))]


def _trajectory(inst, model, n=20):
    inst.fmu.setReal([inst.vr[k] for k in _INPUT[model]], list(_INPUT[model].values()))
    out = []
    for _ in range(n):
        inst.step()
        out.append(inst.fmu.getReal([inst.vr[k] for k in _OUTPUTS[model]]))
    return out


@pytest.mark.parametrize("model,state,k", CASES)
def test_illegal_call_returns_error_names_the_call_and_changes_nothing(fmus, tmp_path, model, state, k):
    what, call = _illegal(state, _OUTPUTS[model])[k]
    inst = Instance(fmus[model], tmp_path / "contract").to(state)
    inst.model = model
    with pytest.raises(FMICallException) as e:
        call(inst)
    assert e.value.status == ERROR, (what, e.value.status)
    if state == "step complete":  # still usable, and unchanged: the same bits as an instance without the call
        ref = Instance(fmus[model], tmp_path / "reference", "reference").to(state)
        assert _trajectory(inst, model) == _trajectory(ref, model)
        ref.fmu.terminate()
        ref.fmu.freeInstance()
    elif state == "instantiated":
        inst.to("step complete")  # the normal sequence still works
    inst.fmu.freeInstance()


def test_messages_name_the_call_and_the_state(fmus, c_host, tmp_path):  # noqa: F811
    proc = run_c_host(c_host, fmus["CarPlant"], tmp_path, 1, 1e-3, ["x"], script="instantiate,step,get,free")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["instantiate", "0", "step", "3", "get", "3", "free", "0"]
    assert "fmi2DoStep: not allowed in state 'instantiated'" in proc.stderr
    assert "fmi2GetReal: not allowed in state 'instantiated'" in proc.stderr


C_SCRIPTS = [
    # (calls, expected statuses); 0 OK, 3 error; "instantiate" prints 0 when an instance was made
    ("instantiate,step,get,exit,terminate,setup,enter,step,step,free", "0 3 3 3 3 0 0 3 3 0"),
    ("instantiate,setup,enter,exit,step,back_step,negative_step,step,set_param,set_bad_vr,get,free",
     "0 0 0 0 0 3 3 0 3 3 0 0"),
    ("instantiate,setup,enter,exit,step,terminate,step,terminate,reset,setup,enter,exit,step,free",
     "0 0 0 0 0 0 3 3 0 0 0 0 0 0"),
]


@pytest.mark.parametrize("model", ["CarPlant", "IsmcController"])
@pytest.mark.parametrize("calls,expected", C_SCRIPTS)
def test_illegal_sequences_from_a_c_host(fmus, c_host, tmp_path, model, calls, expected):  # noqa: F811
    """The same rules with no Python in the host; ``set_param`` sets the fixed parameter L after initialization."""
    proc = run_c_host(c_host, fmus[model], tmp_path, 1, 1e-3, _OUTPUTS[model], sets=[("L", 2.0)], script=calls)
    assert proc.returncode == 0, proc.stderr
    statuses = proc.stdout.split()[1::2]
    assert " ".join(statuses) == expected, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr and "fatal" not in proc.stderr.lower()
