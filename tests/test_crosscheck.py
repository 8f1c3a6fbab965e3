"""carcosim validate against reference results (issue 43, item 1): the FMI cross-check layout (Model_ref.csv,
Model_in.csv, Model_ref.opt beside Model.fmu), the tolerance tube with events, findings per variable, JUnit, plots,
writing a reference. The FMUs are foreign.c (tests/data/foreign), compiled here: an integrator x' = k u (explicit
Euler, x += h k u) and a gain x = k u (-DGAIN)."""

from __future__ import annotations

import json
import subprocess
import sys
from xml.etree import ElementTree as ET

import numpy as np
import pytest

import foreign_fmus

from carcosim.fmu.crosscheck import compare_signal


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    folder = tmp_path_factory.mktemp("crosscheck")
    return {"integrator": foreign_fmus.build(folder, "Integ", edit=foreign_fmus.outputs_on_states_only),
            "gain": foreign_fmus.build(folder, "Gain", fmi=3, defines=["GAIN"], edit=foreign_fmus.gain)}


def _validate(*args, cwd=None):
    proc = subprocess.run([sys.executable, "-m", "carcosim.cli", "validate", *map(str, args), "--json"],
                          capture_output=True, text=True, timeout=300, cwd=cwd)
    assert "Traceback" not in proc.stderr, proc.stderr
    report = json.loads(proc.stdout) if proc.stdout.strip() else {}
    checks = {c["check"]: c for file_checks in report.values() for c in file_checks}
    return proc.returncode, checks, proc.stderr


def _copy(fmu, folder, name):
    target = folder / f"{name}.fmu"
    target.write_bytes(fmu.read_bytes())
    return target


def test_a_written_reference_passes_and_one_signal_shifted_after_some_time_fails_naming_it(fmus, tmp_path):
    """--write-reference on the integrator driven by a ramp (Model_in.csv beside it) writes Model_ref.csv and
    Model_ref.opt; validating it again finds them and passes, every variable within the tube. The same reference
    with x 3 % higher from t = 0.5 s fails, naming x, the first time it leaves the tube and by how much; the other
    signals still pass; JUnit holds one case per compared variable; --plot draws the failing signal."""
    fmu = _copy(fmus["integrator"], tmp_path, "Model")
    (tmp_path / "Model_in.csv").write_text("time,u\n0,1\n0.5,3\n1,0\n")
    (tmp_path / "Model_ref.opt").write_text("StartTime, 0.0\nStopTime, 1.0\nStepSize, 0.01\n")
    status, checks, err = _validate(fmu, "--write-reference")
    assert status == 0 and checks["write reference"]["status"] == "pass", checks
    assert "101 rows of 3 outputs" in checks["write reference"]["detail"]
    status, checks, err = _validate(fmu)
    assert status == 0, checks
    assert {k for k in checks if k.startswith("reference ")} == {"reference x", "reference count", "reference positive"}
    ref = (tmp_path / "Model_ref.csv").read_text().splitlines()
    header, rows = ref[0], [line.split(",") for line in ref[1:]]
    x_at = header.split(",").index('"x"')
    for row in rows:
        if float(row[0]) >= 0.5:
            row[x_at] = repr(float(row[x_at]) * 1.03)
    (tmp_path / "Model_ref.csv").write_text("\n".join([header] + [",".join(r) for r in rows]) + "\n")
    status, checks, err = _validate(fmu, "--junit", tmp_path / "junit.xml", "--plot", tmp_path / "plots")
    assert status == 1, checks
    x = checks["reference x"]
    assert x["status"] == "fail" and x["detail"].startswith("leaves the tube at t = 0.5 s by "), x
    assert checks["reference count"]["status"] == "pass" and checks["reference positive"]["status"] == "pass"
    cases = {c.get("name"): c for c in ET.parse(tmp_path / "junit.xml").getroot().iter("testcase")}
    assert {"reference x", "reference count", "reference positive"} <= set(cases)
    assert cases["reference x"].find("failure") is not None and cases["reference count"].find("failure") is None
    assert [p.name for p in (tmp_path / "plots").iterdir()] == ["Model.x.png"]


