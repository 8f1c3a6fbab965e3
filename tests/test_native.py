"""The native FMUs (fmu_src/native): the same FMUs as the pythonfmu ones, bit for bit, with no Python where they run.

The tests that hold for both flavours take the ``fmus`` fixture (test_fmi_contract, test_fmus, test_runtime,
test_master); here: the bits against the Python core and the pythonfmu twin, the model descriptions, the messages,
other hosts (a bare fmpy, libcosim, ecos, a C host under valgrind) and rebuilding from the FMU's own sources.
"""

import ctypes
import math
import os
import random
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException

from carcosim.core import control, planner, plant
from carcosim.core.params import (
    ActuatorDisturbance, ControllerParams, PathParams, Perturbation, controller_params_from_values,
    controller_params_to_values, declared_fields,
)
from carcosim.cosim import RunSettings, run_scenario
from carcosim.errors import InvalidParameter
from carcosim.fmu.cparams import STRUCTS, c_struct_name, ctypes_params, ctypes_struct, params_header
from carcosim.fmu.native import COMPILE_FLAGS, build_native_fmus
from carcosim.fmu.runtime import binary_requirements
from carcosim.fmu.validate import check_fmu
from carcosim.io.results import read_results
from carcosim.scenarios import BUILTIN
from doubles import doubles
from test_runtime import c_host, run_c_host  # noqa: F401  (c_host is a fixture)

NATIVE_SRC = Path(__file__).resolve().parents[1] / "fmu_src" / "native"


# --- the parameter structures: generated from core/params.py's declarations ------------------------------------

def test_the_committed_parameter_header_is_the_generated_one():
    committed = (NATIVE_SRC / "carcosim_params.h").read_text(encoding="utf-8")
    assert committed == params_header(), "regenerate: python -m carcosim.fmu.cparams"


def test_the_committed_message_header_is_the_generated_one():
    from carcosim.fmu.cparams import messages_header

    committed = (NATIVE_SRC.parent / "contract" / "carcosim_messages.h").read_text(encoding="utf-8")
    assert committed == messages_header(), "regenerate: python -m carcosim.fmu.cparams"


LAYOUT_PROBE = """
#include <stddef.h>
#include <stdio.h>
#include "carcosim_params.h"
int main(void) {
%s
    return 0;
}
"""


def test_the_c_structs_have_the_layout_of_their_declarations(tmp_path):
    """Every member's offset and every struct's size, as the C compiler lays out the generated header, against the
    ctypes structures made from the same declarations (the ones the bit-for-bit tests below pass to the C core)."""
    lines, expected = [], []

    def walk(cls, struct, prefix):
        for f, kind in declared_fields(cls):
            member = prefix + f.name
            lines.append(f'    printf("%s %zu\\n", "{member}", offsetof({c_struct_name(top)}, {member}));')
            expected.append(f"{member} {_offset(ctypes_struct(top), member)}")
            if isinstance(kind, type):
                walk(kind, ctypes_struct(kind), member + ".")

    for top in STRUCTS:
        walk(top, ctypes_struct(top), "")
        lines.append(f'    printf("sizeof {c_struct_name(top)} %zu\\n", sizeof({c_struct_name(top)}));')
        expected.append(f"sizeof {c_struct_name(top)} {ctypes.sizeof(ctypes_struct(top))}")
    (tmp_path / "probe.c").write_text(LAYOUT_PROBE % "\n".join(lines))
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    exe = tmp_path / "probe"
    build = subprocess.run([cc, *COMPILE_FLAGS, f"-I{NATIVE_SRC}", str(tmp_path / "probe.c"), "-o", str(exe)],
                           capture_output=True, text=True)
    assert build.returncode == 0, build.stderr
    got = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.splitlines()
    assert got == expected


def _offset(struct, dotted: str) -> int:
    """The offset of the member ``a.b.c`` in the ctypes ``struct``."""
    total = 0
    for name in dotted.split("."):
        member = getattr(struct, name)
        total += member.offset
        struct = dict(struct._fields_)[name]
    return total


# --- the C core against the Python core, function by function, on random valid states ---------------------------

class CEval(ctypes.Structure):
    _fields_ = ([(n, ctypes.c_double) for n in ("t", "sigma", "sigma_dot", "u1", "u2", "W1", "w2")]
                + [("zeta", ctypes.c_double * 6)] + [(n, ctypes.c_double * 2) for n in ("v", "vc", "Z", "s", "dZ")]
                + [(n, ctypes.c_double) for n in ("x_r", "y_r", "theta_r", "phi_r")])


