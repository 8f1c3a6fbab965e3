"""Hostile input, round two: one writer per output folder, temporary files that cannot be planted, bounded reads,
no setting silently dropped, a garbage system refused before any run."""

import json
import os
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from carcosim.errors import FolderBusy
from carcosim.io.atomic import atomic_file, private_temp
from carcosim.io.lock import LOCK_NAME, output_lock

CLI = [sys.executable, "-m", "carcosim.cli"]


def _cli(*args, cwd, timeout=300):
    return subprocess.run(CLI + [str(a) for a in args], cwd=cwd, capture_output=True, text=True, timeout=timeout)


def _start(*args, cwd):
    return subprocess.Popen(CLI + [str(a) for a in args], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def _wait_for_lock(folder, proc, timeout=60):
    deadline = time.monotonic() + timeout
    while not (Path(folder) / LOCK_NAME).exists():
        assert proc.poll() is None and time.monotonic() < deadline, "the first command never took its folder"
        time.sleep(0.02)


# --- one writer per folder ------------------------------------------------------------------------------------

def test_the_lock_refuses_a_second_holder_and_names_the_first(tmp_path):
    folder = tmp_path / "out"
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time\nfrom carcosim.io.lock import output_lock\n"
                               f"with output_lock({str(folder)!r}, 'the holder'):\n"
                               "    print('held', flush=True); time.sleep(60)"], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(FolderBusy, match=r"in use by pid \d+: the holder"):
            with output_lock(folder):
                pass
    finally:
        holder.kill()
        holder.wait()
    with output_lock(folder):  # the kernel released it with the process, though its file was left behind
        with output_lock(folder):  # re-entrant in one process
            pass
    assert not (folder / LOCK_NAME).exists()


def test_a_folder_made_for_a_refused_command_does_not_stay(built, tmp_path):
    proc = _cli("run", "paper-ismc", "--ssp", tmp_path / "missing.ssp", "--out", tmp_path / "o", cwd=tmp_path)
    assert proc.returncode == 2 and not (tmp_path / "o").exists()


@pytest.mark.slow
@pytest.mark.parametrize("second", ["run", "reference", "check", "plot", "sweep"])
def test_a_second_command_into_a_busy_folder_refuses_and_the_first_completes(built, tmp_path, second):
    out = tmp_path / "D"
    first = _start("run", "paper-ismc", "--ssp", built["ssp"], "--out", out, "--quiet", "--step", "0.0005",
                   cwd=tmp_path)
    _wait_for_lock(out, first)
    spec = tmp_path / "s.toml"
    spec.write_text('name = "s"\nbase = "paper-ismc"\nsamples = 1\nstop = 0.01\n')
    args = {"run": ["run", "paper-vc", "--ssp", built["ssp"], "--out", out, "--quiet"],
            "reference": ["reference", "paper-vc", "--out", out], "check": ["check", out], "plot": ["plot", out],
            "sweep": ["sweep", spec, "--ssp", built["ssp"], "--out", out, "--quiet"]}[second]
    proc = _cli(*args, cwd=tmp_path)
    assert proc.returncode == 2 and f"{out} is in use by pid {first.pid}" in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr
    _out, err = first.communicate(timeout=300)
    assert first.returncode == 0, err
    record = json.loads((out / "run.json").read_text())
    assert record["scenario"] == "paper-ismc" and "status" not in record
    assert {p.name for p in out.iterdir()} == {"results.csv", "run.json", "metrics.json", "checks.json"}
    assert _cli("check", out, cwd=tmp_path).returncode == 0


