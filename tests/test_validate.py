"""``carcosim validate`` on FMUs and systems carcosim did not write (tests/foreign_fmus.py: C against the FMI 2.0
and 3.0 headers fmpy ships; pythonfmu's stock tooling): valid ones pass whatever their variable types, version or
interface, broken ones are findings that name the culprit, and an FMU that crashes, hangs or eats memory never
takes the validator down."""

import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import psutil
import pytest

import foreign_fmus as foreign
from carcosim.fmu.validate import ValidateOptions, check_fmu

CARCOSIM = [sys.executable, "-m", "carcosim.cli"]


def _validate(*args, cwd, env=None, timeout=120):
    return subprocess.run(CARCOSIM + ["validate", *map(str, args)], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=env)


def _by_name(checks):
    return {c["check"]: c for c in checks}


@pytest.fixture(scope="module")
def zoo(tmp_path_factory):
    """The foreign FMUs, built once: ``{name: path}``."""
    d = tmp_path_factory.mktemp("foreign")
    fmus = {
        "typed2": foreign.build(d, "Typed2"),
        "typed3": foreign.build(d, "Typed3", fmi=3),
        "me2": foreign.build(d, "Exchange2", interfaces=("me",)),
        "crash": foreign.build(d, "Crash", defines=["CRASH_IN_INSTANTIATE"]),
        "hang": foreign.build(d, "Hang", defines=["HANG_IN_DOSTEP"]),
        "nan2": foreign.build(d, "Nan2", defines=["NAN_AFTER=3"]),
        "nan3": foreign.build(d, "Nan3", fmi=3, defines=["NAN_AFTER=3"]),
        "nan_me": foreign.build(d, "NanExchange", interfaces=("me",), defines=["NAN_AFTER=3"]),
        "eat": foreign.build(d, "Eat", defines=["EAT_MEMORY"]),
        "logs": foreign.build(d, "Logs", defines=["LOG_EVERY_STEP"]),
        "fork": foreign.build(d, "Forks", defines=["FORK_HELPER"]),
        "closer": foreign.build(d, "Closer", defines=["CLOSE_FDS_IN_DOSTEP"]),
        "closer3": foreign.build(d, "Closer3", fmi=3, defines=["CLOSE_FDS_IN_DOSTEP"]),
        "signaller": foreign.build(d, "Signaller", defines=["SIGNAL_PARENT=SIGTERM"]),
        "signaller3": foreign.build(d, "Signaller3", fmi=3, defines=["SIGNAL_PARENT=SIGINT"]),
        "daemon": foreign.build(d, "Daemon", defines=["START_DAEMON"]),
        "flood": foreign.build(d, "Flood", defines=["FLOOD_OUTPUT=200"]),
        "raise": foreign.build(d, "Raise", defines=["RAISE_MEMORY_LIMIT"]),
        "dangling": foreign.build(d, "Dangling", edit=lambda t: t.replace('<Unknown index="3"/>',
                                                                         '<Unknown index="9"/>')),
        "no_binary": foreign.build(d, "Elsewhere", binary=False),
        "other_id": foreign.build(d, "Renamed", edit=lambda t: t.replace('modelIdentifier="Renamed"',
                                                                        'modelIdentifier="Other"')),
    }
    # a binary built for another platform only: the linux64 folder renamed, as a win64-only FMU would be
    src = fmus["typed2"]
    fmus["win_only"] = d / "WinOnly.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(fmus["win_only"], "w") as zout:
        for item in zin.infolist():
            zout.writestr(item.filename.replace("binaries/linux64/Typed2.so", "binaries/win64/Typed2.dll"),
                          zin.read(item))
    return fmus


@pytest.fixture(scope="module")
def pythonfmu_typed(tmp_path_factory):
    """An FMU made with pythonfmu's stock build (its own C++ wrapper), Real, Integer, Boolean and String outputs."""
    d = tmp_path_factory.mktemp("pythonfmu")
    script = Path(__file__).parent / "data" / "pythonfmu_typed" / "TypedOutputs.py"
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(d)], check=True,
                   capture_output=True)
    return d / "TypedOutputs.fmu"


# --- valid FMUs pass, whatever their types, FMI version or interface ---------------------------------------------

def _passed_but_states(checks, co_simulation: bool = True) -> bool:
    """Every check passed, but the FMU state check of a co-simulation FMU that declares no FMU state: a skip."""
    states = [c for c in checks if c["check"] == "FMU state"]
    if [c["status"] for c in states] != (["skip"] if co_simulation else []):
        return False
    return all(c["status"] == "pass" for c in checks if c["check"] != "FMU state")


