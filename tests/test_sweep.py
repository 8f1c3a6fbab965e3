"""Sweeps: the same rows whatever the executor, resumable after a kill, failed runs recorded, clear spec errors."""

import os
import signal
import subprocess
import sys
import time
from collections import Counter

import pytest

from carcosim.sweep import load_spec, plan_runs, read_rows, run_sweep
from carcosim.sweep.spec import TIMING_COLUMNS

SPEC_8 = """
name = "eight"
base = "paper-ismc"
samples = 4
seed = 11
stop = 3.0
[vary]
"plant.ph1" = { uniform = [0.0, 6.283185307179586] }
"plant.a1" = { normal = [1.5, 0.3] }
"plant.y0" = { uniform = [1.5, 2.5] }
"plant.L" = { uniform = [0.9, 1.1] }
[modes.vc]
"controller.ismc" = false
[modes.ismc]
"controller.ismc" = true
"""


def _spec(tmp_path, text, name="spec.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _without_times(rows):
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows]


def test_batches_hold_whole_realizations_in_run_order_large_first_and_small_last():
    """Every run once, in run order; a realization's modes never split between two batches (their references
    share the disturbance terms in one worker); no batch above MAX_BATCH unless one realization is; many runs go
    in full batches first, and the last batch is one realization (no worker waits long at the end)."""
    from carcosim.sweep.executors import GUIDED, MAX_BATCH, realization_batches
    from carcosim.sweep.sampling import Run

    def runs(spec):  # (realization, modes)
        return [Run(f"{r}-{m}", r, str(m), (), ()) for r, modes in spec for m in range(modes)]

    cases = [runs([(r, 2) for r in range(200)]), runs([(r, 1 + r % 3) for r in range(500)]), runs([(0, 40), (1, 1)]),
             runs([]), runs([(7, 1)]), runs([(r, 1) for r in range(100_000)])]
    for todo in cases:
        for workers in (1, 2, 8, 64):
            batches = realization_batches(todo, workers)
            assert [r for b in batches for r in b] == todo
            owner = {}
            for i, b in enumerate(batches):
                assert b and (len(b) <= MAX_BATCH or len({r.realization for r in b}) == 1)
                for r in b:
                    assert owner.setdefault(r.realization, i) == i, (workers, r)
            if len(todo) >= 2 * GUIDED * workers * MAX_BATCH:
                assert len(batches[0]) >= MAX_BATCH - 2  # full, but for a realization that did not fit
            if todo:
                assert len({r.realization for r in batches[-1]}) == 1


def test_the_modes_of_a_realization_read_its_disturbance_terms_back(built, tmp_path):
    """A sweep's worker shares one tape of disturbance terms between its references (Kernel.share_terms): the
    second mode of a realization reads back every term the first computed, and both still agree with their
    co-simulations to the bit (the check agrees_with_reference measures 0)."""
    from carcosim.cosim import RunSettings
    from carcosim.cosim import kernel
    from carcosim.scenarios import get_scenario
    from carcosim.sweep.runs import run_one

    k = kernel.load()
    assert k is not None, kernel.unavailable()
    spec = load_spec(_spec(tmp_path, SPEC_8.replace("stop = 3.0", "stop = 0.5")))
    base = get_scenario(spec.base).with_settings(step=spec.step, stop=spec.stop)
    vc, ismc = plan_runs(spec)[2:4]
    assert vc.realization == ismc.realization and vc.mode != ismc.mode
    counts = []
    for run in (vc, ismc):
        row = run_one(run, base, RunSettings(coupling=spec.coupling), built["native"]["ssp"])
        assert row["status"] == "ok" and row["check_agrees_with_reference"] == "pass", row
        counts.append(k.tape_counts())
    (read1, computed1, held1), (read2, computed2, held2) = counts
    assert computed1 > 2 * base.n_steps and held1 == computed1  # about 2.3 terms a step, each recorded
    assert (read2, computed2, held2) == (computed1, 0, held1)