@pytest.fixture(scope="module")
def core(tmp_path_factory):
    """carcosim_core.c as a shared library of its own, compiled with the native FMUs' flags."""
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    lib = tmp_path_factory.mktemp("core") / "libcarcosim_core.so"
    cmd = [cc, *COMPILE_FLAGS, "-shared", "-DCARCOSIM_CORE_EXPORT", f"-I{NATIVE_SRC.parent / 'contract'}",
           str(NATIVE_SRC / "carcosim_core.c"), "-o", str(lib), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    lib = ctypes.CDLL(str(lib))
    lib.cc_peak_sigma_dot.restype = lib.cc_gain_schedule.restype = ctypes.c_double
    return lib


def _arr(values):
    return (ctypes.c_double * len(values))(*values)


def _pert(p: Perturbation):
    return ctypes_params(Perturbation, p)


def _ctrl(c: ControllerParams):
    return ctypes_params(ControllerParams, c)


def _random_controller(rng) -> ControllerParams:
    while True:
        try:
            k1 = rng.uniform(1, 40)
            k2 = rng.uniform(1, 200)
            return ControllerParams(
                L=rng.uniform(0.3, 3.0), k1=k1, k2=k2, k3=rng.uniform(0.1, 0.99) * k1 * k2,
                lambda1=rng.uniform(0.5, 50), lambda2=rng.uniform(0.5, 20), M1=rng.uniform(0, 80),
                M2=rng.uniform(0, 20), ismc=rng.random() < 0.7, boundary_layer=rng.choice([0.0, rng.uniform(0, 1)]),
                feedforward=rng.random() < 0.5, remedy=rng.randrange(4),
                gain_cap=rng.choice([1.0, rng.uniform(1, 10), 10 ** rng.uniform(1, 6)]),
                timing_blend=rng.choice([1.0, rng.uniform(1e-3, 1.0)]),
                path=PathParams(t0=rng.uniform(-1, 1), tf=rng.uniform(5, 40), x_start=rng.uniform(-5, 5),
                                y_start=rng.uniform(-5, 5), x_final=rng.uniform(10, 30), y_final=rng.uniform(-10, 15)))
        except InvalidParameter:
            continue


def test_plant_step_gives_the_bits_of_the_python_core(core):
    rng = random.Random(1)
    out = (ctypes.c_double * 4)()
    for _ in range(3000):
        p = Perturbation(enabled=rng.random() < 0.8, on1=rng.random() < 0.8, on2=rng.random() < 0.8,
                         on3=rng.random() < 0.8, on4=rng.random() < 0.8,
                         **{k: rng.uniform(-3, 3) for k in ("a1", "a2", "a3", "a4", "ph1", "ph2", "ph3", "ph4")},
                         **{k: rng.uniform(0, 30) for k in ("f1", "f2", "f3", "f4")})
        act = ActuatorDisturbance(a_u1=rng.choice([0.0, rng.uniform(-2, 2)]), f_u1=rng.uniform(0, 20),
                                  ph_u1=rng.uniform(-3, 3), a_u2=rng.choice([0.0, rng.uniform(-2, 2)]),
                                  f_u2=rng.uniform(0, 20), ph_u2=rng.uniform(-3, 3))
        q = (rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-3, 3), rng.uniform(-1.5, 1.5))
        u = (rng.uniform(-5, 5), rng.uniform(-5, 5))
        ext = tuple(rng.choice([0.0, rng.uniform(-1, 1)]) for _ in range(4))
        t, h, L = rng.uniform(-5, 30), rng.choice([1e-3, 1e-2, rng.uniform(1e-4, 0.1)]), rng.uniform(0.2, 3)
        substeps = rng.choice([1, 1, 2, 7])
        phi_max = rng.choice([0.0, rng.uniform(0.1, 1.5)])
        a = ctypes.byref(ctypes_params(ActuatorDisturbance, act))
        core.cc_plant_step(ctypes.c_double(t), ctypes.c_double(h), _arr(q), _arr(u), ctypes.c_double(L),
                           ctypes.byref(_pert(p)), substeps, _arr(ext), a, ctypes.c_double(phi_max), out)
        expected = plant.plant_step(t, h, q, u, L, p, substeps, ext, act, phi_max)
        assert tuple(out) == expected, (t, h, q, u, L, p, substeps, ext, act, phi_max)


class CTrig(ctypes.Structure):
    _fields_ = [(n, ctypes.c_double) for n in ("theta", "phi", "c", "s", "tan_phi")]


class CMemo(ctypes.Structure):
    _fields_ = [("have_terms", ctypes.c_int), ("have_trig", ctypes.c_int), ("terms_t", ctypes.c_double),
                ("terms", ctypes.c_double * 6), ("trig", CTrig), ("tape", ctypes.c_void_p)]  # tape: NULL here