@pytest.mark.parametrize("name,interface", [("typed2", "co-simulation"), ("typed3", "co-simulation"),
                                            ("me2", "model exchange")])
def test_valid_foreign_fmus_pass_with_every_output_read_by_its_type(zoo, name, interface):
    checks = check_fmu(zoo[name])
    assert _passed_but_states(checks, interface == "co-simulation"), checks
    smoke = _by_name(checks)[f"smoke run ({interface})"]
    if interface == "co-simulation":  # the DefaultExperiment: 0 to 0.1 s in steps of 0.01 s
        assert "10 step(s) of 0.01 s" in smoke["detail"], smoke
        assert all(t in smoke["detail"] for t in ("Boolean", "String")), smoke
        assert ("1 Int32" if name == "typed3" else "1 Integer") in smoke["detail"], smoke
    else:
        assert "model-exchange simulation from t = 0.0 to 0.1 s" in smoke["detail"], smoke


def test_an_fmi3_fmu_is_looked_for_in_its_own_platform_folder(zoo):
    binary = _by_name(check_fmu(zoo["typed3"], ValidateOptions(smoke=False)))["binary"]
    assert binary["detail"] == "binaries/x86_64-linux/Typed3.so", binary


def test_a_pythonfmu_stock_fmu_with_every_type_passes(pythonfmu_typed):
    checks = check_fmu(pythonfmu_typed)
    # pythonfmu's own wrapper steps before initialization and after termination (returns OK): a warning, said
    calls = _by_name(checks)["calls out of their state"]
    assert calls["status"] == "warn" and "fmi2DoStep before initialization" in calls["detail"], calls
    assert _passed_but_states([c for c in checks if c is not calls]), checks
    assert "1 Boolean, 1 Integer, 1 Real, 1 String" in _by_name(checks)["smoke run (co-simulation)"]["detail"]


# --- findings name the culprit ------------------------------------------------------------------------------

@pytest.mark.parametrize("name,check,culprit", [
    ("nan2", "smoke run (co-simulation)", "output x (valueReference 0) is nan at t = 0.03 s"),
    ("nan3", "smoke run (co-simulation)", "output x (valueReference 0) is nan at t = 0.03 s"),
    ("nan_me", "smoke run (model exchange)", "output x (valueReference 0) is nan at t = "),
    ("crash", "smoke run (co-simulation)", "crashed the process (SIGSEGV) in fmi2Instantiate"),
    ("dangling", "model description", "ModelStructure/Outputs/Unknown index='9': index '9' is no variable"),
    ("no_binary", "binary", "no binaries/linux64/Elsewhere.so"),
    ("other_id", "binary", "no binaries/linux64/Other.so"),
    ("win_only", "binary", "the FMU has: win64"),
])
def test_a_broken_fmu_is_a_finding_that_names_the_culprit(zoo, name, check, culprit):
    checks = check_fmu(zoo[name])
    c = _by_name(checks).get(check)
    assert c is not None and c["status"] == "fail" and culprit in c["detail"], checks
    assert [x for x in checks if x["status"] == "fail"] == [c]  # the one finding, and no check after a fatal one


def test_an_fmu_for_another_platform_only_warns_in_static_checks(zoo, tmp_path):
    checks = check_fmu(zoo["win_only"], ValidateOptions(smoke=False))
    assert _by_name(checks)["binary"]["status"] == "warn", checks
    assert not any(c["status"] == "fail" for c in checks)
    assert _validate(zoo["win_only"], "--no-smoke", cwd=tmp_path).returncode == 0
    assert _validate(zoo["win_only"], "--no-smoke", "--strict", cwd=tmp_path).returncode == 1


def test_a_hanging_fmu_is_a_finding_with_the_call_and_the_time(zoo):
    start = time.monotonic()
    checks = check_fmu(zoo["hang"], ValidateOptions(timeout=2.0))
    assert time.monotonic() - start < 10
    smoke = _by_name(checks)["smoke run (co-simulation)"]
    assert smoke["status"] == "fail" and "did not finish within its time limit" in smoke["detail"], smoke
    assert "hung in fmi2DoStep at t = 0.02 s" in smoke["detail"], smoke  # the third step


def test_an_fmu_that_eats_memory_is_stopped_by_the_limit(zoo):
    checks = check_fmu(zoo["eat"], ValidateOptions(memory_mib=256))
    smoke = _by_name(checks)["smoke run (co-simulation)"]
    assert smoke["status"] == "fail" and "memory exhaustion" in smoke["detail"], smoke
    assert "in fmi2DoStep at t = 0.0 s" in smoke["detail"], smoke