@pytest.mark.slow
def test_a_batched_dask_sweep_writes_the_local_pools_rows(built, tmp_path):
    """48 runs on a LocalCluster of 2 go as batches of whole realizations, up to 6 runs a task: the same rows as
    the local pool's."""
    pytest.importorskip("dask.distributed")
    from carcosim.sweep.executors import realization_batches

    spec = load_spec(_spec(tmp_path, SPEC_8.replace("samples = 4", "samples = 24").replace("stop = 3.0",
                                                                                          "stop = 0.5")))
    assert max(len(b) for b in realization_batches(plan_runs(spec), 2)) == 6
    rows = {}
    for label, kw in (("local", dict(workers=2)), ("dask", dict(workers=2, dask_local=True))):
        res = run_sweep(spec, built["native"]["ssp"], tmp_path / label, progress=False, **kw)
        assert (res.ran, res.failed) == (48, 0)
        rows[label] = read_rows(tmp_path / label)
    assert _without_times(rows["local"]) == _without_times(rows["dask"])


@pytest.mark.slow
def test_rows_are_identical_with_1_and_2_workers_and_a_dask_local_cluster(built, tmp_path):
    pytest.importorskip("dask.distributed")
    spec = load_spec(_spec(tmp_path, SPEC_8))
    assert len(plan_runs(spec)) == 8
    rows = {}
    for label, kw in (("one", dict(workers=1)), ("two", dict(workers=2)), ("dask", dict(workers=2, dask_local=True))):
        res = run_sweep(spec, built["ssp"], tmp_path / label, progress=False, **kw)
        assert (res.ran, res.failed) == (8, 0)
        rows[label] = read_rows(tmp_path / label)
    assert [r["run"] for r in rows["one"]] == [r.run for r in plan_runs(spec)]
    assert _without_times(rows["one"]) == _without_times(rows["two"]) == _without_times(rows["dask"])
    for label in rows:  # each executor measured each run's step loop, a part of its time
        assert all(0 < float(r["step_loop_s"]) < float(r["wall_time_s"]) for r in rows[label]), label
    # the modes saw the same samples, and the metrics are real numbers that differ between the modes
    by = {(r["realization"], r["mode"]): r for r in rows["one"]}
    for i in range(4):
        vc, ismc = by[(str(i), "vc")], by[(str(i), "ismc")]
        assert vc["plant.ph1"] == ismc["plant.ph1"] and vc["plant.L"] == ismc["plant.L"]
        assert float(vc["peak_abs_u2_radps"]) != float(ismc["peak_abs_u2_radps"])
        assert ismc["check_sliding_variable_starts_at_zero"] == "pass"
        assert vc["checks_pass"] == ismc["checks_pass"] == "true"
    for f in ("summary.md", "summary.json", "boxplots.png", "scatter.png"):
        assert (tmp_path / "one" / f).stat().st_size > 0