def test_an_explicit_euler_fmu_against_an_exact_reference_fails_saying_by_how_much(fmus, tmp_path):
    """The integrator steps x += h k u (explicit Euler) with u = t from the inputs; the exact solution, x = t^2 / 2,
    written here, is off by h t / 2 at t: 0.5 % at t = 1 with h = 0.01, outside the default tube (0.1 % of the
    signal's magnitude), and the finding says how far; a tube of 1 % passes it."""
    fmu = _copy(fmus["integrator"], tmp_path, "Ramp")
    (tmp_path / "Ramp_in.csv").write_text("time,u\n0,0\n1,1\n")
    t = np.round(np.arange(101) * 0.01, 10)
    (tmp_path / "Ramp_ref.csv").write_text("time,x\n" + "".join(f"{a!r},{a * a / 2!r}\n" for a in map(float, t)))
    (tmp_path / "Ramp_ref.opt").write_text("StartTime, 0\nStopTime, 1\nStepSize, 0.01\nRelTol, 1e-6\n")
    status, checks, _ = _validate(fmu)
    x = checks["reference x"]
    assert status == 1 and x["status"] == "fail", checks
    deviation = float(x["detail"].split(" by ")[1].split(" ")[0])
    h = 0.01
    t_out = float(x["detail"].split("t = ")[1].split(" s")[0])
    assert abs(deviation - h * t_out / 2) < 1e-9, x  # Euler's error of the ramp, x_n = h^2 n (n - 1) / 2
    status, checks, _ = _validate(fmu, "--rtol", "0.01")
    assert status == 0 and checks["reference x"]["status"] == "pass", checks


def _gain_case(folder, fmus, event_in, reference_rows):
    fmu = _copy(fmus["gain"], folder, "Step")
    (folder / "Step_in.csv").write_text(f"time,u\n0,0\n{event_in},0\n{event_in},1\n0.1,1\n")
    (folder / "Step_ref.opt").write_text("StartTime, 0\nStopTime, 0.1\nStepSize, 0.01\n")
    (folder / "Step_ref.csv").write_text("time,x\n" + "".join(f"{t},{x}\n" for t, x in reference_rows))
    return fmu


def test_an_event_one_step_late_fails_and_a_reference_of_events_passes_the_same_events(fmus, tmp_path):
    """The gain x = u with a step of u at 0.05 s: its co-simulation results (written with --write-reference: no
    duplicate rows) fail the gain whose step comes one communication step later, at the step's time. A reference
    with the event as two rows of one time passes the FMU with that event, on the communication grid or off it
    (fmpy then makes a communication point of the input's event: the run shows one side there); the same reference
    with the event at another time fails."""
    right = tmp_path / "right"
    right.mkdir()
    fmu = _gain_case(right, fmus, 0.05, [])
    (right / "Step_ref.csv").unlink()
    assert _validate(fmu, "--write-reference")[0] == 0
    written = (right / "Step_ref.csv").read_text()
    late = tmp_path / "late"
    late.mkdir()
    fmu = _gain_case(late, fmus, 0.06, [])
    (late / "Step_ref.csv").write_text(written)
    status, checks, _ = _validate(fmu)
    assert status == 1 and checks["reference x"]["detail"].startswith("leaves the tube at t = 0.06 s by 1"), checks
    rows_at = {0.05: [(0.0, 0), (0.04, 0), (0.05, 0), (0.05, 1), (0.06, 1), (0.1, 1)],
               0.055: [(0.0, 0), (0.05, 0), (0.055, 0), (0.055, 1), (0.06, 1), (0.1, 1)],
               0.03: [(0.0, 0), (0.03, 0), (0.03, 1), (0.04, 1), (0.1, 1)]}
    for event, rows in rows_at.items():
        folder = tmp_path / f"event-{event}"
        folder.mkdir()
        fmu = _gain_case(folder, fmus, event if event != 0.03 else 0.05, rows)
        status, checks, _ = _validate(fmu)
        if event == 0.03:  # the FMU's step is at 0.05: at 0.04 it still says 0
            assert status == 1 and checks["reference x"]["detail"].startswith("leaves the tube at t = 0.04 s"), checks
        else:
            assert status == 0 and checks["reference x"]["status"] == "pass", (event, checks)