@pytest.mark.slow
def test_two_resumes_of_one_sweep_in_parallel_leave_one_complete_sweep(built, tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text('name = "s"\nbase = "paper-ismc"\nsamples = 6\nseed = 1\nstop = 0.5\n'
                    '[vary]\n"plant.a1" = { uniform = [1.0, 2.0] }\n')
    out = tmp_path / "sweep"
    a = _start("sweep", spec, "--ssp", built["ssp"], "--out", out, "--quiet", cwd=tmp_path)
    _wait_for_lock(out, a)
    b = _cli("sweep", spec, "--ssp", built["ssp"], "--out", out, "--quiet", cwd=tmp_path)
    assert b.returncode == 2 and "is in use by" in b.stderr, b.stderr
    a.communicate(timeout=300)
    assert a.returncode == 0
    rows = (out / "runs.csv").read_text().splitlines()
    assert len(rows) == 1 + 6 and len({r.split(",")[0] for r in rows[1:]}) == 6


# --- temporary files: new, private, unique, in their folder ----------------------------------------------------

def test_temporary_files_are_private_unique_and_never_follow_a_link(tmp_path):
    target = tmp_path / "elsewhere.txt"
    target.write_text("not yours")
    final = tmp_path / "results.csv"
    for legacy in ("results.csv.part", ".results.csv.part"):  # the names an attacker would plant
        (tmp_path / legacy).symlink_to(target)
    fd1, t1 = private_temp(final)
    fd2, t2 = private_temp(final)
    try:
        assert t1 != t2 and t1.parent == t2.parent == tmp_path
        assert stat.S_IMODE(os.fstat(fd1).st_mode) == 0o600
    finally:
        os.close(fd1)
        os.close(fd2)
    final.symlink_to(target)  # a link at the final name is replaced, not written through
    with atomic_file(final, "w") as f:
        f.write("mine")
    assert target.read_text() == "not yours" and not final.is_symlink() and final.read_text() == "mine"
    assert stat.S_IMODE(final.stat().st_mode) == 0o666 & ~_umask()


def _umask():
    mask = os.umask(0o22)
    os.umask(mask)
    return mask


@pytest.mark.parametrize("command", ["run", "reference", "sweep", "study"])
def test_planted_links_at_the_old_temporary_names_change_nothing(built, tmp_path, command):
    target = tmp_path / "precious"
    target.write_text("keep")
    out = tmp_path / "OUT"
    out.mkdir()
    for name in ("results.csv.part", "run.json.part", "sweep.json.part", "metrics.json.part", "checks.json.part",
                 "runs.csv.part", "study.json.part", "channels.csv.part"):
        (out / name).symlink_to(target)
    spec = tmp_path / "s.toml"
    spec.write_text('name = "s"\nbase = "paper-ismc"\nsamples = 1\nstop = 0.05\n')
    args = {"run": ["run", "paper-ismc", "--ssp", built["ssp"], "--stop", "0.05", "--quiet"],
            "reference": ["reference", "paper-ismc", "--stop", "0.05"],
            "sweep": ["sweep", spec, "--ssp", built["ssp"], "--quiet"],
            "study": ["study", "--ssp", built["native"]["ssp"], "--quiet"]}[command]
    proc = _cli(*args, "--out", out, cwd=tmp_path, timeout=900)
    assert proc.returncode in (0, 1), proc.stderr  # it ran and wrote its files (1: a check or prediction failed)
    assert (out / {"run": "results.csv", "reference": "results.csv", "sweep": "runs.csv",
                   "study": "study.json"}[command]).is_file()
    assert target.read_text() == "keep"
    assert not any(p.is_symlink() and p.resolve() != target for p in out.iterdir())
    assert not list(out.glob(".*.part"))  # no temporary file of ours left


def test_a_runs_csv_that_is_a_link_is_refused(built, tmp_path):
    target = tmp_path / "precious"
    target.write_text("keep")
    out = tmp_path / "sweep"
    out.mkdir()
    (out / "runs.csv").symlink_to(target)
    spec = tmp_path / "s.toml"
    spec.write_text('name = "s"\nbase = "paper-ismc"\nsamples = 1\nstop = 0.05\n')
    proc = _cli("sweep", spec, "--ssp", built["ssp"], "--out", out, "--quiet", cwd=tmp_path)
    assert proc.returncode == 2 and "runs.csv is not a regular file" in proc.stderr, proc.stderr
    assert target.read_text() == "keep"


# --- bounded reads ------------------------------------------------------------------------------------------

def _sparse(path, size=1 << 30):
    with open(path, "wb") as f:
        f.truncate(size)
    return path


@pytest.mark.parametrize("what", ["results.csv", "run.json", "spec", "scenario", "ssv", "runs.csv", "sweep.json",
                                  "long results line"])
def test_a_huge_or_sparse_file_is_refused_quickly_in_bounded_memory(built, tmp_path, what):
    import resource as _r

    run = tmp_path / "run"
    if what in ("results.csv", "run.json", "long results line"):
        assert _cli("reference", "paper-ismc", "--stop", "0.01", "--out", run, cwd=tmp_path).returncode == 0
        if what == "long results line":
            header = (run / "results.csv").read_bytes().split(b"\n", 1)[0]  # every column: the line is the culprit
            (run / "results.csv").write_bytes(header + b"\n" + b"1" * (64 << 20) + b"\n")
        else:
            _sparse(run / what)
        args, culprit = ["check", run], what.split()[-1] if what != "long results line" else "is longer than"
    elif what in ("spec", "scenario"):
        f = _sparse(tmp_path / "big.toml", 64 << 20)
        args = ["sweep", f, "--ssp", built["ssp"]] if what == "spec" else ["run", f, "--ssp", built["ssp"]]
        culprit = "more than the 4194304"
    elif what == "ssv":
        f = _sparse(tmp_path / "big.ssv", 128 << 20)
        args, culprit = ["run", f, "--ssp", built["ssp"]], "more than the 67108864"
    else:
        spec = tmp_path / "s.toml"
        spec.write_text('name = "s"\nbase = "paper-ismc"\nsamples = 1\nstop = 0.01\n')
        out = tmp_path / "sweep"
        assert _cli("sweep", spec, "--ssp", built["ssp"], "--out", out, "--quiet", cwd=tmp_path).returncode == 0
        _sparse(out / what, 3 << 30)
        args, culprit = ["sweep", spec, "--ssp", built["ssp"], "--out", out, "--quiet"], "more than the"
    start = time.monotonic()
    proc = subprocess.Popen(CLI + [str(a) for a in args], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    _out, err = proc.communicate(timeout=60)
    usage = _r.getrusage(_r.RUSAGE_CHILDREN)
    assert time.monotonic() - start < 15
    assert proc.returncode == 2 and culprit in err and "Traceback" not in err, err
    assert len(err) < 2000  # a short excerpt, never the file
    assert usage.ru_maxrss < 1_500_000  # KiB: far below the file's size


@pytest.mark.parametrize("text,culprit", [
    ("a = " + "[" * 100_000 + "]" * 100_000 + "\n", "nested too deeply"),
    ('name = "' + "x" * 5_000_000 + '"\n', "more than the"),
    ('name = "' + "x" * 100_000 + '"\nbase = "paper-ismc"\n', "characters)"),
], ids=["deep", "5 MB name", "100 kB name"])
def test_a_hostile_toml_is_one_short_line(built, tmp_path, text, culprit):
    spec = tmp_path / "s.toml"
    spec.write_text(text)
    for args in (["sweep", spec, "--ssp", built["ssp"]], ["run", spec, "--ssp", built["ssp"]]):
        proc = _cli(*args, cwd=tmp_path)
        assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr[:2000]
        assert len(proc.stderr) < 2000, len(proc.stderr)
        if args[0] == "sweep":
            assert culprit in proc.stderr, proc.stderr


@pytest.mark.parametrize("address", ["not a url", "tcp://", "http://x y", "a" * 5000],
                         ids=["words", "no host", "space", "5000 a"])
def test_a_malformed_scheduler_address_is_one_line(built, tmp_path, address):
    spec = tmp_path / "s.toml"
    spec.write_text('name = "s"\nbase = "paper-ismc"\nsamples = 1\nstop = 0.01\n')
    proc = _cli("sweep", spec, "--ssp", built["ssp"], "--scheduler", address, cwd=tmp_path)
    assert proc.returncode == 2 and "Dask scheduler address" in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr) < 2000


# --- no setting silently dropped ----------------------------------------------------------------------------

@pytest.mark.parametrize("vary,mode", [("plant.a1", "plant.a1"), ("controller.M1", "controller.M1")])
def test_a_parameter_set_in_vary_and_in_a_mode_is_refused_naming_both(tmp_path, vary, mode):
    from carcosim.errors import SweepError
    from carcosim.sweep import load_spec

    spec = tmp_path / "s.toml"
    spec.write_text(f'name = "s"\nbase = "paper-ismc"\nsamples = 2\n[vary]\n"{vary}" = {{ grid = [1.0, 2.0] }}\n'
                    f'[modes.low]\n"{mode}" = 0.0\n[modes.high]\n"{mode}" = 50.0\n')
    with pytest.raises(SweepError, match=rf"{vary} is set in two places, vary\.{vary} and modes\.low"):
        load_spec(spec)


# --- a garbage system: every command refuses before its first run ----------------------------------------------

@pytest.mark.parametrize("content", [b"garbage", b"PK\x03\x04broken", b""])
@pytest.mark.parametrize("command", ["run", "sweep", "study"])
def test_every_command_refuses_a_garbage_system_before_running(tmp_path, content, command):
    ssp = tmp_path / "garbage.ssp"
    ssp.write_bytes(content)
    spec = tmp_path / "s.toml"
    spec.write_text('name = "s"\nbase = "paper-ismc"\nsamples = 3\nstop = 0.01\n[vary]\n'
                    '"plant.a1" = { uniform = [1.0, 2.0] }\n')
    args = {"run": ["run", "paper-ismc"], "sweep": ["sweep", spec], "study": ["study"]}[command]
    proc = _cli(*args, "--ssp", ssp, "--out", tmp_path / "o", cwd=tmp_path)
    assert proc.returncode == 2 and "garbage.ssp" in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    assert "sweep s:" not in proc.stdout  # nothing announced before the refusal
    assert not (tmp_path / "o").exists()