def test_a_plant_step_takes_from_its_memo_only_what_has_the_same_bits(core):
    """cc_plant_step_memo (the C reference's step): the memo's terms and trigonometry are used only for a time and
    a pose of the same bits; a memo of another time (-0.0 for 0.0 included) or pose, or a false one, changes
    nothing, and the step leaves the disturbance terms of its end time in it."""
    rng = random.Random(7)
    p = Perturbation(**{k: rng.uniform(-3, 3) for k in ("a1", "a2", "a3", "a4")}, ph1=0.0, ph2=0.0, ph3=0.0,
                     ph4=0.0, **{k: rng.uniform(1, 30) for k in ("f1", "f2", "f3", "f4")})
    act = ctypes.byref(ctypes_params(ActuatorDisturbance, ActuatorDisturbance(a_u1=0.3, f_u1=4.0)))
    pert = ctypes.byref(_pert(p))
    ext = _arr((0.0,) * 4)
    out, plain = (ctypes.c_double * 4)(), (ctypes.c_double * 4)()
    terms = (ctypes.c_double * 6)()
    for t in (0.0, -0.0, 0.25, rng.uniform(0, 20)):
        q = (rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-3, 3), rng.uniform(-1, 1))
        args = (ctypes.c_double(t), ctypes.c_double(1e-3), _arr(q), _arr((1.0, 0.2)), ctypes.c_double(1.5), pert,
                1, ext, act, ctypes.c_double(0.0))
        core.cc_plant_step(*args, plain)
        start = t + 0.0 * 1e-3  # the first sub-step's time, as the step computes it (+0.0 for t = -0.0)
        core.cc_disturbance_terms(ctypes.c_double(start), pert, act, terms)
        true_trig = CTrig(q[2], q[3], math.cos(q[2]), math.sin(q[2]), math.tan(q[3]))
        other_t = -start if start == 0.0 else math.nextafter(start, math.inf)
        false_trig = CTrig(q[2] + 1e-12, q[3], 0.5, 0.5, 0.5)  # of another pose
        for memo in (CMemo(1, 1, start, terms, true_trig), CMemo(0, 0), CMemo(1, 1, other_t, (ctypes.c_double * 6)(
                *[9.0] * 6), false_trig)):
            core.cc_plant_step_memo(*args, ctypes.byref(memo), out)
            assert tuple(out) == tuple(plain), (t, memo.terms_t)
            end = (ctypes.c_double * 6)()
            core.cc_disturbance_terms(ctypes.c_double(t + 1e-3), pert, act, end)
            assert memo.have_terms and memo.terms_t == t + 1e-3 and tuple(memo.terms) == tuple(end)
        # a memo of the same time and pose is taken as it is: a false one shows it was used
        core.cc_plant_step_memo(*args, ctypes.byref(CMemo(1, 0, start, (ctypes.c_double * 6)(*[9.0] * 6))), out)
        assert tuple(out) != tuple(plain)
        core.cc_plant_step_memo(*args, ctypes.byref(CMemo(0, 1, trig=CTrig(q[2], q[3], 0.5, 0.5, 0.5))), out)
        assert tuple(out) != tuple(plain)