@pytest.mark.parametrize("case", ["back", "unknown", "garbage", "cell", "header", "not-input", "opt"])
def test_a_bad_reference_is_a_finding_never_a_traceback(fmus, tmp_path, case):
    fmu = _copy(fmus["integrator"], tmp_path, "Bad")
    (tmp_path / "Bad_ref.csv").write_text({
        "back": "time,x\n0,0\n0.5,1\n0.4,1\n", "unknown": '"time","x","nothing"\n0,0,0\n0.1,0.1,0\n',
        "garbage": "time,x\n0,zero\n", "header": "t,x\n0,0\n", "cell": "time,x\n0,0\n0.1,zero\n"}.get(
            case, "time,x\n0,0\n0.01,0.01\n"))
    if case == "not-input":
        (tmp_path / "Bad_in.csv").write_text("time,x\n0,1\n")
    if case == "opt":
        (tmp_path / "Bad_ref.opt").write_text("StartTime, 0\nStopTime, 0\n")
    status, checks, _ = _validate(fmu)
    said = {"back": "time goes back in data row 3", "unknown": "names nothing, which the FMU has no variable of",
            "garbage": "x (Real) holds text, not numbers", "header": "the first column must be time",
            "cell": "not a table of numbers: x is 'zero' in data row 2",
            "not-input": "name x, which are no inputs of the FMU", "opt": "StopTime 0.0 is not after StartTime"}[case]
    assert status == 1 and said in checks["reference"]["detail"], checks
    if case == "unknown":  # the known columns are compared all the same
        assert checks["reference x"]["status"] == "pass", checks


def test_the_tube_passes_a_run_on_the_reference_and_fails_one_a_little_off():
    """compare_signal alone: within atol + rtol x scale passes; a value just outside fails at its time."""
    t = np.linspace(0, 1, 11)
    y = np.sin(t)
    assert compare_signal(t, y, t, y, 1e-12, 0.0).passed
    off = y.copy()
    off[7] += 2e-3
    found = compare_signal(t, off, t, y, 0.0, 1e-3, scale=1.0)
    assert not found.passed and found.first_outside == t[7] and abs(found.deviation_there - 2e-3) < 1e-15
    assert compare_signal(t, off, t, y, 0.0, 3e-3, scale=1.0).passed


def test_reference_times_inside_the_runs_step_across_an_event_are_not_compared():
    """An event of the reference (two rows of one time) between two points of the run: the run has no value in
    that step (its interpolation crosses the jump), so the reference times inside it are left out, and said; the
    same reference without the duplicate row (no event declared) fails there; at an event on a point of the run,
    either side's value passes, and a value of neither fails."""
    t = np.round(np.arange(11) * 0.01, 10)
    y = (t >= 0.06).astype(float)  # the run: 0 up to 0.05, 1 from 0.06
    t_ref = np.array([0.0, 0.05, 0.055, 0.055, 0.06, 0.1])
    y_ref = np.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0])
    found = compare_signal(t, y, t_ref, y_ref, 1e-9, 0.0)
    assert found.passed and found.skipped == 2 and found.points == 4, found
    assert not compare_signal(t, y, t_ref[[0, 1, 2, 4, 5]], y_ref[[0, 1, 2, 4, 5]], 1e-9, 0.0).passed
    on_grid = np.array([0.0, 0.05, 0.06, 0.06, 0.1])
    for at_event, passes in ((0.0, True), (1.0, True), (0.5, False)):
        run = np.where(t < 0.06, 0.0, 1.0)
        run[6] = at_event
        found = compare_signal(t, run, on_grid, np.array([0.0, 0.0, 0.0, 1.0, 1.0]), 1e-9, 0.0)
        assert found.passed == passes and found.skipped == 0, (at_event, found)


