"""Hostile input, round three: FMUs that end the process from inside a call, systems the master refuses, a
scheduler address that speaks another protocol."""

import io
import json
import os
import subprocess
import sys
import zipfile

import pytest

from test_hostile import _edit_ssp

CLI = [sys.executable, "-m", "carcosim.cli"]
EXIT_AT = 0.0105  # s: the plant's do_step calls C's exit(0) from its second step on


def _cli(*args, cwd, env=None, timeout=300):
    return subprocess.run(CLI + [str(a) for a in args], cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          env=env)


EXIT_0 = "import ctypes\nctypes.CDLL(None).exit(0)"  # as a C FMU's code may
RAISE = "raise RuntimeError('the plant broke')"


def _plant_that(fmu: bytes, code: str) -> bytes:
    """carcosim's pythonfmu CarPlant.fmu, its slave's do_step edited to run ``code`` from t = EXIT_AT on, its
    compiled caches left out."""
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(fmu)) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            if "__pycache__" in info.filename:
                continue
            body = zin.read(info)
            if info.filename == "resources/CarPlant.py":
                anchor = "    def do_step(self, current_time, step_size):\n"
                text = body.decode()
                assert anchor in text
                body = text.replace(anchor, anchor + f"        if current_time > {EXIT_AT}:\n"
                                    + "".join(f"            {line}\n" for line in code.splitlines())).encode()
            zout.writestr(info, body)
    return out.getvalue()


def _system_whose_plant(built, folder, code):
    return _edit_ssp(built["ssp"], folder / "edited.ssp",
                     replace={"resources/CarPlant.fmu": lambda fmu: _plant_that(fmu, code)})


@pytest.fixture(scope="module")
def exiting_ssp(built, tmp_path_factory):
    """CarIsmc.ssp whose plant calls exit(0) inside fmi2DoStep."""
    return _system_whose_plant(built, tmp_path_factory.mktemp("exit"), EXIT_0)


SPEC = """
name = "exits"
base = "paper-ismc"
samples = 2
seed = 1
stop = 0.05
[vary]
"plant.L" = { uniform = [0.9, 1.1] }
"""


@pytest.mark.parametrize("command", ["run", pytest.param("sweep", marks=pytest.mark.slow),
                                     pytest.param("study", marks=pytest.mark.slow)])
def test_an_fmu_that_calls_exit_0_inside_its_step_fails_the_command(exiting_ssp, tmp_path, command):
    """exit(0) inside fmi2DoStep ended `carcosim run` (and `sweep --workers 1`) with status 0, no results.csv and no
    run.json: CI read success. Now the command fails (status 1), says what ended it, and leaves a folder that says
    failed (a run: run.json "failed" with the reason, the rows so far as results.incomplete.csv) and no temporary
    file anywhere."""
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    out = tmp_path / "out"
    args = {"run": ["run", "paper-ismc"], "study": ["study"]}.get(command)
    if command == "sweep":
        (tmp_path / "spec.toml").write_text(SPEC)
        args = ["sweep", tmp_path / "spec.toml", "--workers", "1"]
    done = _cli(*args, "--ssp", exiting_ssp, "--out", out, cwd=tmp_path, env={**os.environ, "TMPDIR": str(scratch)})
    assert done.returncode == 1, (done.returncode, done.stdout[-2000:], done.stderr[-2000:])
    assert "ended by exit(0) from C code inside the command" in done.stderr, done.stderr
    assert "Traceback" not in done.stderr
    assert os.listdir(scratch) == []
    left = {p.name for p in out.iterdir()}
    assert not {n for n in left if ".part" in n or n.startswith(".") and n != ".carcosim.lock"}, left
    if command == "run":
        assert "results.csv" not in left and "results.incomplete.csv" in left and "metrics.json" not in left
        record = json.loads((out / "run.json").read_text())
        assert record["status"] == "failed" and "exit(0)" in record["failure"]["error"], record
    if command == "sweep":
        assert "summary.json" not in left
    if command == "study":
        assert "study.json" not in left