@pytest.mark.slow
def test_planner_and_control_law_give_the_bits_of_the_python_core(core):
    rng = random.Random(2)
    ev = CEval()
    sc3, fo4 = (ctypes.c_double * 3)(), (ctypes.c_double * 4)()
    for _ in range(3000):
        c = _ctrl(params := _random_controller(rng))
        path = params.path
        t = rng.uniform(path.t0 - 2, path.tf + 2)
        if rng.random() < 0.2:  # the ends of the path, where the remedies act
            t = rng.choice([path.t0, path.tf, path.t0 + rng.uniform(0, 1e-3), path.tf - rng.uniform(0, 1e-3)])
        core.cc_time_scaling(ctypes.c_double(t), ctypes.byref(c.path), sc3)
        assert tuple(sc3) == planner.time_scaling(t, path)
        core.cc_blended_time_scaling(ctypes.c_double(t), ctypes.byref(c.path), ctypes.c_double(params.timing_blend),
                                     sc3)
        assert tuple(sc3) == planner.blended_time_scaling(t, path, params.timing_blend)
        core.cc_controller_time_scaling(ctypes.c_double(t), ctypes.byref(c), sc3)
        assert tuple(sc3) == control.controller_time_scaling(t, params)
        assert core.cc_peak_sigma_dot(ctypes.byref(c.path)) == planner.peak_sigma_dot(path)
        sd = rng.choice([0.0, -0.0, sc3[1], rng.uniform(-3, 3), 10 ** rng.uniform(-9, 0)])
        assert core.cc_gain_schedule(ctypes.c_double(sd), ctypes.byref(c)) == control.gain_schedule(sd, params)
        sigma = rng.uniform(path.x_start - 1, path.x_final + 1)
        core.cc_flat_output(ctypes.c_double(sigma), ctypes.byref(c.path), fo4)
        assert tuple(fo4) == planner.flat_output(sigma, path)
        q = (rng.uniform(-5, 30), rng.uniform(-15, 20), rng.uniform(-1.4, 1.4), rng.uniform(-1.4, 1.4))
        w1, dw1 = rng.uniform(0.3, 3), rng.uniform(-2, 2)
        Z = (rng.uniform(-5, 5), rng.uniform(-5, 5))
        init = rng.random() < 0.2
        rc = core.cc_evaluate_control(ctypes.c_double(t), _arr(q), ctypes.c_double(w1), ctypes.c_double(dw1),
                                      _arr(Z), ctypes.byref(c), int(init), None, ctypes.byref(ev))
        assert rc == 0
        py = control.evaluate_control(t, q, w1, dw1, Z, params, initialize=init)
        for name in ("t", "sigma", "sigma_dot", "u1", "u2", "W1", "w2", "x_r", "y_r", "theta_r", "phi_r"):
            assert getattr(ev, name) == getattr(py, name), name
        for name in ("zeta", "v", "vc", "Z", "s", "dZ"):
            assert tuple(getattr(ev, name)) == tuple(getattr(py, name)), name
        dsigma = rng.uniform(0, 0.01)
        nxt = (ctypes.c_double * 4)()
        core.cc_advance_controller_state(ctypes.c_double(w1), ctypes.c_double(dw1), ctypes.byref(ev),
                                         ctypes.c_double(dsigma), nxt)
        w1n, dw1n, Zn = control.advance_controller_state(w1, dw1, py, dsigma)
        assert tuple(nxt) == (w1n, dw1n, *Zn)
        init_state = (ctypes.c_double * 2)()
        core.cc_initial_controller_state(ctypes.byref(c), init_state)
        assert tuple(init_state) == control.initial_controller_state(params)[:2]


def test_the_singular_law_is_refused_like_the_python_core(core):
    params = ControllerParams()
    ev = CEval()
    rc = core.cc_evaluate_control(ctypes.c_double(0.0), _arr((2.0, 2.0, 0.1, 0.0)), ctypes.c_double(0.0),
                                  ctypes.c_double(0.0), _arr((0.0, 0.0)), ctypes.byref(_ctrl(params)), 1, None,
                                  ctypes.byref(ev))
    assert rc == 1
    with pytest.raises(control.SingularControl):
        control.evaluate_control(0.0, (2.0, 2.0, 0.1, 0.0), 0.0, 0.0, (0.0, 0.0), params, initialize=True)
    rc = core.cc_evaluate_control(ctypes.c_double(0.0), _arr((2.0, 2.0, 0.1, 0.0)), ctypes.c_double(1e-170),
                                  ctypes.c_double(0.0), _arr((0.0, 0.0)), ctypes.byref(_ctrl(params)), 1, None,
                                  ctypes.byref(ev))
    assert rc == 2  # w1^2 underflows: Python's ZeroDivisionError
    with pytest.raises(ZeroDivisionError):
        control.evaluate_control(0.0, (2.0, 2.0, 0.1, 0.0), 1e-170, 0.0, (0.0, 0.0), params, initialize=True)


def test_repr_of_a_double_is_pythons(core):
    core.cc_repr.restype = ctypes.c_char_p
    buf = ctypes.create_string_buffer(32)
    rng = random.Random(3)
    values = [0.0, -0.0, 1.0, 20.0, 0.1, 1e-5, 1e-4, 1e15, 1e16, 1.5e16, 123456789012345678.0, 5e-324,
              1.7976931348623157e308, math.inf, -math.inf, math.nan, 1.5310000000000001, 0.001, 2.0**-1074 * 3]
    values += [rng.uniform(-1e3, 1e3) for _ in range(2000)]
    values += [math.ldexp(rng.random(), rng.randint(-1074, 1023)) * rng.choice([1, -1]) for _ in range(2000)]
    values += doubles(40_000, seed=5).tolist()  # the set the kernel's writer is proved on, smaller
    for x in values:
        assert core.cc_repr(ctypes.c_double(x), buf).decode() == repr(x), x


def test_whole_set_checks_give_the_python_messages(core):
    msg = ctypes.create_string_buffer(1024)
    base = controller_params_to_values(ControllerParams())
    cases = [{"tf": -1.0}, {"x_final": 0.0}, {"k3": 5000.0}, {"tf": 1e-160}, {"x_final": 1e-160},
             {"y_final": 1e3}, {"y_final": 1e12}, {"L": 50.0, "y_final": 30.0}]
    for change in cases:
        values = dict(base, **change)
        try:
            controller_params_from_values(values)
            expected = None
        except InvalidParameter as e:
            expected = f"invalid parameter {e.name.split('.')[-1]} = {e.value!r}: {e}"
        p = ctypes_params(ControllerParams, values)
        rc = core.cc_check_controller(ctypes.byref(p), msg, 1024)
        assert (rc != 0) == (expected is not None), change
        if expected is not None:
            assert msg.value.decode() == expected