@pytest.mark.slow
def test_a_dask_sweep_beside_another_cluster_says_nothing_of_its_ports(built, tmp_path):
    """Dask's default HTTP port (8787) taken, as by a second sweep or a notebook's cluster: the sweep's LocalCluster
    takes a free port of the loopback without a word (Dask warned 'Port 8787 is already in use' before)."""
    import errno
    import socket

    pytest.importorskip("dask.distributed")
    spec = _spec(tmp_path, SPEC_8.replace("samples = 4", "samples = 2").replace("stop = 3.0", "stop = 0.05"))
    with socket.socket() as taken:
        try:
            taken.bind(("127.0.0.1", 8787))
            taken.listen()
        except OSError as e:  # taken already, by someone else: the case under test all the same
            assert e.errno == errno.EADDRINUSE, e
        done = subprocess.run([sys.executable, "-m", "carcosim.cli", "sweep", str(spec), "--ssp",
                               str(built["native"]["ssp"]), "--out", str(tmp_path / "out"), "--workers", "2",
                               "--dask-local", "--quiet"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stderr == "", done.stderr
    assert len(read_rows(tmp_path / "out")) == 4


@pytest.mark.slow
def test_killed_sweep_restarted_completes_every_run_exactly_once(built, tmp_path):
    spec_path = _spec(tmp_path, SPEC_8.replace("samples = 4", "samples = 8"))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "carcosim.cli", "sweep", str(spec_path), "--ssp", str(built["ssp"]),
           "--out", str(out), "--workers", "2", "--quiet"]
    scratch = tmp_path / "tmp"  # what a SIGKILL cannot let the sweep remove: in the test's own folder
    scratch.mkdir()
    env = dict(os.environ, TMPDIR=str(scratch))
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True, env=env)
    runs_csv = out / "runs.csv"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if runs_csv.is_file() and runs_csv.read_text().count("\n") >= 4:  # header + 3 runs
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the sweep finished before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = read_rows(out)
    assert 3 <= len(before) < 16
    with open(runs_csv, "a", encoding="utf-8") as f:  # what a kill in the middle of a write would leave
        f.write("0007-ismc,7,ismc,ok,,0.5,1.0")
    left = sorted(scratch.iterdir())
    assert left, "the kill left nothing in TMPDIR: nothing of the clean-up is shown"
    done = subprocess.run(cmd, capture_output=True, text=True, env=env)
    assert done.returncode == 0, done.stderr
    # the completed sweep removed its own temporary files, and what the killed process left (io/tempdirs.py)
    assert sorted(scratch.iterdir()) == [], left
    assert f"{len(before)} already done" in done.stdout
    after = read_rows(out)
    counts = Counter(r["run"] for r in after)
    assert sorted(counts) == sorted(r.run for r in plan_runs(load_spec(spec_path)))
    assert set(counts.values()) == {1}
    kept = {r["run"]: r for r in after}
    for r in before:  # finished runs were kept as they were, not run again
        assert kept[r["run"]] == r
    assert all(r["status"] == "ok" for r in after)


def test_a_sampled_wheelbase_at_or_below_zero_is_a_failed_run_with_its_message(built, tmp_path):
    spec = load_spec(_spec(tmp_path, """
base = "nominal"
stop = 1.0
[vary]
"plant.L" = { grid = [1.0, 0.0, -0.5] }
"""))
    res = run_sweep(spec, built["ssp"], tmp_path / "out", progress=False)
    rows = {r["plant.L"]: r for r in read_rows(tmp_path / "out")}
    assert (res.ran, res.failed) == (3, 2)
    assert rows["1.0"]["status"] == "ok" and rows["1.0"]["checks_pass"] == "true"
    # the one run that stepped: its step loop is a part of its time, and the sweep's loops are that one
    loop = float(rows["1.0"]["step_loop_s"])
    assert 0 < loop < float(rows["1.0"]["wall_time_s"])
    assert res.loop_time == loop and res.run_time == sum(float(r["wall_time_s"]) for r in rows.values())
    for bad in ("0.0", "-0.5"):
        assert rows[bad]["status"] == "failed"
        assert rows[bad]["error"].startswith("plant.L must be > 0, got")  # read back unquoted, whole
        assert rows[bad]["rms_position_error_m"] == ""
        assert rows[bad]["step_loop_s"] == ""  # it failed before its step loop


@pytest.mark.slow
@pytest.mark.parametrize("text,expect", [
    ('samples = 0\n[vary]\n"plant.a1" = { uniform = [0, 1] }', "samples must be an integer >= 1"),
    ('[vary]\n"plant.a9" = { uniform = [0, 1] }', "unknown parameter plant.a9"),
    ('[vary]\n"plant.a1" = { uniform = [1, 0] }', "lo <= hi"),
    ('[vary]\n"plant.a1" = { normal = [1, -1] }', "sd >= 0"),
    ('[vary]\n"plant.a1" = { poisson = [1] }', "exactly one of"),
    ('[vary]\n"plant.a1" = { uniform = [0, nan] }', "finite numbers"),
    ('base = "paper-ismx"', "unknown scenario"),
    ('stop = -1.0', "stop must be a positive number"),
    ('seeds = 3', "unknown key(s) seeds"),
    ('reference_every = 0', "reference_every must be an integer >= 1"),
    ('reference_every = -3', "reference_every must be an integer >= 1"),
    ('reference_every = 2.5', "reference_every must be an integer >= 1"),
    ('reference_every = true', "reference_every must be an integer >= 1"),
    ('reference_every = "10"', "reference_every must be an integer >= 1"),
])
def test_bad_sweep_spec_gets_a_clear_error(built, tmp_path, text, expect):
    path = _spec(tmp_path, text)
    proc = subprocess.run([sys.executable, "-m", "carcosim.cli", "sweep", str(path), "--ssp", str(built["ssp"]),
                           "--out", str(tmp_path / "out")], capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr
    assert expect in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "out" / "runs.csv").exists()


