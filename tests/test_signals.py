"""Ctrl-C and SIGTERM stop any command at any moment: exit 130 / 143 (or 0 with complete results when the work
was already done), never a traceback or a death by signal, no failed row that was not a real failure, no worker
left running, no temporary folder left behind."""

import json
import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import psutil
import pytest

from carcosim.io.results import read_results
from carcosim.sweep import read_rows

SWEEP = """
name = "signals"
base = "paper-ismc"
samples = {samples}
seed = 5
stop = 0.4
[vary]
"plant.a1" = {{ uniform = [1.0, 2.0] }}
"""


def _handling(pid, timeout=60.0) -> None:
    """Wait until process ``pid`` catches SIGINT and SIGTERM (its SigCgt mask in /proc), or has ended: until then
    the signals' default actions are the interpreter's, before any carcosim code runs (a start-up slowed by a
    loaded machine takes longer than any fixed delay)."""
    wanted = (1 << (signal.SIGINT - 1)) | (1 << (signal.SIGTERM - 1))
    deadline = time.time() + timeout
    while time.time() < deadline:
        try:
            status = Path(f"/proc/{pid}/status").read_text()
        except OSError:
            return
        caught = int(next((line.split()[1] for line in status.splitlines() if line.startswith("SigCgt:")), "0"), 16)
        if caught & wanted == wanted or "State:\tZ" in status:
            return
        time.sleep(0.002)


def _try(cmd, tmp, delay, signum):
    """Run ``cmd`` with a private TMPDIR, send ``signum`` ``delay`` s after it handles signals; return (sent, rc,
    stderr, children)."""
    env = dict(os.environ, TMPDIR=str(tmp))
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
    _handling(proc.pid)
    time.sleep(delay)
    children = []
    sent = proc.poll() is None
    if sent:
        try:
            children = psutil.Process(proc.pid).children(recursive=True)
        except psutil.NoSuchProcess:
            pass
        proc.send_signal(signum)
    _out, err = proc.communicate(timeout=120)
    return sent, proc.returncode, err, children


def _alive(child) -> bool:
    """Whether ``child`` (a psutil.Process) still runs: not gone, not a zombie. A child that ends between the two
    questions is gone (psutil raises NoSuchProcess for it)."""
    try:
        return child.is_running() and child.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def _check_common(sent, rc, err, children, tmp, signum):
    expected = {signal.SIGINT: 130, signal.SIGTERM: 143}[signum]
    assert rc in ((expected, 0) if sent else (0,)), (rc, err[-2000:])
    assert "Traceback" not in err, err[-3000:]
    deadline = time.time() + 10
    while time.time() < deadline and any(_alive(c) for c in children):
        time.sleep(0.1)
    alive = [c for c in children if _alive(c)]
    assert not alive, f"orphaned processes: {alive}"
    assert list(Path(tmp).iterdir()) == [], f"left in TMPDIR: {list(Path(tmp).iterdir())}"
    return expected