# --- the FMUs ------------------------------------------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("scenario", ["paper-ismc", "paper-vc", "nominal"])
def test_native_runs_write_the_same_results_csv_bytes(built, tmp_path, scenario, coupling):
    files = []
    for flavour, ssp in (("python", built["ssp"]), ("native", built["native"]["ssp"])):
        res = run_scenario(BUILTIN[scenario], ssp, tmp_path / flavour, RunSettings(coupling=coupling))
        files.append(res.results_path.read_bytes())
    assert files[0] == files[1]


def test_the_cli_runs_the_native_ssp(built, tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "carcosim.cli", "run", "paper-ismc", "--ssp",
                           str(built["native"]["ssp"]), "--stop", "2", "--quiet", "--out", str(out)],
                          capture_output=True, text=True)
    assert proc.returncode == 0 and "checks: all" in proc.stdout, proc.stdout + proc.stderr
    py = run_scenario(BUILTIN["paper-ismc"].with_settings(stop=2.0), built["ssp"], tmp_path / "py", RunSettings())
    assert (out / "results.csv").read_bytes() == py.results_path.read_bytes()


def _without(root):
    """A model description as a tree of (tag, attributes, children), minus what the flavours may differ in."""
    drop = {"guid", "generationTool"}
    return (root.tag, {k: v for k, v in root.attrib.items() if k not in drop},
            [_without(c) for c in root if c.tag != "SourceFiles"])


@pytest.mark.parametrize("model", ["CarPlant", "IsmcController"])
def test_the_model_descriptions_are_the_pythonfmu_ones(built, model):
    from xml.etree import ElementTree as ET

    trees = [ET.fromstring(zipfile.ZipFile(p).read("modelDescription.xml"))
             for p in (built[model], built["native"][model])]
    assert _without(trees[0]) == _without(trees[1])
    md = read_model_description(str(built["native"][model]))
    files = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
    names = set(zipfile.ZipFile(built["native"][model]).namelist())
    assert files and all(f"sources/{f}" in names for f in files)
    assert trees[1].get("guid") != trees[0].get("guid")


@pytest.mark.parametrize("model", ["CarPlant", "IsmcController"])
def test_the_native_binary_needs_libc_and_libm_only(built, model, tmp_path):
    folder = Path(extract(str(built["native"][model]), str(tmp_path / "x")))
    req = binary_requirements(folder / "binaries" / "linux64" / f"{model}.so")
    if shutil.which("readelf"):
        assert set(req["needed"]) <= {"libc.so.6", "libm.so.6"}, req
    assert req["glibcxx"] is None and req["rpath"] is None
    assert not any((folder / "resources").glob("*.py")) if (folder / "resources").is_dir() else True


def test_carcosim_validate_passes_the_native_fmus_and_ssp(built):
    from carcosim.ssp.validate import check_ssp

    for model in ("CarPlant", "IsmcController"):
        failed = [c for c in check_fmu(built["native"][model]) if not c["pass"]]
        assert not failed, failed
    failed = [c for c in check_ssp(built["native"]["ssp"]) if not c["pass"]]
    assert not failed, failed


@pytest.mark.slow
def test_the_native_build_is_reproducible(built, tmp_path):
    again = build_native_fmus(tmp_path)
    for model, path in again.items():
        assert path.read_bytes() == built["native"][model].read_bytes(), model


BARE_FMPY = '''
import sys
fmu, bare = sys.argv[1], sys.argv[2:] == ["--bare"]
for name in ("carcosim", "pythonfmu") if bare else ():
    try:
        __import__(name)
    except ImportError:
        pass
    else:
        raise SystemExit(f"{name} is importable")
from fmpy import simulate_fmu
r = simulate_fmu(fmu, stop_time=2.0, output_interval=1e-3, step_size=1e-3,
                 start_values={"u1": 1.0, "u2": 0.1} if "Plant" in fmu else {"x": 2.1, "y": 1.9})
names = [n for n in r.dtype.names if n != "time"]
for row in r:
    print(" ".join(float(row[n]).hex() for n in names))
'''