def _processes(match) -> list:
    import psutil

    found = []
    for proc in psutil.process_iter(["cmdline"]):
        try:
            if match(proc.info["cmdline"] or []):
                found.append(proc)
        except psutil.Error:
            pass
    return found


@pytest.mark.parametrize("kind", ["fork", "daemon"])
def test_what_the_fmu_leaves_running_ends_with_its_smoke_run(zoo, kind):
    """A helper the FMU forks inherits the answer pipe and kept it open: a finished FMU was reported "hung in
    fmi2FreeInstance" and the helper survived; a daemon it started (`system("sleep 61 &")`) survived. The parent
    now waits for the child itself, and kills what is left in the child's process group."""
    start = time.monotonic()
    checks = check_fmu(zoo[kind], ValidateOptions(timeout=20.0))
    took = time.monotonic() - start
    smoke = _by_name(checks)["smoke run (co-simulation)"]
    assert smoke["status"] == "pass", smoke
    assert took < 15, took  # not the helper's 60 s, nor the time limit
    if kind == "fork":  # the helper is a fork of the child's interpreter: its command line
        left = _processes(lambda cmd: any("_spawned()" in part for part in cmd))
    else:
        left = _processes(lambda cmd: cmd[:2] == ["sleep", "61"])
    deadline = time.monotonic() + 5
    while left and time.monotonic() < deadline:  # SIGKILLed: gone once its parent (init) has reaped it
        time.sleep(0.1)
        left = [p for p in left if p.is_running() and p.status() != "zombie"]
    assert not left, left


@pytest.mark.parametrize("kind,call", [("closer", "fmi2DoStep"), ("closer3", "fmi3DoStep")])
def test_an_fmu_that_closes_the_hosts_descriptors_is_named_with_the_call(zoo, kind, call):
    """An FMU that closes every descriptor from 3 up in its second step took the validator's answer pipe with it:
    every check passed (the phases' answers come through a file) and nothing said so. The child now checks its
    answer pipe before each call it announces: the validator fails the FMU naming the step that did it, keeps the
    checks before it, and never writes its answer into a file that took the pipe's number."""
    checks = _by_name(check_fmu(zoo[kind], ValidateOptions(timeout=30.0)))
    found = checks["host process"]
    assert found["status"] == "fail" and f"answer pipe) in {call} at t = 0.01 s" in found["detail"], found
    assert found["rule"] == "host"
    assert checks["smoke run (co-simulation)"]["status"] == "pass"


@pytest.mark.parametrize("kind,signame,call", [("signaller", "SIGTERM", "fmi2DoStep"),
                                               ("signaller3", "SIGINT", "fmi3DoStep")])
def test_an_fmu_that_signals_its_host_is_named_and_the_validator_answers(zoo, tmp_path, kind, signame, call):
    """An FMU that sends its parent SIGTERM (or SIGINT) in its second step stopped `carcosim validate` itself (exit
    143 or 130, no answer). The isolated child is now a warden and its worker: the FMU's parent is the warden, which
    notes the signal; the validator answers, every check made, and fails the host process check naming the signal
    and the call; the CLI says so with exit status 1 and its JSON report."""
    checks = _by_name(check_fmu(zoo[kind], ValidateOptions(timeout=30.0)))
    found = checks["host process"]
    assert found["status"] == "fail" and f"{signame} (taken while it was in {call} at t = 0.01 s)" in found["detail"]
    assert checks["smoke run (co-simulation)"]["status"] == "pass"
    assert checks["instantiate and free"]["status"] == "pass"
    done = _validate(str(zoo[kind]), "--json", cwd=tmp_path)
    assert done.returncode == 1, (done.returncode, done.stderr[-2000:])
    assert "Traceback" not in done.stderr
    (got,) = json.loads(done.stdout).values()
    host = _by_name(got)["host process"]
    assert host["status"] == "fail" and f"{signame} (taken while it was in {call}" in host["detail"], host


def test_an_fmu_that_leaves_its_host_alone_passes_that_check(zoo):
    checks = _by_name(check_fmu(zoo["logs"], ValidateOptions(timeout=30.0)))
    assert checks["host process"]["status"] == "pass", checks["host process"]