@pytest.mark.slow
def test_signals_at_random_moments_of_run_and_sweep(built, tmp_path):
    rng = random.Random(2026)
    spec2 = tmp_path / "two.toml"
    spec2.write_text(SWEEP.format(samples=8))
    tries = []
    # (delays from the moment the process handles the signals (_try): before that, Python itself is starting
    # and the signal's default action is the interpreter's, before any carcosim code runs)
    # run: the imports, loading, instantiation, initialization, stepping, writing and analysis all take part of
    # the ~0.4 s of the 20 s scenario; reference: the monolithic simulation writing its rows (~0.3 s); sweep:
    # between runs and inside them, with 1 and 2 workers (~1.3 s)
    for _ in range(20):
        tries.append(("run", None, rng.uniform(0.0, 0.45), rng.choice([signal.SIGINT, signal.SIGTERM])))
    for _ in range(10):
        tries.append(("reference", None, rng.uniform(0.0, 0.3), rng.choice([signal.SIGINT, signal.SIGTERM])))
    for k in range(26):
        tries.append(("sweep", 1 + k % 2, rng.uniform(0.05, 1.25), rng.choice([signal.SIGINT, signal.SIGTERM])))
    outcomes = {"stopped": 0, "finished": 0}
    for k, (kind, workers, delay, signum) in enumerate(tries):
        tmp = tmp_path / f"tmp{k}"
        tmp.mkdir()
        out = tmp_path / f"out{k}"
        if kind == "run":
            cmd = [sys.executable, "-m", "carcosim.cli", "run", "paper-ismc", "--ssp", str(built["ssp"]),
                   "--out", str(out)]
        elif kind == "reference":
            cmd = [sys.executable, "-m", "carcosim.cli", "reference", "paper-ismc", "--out", str(out)]
        else:
            cmd = [sys.executable, "-m", "carcosim.cli", "sweep", str(spec2), "--ssp", str(built["ssp"]),
                   "--out", str(out), "--workers", str(workers)]
        sent, rc, err, children = _try(cmd, tmp, delay, signum)
        _check_common(sent, rc, err, children, tmp, signum)
        if rc == 0:
            outcomes["finished"] += 1
            if kind in ("run", "reference"):
                assert (out / "results.csv").is_file() and not (out / "results.incomplete.csv").exists()
                assert (out / "run.json").is_file()
            else:
                assert len(read_rows(out)) == 8
        else:
            outcomes["stopped"] += 1
            if kind in ("run", "reference"):
                assert not (out / "results.csv").exists()  # a stopped run never looks complete
                if (out / "run.json").exists():
                    assert json.loads((out / "run.json").read_text())["status"] == "failed"
                if (out / "results.incomplete.csv").exists():  # the rows so far, each once, whole
                    t = read_results(out / "results.incomplete.csv")["time"]
                    assert np.array_equal(t, np.arange(len(t)) * 1e-3), kind
        if kind == "sweep" and (out / "runs.csv").is_file():
            rows = read_rows(out)
            assert all(r["status"] == "ok" for r in rows), [r["error"] for r in rows if r["status"] != "ok"]
    assert outcomes["stopped"] >= 25, outcomes  # the signals really landed in the middle of the work


@pytest.mark.slow
def test_a_ctrl_c_to_the_whole_process_group_leaves_no_traceback(built, tmp_path):
    """A Ctrl-C (or a SIGTERM to the job) in a terminal reaches the whole process group: the sweep's workers (its
    own or a Dask LocalCluster's) and the run's reference process as well (a Python reference, ``--engine python``:
    the C one runs in the command's own process), signalled here as they start (a worker then still imports and
    unpickles; one printed a traceback in 12 of 30 tries, and a Dask sweep in 2 of 8, before the workers started
    with the signals blocked)."""
    rng = random.Random(11)
    spec2 = tmp_path / "two.toml"
    spec2.write_text(SWEEP.format(samples=8))
    stopped = 0
    for k in range(22):
        tmp, out = tmp_path / f"tmp{k}", tmp_path / f"out{k}"
        tmp.mkdir()
        kind = ("run", "sweep", "dask")[k % 3] if k < 18 else "run"
        if kind == "run":
            cmd = [sys.executable, "-m", "carcosim.cli", "run", "paper-ismc", "--ssp", str(built["ssp"]),
                   "--out", str(out), "--engine", "python"]
        else:  # its local workers, or the workers of a Dask LocalCluster
            cmd = [sys.executable, "-m", "carcosim.cli", "sweep", str(spec2), "--ssp", str(built["ssp"]),
                   "--out", str(out), "--workers", "2"] + (["--dask-local"] if kind == "dask" else [])
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                env=dict(os.environ, TMPDIR=str(tmp)), start_new_session=True)
        children = _children_of(proc, 1)
        delay = rng.uniform(0.0, 1.5 if kind == "dask" else 0.05)  # a Dask cluster starts in about 1 s
        time.sleep(delay)
        signum = rng.choice([signal.SIGINT, signal.SIGTERM])
        sent = proc.poll() is None
        if sent:
            os.killpg(proc.pid, signum)
        try:
            _out, err = proc.communicate(timeout=120)
        except subprocess.TimeoutExpired:  # fail saying which try and what still runs (and holds stderr)
            left = _group_processes(proc.pid)
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
            pytest.fail(f"try {k} ({kind}, {signal.Signals(signum).name} after {delay:.3f} s): no end after 120 s; "
                        f"the command {'ended' if proc.returncode is not None else 'ran'}; its group: {left}")
        stopped += proc.returncode != 0
        _check_common(sent, proc.returncode, err, children, tmp, signum)
        assert "Exception" not in err, err[-3000:]
    assert stopped >= 16  # the signals landed while the children were starting, not after the command


def _group_processes(pgid) -> list:
    """What runs in the process group ``pgid``: (pid, status, command line) of each process."""
    found = []
    for c in psutil.process_iter(["pid", "status", "cmdline"]):
        try:
            if os.getpgid(c.pid) == pgid:
                found.append((c.pid, c.info["status"], " ".join(c.info["cmdline"] or [])[:200]))
        except (ProcessLookupError, psutil.NoSuchProcess, PermissionError):
            continue
    return found