@pytest.mark.slow
def test_the_built_fmus_pass_their_shipped_references_and_a_moved_trajectory_fails(built, tmp_path):
    """carcosim build places each FMU's cross-check files beside it (fmu_src/<folder>/NAME_in.csv, _ref.csv,
    _ref.opt); every flavour, pythonfmu, native and native FMI 3.0, gives their bits (largest deviation 0). The
    CarPlant driven 1 % faster than its reference's inputs fails, naming the position and the first time out."""
    fmus = [built["CarPlant"], built["IsmcController"], built["native"]["CarPlant"],
            built["native"]["IsmcController"], built["native"]["fmi3"]["CarPlant"],
            built["native"]["fmi3"]["IsmcController"]]
    proc = subprocess.run([sys.executable, "-m", "carcosim.cli", "validate", *map(str, fmus), "--json"],
                          capture_output=True, text=True, timeout=300)
    report = json.loads(proc.stdout)
    assert proc.returncode == 0, report
    for fmu, checks in report.items():
        compared = [c for c in checks if c["check"].startswith("reference ")]
        assert len(compared) == (4 if "CarPlant" in fmu else 10), (fmu, checks)
        assert all(c["status"] == "pass" and "(largest deviation 0)" in c["detail"] for c in compared), fmu
    plant = _copy(built["CarPlant"], tmp_path, "CarPlant")
    for suffix in ("_ref.csv", "_ref.opt"):
        (tmp_path / f"CarPlant{suffix}").write_bytes(built["CarPlant"].with_name(f"CarPlant{suffix}").read_bytes())
    rows = built["CarPlant"].with_name("CarPlant_in.csv").read_text().splitlines()
    faster = [rows[0]] + [",".join([t, repr(float(u1) * 1.01), u2]) for t, u1, u2 in (r.split(",") for r in rows[1:])]
    (tmp_path / "CarPlant_in.csv").write_text("\n".join(faster) + "\n")
    status, checks, _ = _validate(plant)
    assert status == 1 and checks["reference x"]["status"] == "fail", checks
    assert checks["reference x"]["detail"].startswith("leaves the tube at t = "), checks


def test_the_api_lists_are_the_headers_functions():
    """carcosim.fmu.api's lists, by interface, are together exactly the functions each standard's header declares,
    in its order (fmu_src's copies, fmpy's headers)."""
    import re
    from pathlib import Path

    from carcosim.fmu.api import FUNCTIONS, required_functions

    for version in (2, 3):
        header = (Path(__file__).parents[1] / "fmu_src" / f"fmi{version}_headers" / f"fmi{version}Functions.h")
        declared = re.findall(rf"FMI{version}_Export\s+fmi{version}\w+TYPE\s+(fmi{version}\w+);", header.read_text())
        listed = [f for group in FUNCTIONS[version].values() for f in group]
        assert listed == declared, version
    cs = required_functions(3, ["coSimulation"])
    assert "fmi3InstantiateCoSimulation" in cs and "fmi3InstantiateModelExchange" not in cs and "fmi3DoStep" in cs
    assert "fmi2GetDerivatives" not in required_functions(2, ["coSimulation"])