def test_a_folder_holding_another_sweep_is_refused(built, tmp_path):
    a = load_spec(_spec(tmp_path, 'stop = 0.5\n[vary]\n"plant.a1" = { grid = [1.0] }', "a.toml"))
    b = load_spec(_spec(tmp_path, 'stop = 0.5\n[vary]\n"plant.a1" = { grid = [2.0] }', "b.toml"))
    run_sweep(a, built["ssp"], tmp_path / "out", progress=False)
    from carcosim.errors import SweepError

    with pytest.raises(SweepError, match="holds another sweep"):
        run_sweep(b, built["ssp"], tmp_path / "out", progress=False)


def _line_ranges(data: bytes, header_len: int) -> list:
    """(byte range, line) of every whole line after the header, as a plain reading of the file gives them."""
    out, pos = [], header_len
    while (end := data.find(b"\n", pos)) != -1:
        out.append(((pos, end + 1), data[pos:end + 1]))
        pos = end + 1
    return out


@pytest.mark.parametrize("chunk", [1, 7, 64, 1000, 4 << 20])
def test_a_resumed_runs_csv_is_indexed_line_by_line_whatever_the_chunks(tmp_path, monkeypatch, chunk):
    """Lines that straddle the chunks runs.csv is read in, non-ASCII error messages, quoted cells, a damaged and a
    repeated line, a torn last line: each finished run's byte range is its line's, the first line of a run
    counts, the torn line is cut off the file."""
    from carcosim.sweep import columns_of, runlog
    from carcosim.sweep.runlog import RowLog, _line

    monkeypatch.setattr(runlog, "_CHUNK_BYTES", chunk)
    spec = load_spec(_spec(tmp_path, SPEC_8))
    cols = columns_of(spec)
    out = tmp_path / "out"
    out.mkdir()
    errors = ["", "", "lost: |w1| < 1e-12 at t = 3.0 s — θ̃ beyond π/2", 'FMU said "no", then, stopped', ""]
    body = []
    for k, r in enumerate(plan_runs(spec, sampled=False)):
        row = {c: 0.125 * k for c in cols}
        row.update(run=r.run, realization=r.realization, mode=r.mode, status="ok" if k % 3 else "failed",
                   error=errors[k % len(errors)], checks_pass=True)
        body.append(_line(cols, row).encode("utf-8"))
    body.insert(3, body[3][: len(body[3]) // 2] + b"\n")  # damaged: cut short
    body.insert(6, body[1])  # run 1 again: the first one counts
    header = (",".join(cols) + "\n").encode("utf-8")
    whole = header + b"".join(body)
    (out / "runs.csv").write_bytes(whole + b"00099-vc,99,vc,o")  # torn last line
    log = RowLog(out, cols)
    log.close()
    want = {}
    for (span, line) in _line_ranges(whole, len(header)):
        run = line.split(b",", 1)[0].decode()
        if line.count(b",") >= len(cols) - 1 and run not in want and line != body[3]:
            want[run] = span
    assert log.done == want and len(want) == len(plan_runs(spec, sampled=False)) - 1 + 1
    assert (out / "runs.csv").read_bytes() == whole  # the torn line is gone, nothing else changed


def test_a_runs_csv_written_before_step_loop_s_is_resumed_in_its_own_columns(built, tmp_path):
    """A sweep folder an earlier carcosim left half done (no step_loop_s column) is resumed, not refused: its
    finished rows are kept as they are, the runs still to do are added in the file's own columns, one header."""
    from carcosim.sweep.runlog import _line
    from carcosim.sweep.spec import ADDED_COLUMNS

    spec = load_spec(_spec(tmp_path, SPEC_8.replace("stop = 3.0", "stop = 0.05")))
    out = tmp_path / "out"
    run_sweep(spec, built["native"]["ssp"], out, progress=False)
    rows = read_rows(out)
    old_columns = [c for c in rows[0] if c not in ADDED_COLUMNS]
    assert len(old_columns) == len(rows[0]) - 1
    old_text = ",".join(old_columns) + "\n" + "".join(_line(old_columns, r) for r in rows[:3])
    (out / "runs.csv").write_text(old_text, encoding="utf-8")
    (out / "summary.json").unlink()
    res = run_sweep(spec, built["native"]["ssp"], out, progress=False)
    assert (res.ran, res.skipped, res.failed) == (5, 3, 0)
    text = (out / "runs.csv").read_text(encoding="utf-8")
    assert text.startswith(old_text)  # the header and the finished rows, as they were (already in run order)
    after = read_rows(out)
    assert [r["run"] for r in after] == [r.run for r in plan_runs(spec)]
    assert all(list(r) == old_columns for r in after) and text.count("\n") == 9
    assert _without_times(after) == _without_times(rows)  # the runs done again, to the same values
    assert res.loop_time > 0  # measured all the same, though the file has no column for it


def test_a_garbage_or_stale_summary_is_made_again(built, tmp_path):
    """summary.json is reused only when it names runs.csv as it is: garbage, a foreign JSON value or another
    stamp, and the resumed sweep summarizes its rows again (what it writes is the same as the first time)."""
    spec = load_spec(_spec(tmp_path, SPEC_8.replace("stop = 3.0", "stop = 0.05")))
    out = tmp_path / "out"
    first = run_sweep(spec, built["native"]["ssp"], out, progress=False)
    made = (out / "summary.json").read_text()
    assert '"runs_csv"' in made
    for planted in ("{not json", "[1, 2, 3]", made.replace('"runs_csv": "', '"runs_csv": "1:')):
        (out / "summary.json").write_text(planted)
        again = run_sweep(spec, built["native"]["ssp"], out, progress=False)
        assert again.ran == 0 and _as_json(again.summary) == _as_json(first.summary)
        assert (out / "summary.json").read_text() == made
    stamp = (out / "summary.json").stat().st_mtime_ns
    unchanged = run_sweep(spec, built["native"]["ssp"], out, progress=False)  # reused: the same file, untouched
    assert _as_json(unchanged.summary) == _as_json(first.summary)
    assert (out / "summary.json").stat().st_mtime_ns == stamp


def _as_json(summary) -> str:
    """A summary as JSON text (its NaN figures compare equal so, and key order does not count)."""
    import json

    return json.dumps(summary, sort_keys=True)


def test_a_sweep_worker_keeps_the_memory_its_runs_free():
    """The setting a sweep's workers make (carcosim._malloc): on glibc it is taken, and a block as large as a
    run's rows, freed and allocated again, no longer faults its pages in again (a fresh mapping would)."""
    code = ("import resource, numpy as np\n"
            "from carcosim._malloc import keep_freed_memory\n"
            "ok = keep_freed_memory()\n"
            "a = np.ones(20001 * 21); del a\n"
            "f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt\n"
            "for _ in range(20):\n"
            "    a = np.ones(20001 * 21); del a\n"
            "print(ok, resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)\n")
    taken, faults = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                   check=True).stdout.split()
    untouched = subprocess.run([sys.executable, "-c", code.replace("ok = keep_freed_memory()", "ok = 'default'")],
                               capture_output=True, text=True, check=True).stdout.split()
    assert taken == "True"  # this machine's C library is glibc, as CI's
    assert int(faults) < 100 < int(untouched[1])  # 20 x 821 pages fault in again without it