def _children_of(proc, n, timeout=60):
    """The child processes running Python of ``proc`` (its workers, its reference process), once ``n`` are up."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        try:
            candidates = psutil.Process(proc.pid).children(recursive=True)
        except psutil.NoSuchProcess:  # the command itself has ended
            return []
        kids = []
        for c in candidates:
            try:  # a child that ends while it is looked at is no worker
                if "python" in c.name().lower() and "resource_tracker" not in " ".join(c.cmdline()):
                    kids.append(c)
            except psutil.NoSuchProcess:
                continue
        if len(kids) >= n:
            return kids
        time.sleep(0.001)
    return []


@pytest.mark.slow
@pytest.mark.parametrize("victim", ["worker", "parent"])
def test_a_killed_worker_or_parent_leaves_no_process_and_the_sweep_resumes(built, tmp_path, victim):
    """SIGKILL of a worker: one line naming what happened, no traceback, the finished runs kept. SIGKILL of the
    parent: its workers die with it. Either way, the same command afterwards completes every run exactly once."""
    spec = tmp_path / "spec.toml"
    spec.write_text(SWEEP.format(samples=12).replace("stop = 0.4", "stop = 2.0"))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "carcosim.cli", "sweep", str(spec), "--ssp", str(built["ssp"]), "--out", str(out),
           "--workers", "2", "--quiet"]
    scratch = tmp_path / "tmp"  # what a SIGKILL cannot let the sweep remove: in the test's own folder
    scratch.mkdir()
    env = dict(os.environ, TMPDIR=str(scratch))
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
    workers = _children_of(proc, 2)
    assert len(workers) >= 2, "the sweep's workers did not start"
    time.sleep(0.5)
    (workers[0] if victim == "worker" else psutil.Process(proc.pid)).kill()
    _out, err = proc.communicate(timeout=120)
    if victim == "worker":
        assert proc.returncode == 1 and "worker process died" in err and "Traceback" not in err, err[-2000:]
    else:
        assert proc.returncode == -signal.SIGKILL
    gone, alive = psutil.wait_procs(workers, timeout=10)
    assert not alive, f"orphaned workers: {alive}"
    left = sorted(scratch.iterdir())
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    assert done.returncode == 0, done.stderr[-2000:]
    # the completed sweep removed its own temporary files, and what the killed process left (io/tempdirs.py)
    assert sorted(scratch.iterdir()) == [], left
    rows = read_rows(out)
    assert sorted(r["run"] for r in rows) == sorted({r["run"] for r in rows}) and len(rows) == 12
    assert all(r["status"] == "ok" for r in rows)


def test_a_signal_that_lands_in_a_finalizer_still_stops_the_command():
    """Python swallows an exception raised inside a ``__del__`` ("Exception ignored in ..."), the signal handler's
    included: the command would run on to the end and print a traceback. It is delivered again, outside."""
    code = textwrap.dedent("""
        import os, signal, sys, time
        from carcosim import cli

        class Finalized:
            def __del__(self):
                os.kill(os.getpid(), signal.SIGTERM)  # the handler runs here, inside the finalizer

        def command(argv):  # a command's work, during which a finalizer runs
            Finalized()
            time.sleep(120)
            print("not stopped")
            return 0

        cli._main = command
        sys.exit(cli.main([]))
    """)
    # (a sleep the signal does not end outlasts the timeout: the stop must not wait for the main thread's next
    # Python instruction)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=30)
    assert proc.returncode == 143, (proc.stdout, proc.stderr)
    assert "not stopped" not in proc.stdout and "Exception ignored" not in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr


# SLICED: the commands below stand for 120 s of work with sleeps of 10 ms, not one sleep of 120 s. A signal that
# lands after the interpreter's last check for signals and before a sleep's system call begins does not end that
# sleep: CPython runs the handler only when the call returns (seen here: about 1 process in 120 under load, a sleep
# of 120 s then outlasted the test's timeout). The signal is not lost: a carcosim command stopped at that moment
# stops when that call returns (a worker's next result, a file written), as these stop at the end of a slice.


def test_a_second_signal_does_not_cut_the_first_ones_clean_up_short():
    """SIGTERM, then SIGINT while the command cleans up after the first: the clean-up completes, the status is the
    first signal's, no traceback."""
    code = textwrap.dedent("""
        import sys, time
        from carcosim import cli

        def command(argv):
            try:
                print("working", flush=True)
                for _ in range(12000):  # 120 s of work, in 10 ms slices (see SLICED)
                    time.sleep(0.01)
            except KeyboardInterrupt:
                print("cleaning", flush=True)
                time.sleep(1.0)  # the second signal lands here
                print("cleaned", flush=True)
                raise

        cli._main = command
        sys.exit(cli.main([]))
    """)
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline() == "working\n"
    proc.send_signal(signal.SIGTERM)
    assert proc.stdout.readline() == "cleaning\n"
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 143 and out == "cleaned\n", (proc.returncode, out, err)
    assert "Traceback" not in err, err


