"""A serialized FMU state is input from outside: both flavours refuse a doctored one at fmi2DeSerializeFMUstate
with fmi2Error (never fatal), name the culprit where there is one, and the instance is unchanged and usable."""

import json
import math
import struct
from pathlib import Path

import pytest
from fmpy.fmi1 import FMICallException

from test_runtime import c_host  # noqa: F401  (a fixture)

from carcosim.cosim.slave import open_slave

HEADER = 16  # the pythonfmu flavour's blob: "CCS1", 4 reserved bytes, the time; then the slave's JSON


def _ready(fmu, name="state"):
    s = open_slave(name, Path(fmu))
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
    # the native blob: header (16: magic, word, time), then real[0], real[1], ...
    def doctor(blob, other):
        blob = bytearray(blob)
        blob[16 + 8 * name_index:24 + 8 * name_index] = struct.pack("<d", value)
        return bytes(blob)
    return doctor


NOT_OURS = "not a state of this FMU"  # the pythonfmu flavour: a well-formed blob that is no state of this FMU
NOT_SERIALIZED = "not a serialized state of this FMU ("  # a blob that is no serialized state (its size follows)

# case: (pythonfmu doctoring, what its refusal says, native doctoring, what its refusal says); None: no native case
CASES = {
    "L = -10": (_json_edit(lambda s: {**s, "L": -10.0}), "the state holds an invalid value of L",
                _native_real(0, -10.0), "the state holds an invalid value of L"),
    "L = nan": (_json_edit(lambda s: {**s, "L": math.nan}), "the state holds an invalid value of L",
                _native_real(0, math.nan), "the state holds an invalid value of L"),
    "u1 a string": (_json_edit(lambda s: {**s, "u1": "a"}), "the state holds an invalid value of u1", None, None),
    "a key missing": (_json_edit(lambda s: {k: v for k, v in s.items() if k != "x0"}), NOT_OURS, None, None),
    "the pose of 3": (_json_edit(lambda s: {**s, "__model__": [0.0, 1.0, 2.0]}),
                      "the state holds an invalid model state: the pose must be 4 finite numbers", None, None),
    "[]": (_payload(b"[]"), NOT_OURS, _payload(b"[]"), NOT_SERIALIZED),
    "{}": (_payload(b"{}"), NOT_OURS, _payload(b"{}"), NOT_SERIALIZED),
    "null": (_payload(b"null"), NOT_OURS, _payload(b"null"), NOT_SERIALIZED),
    "1": (_payload(b"1"), NOT_OURS, _payload(b"1"), NOT_SERIALIZED),
    "not JSON": (_payload(b"\xff\x00garbage"), NOT_SERIALIZED, _payload(b"\xff\x00garbage"), NOT_SERIALIZED),
    "the other FMU's state": (lambda blob, other: other, NOT_OURS, lambda blob, other: other, NOT_SERIALIZED),
}


def _values(s) -> dict:
    """Every variable of the instance ``s`` that FMI 2.0 reads by type (Real, Integer, Boolean), by name."""
    getters = {"Real": s.fmu.getReal, "Integer": s.fmu.getInteger, "Boolean": s.fmu.getBoolean}
    return {v.name: getters[v.type]([v.valueReference])[0] for v in s.md.modelVariables if v.type in getters}


def _refused(fmus, doctor, said):
    """The doctored blob is refused with fmi2Error, the refusal's message says ``said``, and it is refused whole:
    every variable reads as before, and the instance steps to the bits of a twin that never saw the blob."""
    plant, controller = _ready(fmus["CarPlant"], "plant"), _ready(fmus["IsmcController"], "controller")
    twin = _ready(fmus["CarPlant"], "twin")
    try:
        for s in (plant, twin):  # a step first: the state holds a time and a pose that are not the start's
            s.fmu.setReal([_vr(s, "u1"), _vr(s, "u2")], [0.7, -0.3])
            s.fmu.doStep(0.0, 1e-3)
        blob = plant.fmu.serializeFMUstate(plant.fmu.getFMUstate())
        other = controller.fmu.serializeFMUstate(controller.fmu.getFMUstate())
        before = _values(plant)
        bad = doctor(bytes(blob), bytes(other))
        with pytest.raises(FMICallException) as e:
            plant.fmu.deSerializeFMUstate(bad)
        assert e.value.status == 3, plant.log  # error, never fatal: the instance lives on
        refusal = [line for line in plant.log if "fmi2DeSerializeFMUstate" in line]
        assert refusal and said in refusal[-1], (said, plant.log)
        after = _values(plant)
        assert after.keys() == before.keys() and len(after) > 10
        assert [k for k in before if not _same(before[k], after[k])] == []  # nothing of it applied
        for s in (plant, twin):
            s.fmu.doStep(1e-3, 1e-3)
        assert [k for k, v in _values(plant).items() if not _same(v, _values(twin)[k])] == []
        plant.fmu.setFMUstate(plant.fmu.deSerializeFMUstate(blob))  # the genuine state still goes through
        plant.fmu.doStep(1e-3, 1e-3)  # from the restored time
    finally:
        plant.close()
        controller.close()
        twin.close()


def _same(a, b) -> bool:
    return a == b or (isinstance(a, float) and math.isnan(a) and isinstance(b, float) and math.isnan(b))


@pytest.mark.parametrize("case", list(CASES))
def test_a_doctored_state_is_refused_whole_by_the_pythonfmu_flavour(built, case):
    doctor, said, _native, _native_said = CASES[case]
    _refused(built, doctor, said)


@pytest.mark.parametrize("case", [c for c, (_p, _s, native, _n) in CASES.items() if native is not None])
def test_the_same_doctored_state_is_refused_whole_by_the_native_flavour(built, case):
    _python, _said, doctor, said = CASES[case]
    _refused(built["native"], doctor, said)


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

