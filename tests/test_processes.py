"""The processes carcosim starts (the validator's isolated child, the background Python reference, a sweep's local
workers) are never forks of the caller, whatever threads it has and whatever the default start method of the
Python in use (fork on Linux up to 3.13, forkserver from 3.14, spawn elsewhere): the same results under each."""

import json
import multiprocessing
import subprocess
import sys
import threading

import pytest

from carcosim.fmu.isolation import run_isolated

HELD = threading.Lock()  # held by a thread of the parent in the test below


def take_the_lock(marker):
    """In the isolated child: take :data:`HELD` (a forked copy of the parent would wait for ever: the thread that
    holds it in the parent does not exist in the child, and no one releases it)."""
    marker("taking the lock")
    with HELD:
        return "took it"


def test_the_validators_child_does_not_inherit_a_lock_another_thread_holds(tmp_path):
    taken, release = threading.Event(), threading.Event()

    def hold():
        with HELD:
            taken.set()
            release.wait(60)

    holder = threading.Thread(target=hold)
    holder.start()
    try:
        assert taken.wait(10)
        outcome = run_isolated(take_the_lock, scratch=tmp_path, timeout=30)
    finally:
        release.set()
        holder.join()
    assert outcome.ok and outcome.result == "took it", (outcome.call, outcome.error, outcome.hung, outcome.log)
    assert list(tmp_path.iterdir()) == []  # the child's log removed; the task and the marker never had a name


SCRIPT = r"""
import hashlib, json, multiprocessing, os, sys, threading
from pathlib import Path

method, fmu, ssp, spec_path, out = sys.argv[1:]
multiprocessing.set_start_method(method)
forks = []
os.register_at_fork(before=lambda: forks.append(1))  # every fork of Python's: os.fork, multiprocessing's "fork"
release = threading.Event()
threading.Thread(target=release.wait, daemon=True).start()  # the caller has threads, as an application has

from carcosim.fmu.validate import check_fmu
from carcosim.reference import BackgroundReference
from carcosim.scenarios import BUILTIN
from carcosim.sweep import load_spec, run_sweep
from carcosim.sweep.runlog import read_rows

checks = check_fmu(fmu)
with BackgroundReference(BUILTIN["paper-ismc"].with_settings(stop=1.0), engine="python") as ref:
    columns = ref.result()
result = run_sweep(load_spec(spec_path), ssp, out, workers=2, progress=False)
rows = [{k: v for k, v in r.items() if not k.endswith("_s")} for r in read_rows(out)]
release.set()
print(json.dumps({
    "forks": len(forks),
    "checks": [(c["check"], c["status"]) for c in checks],
    "reference": hashlib.sha256(b"".join(columns[k].tobytes() for k in sorted(columns))).hexdigest(),
    "sweep": [result.ran, result.failed, rows]}))
"""

SPEC = """
name = "methods"
base = "paper-ismc"
samples = 2
seed = 3
stop = 0.3
[vary]
"plant.L" = { uniform = [0.9, 1.1] }
[modes.vc]
"controller.ismc" = false
[modes.ismc]
"controller.ismc" = true
"""


@pytest.mark.slow
def test_the_same_results_and_no_fork_under_every_start_method(built, tmp_path):
    spec = tmp_path / "methods.toml"
    spec.write_text(SPEC)
    seen = {}
    for method in multiprocessing.get_all_start_methods():
        done = subprocess.run([sys.executable, "-c", SCRIPT, method, str(built["IsmcController"]),
                               str(built["ssp"]), str(spec), str(tmp_path / method)],
                              capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr[-3000:]
        seen[method] = json.loads(done.stdout.splitlines()[-1])
        assert seen[method]["forks"] == 0, method
        assert ["smoke run (co-simulation)", "pass"] in seen[method]["checks"], seen[method]["checks"]
        assert not [c for c in seen[method]["checks"] if c[1] == "fail"], seen[method]["checks"]
        assert seen[method]["sweep"][:2] == [4, 0], method
        assert "DeprecationWarning" not in done.stderr, done.stderr[-3000:]
    first, *others = seen.values()
    assert set(seen) >= {"fork", "spawn", "forkserver"}
    for method in others:
        assert method == first