def _bare_site(tmp_path):
    """A folder holding fmpy and what it imports, and nothing else: carcosim and pythonfmu are not importable."""
    import attr
    import fmpy
    import lxml

    site = tmp_path / "site"
    site.mkdir()
    for mod in (fmpy, np, lxml, attr):
        src = Path(mod.__file__).parent
        (site / src.name).symlink_to(src)
    for extra in ("attrs", "numpy.libs"):
        cand = Path(np.__file__).parent.parent / extra
        if cand.exists():
            (site / extra).symlink_to(cand)
    return site


@pytest.mark.parametrize("model", ["CarPlant", "IsmcController"])
def test_native_fmus_run_in_fmpy_without_carcosim_or_pythonfmu(built, model, tmp_path):
    site = _bare_site(tmp_path)
    script = tmp_path / "bare.py"
    script.write_text(BARE_FMPY)
    # the native FMU in a Python that sees fmpy and its dependencies only (no site-packages, no environment)
    bare = subprocess.run([sys.executable, "-S", "-E", "-c",
                           f"import sys; sys.path.insert(0, {str(site)!r}); sys.argv = ['bare', "
                           f"{str(built['native'][model])!r}, '--bare']; exec(open({str(script)!r}).read())"],
                          env={"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}, capture_output=True, text=True,
                          cwd=tmp_path)
    assert bare.returncode == 0, bare.stderr[-2000:]
    # its pythonfmu twin in this test's Python
    twin = subprocess.run([sys.executable, str(script), str(built[model])], capture_output=True, text=True,
                          cwd=tmp_path)
    assert twin.returncode == 0, twin.stderr[-2000:]
    outs = [bare.stdout, twin.stdout]
    assert outs[0] == outs[1] and outs[0].count("\n") == 2001  # the same bits as the pythonfmu flavour


@pytest.mark.slow
@pytest.mark.parametrize("model", ["CarPlant", "IsmcController"])
def test_fmpy_rebuilds_the_binary_from_the_fmus_sources_with_the_same_bits(built, model, tmp_path):
    pytest.importorskip("cmake")
    from fmpy.build import build_platform_binary

    folder = Path(extract(str(built["native"][model]), str(tmp_path / "unzipped")))
    shutil.rmtree(folder / "binaries")
    (tmp_path / "cmake-build").mkdir()
    build_platform_binary(folder, tmp_path / "cmake-build")
    assert (folder / "binaries" / "linux64" / f"{model}.so").is_file()
    from test_runtime import CASES, run_fmpy

    sets, outputs = CASES[model]
    rebuilt = tmp_path / "rebuilt.fmu"
    with zipfile.ZipFile(rebuilt, "w") as z:
        for f in sorted(folder.rglob("*")):
            if f.is_file():
                z.write(f, f.relative_to(folder).as_posix())
    assert (run_fmpy(rebuilt, tmp_path / "rebuilt", 1000, 1e-3, outputs, sets)
            == run_fmpy(built[model], tmp_path / "built", 1000, 1e-3, outputs, sets))


def _interop_xy(tool, ssp, n):
    """x, y of the plant after each of n steps of 1 ms of paper-ismc, co-simulated by libcosim or ecos."""
    xy = []
    if tool == "libcosim":
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimObserver import CosimObserver

        log_output_level(CosimLogLevel.ERROR)
        ex = CosimExecution.from_ssp_file(str(ssp))
        obs = CosimObserver.create_last_value()
        ex.add_observer(obs)
        pi = ex.slave_index_from_instance_name("plant")
        vr = {v.name.decode(): v.reference for v in ex.slave_variables(pi)}
        for _ in range(n):
            assert ex.step(1)
            xy.append(tuple(obs.last_real_values(pi, [vr["x"], vr["y"]])))
    else:
        from ecospy import EcosSimulation

        sim = EcosSimulation(step_size=0.001, ssp_path=str(ssp))
        sim.init(parameter_set="paper-ismc")
        for _ in range(n):
            sim.step(1)
            xy.append((sim.get_real("plant::x"), sim.get_real("plant::y")))
        sim.terminate()
    return np.array(xy)


@pytest.mark.slow
@pytest.mark.parametrize("tool", ["libcosim", "ecos"])
def test_libcosim_and_ecos_run_the_native_ssp_with_the_bits_of_the_pythonfmu_one(built, tool, tmp_path,
                                                                                 monkeypatch):
    """In one tool, the native and the pythonfmu FMUs give the same bits. Against carcosim's Jacobi the tools agree
    to rounding only: libcosim and ecos count time in integer nanoseconds and hand the FMUs their own double of
    each communication point, which differs in the last bit from carcosim's t0 + n h at some n (the perturbation's
    sin(f t) then differs at 1e-16)."""
    pytest.importorskip("libcosimpy" if tool == "libcosim" else "ecospy")
    monkeypatch.setenv("TMPDIR", str(tmp_path))  # ecos extracts each .ssp there and leaves it
    n = 5000
    native = _interop_xy(tool, built["native"]["ssp"], n)
    assert np.array_equal(native, _interop_xy(tool, built["ssp"], n))
    ours = read_results(run_scenario(BUILTIN["paper-ismc"].with_settings(stop=n * 1e-3), built["native"]["ssp"],
                                     tmp_path, RunSettings(coupling="jacobi")).results_path)
    assert np.max(np.abs(native[:, 0] - ours["plant.x"][1:n + 1])) <= 1e-12
    assert np.max(np.abs(native[:, 1] - ours["plant.y"][1:n + 1])) <= 1e-12


def _log_lines(flavour_fmus, model, action):
    """The status and the log of ``action(fmu, vr)`` on a fresh instance (carcosim's Slave keeps the log)."""
    from carcosim.cosim.slave import open_slave

    s = open_slave("same", Path(flavour_fmus[model]))
    status = 0
    try:
        s.instantiate()
        md = read_model_description(str(flavour_fmus[model]))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        try:
            action(s.fmu, vr)
        except FMICallException as e:
            status = e.status
        return status, [line for line in s.log if not line.startswith("[OK]")]
    finally:
        s.close()


ACTIONS = {
    "L = 0": ("CarPlant", lambda f, vr: f.setReal([vr["L"]], [0.0])),
    "x0 = nan": ("CarPlant", lambda f, vr: f.setReal([vr["x0"]], [math.nan])),
    "substeps = 0": ("CarPlant", lambda f, vr: f.setInteger([vr["substeps"]], [0])),
    "phi_max below phi0": ("CarPlant", lambda f, vr: (f.setReal([vr["phi_max"], vr["phi0"]], [0.3, 0.5]),
                                                      f.setupExperiment(startTime=0.0), f.enterInitializationMode())),
    "tf = -1": ("IsmcController", lambda f, vr: (f.setReal([vr["tf"]], [-1.0]), f.setupExperiment(startTime=0.0),
                                                 f.enterInitializationMode())),
    "k3 not Hurwitz": ("IsmcController", lambda f, vr: (f.setReal([vr["k3"]], [1e4]),
                                                        f.setupExperiment(startTime=0.0),
                                                        f.enterInitializationMode())),
    "y_final too steep": ("IsmcController", lambda f, vr: (f.setReal([vr["y_final"]], [1e12]),
                                                           f.setupExperiment(startTime=0.0),
                                                           f.enterInitializationMode())),
    "M1 < 0": ("IsmcController", lambda f, vr: f.setReal([vr["M1"]], [-5.0])),
    "remedy = 4": ("IsmcController", lambda f, vr: f.setInteger([vr["remedy"]], [4])),
    "gain_cap = 0.5": ("IsmcController", lambda f, vr: f.setReal([vr["gain_cap"]], [0.5])),
    "timing_blend = 0": ("IsmcController", lambda f, vr: f.setReal([vr["timing_blend"]], [0.0])),
    "doStep before init": ("IsmcController", lambda f, vr: f.doStep(0.0, 1e-3)),
    "nan pose": ("IsmcController", lambda f, vr: (f.setupExperiment(startTime=0.0), f.enterInitializationMode(),
                                                  f.exitInitializationMode(), f.setReal([vr["x"]], [math.nan]),
                                                  f.getReal([vr["u1"]]), f.doStep(0.0, 1e-3))),
    "nan input": ("CarPlant", lambda f, vr: (f.setupExperiment(startTime=0.0), f.enterInitializationMode(),
                                             f.exitInitializationMode(), f.setReal([vr["u2"]], [math.inf]),
                                             f.doStep(0.0, 1e-3))),
    "time ahead": ("CarPlant", lambda f, vr: (f.setupExperiment(startTime=0.0), f.enterInitializationMode(),
                                              f.exitInitializationMode(), f.doStep(0.5, 1e-3))),
    "fixed after init": ("IsmcController", lambda f, vr: (f.setupExperiment(startTime=0.0),
                                                          f.enterInitializationMode(), f.exitInitializationMode(),
                                                          f.setReal([vr["L"]], [2.0]))),
    "bad serialized state": ("CarPlant", lambda f, vr: f.deSerializeFMUstate(b"CCS1" + bytes(40))),
}


@pytest.mark.parametrize("case", list(ACTIONS))
def test_each_refusal_gives_the_same_status_and_message_in_both_flavours(built, case):
    model, action = ACTIONS[case]
    python = _log_lines(built, model, action)
    native = _log_lines(built["native"], model, action)
    assert python[0] == native[0] and python[0] in (2, 3), (python, native)  # discard or error, never fatal
    assert native[1], "the native FMU said nothing"
    assert python[1] == native[1]


@pytest.mark.slow
def test_the_refusals_are_clean_under_valgrind(built, c_host, tmp_path):  # noqa: F811
    """The C host's illegal call sequences and a bad parameter, against both native FMUs, under valgrind."""
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.fail("valgrind is not installed (.ci/run installs it)")
    from test_fmi_contract import C_SCRIPTS

    for model, outputs in (("CarPlant", ["x", "y"]), ("IsmcController", ["u1", "s1"])):
        for calls, _expected in C_SCRIPTS:
            proc = run_c_host(c_host, built["native"][model], tmp_path, 1, 1e-3, outputs, sets=[("L", 2.0)],
                              script=calls, wrapper=[valgrind, "--error-exitcode=99", "--leak-check=full",
                                                     "--errors-for-leak-kinds=definite", "-q"])
            assert proc.returncode == 0, proc.stderr[-3000:]
        proc = run_c_host(c_host, built["native"][model], tmp_path, 200, 1e-3, outputs, sets=[("L", 0.0)],
                          wrapper=[valgrind, "--error-exitcode=99", "-q"])
        assert proc.returncode != 99, proc.stderr[-3000:]
        assert "invalid parameter L = 0.0" in proc.stderr


@pytest.mark.parametrize("corrupt", ["nan parameter", "wrong size", "wrong variable count"])
def test_a_hostile_serialized_state_is_refused_by_the_native_fmu(built, corrupt):
    """A serialized state is input from outside: its parameters are checked like new values, its layout exactly."""
    import struct

    from carcosim.cosim.slave import open_slave

    s = open_slave("hostile", Path(built["native"]["CarPlant"]))
    try:
        s.instantiate()
        s.enter_initialization(0.0, 1.0)
        s.exit_initialization()
        blob = bytearray(s.fmu.serializeFMUstate(s.fmu.getFMUstate()))
        if corrupt == "nan parameter":  # header (16: magic, word, time), then real[0] = L
            blob[16:24] = struct.pack("<d", math.nan)
        elif corrupt == "wrong size":
            blob = blob[:-1]
        else:
            blob[4:8] = struct.pack("<I", 9999)
        with pytest.raises(FMICallException) as e:
            s.fmu.deSerializeFMUstate(bytes(blob))
        assert e.value.status == 3
        expected = "invalid value of L" if corrupt == "nan parameter" else "not a serialized state of this FMU"
        assert any(expected in line for line in s.log), s.log
        s.fmu.doStep(0.0, 1e-3)  # still usable
    finally:
        s.close()


def test_the_native_switch_and_the_study_refuse_bad_input_in_one_line(built, tmp_path):
    cli = [sys.executable, "-m", "carcosim.cli"]
    both = subprocess.run(cli + ["run", "paper-ismc", "--native", "--ssp", str(built["ssp"])], capture_output=True,
                          text=True, cwd=tmp_path)
    assert both.returncode == 2 and "not allowed with argument" in both.stderr
    missing = subprocess.run(cli + ["study", "--native", "--out", "o"], capture_output=True, text=True, cwd=tmp_path)
    assert missing.returncode == 2 and "build/native/CarIsmc.ssp does not exist" in missing.stderr
    assert "carcosim build --native" in missing.stderr and "Traceback" not in missing.stderr
    assert not (tmp_path / "o").exists()


NATIVE_ALONE = '''
import sys
sys.modules["pythonfmu"] = None  # pythonfmu cannot be imported in this process
from carcosim.fmu import runtime
def refuse(*args, **kwargs):
    raise SystemExit("the native build compiled the Python runtime")
runtime.compile_python_runtime = refuse
from carcosim.fmu.native import build_native_fmus, build_native_fmus3
fmus = build_native_fmus(sys.argv[1])
fmus3 = build_native_fmus3(sys.argv[1] + "/fmi3")
print(fmus["CarPlant"], fmus3["CarPlant"])
'''


@pytest.mark.slow
def test_the_native_build_needs_neither_pythonfmu_nor_the_python_build(built, tmp_path):
    """The native FMUs' model descriptions are generated from the declarations, as the pythonfmu ones: a process in
    which pythonfmu cannot be imported and the Python runtime is never compiled builds the same native FMUs, byte for
    byte, as carcosim's full build."""
    script = tmp_path / "alone.py"
    script.write_text(NATIVE_ALONE)
    proc = subprocess.run([sys.executable, str(script), str(tmp_path / "out")], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    for model in ("CarPlant", "IsmcController"):
        assert (tmp_path / "out" / f"{model}.fmu").read_bytes() == built["native"][model].read_bytes(), model
        assert (tmp_path / "out" / "fmi3" / f"{model}.fmu").read_bytes() == \
            built["native"]["fmi3"][model].read_bytes(), model