def test_a_run_whose_fmus_end_normally_is_not_taken_for_an_exit_from_c(built, tmp_path):
    """The guard is disarmed when the command ends: a finished run exits 0, also through the interpreter's full
    exit (under a profiler the fast exit steps aside, and C's exit() runs its handlers)."""
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-m", "cProfile", "-o", str(tmp_path / "p.prof"), "-m", "carcosim.cli",
                           "run", "paper-ismc", "--stop", "0.05", "--ssp", str(built["ssp"]), "--out", str(out)],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert done.returncode == 0 and "exit(" not in done.stderr, done.stderr[-2000:]
    assert (out / "results.csv").is_file() and json.loads((out / "run.json").read_text()).get("status") != "failed"


@pytest.mark.slow
def test_a_study_whose_runs_fail_is_a_failed_study_not_a_loss_of_control(built, tmp_path):
    """`carcosim study` on a system whose runs all fail reported every run as "lost control at t = nan s" and exited
    0. A failed run is not a loss of control: the predictions say "failed (its reason)", the study exits 1 naming
    how many runs failed and why."""
    ssp = _system_whose_plant(built, tmp_path, RAISE)
    out = tmp_path / "study"
    done = _cli("study", "--ssp", ssp, "--out", out, "--quiet", cwd=tmp_path)
    assert done.returncode == 1, (done.stdout[-2000:], done.stderr[-2000:])
    assert "140 of 140 study runs and searches failed (not a loss of control)" in done.stderr, done.stderr
    assert "plant: fmi2DoStep failed at t = 0.011 s" in done.stderr  # the first failure: instance, call, time
    assert "Traceback" not in done.stderr and "Warning" not in done.stderr, done.stderr
    assert "lost control" not in done.stdout and "nan" not in done.stdout, done.stdout
    assert "failed (" in done.stdout
    study = json.loads((out / "study.json").read_text())
    assert {r["status"] for r in study["grid"] + study["widths"]} == {"failed"}
    assert not any(holds for _name, _statement, _measured, holds in study["predictions"]), study["predictions"]


@pytest.mark.parametrize("command", ["study", "sweep"])
def test_a_system_the_master_refuses_is_refused_before_the_first_run(built, tmp_path, command):
    """A valid .ssp with what the master does not apply (a mapping transformation on a connection): `run` refused it,
    `study` reported 94 losses of control and `sweep` a table of failed runs, both exit 0. Both refuse it now, as
    `run` does, exit 2, before any run and without a folder."""
    x_to_x = '<ssd:Connection startElement="plant" startConnector="x" endElement="controller" endConnector="x"/>'
    ssp = _ssd_edited(built, tmp_path, lambda t: t.replace(
        x_to_x, x_to_x[:-2] + '><ssc:EnumerationMappingTransformation><ssc:MapEntry source="a" target="b"/>'
        '</ssc:EnumerationMappingTransformation></ssd:Connection>'))
    (tmp_path / "spec.toml").write_text(SPEC)
    out = tmp_path / "out"
    args = ["study"] if command == "study" else ["sweep", tmp_path / "spec.toml"]
    done = _cli(*args, "--ssp", ssp, "--out", out, cwd=tmp_path)
    assert done.returncode == 2, (done.stdout[-2000:], done.stderr[-2000:])
    assert "connection plant.x -> controller.x has a EnumerationMappingTransformation" in done.stderr
    assert "does not apply" in done.stderr and "Traceback" not in done.stderr
    assert not out.exists()


def _server(answer: bytes | None):
    """A TCP server on the loopback that, per connection, says nothing (``answer`` None) or reads what comes and
    sends ``answer``; returns its port and a stop()."""
    import socket
    import threading

    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen()
    stop = threading.Event()
    conns = []

    def serve():
        listener.settimeout(0.2)
        while not stop.is_set():
            try:
                conn, _ = listener.accept()
            except OSError:
                continue
            conns.append(conn)
            if answer is not None:
                conn.settimeout(5)
                try:
                    conn.recv(65536)
                    conn.sendall(answer)
                except OSError:
                    pass
                conn.close()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()

    def close():
        stop.set()
        thread.join()
        for c in conns:
            c.close()
        listener.close()

    return listener.getsockname()[1], close