def test_a_flood_of_output_is_kept_bounded_and_written_nowhere(zoo, tmp_path):
    """200 MB printed by the FMU: the validator keeps its last 64 KiB in memory (a log file in TMPDIR once grew to
    3 GB for a pass) and says how much it left out; the temporary folder stays empty."""
    from carcosim.fmu.isolation import MAX_LOG_BYTES

    import resource

    scratch = tmp_path / "tmp"
    scratch.mkdir()
    # no file may grow beyond 16 MiB in the validator or its child: an output written to a file would be cut there
    limit = 16 << 20
    proc = subprocess.run(CARCOSIM + ["validate", str(zoo["flood"]), "--json"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120, env={**os.environ, "TMPDIR": str(scratch)},
                          preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit)))
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    [checks] = json.loads(proc.stdout).values()
    smoke = _by_name(checks)["smoke run (co-simulation)"]
    assert smoke["status"] == "pass"
    log = smoke["log"]
    assert log[0].startswith("[... ") and "bytes of earlier output left out]" in log[0], log[0]
    left_out = int(log[0].split()[1])
    assert left_out + sum(len(line) + 1 for line in log[1:]) >= 200 * 1024 * 1024 - 2 * MAX_LOG_BYTES
    assert sum(len(line) + 1 for line in log[1:]) <= MAX_LOG_BYTES
    assert os.listdir(scratch) == []


def test_an_fmu_cannot_raise_its_memory_limit(zoo):
    """`--memory` set the soft limit only: the FMU raised it to unlimited and took 700 MiB under 256, and passed.
    The hard limit is set too, and a child run as root loses CAP_SYS_RESOURCE, which would let it raise that."""
    checks = check_fmu(zoo["raise"], ValidateOptions(memory_mib=256))
    smoke = _by_name(checks)["smoke run (co-simulation)"]
    assert smoke["status"] == "fail", smoke
    assert "fmi2DoStep" in smoke["detail"] and "t = 0.0 s" in smoke["detail"], smoke


# --- several files, a crash among them: every file answered, JSON and JUnit that parse ---------------------------

def test_a_crashing_fmu_among_others_leaves_every_file_reported(zoo, tmp_path):
    files = [zoo["typed2"], zoo["crash"], zoo["logs"], zoo["typed3"], tmp_path / "missing.fmu"]
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    env = {**os.environ, "TMPDIR": str(scratch)}
    junit = tmp_path / "report.xml"
    proc = _validate(*files, "--json", "--junit", junit, cwd=tmp_path, env=env)
    assert proc.returncode == 1, proc.stderr
    report = json.loads(proc.stdout)  # the FMUs' own output (Logs prints at every step) is inside, not before it
    assert list(report) == [str(f) for f in files]
    status = {f: [c["status"] for c in checks] for f, checks in report.items()}
    assert "fail" not in status[str(files[0])] and "fail" not in status[str(files[2])]
    assert "fail" not in status[str(files[3])]
    assert status[str(files[1])][-1] == "fail" and status[str(files[4])] == ["fail"]
    logs = _by_name(report[str(files[2])])["smoke run (co-simulation)"]["log"]
    assert logs == ["[OK] stepped"] * 10  # one line per step of the DefaultExperiment
    root = ET.parse(junit).getroot()
    suites = root.findall("testsuite")
    assert [s.get("name") for s in suites] == [str(f) for f in files]
    n_checks = sum(len(c) for c in report.values())
    n_failed = sum(s == "fail" for st in status.values() for s in st)
    assert int(root.get("tests")) == n_checks == len(root.findall(".//testcase"))
    assert int(root.get("failures")) == n_failed == len(root.findall(".//failure")) == 2
    crash = [s for s in suites if s.get("name") == str(files[1])][0]
    assert "SIGSEGV" in crash.find(".//failure").get("message")
    assert list(scratch.iterdir()) == []  # nothing left in TMPDIR


def test_sigterm_while_an_fmu_hangs_ends_the_validator_at_once(zoo, tmp_path):
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    proc = subprocess.Popen(CARCOSIM + ["validate", str(zoo["hang"]), "--json"], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "TMPDIR": str(scratch)})
    parent = psutil.Process(proc.pid)
    deadline = time.monotonic() + 30
    while not parent.children() and time.monotonic() < deadline:  # the smoke run's child is there: the FMU hangs
        time.sleep(0.05)
    children = parent.children(recursive=True)
    assert children, "the smoke run never started"
    time.sleep(0.5)
    start = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    _out, err = proc.communicate(timeout=10)
    assert time.monotonic() - start < 2.0
    assert proc.returncode == 143 and "Traceback" not in err, err
    gone, alive = psutil.wait_procs(children, timeout=2)
    assert not alive, alive
    assert list(scratch.iterdir()) == []