@pytest.mark.parametrize("fmi, missing", [(2, "fmi2GetDirectionalDerivative"), (3, "fmi3GetAdjointDerivative")])
def test_a_binary_missing_a_required_export_fails_naming_it(tmp_path, fmi, missing):
    """FMI 2.0 and 3.0 require every function of a declared interface to be exported (returning an error where a
    capability is not supported): a binary without one fails the exports check, naming it; the same FMU with
    every function passes."""
    bad = foreign_fmus.build(tmp_path, f"Short{fmi}", fmi=fmi, omit=[missing])
    good = foreign_fmus.build(tmp_path, f"Whole{fmi}", fmi=fmi)
    status, checks, _ = _validate(bad)
    assert status == 1 and checks["exports"]["status"] == "fail", checks
    assert f"does not export {missing}, which FMI {fmi}.0 requires" in checks["exports"]["detail"], checks
    status, checks, _ = _validate(good)
    assert checks["exports"]["status"] == "pass", checks


@pytest.mark.parametrize("fmi", [2, 3])
def test_a_declared_fmu_state_must_restore_the_run_and_survive_serialization(tmp_path, fmi):
    """Issue 43, item 2: foreign.c with -DSTATES (its state: x, u, k, time, count) passes the state check, set back
    and through serialization into a new instance; with -DBROKEN_SET_STATE (set returns OK, restores nothing) it
    fails, naming the output, the time and both values; without FMU states declared the check is a skip."""
    good = foreign_fmus.build(tmp_path, f"States{fmi}", fmi=fmi, defines=["STATES"], edit=foreign_fmus.with_states)
    broken = foreign_fmus.build(tmp_path, f"Broken{fmi}", fmi=fmi, defines=["STATES", "BROKEN_SET_STATE"],
                                edit=foreign_fmus.with_states)
    plain = foreign_fmus.build(tmp_path, f"Plain{fmi}", fmi=fmi)
    status, checks, _ = _validate(good)
    state = checks["FMU state"]
    assert status == 0 and state["status"] == "pass" and "through serialization" in state["detail"], checks
    status, checks, _ = _validate(broken)
    state = checks["FMU state"]
    assert status == 1 and state["status"] == "fail", checks
    set_call = "fmi3SetFMUState" if fmi == 3 else "fmi2SetFMUstate"
    assert state["detail"].startswith(f"after {set_call} back, x at t = 0.06 s is ") and "not restored" in \
        state["detail"], state
    status, checks, _ = _validate(plain)
    assert status == 0 and checks["FMU state"]["status"] == "skip", checks


@pytest.mark.parametrize("fmi", [2, 3])
def test_calls_out_of_their_state_are_answered_with_an_error_and_instances_leave_nothing(tmp_path, fmi):
    """Issue 43, item 3: foreign.c refuses a step before initialization and after termination and a value
    reference no variable has (each answered with an error status: pass), and 200 instantiate/free cycles leave
    the process as it was; built with -DLAX_STATES it steps in any state, which is a warning naming the calls
    (exit 0, a finding under --strict)."""
    strict = foreign_fmus.build(tmp_path, f"Strict{fmi}", fmi=fmi)
    lax = foreign_fmus.build(tmp_path, f"Lax{fmi}", fmi=fmi, defines=["LAX_STATES"])
    status, checks, _ = _validate(strict)
    assert status == 0 and checks["calls out of their state"]["status"] == "pass", checks
    assert checks["instantiate and free"]["status"] == "pass", checks
    status, checks, _ = _validate(lax)
    calls = checks["calls out of their state"]
    assert status == 0 and calls["status"] == "warn", checks
    step = "fmi3DoStep" if fmi == 3 else "fmi2DoStep"
    assert f"{step} before initialization" in calls["detail"] and f"{step} after" in calls["detail"], calls
    assert "value reference" not in calls["detail"]  # that one it refuses
    assert _validate(lax, "--strict")[0] == 1