@pytest.mark.parametrize("kind", [pytest.param("silent", marks=pytest.mark.slow), "HTTP 400"])
def test_a_scheduler_address_that_speaks_another_protocol_is_refused_in_bounded_time(built, tmp_path, kind):
    """--scheduler at a port that speaks HTTP (Dask's dashboard, printed under the scheduler's address) hung for ever
    holding the folder's lock: Dask bounds the connect, not the handshake; an HTTP answer, read as Dask's frame
    lengths, gave a traceback allocating 3 EiB. Now: one line naming the address, exit 2, within the handshake's
    10 s (and a margin), and no folder."""
    import time

    pytest.importorskip("distributed")
    answer = None if kind == "silent" else b"HTTP/1.1 400 Bad Request\r\nContent-Length: 11\r\n\r\nBad Request"
    port, close = _server(answer)
    (tmp_path / "spec.toml").write_text(SPEC)
    out = tmp_path / "out"
    try:
        t0 = time.monotonic()
        done = _cli("sweep", tmp_path / "spec.toml", "--ssp", built["ssp"], "--out", out, "--scheduler",
                    f"tcp://127.0.0.1:{port}", cwd=tmp_path, timeout=120)
        took = time.monotonic() - t0
    finally:
        close()
    assert done.returncode == 2, (done.stdout[-2000:], done.stderr[-2000:])
    assert f"127.0.0.1:{port}" in done.stderr and "Traceback" not in done.stderr and len(done.stderr) < 1000
    if kind == "silent":
        assert "did not answer Dask's handshake within 10 s" in done.stderr, done.stderr
    assert took < 40, took
    assert not out.exists()


