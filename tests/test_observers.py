"""What surrounds the step loop: results.csv formatted on threads while the FMUs step, the rows kept without a copy,
and the C reference on a thread of its own; the same bytes as the serial way, failures kept and named, no thread
left behind."""

import resource
import signal
import subprocess
import sys
import threading

import numpy as np
import pytest

from carcosim.cosim import MemoryObserver, RunSettings, kernel, run_scenario
from carcosim.cosim.observers import BLOCK_ROWS, QUEUED_BLOCKS, CsvObserver
from carcosim.io.results import repr_lines
from carcosim.reference import BackgroundReference, simulate_sampled
from carcosim.scenarios import BUILTIN, apply_overrides


def _carcosim_threads():
    return [t.name for t in threading.enumerate() if t.name.startswith("carcosim-")]


def _expected_bytes(columns: dict) -> bytes:
    """results.csv as the Python writer makes it, from the rows the run kept: header, then repr of each value."""
    rows = np.column_stack(list(columns.values())).tolist()
    return (",".join(columns) + "\n").encode("ascii") + repr_lines(rows)


@pytest.mark.parametrize("stop", [20.0, 2 * BLOCK_ROWS * 1e-3, 0.5])
def test_results_csv_written_on_threads_is_reprs_bytes_in_order(built, tmp_path, stop):
    """More blocks than may wait (20 s: 10 blocks), a whole number of blocks plus one row, less than a block: the
    file is the rows the run kept, formatted by Python's repr, in order, and no formatter thread outlives the run."""
    assert kernel.load() is not None  # the threaded path is the kernel's
    sc = BUILTIN["paper-ismc"].with_settings(stop=stop)
    assert sc.n_steps + 1 > (QUEUED_BLOCKS + 1) * BLOCK_ROWS or stop != 20.0
    res = run_scenario(sc, built["native"]["ssp"], tmp_path, RunSettings())
    assert len(res.columns["time"]) == sc.n_steps + 1
    assert (tmp_path / "results.csv").read_bytes() == _expected_bytes(res.columns)
    assert _carcosim_threads() == []


def test_an_observer_fed_blocks_from_outside_copies_them(tmp_path):
    """A caller of the observers' API that reserves nothing and reuses its block: both observers keep every row."""
    rng = np.random.default_rng(7)
    names = ("time", "a", "b")
    mem, csv = MemoryObserver(), CsvObserver(tmp_path)
    for obs in (mem, csv):
        obs.start(names)
    block, rows = np.empty((BLOCK_ROWS, 3)), []
    for k in range(QUEUED_BLOCKS + 3):  # more than may wait: record waits for the oldest
        block[:] = rng.standard_normal((BLOCK_ROWS, 3)) * 10.0 ** rng.integers(-30, 30, (BLOCK_ROWS, 3))
        n = BLOCK_ROWS - k
        rows.append(block[:n].copy())
        for obs in (mem, csv):
            obs.record(block[:n])
    for obs in (mem, csv):
        obs.finish(True)
    data = np.concatenate(rows)
    kept = mem.columns()
    assert list(kept) == list(names)
    assert all(np.array_equal(kept[n], data[:, i]) for i, n in enumerate(names))
    assert (tmp_path / "results.csv").read_bytes() == _expected_bytes(kept)
    assert _carcosim_threads() == []


def _file_size_limit(limit):
    def set_limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # the write fails with EFBIG instead of killing the process
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))
    return set_limit


def test_a_write_that_fails_mid_run_keeps_the_rows_before_it_and_names_the_file(built, tmp_path):
    """A real failure to write (a file size limit, as a full disk gives): exit status 2, one line naming
    results.csv, and the rows written before the failure kept as results.incomplete.csv, a prefix of the file the
    same run writes without the limit."""
    cmd = [sys.executable, "-m", "carcosim.cli", "run", "paper-ismc", "--ssp", str(built["native"]["ssp"]),
           "--quiet"]
    full = subprocess.run(cmd + ["--out", str(tmp_path / "full")], capture_output=True, text=True)
    assert full.returncode == 0, full.stderr
    whole = (tmp_path / "full" / "results.csv").read_bytes()
    limit = len(whole) // 3
    proc = subprocess.run(cmd + ["--out", str(tmp_path / "cut")], capture_output=True, text=True,
                          preexec_fn=_file_size_limit(limit))
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip() == f"carcosim: error: {tmp_path / 'cut' / 'results.csv'}: File too large"
    assert not (tmp_path / "cut" / "results.csv").exists()
    kept = (tmp_path / "cut" / "results.incomplete.csv").read_bytes()
    assert 0 < len(kept) <= limit and whole.startswith(kept)
    assert not list((tmp_path / "cut").glob(".*.part"))


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_the_background_reference_is_the_reference(coupling):
    sc = apply_overrides(BUILTIN["paper-ismc"], [("plant", "a2", 2.5)])
    with BackgroundReference(sc, coupling) as ref:
        assert ref.thread is not None  # the kernel is built: a thread, no process
        got = ref.result()
    want = simulate_sampled(sc, coupling=coupling, engine="python")
    assert list(got) == list(want)
    assert all(np.array_equal(got[n], want[n]) for n in want)
    assert _carcosim_threads() == []


def test_a_c_reference_is_cancelled_by_its_flag():
    import ctypes

    sc = BUILTIN["paper-ismc"]
    flag = ctypes.c_int(1)
    status, rows, _why = kernel.load().reference(sc.plant, sc.controller, sc.start, sc.step, sc.n_steps, False,
                                                  cancel=flag)
    assert (status, len(rows)) == ("cancelled", 0)


def test_a_background_reference_left_unfinished_stops_its_thread():
    """The block ends before the result is asked for (a failed run): the thread is stopped and gone."""
    sc = BUILTIN["paper-ismc"].with_settings(stop=200.0)  # 200 000 steps: longer than entering and leaving
    with BackgroundReference(sc) as ref:
        thread = ref.thread.thread
    assert not thread.is_alive()
    assert ref.thread.outcome[0] in ("cancelled", "ok")
    assert _carcosim_threads() == []


def test_a_memory_observer_started_again_leaves_the_earlier_columns_as_they_were():
    """Two runs through one MemoryObserver: the first run's columns are not overwritten by the second's rows."""
    obs = MemoryObserver()
    obs.start(("time", "a"))
    rows = obs.reserve(4, 2)
    rows[:] = 1.0
    obs.record(rows)
    first = obs.columns()
    obs.start(("time", "a"))
    obs.record(np.full((4, 2), 2.0))  # no reserve: copied into an array of its own
    assert np.array_equal(first["a"], np.ones(4)) and np.array_equal(obs.columns()["a"], np.full(4, 2.0))
