"""A serialized FMU state is input from outside: both flavours refuse a doctored one at fmi2DeSerializeFMUstate
with fmi2Error (never fatal), name the culprit where there is one, and the instance is unchanged and usable."""

import json
import math
import struct
from pathlib import Path

import pytest
from fmpy.fmi1 import FMICallException

from test_runtime import c_host  # noqa: F401  (a fixture)

from carcosim.cosim import Slave

HEADER = 16  # the pythonfmu flavour's blob: "CCS1", 4 reserved bytes, the time; then the slave's JSON


def _ready(fmu, name="state"):
    s = Slave(name, Path(fmu))
    s.instantiate()
    s.enter_initialization(0.0, 1.0)
    s.exit_initialization()
    return s


def _vr(s, name):
    return next(v.valueReference for v in s.md.modelVariables if v.name == name)


def _json_edit(edit):
    def doctor(blob, other):
        state = json.loads(blob[HEADER:].decode())
        return blob[:HEADER] + json.dumps(edit(state)).encode()
    return doctor


def _payload(text):
    return lambda blob, other: blob[:HEADER] + text


def _native_real(name_index, value):
    # the native blob: header (8), tag and padding (8), time (8), then real[0], real[1], ...
    def doctor(blob, other):
        blob = bytearray(blob)
        blob[24 + 8 * name_index:32 + 8 * name_index] = struct.pack("<d", value)
        return bytes(blob)
    return doctor


# case: (pythonfmu doctoring, native doctoring, what the message names)
CASES = {
    "L = -10": (_json_edit(lambda s: {**s, "L": -10.0}), _native_real(0, -10.0), "invalid value of L"),
    "L = nan": (_json_edit(lambda s: {**s, "L": math.nan}), _native_real(0, math.nan), "invalid value of L"),
    "u1 a string": (_json_edit(lambda s: {**s, "u1": "a"}), None, "invalid value of u1"),
    "a key missing": (_json_edit(lambda s: {k: v for k, v in s.items() if k != "x0"}), None,
                      "not a state of this FMU"),
    "the pose of 3": (_json_edit(lambda s: {**s, "__model__": [0.0, 1.0, 2.0]}), None, "invalid model state"),
    "[]": (_payload(b"[]"), _payload(b"[]"), ""),
    "{}": (_payload(b"{}"), _payload(b"{}"), ""),
    "null": (_payload(b"null"), _payload(b"null"), ""),
    "1": (_payload(b"1"), _payload(b"1"), ""),
    "not JSON": (_payload(b"\xff\x00garbage"), _payload(b"\xff\x00garbage"), "not a serialized state of this FMU"),
    "the other FMU's state": (lambda blob, other: other, lambda blob, other: other, ""),
}


def _refused(fmus, doctor, named):
    plant, controller = _ready(fmus["CarPlant"], "plant"), _ready(fmus["IsmcController"], "controller")
    try:
        blob = plant.fmu.serializeFMUstate(plant.fmu.getFMUstate())
        other = controller.fmu.serializeFMUstate(controller.fmu.getFMUstate())
        bad = doctor(bytes(blob), bytes(other))
        with pytest.raises(FMICallException) as e:
            plant.fmu.deSerializeFMUstate(bad)
        assert e.value.status == 3, plant.log  # error, never fatal: the instance lives on
        refusal = [line for line in plant.log if "fmi2DeSerializeFMUstate" in line]
        assert refusal and (named in refusal[-1]), plant.log
        assert plant.fmu.getReal([_vr(plant, "L")]) == [1.0]  # unchanged
        plant.fmu.doStep(0.0, 1e-3)  # and usable
        plant.fmu.setFMUstate(plant.fmu.deSerializeFMUstate(blob))  # the genuine state still goes through
        plant.fmu.doStep(0.0, 1e-3)  # from the restored time
    finally:
        plant.close()
        controller.close()


@pytest.mark.parametrize("case", list(CASES))
def test_a_doctored_state_is_refused_whole_by_the_pythonfmu_flavour(built, case):
    doctor, _native, named = CASES[case]
    _refused(built, doctor, named)


@pytest.mark.parametrize("case", [c for c, (_p, native, _n) in CASES.items() if native is not None])
def test_the_same_doctored_state_is_refused_by_the_native_flavour(built, case):
    _python, doctor, named = CASES[case]
    _refused(built["native"], doctor, "" if named == "not a serialized state of this FMU" else named)


# --- the importer's misuses, from a C host, under valgrind ---------------------------------------------------

def _valgrind():
    import shutil

    path = shutil.which("valgrind")
    if path is None:
        pytest.fail("valgrind is not installed (.ci/run installs it)")
    return [path, "--error-exitcode=99", "--leak-check=full", "--errors-for-leak-kinds=definite", "-q"]


MISUSES = [  # (script, the statuses it must print): 0 OK, 3 error
    ("instantiate,free,free_again", "0 0 0"),  # the second free does nothing, reads nothing
    ("instantiate,setup,enter,exit,keep_states,free", "0 0 0 0 0 0"),  # the states go with the instance
    ("instantiate,setup,enter,exit,state_free_again,free", "0 0 0 0 3 0"),  # refused, not freed twice
    ("instantiate,setup,enter,exit,cross,free", "0 0 0 0 3 0"),  # the other model's instance is refused
]


@pytest.mark.slow
@pytest.mark.parametrize("flavour", ["native", "python"])
@pytest.mark.parametrize("script,expected", MISUSES)
def test_the_importers_misuses_are_refused_cleanly_under_valgrind(built, c_host, tmp_path,  # noqa: F811
                                                                   flavour, script, expected):
    from fmpy import extract, read_model_description

    from test_runtime import run_c_host

    fmus = built["native"] if flavour == "native" else built
    other = fmus["CarPlant"]  # the controller's functions, handed a plant instance
    md = read_model_description(str(other))
    folder = Path(extract(str(other), str(tmp_path / "other")))
    env = {"OTHER_LIBRARY": str(folder / "binaries" / "linux64" / "CarPlant.so"),
           "OTHER_RESOURCES": (folder / "resources").as_uri(), "OTHER_GUID": md.guid}
    wrapper = _valgrind() if flavour == "native" else []  # the embedded CPython is not valgrind-clean by itself
    proc = run_c_host(c_host, fmus["IsmcController"], tmp_path, 1, 1e-3, ["u1"], script=script, wrapper=wrapper,
                      env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert " ".join(proc.stdout.split()[1::2]) == expected, proc.stdout + proc.stderr
    assert "Invalid" not in proc.stderr, proc.stderr[-3000:]


def test_an_instance_with_another_fmus_guid_is_refused(built, c_host, tmp_path):  # noqa: F811
    from fmpy import read_model_description

    from test_runtime import run_c_host

    for flavour, fmus in (("python", built), ("native", built["native"])):
        mine = read_model_description(str(fmus["CarPlant"])).guid
        other = read_model_description(str(fmus["IsmcController"])).guid
        proc = run_c_host(c_host, fmus["CarPlant"], tmp_path / flavour, 1, 1e-3, ["x"], script="instantiate",
                          env={"FMU_GUID": other})
        assert proc.stdout.split() == ["instantiate", "3"], proc.stdout + proc.stderr
        assert f"the GUID {other} is not this FMU's ({mine})" in proc.stderr, proc.stderr