def test_every_check_names_a_rule_of_the_catalogue_which_the_readme_lists(built, tmp_path):
    """Issue 43, item 4: --rules prints every rule with what it enforces; every check of a real validation (our
    FMUs with their references, the .ssp) names a rule of the catalogue, in text, JSON and JUnit; the README lists
    the rules and what is not checked, as the catalogue says."""
    from pathlib import Path

    from carcosim.fmu.rules import NOT_CHECKED, RULES

    proc = subprocess.run([sys.executable, "-m", "carcosim.cli", "validate", "--rules"], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0
    for rule in RULES:
        assert f"  {rule.id:<18} {rule.statement}" in proc.stdout and f"({rule.source})" in proc.stdout, rule.id
    files = [built["native"]["CarPlant"], built["native"]["fmi3"]["IsmcController"], built["native"]["ssp"]]
    proc = subprocess.run([sys.executable, "-m", "carcosim.cli", "validate", *map(str, files), "--json", "--junit",
                           str(tmp_path / "j.xml")], capture_output=True, text=True, timeout=300)
    ids = {r.id for r in RULES}
    checks = [c for cs in json.loads(proc.stdout).values() for c in cs]
    assert proc.returncode == 0 and all(c["rule"] in ids for c in checks), [c for c in checks if c["rule"] not in ids]
    junit = [(case.get("name"), case.find("properties/property").get("value"))
             for case in ET.parse(tmp_path / "j.xml").getroot().iter("testcase")]
    assert [r for _n, r in junit] == [c["rule"] for c in checks]
    readme = (Path(__file__).parents[1] / "README.md").read_text()
    for rule in RULES:
        assert f"| `{rule.id}` | {rule.statement} | {rule.source} |" in readme, rule.id
    for line in NOT_CHECKED:
        assert f"- {line}\n" in readme, line


def test_a_waived_rule_is_reported_as_waived_and_an_unknown_one_refused(tmp_path):
    broken = foreign_fmus.build(tmp_path, "Broken", defines=["STATES", "BROKEN_SET_STATE"],
                                edit=foreign_fmus.with_states)
    status, checks, _ = _validate(broken, "--ignore", "fmu-state", "--junit", tmp_path / "j.xml")
    state = checks["FMU state"]
    assert status == 0 and state["status"] == "waived" and state["detail"].startswith(
        "waived (--ignore fmu-state), it was fail: after fmi2SetFMUstate back"), state
    case = next(c for c in ET.parse(tmp_path / "j.xml").getroot().iter("testcase") if c.get("name") == "FMU state")
    assert case.find("skipped").get("message").startswith("waived (--ignore fmu-state)")
    text = subprocess.run([sys.executable, "-m", "carcosim.cli", "validate", str(broken), "--ignore", "fmu-state"],
                          capture_output=True, text=True, timeout=120).stdout
    assert "1 waived)" in text and "WAIVED FMU state: waived" in text and "[rule fmu-state]" in text, text
    proc = subprocess.run([sys.executable, "-m", "carcosim.cli", "validate", str(broken), "--ignore", "states"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "--ignore states: no such rule" in proc.stderr and "Traceback" not in proc.stderr


def test_a_crash_in_the_state_check_keeps_the_smoke_runs_answer_and_names_the_call(tmp_path):
    """The smoke run, the state and the misuse checks share one isolated child, each answer streamed to the parent
    as soon as it is known: an FMU that crashes when asked for its state keeps its passed smoke run, fails the
    state check naming the signal and the call, and the checks after it are not made."""
    fmu = foreign_fmus.build(tmp_path, "CrashState", defines=["STATES", "CRASH_IN_GET_STATE"],
                             edit=foreign_fmus.with_states)
    status, checks, _ = _validate(fmu)
    assert status == 1 and checks["smoke run (co-simulation)"]["status"] == "pass", checks
    state = checks["FMU state"]
    assert state["status"] == "fail" and "crashed the process (SIGSEGV) in fmi2GetFMUstate" in state["detail"], state
    assert "calls out of their state" not in checks and "instantiate and free" not in checks