# --- foreign systems ----------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def systems(zoo, tmp_path_factory):
    d = tmp_path_factory.mktemp("ssp")
    fmu = zoo["typed2"]
    nope = '<ssd:Connector name="nope" kind="input"><ssc:Real/></ssd:Connector>'
    return {
        "inline": foreign.ssp(d, "inline", fmu),
        "file": foreign.ssp(d, "file", fmu, inline=False),
        "missing": foreign.ssp(d, "missing", fmu, connections=[("a", "x", "b", "nope")], extra_connector=nope),
        "outputs": foreign.ssp(d, "outputs", fmu, connections=[("a", "x", "b", "x")]),
        "wrong_kind": foreign.ssp(d, "wrong_kind", fmu, extra_connector='<ssd:Connector name="k" kind="input">'
                                                                       '<ssc:Real/></ssd:Connector>'),
    }


@pytest.mark.parametrize("name", ["inline", "file"])
def test_a_foreign_system_that_fmpy_runs_passes(systems, tmp_path, name):
    from fmpy.ssp.simulation import simulate_ssp

    simulate_ssp(str(systems[name]), stop_time=0.05, step_size=0.01)  # fmpy runs it as it is
    proc = _validate(systems[name], "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    checks = _by_name(json.loads(proc.stdout)[str(systems[name])])
    assert checks["parameter bindings"]["detail"].startswith("1 bound values"), checks
    assert checks["component a"]["status"] == checks["component b"]["status"] == "pass"


def test_an_inline_binding_is_read_with_its_values(systems):
    from carcosim.ssp import read_system

    system = read_system(systems["inline"])
    try:
        assert system.component("b").parameters == {"k": 2.5}
        assert system.component("b").parameter_set == "set"
    finally:
        system.close()


@pytest.mark.parametrize("name,check,culprit", [
    ("missing", "connectors", "component 'b', connector 'nope': its FMU has no variable 'nope'"),
    ("outputs", "system structure", "connection a.x -> b.x must go from an output to an input"),
    ("wrong_kind", "connectors", "connector 'k' is declared 'input', but the FMU's variable (valueReference 5) is "
                                 "'parameter'"),
])
def test_a_broken_foreign_system_names_the_culprit(systems, tmp_path, name, check, culprit):
    proc = _validate(systems[name], "--no-smoke", cwd=tmp_path)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stdout + proc.stderr
    assert any(line.strip().startswith(f"FAIL {check}:") and culprit in line for line in proc.stdout.splitlines()), \
        proc.stdout


def test_carcosim_run_runs_a_foreign_system_and_asks_for_the_step_its_experiment_lacks(systems, tmp_path):
    """The foreign system (a loop of two instances of foreign.c) was refused as "not a carcosim system"; it runs now,
    with its own experiment (stop 0.1 s), and the step its DefaultExperiment does not give is asked for by name."""
    proc = subprocess.run(CARCOSIM + ["run", "--ssp", str(systems["inline"]), "--out", str(tmp_path / "o")],
                          cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "no communication step" in proc.stderr and "pass --step" in proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "o").exists()
    # its FMU declares its outputs' dependencies on nothing in particular: on every input (FMI 2.0, 5.3.2), so the
    # loop of two instances is an algebraic loop to Gauss-Seidel, and nothing to Jacobi (the previous step's values)
    run = CARCOSIM + ["run", "--ssp", str(systems["inline"]), "--out", str(tmp_path / "o"), "--step", "0.01",
                      "--quiet"]
    proc = subprocess.run(run, cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "algebraic loop" in proc.stderr and "a.x -> b.u" in proc.stderr, proc.stderr
    proc = subprocess.run(run + ["--coupling", "jacobi"], cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "checks: all 3 passed" in proc.stdout, proc.stdout + proc.stderr
    with open(tmp_path / "o" / "results.csv") as f:
        assert f.readline().strip() == "time,a.x,a.u,b.x,b.u"


def test_a_source_fmu_fails_without_a_binary_and_passes_once_compiled(tmp_path):
    """fmpy's build compiles the FMU's sources/ (listed in its SourceFiles) for this platform, then it is smoke-run."""
    listed = ('canHandleVariableCommunicationStepSize="true"><SourceFiles><File name="foreign.c"/>'
              '<File name="stubs.c"/></SourceFiles></CoSimulation>')
    fmu = foreign.build(tmp_path, "Sources", binary=False, sources=True,
                        edit=lambda t: t.replace('canHandleVariableCommunicationStepSize="true"/>', listed))
    binary = _by_name(check_fmu(fmu))["binary"]
    assert binary["status"] == "fail" and "the FMU has: sources" in binary["detail"]
    assert "'--compile' builds a binary for this platform" in binary["detail"]
    checks = check_fmu(fmu, ValidateOptions(compile_sources=True))
    assert _passed_but_states(checks), checks
    assert _by_name(checks)["binary"]["detail"].startswith("compiled for this platform from its sources")
    assert "10 step(s)" in _by_name(checks)["smoke run (co-simulation)"]["detail"]


def test_a_scheduled_execution_fmu_gets_its_static_checks_and_no_smoke_run(tmp_path):
    fmu = foreign.build(tmp_path, "Scheduled", fmi=3, edit=lambda t: t.replace(
        '<CoSimulation modelIdentifier="Scheduled" canHandleVariableCommunicationStepSize="true"/>',
        '<ScheduledExecution modelIdentifier="Scheduled"/>'))
    checks = _by_name(check_fmu(fmu))
    assert checks["interfaces"]["detail"] == "scheduled execution (Scheduled)"
    assert checks["binary"]["status"] == "pass"
    assert checks["smoke run (scheduled execution)"]["status"] == "skip"
    assert all(c["status"] != "fail" for c in checks.values())


@pytest.mark.parametrize("kind", ["a member twice", "a file and a folder"])
def test_an_ambiguous_archive_is_a_finding_and_the_other_files_are_checked(zoo, tmp_path, kind):
    """A zip with a member twice (or a file and a folder of one name) ended `validate` with exit 2, an internal
    temporary path ("File exists"), no JSON and the other files unchecked. It is the archive check's failure now,
    naming the member; the other files are checked and the report is whole."""
    import warnings

    bad = tmp_path / "ambiguous.fmu"
    with zipfile.ZipFile(zoo["typed2"]) as src, zipfile.ZipFile(bad, "w") as z, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # zipfile warns of the duplicate name
        for item in src.infolist():
            z.writestr(item, src.read(item))
        if kind == "a member twice":
            z.writestr("modelDescription.xml", src.read("modelDescription.xml"))
        else:
            z.writestr("resources/x", b"a file")
            z.writestr("resources/x/y", b"in a folder of the same name")
    proc = _validate(bad, zoo["typed2"], "--json", cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    report = json.loads(proc.stdout)
    assert list(report) == [str(bad), str(zoo["typed2"])]
    [archive] = [c for c in report[str(bad)] if c["check"] == "archive"]
    expected = ("'modelDescription.xml' is in the archive twice" if kind == "a member twice"
                else "'resources/x' is both a file and a folder")
    assert archive["status"] == "fail" and expected in archive["detail"], archive
    assert "carcosim-validate-" not in proc.stdout + proc.stderr
    assert all(c["status"] != "fail" for c in report[str(zoo["typed2"])])


_OWN_MEMORY = """
import json, sys
from carcosim.fmu.validate import ValidateOptions, check_fmu
import fmpy.model_description, fmpy.validation, lxml.etree, numpy  # what any validation imports: the baseline

def high_water():
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) << 10 for line in f if line.startswith("VmHWM:"))

before = high_water()
checks = check_fmu(sys.argv[1], ValidateOptions(smoke=False))
print(json.dumps({"growth": high_water() - before, "checks": checks}))
"""


@pytest.fixture(scope="module")
def large_description(tmp_path_factory):
    """An FMU of 50 000 Real outputs: a model description of 8.7 MB."""
    return foreign.build(tmp_path_factory.mktemp("large"), "Large", defines=["MANY_OUTPUTS"],
                         edit=foreign.many_outputs(50_000),
                         experiment='<DefaultExperiment startTime="0" stopTime="0.01" stepSize="0.001"/>')


def _description_bytes(fmu) -> int:
    with zipfile.ZipFile(fmu) as z:
        return z.getinfo("modelDescription.xml").file_size


@pytest.mark.slow
def test_a_large_model_description_stays_out_of_the_validators_own_memory(large_description):
    """200 000 variables once took 950 MB of the validator's own process, which has no memory limit: an
    ElementTree of the file, fmpy's validation and fmpy's description of it, at once (about 28 times the file).
    The validator's process now streams the file and holds its bytes; fmpy reads it in the isolated child, under
    the limit. Measured in a process of its own (its high-water mark), after the imports every validation makes."""
    size = _description_bytes(large_description)
    assert size > 8 << 20
    proc = subprocess.run([sys.executable, "-c", _OWN_MEMORY, str(large_description)], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    assert all(c["status"] == "pass" for c in got["checks"]), got["checks"]
    assert [c["check"] for c in got["checks"]] == ["archive", "model description", "fmpy validation", "interfaces",
                                                   "binary"]
    assert got["growth"] < 4 * size, f"the validator's own process grew by {got['growth'] >> 20} MiB"


@pytest.mark.slow
def test_a_model_description_beyond_the_memory_limit_is_a_finding(tmp_path, large_description, zoo):
    """Reading a description takes memory the validator gives the isolated child (``--memory``): one beyond it
    fails fmpy's validation saying so, and the other files are still checked."""
    proc = _validate(large_description, zoo["typed2"], "--no-smoke", "--memory", "100", "--json", cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    report = json.loads(proc.stdout)
    fmpy_check = _by_name(report[str(large_description)])["fmpy validation"]
    assert fmpy_check["status"] == "fail"
    assert "reading it takes more than the 100 MiB the validator gives it (--memory)" in fmpy_check["detail"]
    assert all(c["status"] != "fail" for c in report[str(zoo["typed2"])])


@pytest.mark.slow
def test_a_system_of_large_descriptions_stays_out_of_the_validators_own_memory(tmp_path, large_description):
    """An .ssp of two instances of the 50 000-output FMU: its connectors, units and bindings are judged against
    fmpy's descriptions of both, read in the isolated child; the validator's own process grows by less than four
    times one file, where it held fmpy's description of each component."""
    system = foreign.ssp(tmp_path, "large", large_description)
    size = _description_bytes(large_description)
    script = _OWN_MEMORY.replace("from carcosim.fmu.validate import ValidateOptions, check_fmu",
                                 "from carcosim.fmu.validate import ValidateOptions\n"
                                 "from carcosim.ssp.validate import check_ssp as check_fmu")
    proc = subprocess.run([sys.executable, "-c", script, str(system)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    checks = _by_name(got["checks"])
    assert all(c["status"] == "pass" for c in got["checks"]), got["checks"]
    assert checks["connectors"]["detail"].startswith("4 connectors name variables"), checks["connectors"]
    assert checks["parameter bindings"]["detail"].startswith("1 bound values"), checks["parameter bindings"]
    assert got["growth"] < 4 * size, f"the validator's own process grew by {got['growth'] >> 20} MiB"


@pytest.mark.slow
def test_a_system_whose_descriptions_exceed_the_memory_limit_says_so(tmp_path, large_description, monkeypatch):
    """The child that judges the connectors reads every component's description under ``--memory``: beyond it,
    the check ``connectors`` fails saying so (the FMU checks made here, in this process, for the test)."""
    import carcosim.fmu.validate as fmu_validate
    from carcosim.ssp.validate import check_ssp

    monkeypatch.setattr(fmu_validate, "IN_PROCESS_BYTES", 64 << 20)
    checks = _by_name(check_ssp(foreign.ssp(tmp_path, "large", large_description),
                                ValidateOptions(smoke=False, memory_mib=50)))
    assert checks["component a"]["status"] == checks["component b"]["status"] == "pass"
    assert checks["connectors"]["status"] == "fail"
    assert checks["connectors"]["detail"] == (
        "reading the FMUs' model descriptions takes more than the 50 MiB the validator gives it (--memory); "
        "connectors, units and parameter bindings not checked"), checks["connectors"]


@pytest.mark.parametrize("case", ["fmu", "fmu with a dangling ModelStructure", "fmu that fmpy refuses",
                                  "system", "system with a missing connector", "system binding an input"])
def test_a_description_read_in_the_child_gives_the_checks_read_here(zoo, systems, monkeypatch, tmp_path, case):
    """Which process reads a description depends on its size alone: every check and its words are the same read
    in the isolated child (the limit set to 0 bytes) as read in the validator's own process."""
    import carcosim.fmu.validate as fmu_validate
    import carcosim.ssp.validate as ssp_validate

    path = {"fmu": zoo["typed3"], "fmu with a dangling ModelStructure": zoo["dangling"],
            "fmu that fmpy refuses": foreign.build(tmp_path, "Swapped", edit=_structure_first) if "refuses" in case
            else None, "system": systems["file"],
            "system with a missing connector": systems["missing"], "system binding an input": systems["wrong_kind"]
            }[case]
    check = ssp_validate.check_ssp if case.startswith("system") else check_fmu
    here = check(path, ValidateOptions(smoke=False))
    monkeypatch.setattr(fmu_validate, "IN_PROCESS_BYTES", 0)
    monkeypatch.setattr(ssp_validate, "IN_PROCESS_BYTES", 0)
    there = check(path, ValidateOptions(smoke=False))
    assert there == here
    if case not in ("fmu", "system"):
        assert any(c["status"] == "fail" for c in here), here


def _structure_first(text: str) -> str:
    """An edit of a model description: ModelStructure moved before ModelVariables (out of the schema's order)."""
    structure = text[text.index("<ModelStructure>"):text.index("</ModelStructure>") + len("</ModelStructure>")]
    text = text.replace(structure, "")
    return text.replace("<ModelVariables>", structure + "<ModelVariables>")


def test_model_structure_problems_beyond_a_hundred_are_counted(tmp_path):
    """A ModelStructure of 250 entries that point at no variable: the first 100 said, the others counted (one
    detail of every problem once made lines of megabytes)."""
    fmu = foreign.build(tmp_path, "Dangles", edit=lambda t: t.replace(
        "</Outputs>", "".join(f'<Unknown index="{9000 + k}"/>' for k in range(250)) + "</Outputs>"))
    check = _by_name(check_fmu(fmu, ValidateOptions(smoke=False)))["model description"]
    assert check["status"] == "fail"
    assert "index '9000' is no variable" in check["detail"] and "index '9099' is no variable" in check["detail"]
    assert "'9100'" not in check["detail"] and check["detail"].endswith("; and 150 more"), check["detail"][-200:]


def test_a_million_dangling_dependencies_are_counted_in_bounded_memory(tmp_path):
    """One Unknown whose dependencies name a million variables that do not exist (a 2 MB attribute): each is
    judged as it is read and the first 100 are said; the validator's own process does not keep a million
    problems (it once made one string of each, and joined them into one detail)."""
    n = 1_000_000
    fmu = foreign.build(tmp_path, "Deps", edit=lambda t: t.replace(
        '<Unknown index="3"/>', '<Unknown index="3" dependencies="' + " ".join(["0"] * n) + '"/>'))
    proc = subprocess.run([sys.executable, "-c", _OWN_MEMORY, str(fmu)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    check = _by_name(got["checks"])["model description"]
    assert check["status"] == "fail"
    assert check["detail"].count("dependencies '0' is no variable") == 100
    assert check["detail"].endswith(f"; and {n - 100} more"), check["detail"][-100:]
    assert len(check["detail"]) < 30_000
    assert got["growth"] < 32 << 20, f"the validator's own process grew by {got['growth'] >> 20} MiB"


def test_model_structure_before_its_variables_is_judged_on_all_of_them(tmp_path):
    """The file is read as a stream: a ModelStructure written before ModelVariables (out of the schema's order,
    which fmpy's validation then refuses) is judged once every variable is known, not against those read so far."""
    fmu = foreign.build(tmp_path, "Swapped", edit=_structure_first)
    checks = _by_name(check_fmu(fmu, ValidateOptions(smoke=False)))
    assert checks["model description"]["status"] == "pass", checks["model description"]
    assert checks["fmpy validation"]["status"] == "fail", checks["fmpy validation"]


@pytest.mark.parametrize("inf", [False, True], ids=["finite", "y12345 infinite"])
def test_twenty_thousand_outputs_are_read_in_seconds(tmp_path, inf):
    """20 000 Real outputs over 10 000 steps took 59 of the 60 s default in per-value Python, and read as "hung in
    fmi2GetReal" under a shorter limit. Read into arrays made once and checked by numpy, they pass well inside
    20 s; a non-finite one among them is still named, with its time."""
    fmu = foreign.build(tmp_path, "Many", defines=["MANY_OUTPUTS"] + (["INF_IN_Y12345"] if inf else []),
                        edit=foreign.many_outputs(20_000),
                        experiment='<DefaultExperiment startTime="0" stopTime="10" stepSize="0.001"/>')
    checks = check_fmu(fmu, ValidateOptions(timeout=20.0))
    smoke = _by_name(checks)["smoke run (co-simulation)"]
    if inf:
        assert smoke["status"] == "fail", smoke
        assert "output y12345 (valueReference 12445) is inf at t = 0.003 s" in smoke["detail"], smoke
    else:
        assert smoke["status"] == "pass" and "10000 step(s)" in smoke["detail"] and "20001 Real" in smoke["detail"]
