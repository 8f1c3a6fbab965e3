"""Hostile input, round three: FMUs that end the process from inside a call, systems the master refuses, a
scheduler address that speaks another protocol."""

import io
import json
import os
import subprocess
import sys
import zipfile

import pytest

CLI = [sys.executable, "-m", "carcosim.cli"]
EXIT_AT = 0.0105  # s: the plant's do_step calls C's exit(0) from its second step on


def _cli(*args, cwd, env=None, timeout=300):
    return subprocess.run(CLI + [str(a) for a in args], cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          env=env)


def _plant_that_exits(fmu: bytes) -> bytes:
    """carcosim's pythonfmu CarPlant.fmu, its slave's do_step edited to call the C library's exit(0) (as a C FMU's
    code may), its compiled caches left out."""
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
                                    "            import ctypes\n            ctypes.CDLL(None).exit(0)\n").encode()
            zout.writestr(info, body)
    return out.getvalue()


@pytest.fixture(scope="module")
def exiting_ssp(built, tmp_path_factory):
    """CarIsmc.ssp whose plant calls exit(0) inside fmi2DoStep."""
    path = tmp_path_factory.mktemp("exit") / "exit.ssp"
    with zipfile.ZipFile(built["ssp"]) as zin, zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            body = zin.read(info)
            zout.writestr(info, _plant_that_exits(body) if info.filename == "resources/CarPlant.fmu" else body)
    return path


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