@pytest.mark.parametrize("complete", [True, False])
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_after_the_result_is_complete_leaves_the_commands_outcome(tmp_path, complete, signum):
    """A command whose folder holds the finished run (its failed_if_interrupted block completed) ends with its own
    status when a signal lands after that: the exit status agrees with the folder. A signal inside the block stops
    it and marks the folder failed (found: 'carcosim reference' signalled after writing run.json, while its
    folder's lock was released, exited 130 beside a finished folder)."""
    code = textwrap.dedent(f"""
        import os, sys, time
        from carcosim import cli
        from carcosim.io.results import failed_if_interrupted

        def command(argv):
            with failed_if_interrupted(sys.argv[1]):
                open(os.path.join(sys.argv[1], "results.csv"), "w").write("time\\n0.0\\n")
                if not {complete}:
                    os.kill(os.getpid(), {int(signum)})
                    for _ in range(50):  # the rest of the block (see SLICED)
                        time.sleep(0.01)
            if {complete}:
                os.kill(os.getpid(), {int(signum)})
            for _ in range(50):  # what a command does after its folder is finished (see SLICED)
                time.sleep(0.01)
            print("returned", flush=True)
            return 0

        cli._main = command
        sys.exit(cli.main([]))
    """)
    proc = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True, timeout=60)
    expected = 0 if complete else {signal.SIGINT: 130, signal.SIGTERM: 143}[signum]
    assert proc.returncode == expected, (proc.returncode, proc.stdout, proc.stderr)
    assert ("returned" in proc.stdout) is complete and "Traceback" not in proc.stderr, proc.stderr
    assert (tmp_path / "results.csv").is_file() is complete  # else renamed results.incomplete.csv
    assert (tmp_path / "results.incomplete.csv").is_file() is not complete


def test_an_interrupt_inside_an_eval_still_exits_with_the_commands_status(tmp_path):
    """A KeyboardInterrupt that leaves an eval() of a string (as one landing while a dataclass or namedtuple is
    made, during an import) made CPython kill a ``python -m`` process with SIGINT at exit, after the command had
    handled it (the tests and the benchmark start carcosim that way)."""
    (tmp_path / "evalcommand.py").write_text(textwrap.dedent("""
        import sys
        from carcosim import cli

        def command(argv):
            print("working", flush=True)
            eval("[__import__('time').sleep(0.01) for _ in range(12000)]")  # the signal lands inside the eval
            return 0

        cli._main = command
        sys.exit(cli.main())
    """))
    proc = subprocess.Popen([sys.executable, "-m", "evalcommand"], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline() == "working\n"
    proc.send_signal(signal.SIGINT)
    _out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, (proc.returncode, err)
    assert "Traceback" not in err, err


CONVERTED = '''
import os, signal, sys
import carcosim.cli as cli

def converting(args):
    """What numpy's import_array does to a SIGTERM that lands in it: PyErr_Print (sys.excepthook) prints the stop,
    and it comes out as an ImportError."""
    try:
        os.kill(os.getpid(), signal.SIG{signal})
        signal.pause()
    except KeyboardInterrupt:
        sys.excepthook(*sys.exc_info())
        raise ImportError('PyCapsule_Import could not import module "datetime"')
    return 0

cli.cmd_check = converting
sys.exit(cli.main(["check", "anywhere"]))
'''


@pytest.mark.parametrize("name,status,word", [("TERM", 143, "terminated"), ("INT", 130, "interrupted")])
def test_a_stop_that_an_extension_turned_into_another_exception_still_ends_as_the_signal(name, status, word):
    """A signal that lands inside an extension module's import can come out of it as another exception (numpy's
    import turned a SIGTERM into an ImportError, seen under load): the command still ends as the signal asked,
    with its status and one line, and no traceback."""
    proc = subprocess.run([sys.executable, "-c", CONVERTED.format(signal=name)], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == status, proc.stderr
    assert proc.stderr.strip() == f"carcosim: {word}", proc.stderr