@pytest.mark.slow
def test_a_sweep_on_a_real_scheduler_still_runs(built, tmp_path):
    """The probe is Dask's own connect and handshake: a scheduler that is one runs the sweep."""
    distributed = pytest.importorskip("distributed")
    (tmp_path / "spec.toml").write_text(SPEC)
    out = tmp_path / "out"
    import dask

    with dask.config.set({"temporary-directory": str(tmp_path / "dask")}), \
            distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp",
                                     dashboard_address=None) as c:  # (its scratch space in tmp_path)
        done = _cli("sweep", tmp_path / "spec.toml", "--ssp", built["ssp"], "--out", out, "--scheduler",
                    c.scheduler_address, cwd=tmp_path, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert (out / "runs.csv").read_text().count("\n") == 3  # the header and the two runs


# --- folders ---------------------------------------------------------------------------------------------------

def test_a_killed_writers_partial_file_is_removed_by_the_next_command_on_the_folder(built, tmp_path):
    """Every SIGKILL of a run left a hidden `.results.csv.*.part` (125-150 MB) that no later run removed. The next
    command that takes the folder removes what a killed writer left (its names, regular files of this user); what
    is not its kind of leftover stays."""
    import signal
    import time

    out = tmp_path / "out"
    scratch = tmp_path / "tmp"  # what the killed run extracted stays there (a SIGKILL runs no clean-up)
    scratch.mkdir()
    proc = subprocess.Popen(CLI + ["run", "paper-ismc", "--ssp", str(built["ssp"]), "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env={**os.environ, "TMPDIR": str(scratch)})
    deadline = time.monotonic() + 120
    while not list(out.glob(".results.csv.*.part")) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    left = list(out.glob(".results.csv.*.part"))
    assert left, "the run was killed before it wrote anything: nothing to test"
    (out / ".notes.txt.part").write_text("not a carcosim temporary name")
    (out / ".foreign.abcdefgh.part").mkdir()  # a folder, not a file
    done = _cli("run", "paper-ismc", "--stop", "0.1", "--ssp", built["ssp"], "--out", out, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    names = {p.name for p in out.iterdir()}
    assert not {n for n in names if n.startswith(".results.csv.")}, names
    assert {".notes.txt.part", ".foreign.abcdefgh.part"} <= names


@pytest.mark.parametrize("command", [["run", "paper-ismc", "--out"], ["sweep", "SPEC", "--out"], ["check"],
                                     ["plot"], ["demo", "--build"]])
def test_an_empty_folder_name_is_refused(tmp_path, command):
    """`--out ""` (an unset variable in a script) wrote into the working folder and replaced a results.csv there,
    exit 0. An empty or blank folder name is bad usage, named."""
    (tmp_path / "results.csv").write_text("time\n0.0\n")
    (tmp_path / "SPEC").write_text(SPEC)
    for empty in ("", "  "):
        done = _cli(*command, empty, cwd=tmp_path)
        assert done.returncode == 2 and "names no folder" in done.stderr, done.stderr
    assert (tmp_path / "results.csv").read_text() == "time\n0.0\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["SPEC", "results.csv"]


@pytest.fixture(scope="module")
def a_run(built, tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "good"
    done = _cli("run", "paper-ismc", "--stop", "0.5", "--ssp", built["ssp"], "--out", out, cwd=out.parent)
    assert done.returncode == 0, done.stderr
    return out


def _without_column(text: str, name: str) -> str:
    lines = text.splitlines()
    i = lines[0].split(",").index(name)
    return "".join(",".join(c for j, c in enumerate(line.split(",")) if j != i) + "\n" for line in lines)


@pytest.mark.parametrize("case,commands,said", [
    ("run.json a list", ["check"], "run.json is not a run record: a JSON object was expected, got list"),
    ("run.json without coupling", ["check"], "run.json is malformed: no 'coupling'"),
    ("fmi_calls_ok 'no'", ["check"], "run.json is malformed: fmi_calls_ok = 'no': not of its type"),
    ("results.csv a header only", ["check", "plot"], "results.csv: 0 rows of results, at least 2 needed"),
    ("results.csv without plant.x", ["check", "plot"], "results.csv: no column plant.x"),
])
def test_a_malformed_result_folder_is_one_line_and_bad_input(a_run, tmp_path, case, commands, said):
    """`check` and `plot` printed tracebacks, with exit 1 ("a check failed"), when run.json was not an object or
    lacked a key, or results.csv lacked a column or held only its header; `"fmi_calls_ok": "no"` passed by its
    truth. Each is one line naming the file and what is wrong, exit 2."""
    import shutil

    folder = tmp_path / "edited"
    shutil.copytree(a_run, folder)
    record, results = folder / "run.json", folder / "results.csv"
    if case == "run.json a list":
        record.write_text("[]")
    elif case == "run.json without coupling":
        record.write_text(json.dumps({k: v for k, v in json.loads(record.read_text()).items() if k != "coupling"}))
    elif case == "fmi_calls_ok 'no'":
        record.write_text(json.dumps({**json.loads(record.read_text()), "fmi_calls_ok": "no"}))
    elif case == "results.csv a header only":
        results.write_text(results.read_text().splitlines()[0] + "\n")
    else:
        results.write_text(_without_column(results.read_text(), "plant.x"))
    for command in commands:
        done = _cli(command, folder, cwd=tmp_path)
        assert done.returncode == 2, (command, done.returncode, done.stderr[-2000:])
        assert said in done.stderr and "Traceback" not in done.stderr and len(done.stderr.splitlines()) == 1, \
            done.stderr


# --- sweeps ----------------------------------------------------------------------------------------------------

def _spec_file(tmp_path, vary: str, extra: str = "") -> str:
    path = tmp_path / "s.toml"
    path.write_text(f'name = "s"\nbase = "paper-ismc"\nstop = 0.05\n{extra}[vary]\n{vary}\n')
    return path


@pytest.mark.parametrize("vary,said", [
    ('"plant.a1" = { uniform = [-1.7e308, 1.7e308] }', "the span of [-1.7e+308, 1.7e+308] is larger than a double"),
    ('"controller.ismc" = { normal = [0.5, 0.1] }', "controller.ismc is a Boolean, which normal cannot draw"),
    ('"plant.substeps" = { uniform = [1, 4] }', "plant.substeps is an Integer, which uniform cannot draw"),
    ('"plant.substeps" = { grid = [1, 2.5] }', "vary.plant.substeps.grid must be a list of whole numbers"),
    ('"plant.on1" = { grid = [0, 1] }', "vary.plant.on1.grid must be a list of true and false"),
])
def test_a_distribution_that_does_not_fit_its_parameter_is_refused(tmp_path, vary, said):
    """`uniform` bounds whose span overflows gave a traceback; a normal on a Boolean or an Integer made every run
    fail, exit 0. Each is the spec's fault, named, before any run."""
    from carcosim.errors import SweepError
    from carcosim.sweep import load_spec

    with pytest.raises(SweepError) as e:
        load_spec(_spec_file(tmp_path, vary))
    assert said in str(e.value), str(e.value)


def test_a_boolean_and_an_integer_can_be_gridded(built, tmp_path):
    """A Boolean could not be gridded at all (a grid took numbers only): true and false, and whole numbers for an
    Integer, are the values a grid takes; each run gets its point."""
    from carcosim.sweep import load_spec, plan_runs, run_sweep
    from carcosim.sweep.runlog import read_rows

    spec = load_spec(_spec_file(tmp_path, '"controller.ismc" = { grid = [false, true] }\n'
                                          '"plant.substeps" = { grid = [1, 2] }'))
    assert [dict(r.values) for r in plan_runs(spec)] == [
        {"controller.ismc": a, "plant.substeps": b} for a in (False, True) for b in (1, 2)]
    res = run_sweep(spec, built["ssp"], tmp_path / "out", progress=False)
    assert (res.ran, res.failed) == (4, 0)
    rows = read_rows(tmp_path / "out")
    assert [(r["controller.ismc"], r["plant.substeps"]) for r in rows] == [
        ("false", "1"), ("false", "2"), ("true", "1"), ("true", "2")]
    assert rows[0]["peak_abs_s1"] != rows[2]["peak_abs_s1"]  # ismc off and on: not the same run


def test_grid_points_are_decoded_not_listed_for_every_realization(tmp_path):
    """Each realization built the whole list of grid points to take one (quadratic: 4 096 points took 11 s to plan,
    an allowed 10^5 hours). A point is decoded from its index, in itertools.product's order; 40 000 points plan."""
    import itertools

    from carcosim.sweep import load_spec, plan_runs

    spec = load_spec(_spec_file(tmp_path, '"plant.a1" = { grid = [1.0, 2.0, 3.0] }\n'
                                          '"plant.L" = { grid = [0.9, 1.0] }\n'
                                          '"plant.y0" = { grid = [1.5, 2.0, 2.5, 3.0] }', extra="samples = 2\n"))
    product = [dict(zip(("plant.a1", "plant.L", "plant.y0"), c, strict=True))
               for c in itertools.product([1.0, 2.0, 3.0], [0.9, 1.0], [1.5, 2.0, 2.5, 3.0])]
    assert spec.grid_points == product and spec.realizations == 2 * 24
    assert [dict(r.values) for r in plan_runs(spec)] == [p for p in product for _sample in range(2)]
    big = load_spec(_spec_file(tmp_path, "\n".join(f'"plant.a{k}" = {{ grid = {list(range(1, 11))} }}'
                                                   for k in range(1, 5)) + '\n"plant.L" = { grid = [1, 2, 3, 4] }'))
    runs = plan_runs(big)
    assert len(runs) == 40_000 and dict(runs[-1].values) == {"plant.a1": 10, "plant.a2": 10, "plant.a3": 10,
                                                             "plant.a4": 10, "plant.L": 4}


# --- SSP: what the master does not do is refused, as validate judges it -------------------------------------------

def _ssd_edited(built, tmp_path, edit):
    def checked(text):
        edited = edit(text)
        assert edited != text, "the edit took"
        return edited
    return _edit_ssp(built["ssp"], tmp_path / "edited.ssp", ssd=checked)


_CONTROLLER_X = '<ssd:Connector name="x" kind="input"><ssc:Real unit="m"/></ssd:Connector>'
_K1 = '<ssd:Connector name="k1" kind="parameter"><ssc:Real/></ssd:Connector>'


@pytest.mark.parametrize("case", ["m into rad", "a connection into a parameter"])
def test_what_validate_flags_in_a_connection_the_run_refuses(built, tmp_path, case):
    """`run` ignored connector units that `validate` flags ('m' into 'rad' ran until it lost control), and a
    connection into a parameter passed `validate` and gave a traceback in `run`. Both are refused now before any
    step, exit 2, naming the connector or connection: 'rad' on a connector whose FMU variable is in 'm' converts to
    nothing (the units the master converts, tests/test_anyssp.py), and `validate` fails its units check by the same
    judgement; a connection into a parameter is not applied, and `validate` says so."""
    if case == "m into rad":
        def edit(t):
            return t.replace(_CONTROLLER_X, _CONTROLLER_X.replace('unit="m"', 'unit="rad"'))
        said = ("controller.x: the connector's unit 'rad' and its FMU variable's unit 'm': 'rad' (rad^1) and 'm' "
                "(m^1) are not of one dimension")
    else:
        def edit(t):
            t = t.replace(_CONTROLLER_X, _CONTROLLER_X + _K1)
            return t.replace('</ssd:Connections>', '<ssd:Connection startElement="plant" startConnector="x" '
                             'endElement="controller" endConnector="k1"/></ssd:Connections>')
        said = "connection plant.x -> controller.k1 joins a output to a parameter"
    ssp = _ssd_edited(built, tmp_path, edit)
    out = tmp_path / "out"
    done = _cli("run", "paper-ismc", "--ssp", ssp, "--out", out, cwd=tmp_path)
    assert done.returncode == 2, (done.stdout[-2000:], done.stderr[-2000:])
    assert said in done.stderr and "Traceback" not in done.stderr, done.stderr
    assert not out.exists()
    check = _cli("validate", ssp, "--json", "--no-smoke", cwd=tmp_path)
    [checks] = json.loads(check.stdout).values()
    judged = [c for c in checks if c["check"] == ("units" if case == "m into rad" else "not applied")]
    assert len(judged) == 1 and said in judged[0]["detail"], checks
    assert judged[0]["status"] == ("fail" if case == "m into rad" else "warn"), checks
    if case == "m into rad":
        assert check.returncode == 1, checks


@pytest.mark.parametrize("start,stop,said", [
    ("3.0", "20.0", "its DefaultExperiment starts at startTime 3.0, its controller's t0 at 0.0"),
    ("5.0", "1.0", "the DefaultExperiment runs from startTime 5.0 to stopTime 1.0: its stop must lie after"),
])
def test_the_default_experiments_start_is_not_ignored(built, tmp_path, start, stop, said):
    """The DefaultExperiment's startTime was ignored: startTime 3 ran from 0; start 5 with stop 1 ran 0 to 1, every
    check passing. A start that is not the controller's t0 is refused by a run of the .ssp's own experiment, and an
    experiment whose stop is not after its start by any reader of the .ssp."""
    ssp = _ssd_edited(built, tmp_path, lambda t: t.replace('<ssd:DefaultExperiment startTime="0.0" stopTime="20.0">',
                                                           f'<ssd:DefaultExperiment startTime="{start}" '
                                                           f'stopTime="{stop}">'))
    done = _cli("run", "--ssp", ssp, "--out", tmp_path / "out", cwd=tmp_path)
    assert done.returncode == 2 and said in done.stderr and "Traceback" not in done.stderr, done.stderr
    assert not (tmp_path / "out").exists()


def test_two_checks_of_one_folder_do_not_refuse_each_other(a_run, tmp_path):
    """`check` took the writer's lock, so two checks of one folder refused each other. A check holds the folder as
    a reader: beside another reader it runs, beside a writer it is refused, and the last reader removes the lock
    file; a writer beside a reader is refused."""
    import shutil

    from carcosim.io.lock import LOCK_NAME, output_lock

    folder = tmp_path / "run"
    shutil.copytree(a_run, folder)
    with output_lock(folder, shared=True):  # another check, in this process
        done = _cli("check", folder, cwd=tmp_path)
        assert done.returncode == 0, done.stderr
        writer = _cli("plot", folder, cwd=tmp_path)  # writes its figures into the folder: a writer
        assert writer.returncode == 2 and "is in use by" in writer.stderr, writer.stderr
        assert (folder / LOCK_NAME).exists()  # still held, by this reader
    assert not (folder / LOCK_NAME).exists()
    with output_lock(folder, what="carcosim run paper-ismc"):
        done = _cli("check", folder, cwd=tmp_path)
        assert done.returncode == 2 and "is in use by" in done.stderr and "carcosim run" in done.stderr, done.stderr
    assert sorted(p.name for p in folder.iterdir()) == ["checks.json", "metrics.json", "results.csv", "run.json"]


@pytest.mark.parametrize("kind", ["a file", "a dangling link", "under a file"])
def test_an_output_folder_that_cannot_be_one_is_named(built, tmp_path, kind):
    """A --out that is a file or a dangling link said only "File exists"."""
    target = tmp_path / "out"
    if kind == "a file":
        target.write_text("mine")
        said = "out is a file, not a folder"
    elif kind == "a dangling link":
        target.symlink_to(tmp_path / "nowhere")
        said = "is a link to"
    else:
        (tmp_path / "file").write_text("mine")
        target, said = tmp_path / "file" / "out", "cannot make the folder"
    done = _cli("run", "paper-ismc", "--stop", "0.1", "--ssp", built["ssp"], "--out", target, cwd=tmp_path)
    assert done.returncode == 2 and said in done.stderr and "File exists" not in done.stderr, done.stderr
    assert "Traceback" not in done.stderr


def test_a_parameter_bound_twice_in_one_parameter_set_is_refused(built, tmp_path):
    """A parameter bound twice in one .ssv took the last value silently."""
    def twice(data: bytes) -> bytes:  # its first parameter bound a second time
        text = data.decode()
        first = text.index("<ssv:Parameter ")
        end = text.index("</ssv:Parameter>", first) + len("</ssv:Parameter>")
        return (text[:end] + text[first:end] + text[end:]).encode()

    path = _edit_ssp(built["ssp"], tmp_path / "twice.ssp", replace={"resources/paper-ismc.plant.ssv": twice})
    done = _cli("run", "--ssp", path, "--out", tmp_path / "out", cwd=tmp_path)
    assert done.returncode == 2 and "is bound twice in this parameter set" in done.stderr, done.stderr


def test_an_fmus_huge_log_line_is_quoted_in_part():
    """A 1.7 MB line of an FMU's log was quoted whole in the error (and in a sweep's runs.csv)."""
    from carcosim.errors import MAX_LOG_LINE, SimulationError

    e = SimulationError("plant", "fmi2DoStep", 0.1, "status 3", ["x" * 1_700_000])
    text = str(e)
    assert len(text) < MAX_LOG_LINE + 300 and "[... 1700000 characters in all]" in text, len(text)


def test_what_a_killed_command_left_in_tmpdir_goes_with_the_next_and_a_living_ones_stays(built, tmp_path):
    """A SIGKILLed command's temporary folders (its extracted FMUs, its system's work folder) stayed in TMPDIR for
    good. The next command to make a folder there removes them (their lease is no living process's lock), and not
    those of a command still running beside it."""
    import signal
    import time

    scratch = tmp_path / "tmp"
    scratch.mkdir()
    env = {**os.environ, "TMPDIR": str(scratch)}

    def start(out, stop="20"):
        return subprocess.Popen(CLI + ["run", "paper-ismc", "--stop", stop, "--ssp", str(built["ssp"]), "--out",
                                       str(tmp_path / out)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                env=env, text=True)

    def folders_of(lease):
        return {p.name for p in scratch.iterdir() if p.is_dir() and f"-{lease}-" in p.name}

    def wait_for_fmus(proc, known=()):
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            leases = {p.name.split("-")[-1] for p in scratch.glob("carcosim-lease-*")}
            fmus = {p.name.split("-")[2] for p in scratch.glob("carcosim-fmu-*")}
            if (leases & fmus) - set(known):
                return (leases & fmus) - set(known)
            time.sleep(0.01)
        raise AssertionError("the run extracted no FMU")

    killed = start("killed")
    [dead] = wait_for_fmus(killed)
    killed.send_signal(signal.SIGKILL)
    killed.wait()
    assert folders_of(dead), "nothing left behind by the kill: nothing to test"
    spec = tmp_path / "long.toml"  # a sweep that runs for a minute or more: alive while the check runs
    spec.write_text('name = "long"\nbase = "paper-ismc"\nsamples = 400\n[vary]\n'
                    '"plant.L" = { uniform = [0.9, 1.1] }\n')
    alive = subprocess.Popen(CLI + ["sweep", str(spec), "--ssp", str(built["ssp"]), "--out", str(tmp_path / "sw"),
                                    "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env,
                             text=True)
    try:
        [live_id] = wait_for_fmus(alive, known=[dead])
        while_alive = folders_of(live_id)
        check = _cli("validate", built["CarPlant"], cwd=tmp_path, env=env)  # takes a lease: cleans up
        assert check.returncode == 0, check.stderr
        assert alive.poll() is None, "the sweep ended before the check: nothing shown of a living command"
        assert while_alive <= folders_of(live_id)  # the living command's folders, all there
        assert not folders_of(dead) and not (scratch / f"carcosim-lease-{dead}").exists()  # the killed one's gone
    finally:
        alive.send_signal(signal.SIGTERM)  # it stops, cleaning up after itself
        assert alive.wait(timeout=120) == 143, alive.stderr.read()[-2000:]
    assert list(scratch.iterdir()) == []  # and each took its own with it
