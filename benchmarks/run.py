"""carcosim benchmarks: the master against libcosim, ecos and fmpy on the same FMUs; the floor; accuracy versus h.

    python benchmarks/run.py [--repeats 5] [--build build] [--skip-accuracy] [--skip-sweep]

Prints tables and writes results.md, figures.json and accuracy.png to benchmarks/out/ (with --record, the figures of
record: benchmarks/ and the README's benchmark paragraphs, from the same figures). Every figure is measured in this
one run, with the tools interleaved repeat by repeat, so the machine's noise hits all alike. Nothing here is
asserted: the targets are printed next to the measurements, met or missed.

Wall times are of paper-ismc (20 000 steps of 1 ms) over build/CarPlant.fmu, build/IsmcController.fmu and
build/CarIsmc.ssp, the stepping only (instantiation and initialization excluded), except fmpy's simulate_ssp,
which cannot be split and is timed whole. carcosim's runs keep their results in memory; writing results.csv is
timed separately.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
STEPS_H = (0.010, 0.005, 0.002, 0.001, 0.0005, 0.00025)
TARGETS = {"vs_libcosim": 0.25, "vs_ecos": 0.25, "overhead_us": 5.0, "vs_floor": 3.0,
           "native_plant_us": 0.5, "native_controller_us": 1.5, "native_speedup": 50.0,
           "whole_vs_loop": 1.5, "whole_vs_libcosim": 0.25, "validate_vs_fmpy": 1.5,
           "whole_native_vs_libcosim": 0.7, "whole_native_vs_floor": 1.3, "c_reference_speedup": 20.0,
           "sweep_vs_limit": 0.6, "dask_vs_local": 0.8, "resume_s": 2.0,
           "validate_references_vs_before": 2.0}
# carcosim validate on the four built FMUs before the reference, state and API checks (issue 43): benchmarks/results.md
# as recorded on 2026-12-18 on this machine (AMD EPYC, 2 cores), the time "today" that target is a ratio of
VALIDATE_BEFORE_S = 2.240


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, "
            f"Python {platform.python_version()}")


# --- one measurement each -------------------------------------------------------------------------------------

def carcosim_run(ssp, coupling, timed=False, out_dir=None, engine="c"):
    from carcosim.cosim import RunSettings, run_scenario
    from carcosim.scenarios import BUILTIN

    return run_scenario(BUILTIN["paper-ismc"], ssp, out_dir, RunSettings(coupling=coupling, timed=timed,
                                                                         engine=engine))


def floor_run():
    """The Python reference loop of the same equations, no FMU: the floor of a master in Python."""
    from carcosim.reference import simulate_sampled
    from carcosim.scenarios import BUILTIN

    t0 = time.perf_counter()
    simulate_sampled(BUILTIN["paper-ismc"], engine="python")
    return time.perf_counter() - t0


def libcosim_run(ssp):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(ssp))
    t0 = time.perf_counter()
    ok = ex.simulate_until(int(20e9))
    wall = time.perf_counter() - t0
    if not ok:
        raise RuntimeError("libcosim: simulate_until failed")
    del ex
    return wall


@contextlib.contextmanager
def ecos_scratch():
    """TMPDIR pointed at a folder of ours for the block, removed after: ecos extracts an .ssp into the temporary
    directory and leaves it there."""
    with tempfile.TemporaryDirectory(prefix="carcosim-bench-ecos-") as scratch:
        before = os.environ.get("TMPDIR")
        os.environ["TMPDIR"] = scratch
        try:
            yield
        finally:
            if before is None:
                del os.environ["TMPDIR"]
            else:
                os.environ["TMPDIR"] = before


def ecos_run(ssp):
    from ecospy import EcosSimulation

    with ecos_scratch():
        sim = EcosSimulation(step_size=0.001, ssp_path=str(ssp))
        sim.init(parameter_set="paper-ismc")
        t0 = time.perf_counter()
        sim.step_until(20.0)
        wall = time.perf_counter() - t0
        x = sim.get_real("plant::x")
        if not math.isfinite(x):
            raise RuntimeError("ecos: non-finite result")
        sim.terminate()
    return wall


def fmpy_ssp_run(ssp):
    from fmpy.ssp.simulation import simulate_ssp

    t0 = time.perf_counter()
    simulate_ssp(str(ssp), stop_time=20.0, step_size=0.001)
    return time.perf_counter() - t0


# --- the tables -----------------------------------------------------------------------------------------------

def wall_times(ssp, repeats):
    """Interleaved repeats of every master; returns {label: [seconds]} and the timed carcosim runs."""
    tools = [
        ("carcosim Gauss-Seidel", lambda: carcosim_run(ssp, "gauss-seidel").loop_time),
        ("carcosim Jacobi", lambda: carcosim_run(ssp, "jacobi").loop_time),
        ("carcosim Gauss-Seidel, Python loop", lambda: carcosim_run(ssp, "gauss-seidel", engine="python").loop_time),
        ("libcosim (simulate_until)", lambda: libcosim_run(ssp)),
        ("ecos (step_until)", lambda: ecos_run(ssp)),
        ("fmpy simulate_ssp (whole run)", lambda: fmpy_ssp_run(ssp)),
        ("in-process reference (floor, no FMU)", floor_run),
    ]
    times = {label: [] for label, _ in tools}
    missing = {}
    timed = {"gauss-seidel": [], "jacobi": [], "python": []}
    csv = []
    for r in range(repeats):
        for label, fn in tools:
            if label in missing:
                continue
            try:
                times[label].append(fn())
            except ImportError as e:
                missing[label] = f"not installed ({e.name})"
            print(f"  repeat {r + 1}/{repeats}: {label}: "
                  + (f"{times[label][-1]:.3f} s" if label not in missing else missing[label]), flush=True)
        for coupling in ("gauss-seidel", "jacobi"):
            timed[coupling].append(carcosim_run(ssp, coupling, timed=True))
        timed["python"].append(carcosim_run(ssp, "gauss-seidel", timed=True, engine="python"))
        with tempfile.TemporaryDirectory() as d:
            res = carcosim_run(ssp, "gauss-seidel", out_dir=d)
            csv.append(res.loop_time)
    return times, missing, timed, csv


def per_call(timed_runs):
    """Median per-call cost in µs of each (instance, call), and the master's own time per step."""
    out = {}
    for key in timed_runs[0].call_times:
        out[key] = statistics.median(1e6 * r.call_times[key][0] / max(1, r.call_times[key][1]) for r in timed_runs)
    overhead = statistics.median(1e6 * (r.loop_time - r.time_in_fmus) / r.steps for r in timed_runs)
    return out, overhead


def untimed_overhead(loop_times, timed_runs):
    """The untimed loop minus the time inside FMU calls of the timed runs, per step (the timers' own cost removed)."""
    steps = timed_runs[0].steps
    return 1e6 * (min(loop_times) - min(r.time_in_fmus for r in timed_runs)) / steps


def sweep_rates(ssp, runs=8):
    """Runs per second of a paper-ismc sweep (random phases) with 1 and 2 local workers."""
    from carcosim.sweep import load_spec, run_sweep

    rates = {}
    with tempfile.TemporaryDirectory() as d:
        spec_path = Path(d) / "rate.toml"
        spec_path.write_text(f'name = "rate"\nbase = "paper-ismc"\nsamples = {runs}\nseed = 1\n'
                             '[vary]\n"plant.ph1" = { uniform = [0.0, 6.283185307179586] }\n')
        spec = load_spec(spec_path)
        for workers in (1, 2):
            res = run_sweep(spec, ssp, Path(d) / f"w{workers}", workers=workers, progress=False)
            rates[workers] = res.ran / res.wall_time
            print(f"  sweep of {runs} paper-ismc runs, {workers} worker(s): {rates[workers]:.3f} runs/s", flush=True)
    return rates


def native_figures(ssp, native_ssp, repeats):
    """The native FMUs against the pythonfmu ones in the same master, and libcosim and ecos on the native .ssp."""
    tools = [
        ("carcosim GS, pythonfmu FMUs", lambda: carcosim_run(ssp, "gauss-seidel").loop_time),
        ("carcosim GS, native FMUs", lambda: carcosim_run(native_ssp, "gauss-seidel").loop_time),
        ("carcosim Jacobi, native FMUs", lambda: carcosim_run(native_ssp, "jacobi").loop_time),
        ("carcosim GS, native FMI 3.0 FMUs", lambda: carcosim_run(native_ssp.parent / "fmi3" / native_ssp.name,
                                                                 "gauss-seidel").loop_time),
        ("libcosim, native FMUs", lambda: libcosim_run(native_ssp)),
        ("ecos, native FMUs", lambda: ecos_run(native_ssp)),
    ]
    times = {label: [] for label, _ in tools}
    timed = []
    for r in range(repeats):
        for label, fn in tools:
            try:
                times[label].append(fn())
            except ImportError:
                continue
            print(f"  repeat {r + 1}/{repeats}: {label}: {times[label][-1]:.4f} s", flush=True)
        timed.append(carcosim_run(native_ssp, "gauss-seidel", timed=True))
    calls, _ = per_call(timed)
    return times, calls


LIBCOSIM_PROCESS = """
import sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
log_output_level(CosimLogLevel.ERROR)
ex = CosimExecution.from_ssp_file(sys.argv[1])
assert ex.simulate_until(int(20e9))
"""


PROCESS_REPEATS = 10  # at least: a whole process lasts half a second and moves by tens of ms from one to the next


def whole_processes(ssp, native_ssp, repeats, beside=None):
    """Wall time of whole processes, start to exit: `carcosim run paper-ismc` (results.csv, metrics, every check
    including the reference) on each flavour, and a libcosim process that runs the same .ssp (no output), each
    ``repeats`` times, interleaved (every command once per repeat, in turn). ``beside(folder)``, when given, runs
    once per repeat after the processes, in this process (a figure the processes are compared with, measured in
    the same moments: this VM's speed moves by tens of percent from one minute to the next); its results are the
    second value returned."""
    import subprocess

    cmds = {
        "carcosim run paper-ismc, pythonfmu FMUs": [sys.executable, "-m", "carcosim.cli", "run", "paper-ismc",
                                                    "--ssp", str(ssp), "--quiet"],
        "carcosim run paper-ismc, native FMUs": [sys.executable, "-m", "carcosim.cli", "run", "paper-ismc",
                                                 "--ssp", str(native_ssp), "--quiet"],
        "libcosim process, pythonfmu FMUs": [sys.executable, "-c", LIBCOSIM_PROCESS, str(ssp)],
        "libcosim process, native FMUs": [sys.executable, "-c", LIBCOSIM_PROCESS, str(native_ssp)],
        # the floor of any Python master driven by fmpy: the interpreter and the imports a run cannot avoid
        "python importing numpy and fmpy (nothing else)": [sys.executable, "-c",
                                                           "import numpy, fmpy.fmi2, fmpy.ssp.ssd"],
    }
    times = {k: [] for k in cmds}
    besides = []
    # carcosim's own modules byte-compiled first, as an installed wheel has them: with PYTHONDONTWRITEBYTECODE set
    # (this machine sets it) an editable install would compile them at every start (about 0.15 s measured)
    import compileall

    import carcosim

    compileall.compile_dir(str(Path(carcosim.__file__).parent), quiet=1)
    with tempfile.TemporaryDirectory() as d:
        for _ in range(repeats):
            for label, cmd in cmds.items():
                t0 = time.perf_counter()
                proc = subprocess.run(cmd + (["--out", str(Path(d) / "run")] if "carcosim" in label else []),
                                      capture_output=True, text=True)
                wall = time.perf_counter() - t0
                if proc.returncode == 0:
                    times[label].append(wall)
                print(f"  {label}: {wall:.3f} s" + ("" if proc.returncode == 0 else " (failed)"), flush=True)
            if beside is not None:
                besides.append(beside(Path(d) / "beside"))
                print(f"  beside them: {besides[-1]:.4f}", flush=True)
    return times, besides


def validation_times(build, repeats):
    """`carcosim validate` (every check, smoke runs isolated) against `fmpy validate` (its static checks; one FMU
    per process, as its command line takes one) on the same four FMUs, both flavours, copied without their
    cross-check files; and carcosim's on the built FMUs, whose shipped references it checks too: whole processes,
    min of ``repeats``. Returns ``{label: seconds}``."""
    import shutil
    import subprocess

    fmus = [build / "CarPlant.fmu", build / "IsmcController.fmu", build / "native" / "CarPlant.fmu",
            build / "native" / "IsmcController.fmu"]
    best = {}
    with tempfile.TemporaryDirectory() as d:
        bare = []
        for i, f in enumerate(fmus):  # the FMUs alone, in folders of their own (nothing beside them)
            (Path(d) / str(i)).mkdir()
            bare.append(Path(shutil.copy(f, Path(d) / str(i) / f.name)))
        runs = {"carcosim validate, the 4 FMUs in one call": [[sys.executable, "-m", "carcosim.cli", "validate",
                                                               *map(str, bare)]],
                "fmpy validate, each of the 4 FMUs": [[sys.executable, "-m", "fmpy.cli", "validate", str(f)]
                                                      for f in bare],
                "carcosim validate, the 4 FMUs and their shipped references": [
                    [sys.executable, "-m", "carcosim.cli", "validate", *map(str, fmus)]],
                "carcosim validate, the 2 .ssp files (their 4 FMUs included)": [
                    [sys.executable, "-m", "carcosim.cli", "validate", str(build / "CarIsmc.ssp"),
                     str(build / "native" / "CarIsmc.ssp")]]}
        for _ in range(repeats):
            for label, commands in runs.items():
                t0 = time.perf_counter()
                ok = all(subprocess.run(c, capture_output=True).returncode == 0 for c in commands)
                wall = time.perf_counter() - t0
                if ok:
                    best[label] = min(best.get(label, wall), wall)
                print(f"  {label}: {wall:.3f} s" + ("" if ok else " (failed)"), flush=True)
    return best


def child_starts(repeats, n=20):
    """ms to start and reap the validator's isolated child with an empty task (run_isolated: posix_spawn of a fresh
    interpreter, the task pickled) against a bare fork of this process that exits at once (what it did before, and
    what a fork of a threaded caller risks a deadlock for): min over ``repeats`` of the mean of ``n``. Returns
    ``{label: ms}``."""
    from carcosim.fmu.isolation import run_isolated

    def fork_once():
        pid = os.fork()
        if pid == 0:
            os._exit(0)
        os.waitpid(pid, 0)

    with tempfile.TemporaryDirectory() as scratch:
        cases = {"the isolated child (posix_spawn, a fresh interpreter)": lambda: run_isolated(bool, scratch=scratch),
                 "a bare fork of the validator's process": fork_once}
        best = {}
        for _ in range(repeats):
            for label, start in cases.items():
                t0 = time.perf_counter()
                for _ in range(n):
                    start()
                ms = (time.perf_counter() - t0) / n * 1e3
                best[label] = min(best.get(label, ms), ms)
                print(f"  start and reap {label}: {ms:.1f} ms", flush=True)
    return best


def row_formatting(ssp, repeats):
    """ns per value of formatting paper-ismc's rows for results.csv: the C kernel against repr (the same bytes)."""
    from carcosim.cosim import kernel
    from carcosim.io.results import repr_lines

    cols = carcosim_run(ssp, "gauss-seidel").columns
    block = np.ascontiguousarray(np.column_stack(list(cols.values())))
    k = kernel.load()
    out = {}
    for label, fn in (("C kernel (_rowformat.cpp)", (lambda: k.format_rows(block)) if k else None),
                      ("Python repr", lambda: repr_lines(block.tolist()))):
        if fn is None:
            continue
        best = math.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn()
            best = min(best, time.perf_counter() - t0)
        out[label] = best / block.size * 1e9
        print(f"  results.csv formatting, {label}: {out[label]:.0f} ns per value", flush=True)
    same = k is None or bytes(k.format_rows(block)) == repr_lines(block.tolist())
    return out, block.shape, same


def reference_engines(repeats):
    """paper-ismc's monolithic reference in Python and in C (min over the repeats), and whether their bits agree."""
    from carcosim.reference import simulate_sampled
    from carcosim.scenarios import BUILTIN

    out, cols = {}, {}
    for engine in ("python", "c"):
        best = math.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            cols[engine] = simulate_sampled(BUILTIN["paper-ismc"], engine=engine)
            best = min(best, time.perf_counter() - t0)
        out[engine] = best
        print(f"  monolithic reference, {engine}: {best * 1e3:.1f} ms", flush=True)
    same = all(cols["c"][k].tobytes() == cols["python"][k].tobytes() for k in cols["c"])
    return out, same


def native_sweeps(native_ssp, repeats=1):
    """sweeps/paper-robustness.toml (400 runs, every one with its metrics and all its checks, the reference's
    included) on the native FMUs: local pools of 1 and 2 workers and a Dask LocalCluster of 2. For each: runs/s
    over the whole sweep (the workers' or the cluster's start included), the steady throughput once a quarter of
    the runs are done (SweepResult.steady_rate: what a long sweep sees), and the driver process's CPU time per run
    in that steady part (its share of the work that does not spread over workers; the summary is not in it).

    The three are interleaved ``repeats`` times, each repeat after its own measure of the limit (the best step
    loop of 5 paper-ismc runs, no results.csv), so that every ratio compares figures taken side by side: the
    ratios are the medians of the repeats' ratios. The sweeps' throughput is also set against the runs' own
    step loops (their rows' step_loop_s, the mean over the steady part): ``steady runs/s x that loop / workers``
    is the share of the workers' time that the co-simulations stepped, measured in the same runs and moments;
    the best loop of 5 is the fastest this machine stepped around them. Returns ``(table, ratios)``: per executor
    the repeat of median steady throughput; the ratios and the median limit."""
    from carcosim._malloc import keep_freed_memory
    from carcosim.sweep import load_spec, run_sweep

    keep_freed_memory()  # as `carcosim sweep` does in its own process (1 worker) and in its workers
    spec = load_spec(ROOT / "sweeps" / "paper-robustness.toml")
    labels = ("local, 1 worker", "local, 2 workers", "Dask LocalCluster, 2 workers")
    runs: dict = {label: [] for label in labels}
    limits = []
    for _ in range(repeats):
        limits.append(min(carcosim_run(native_ssp, "gauss-seidel").loop_time for _ in range(5)))
        print(f"  the limit: one paper-ismc step loop, native FMUs, {1e3 * limits[-1]:.1f} ms", flush=True)
        for label, kw in zip(labels, ({"workers": 1}, {"workers": 2}, {"workers": 2, "dask_local": True}),
                             strict=True):
            with tempfile.TemporaryDirectory() as d:
                res = run_sweep(spec, native_ssp, Path(d), progress=False, **kw)
            refs = sum(e["reference_checked"] for e in res.summary["modes"].values())
            print(f"  sweep paper-robustness, native FMUs, {label}: {res.ran} runs, {res.ran / res.wall_time:.1f} "
                  f"runs/s whole, {res.steady_rate:.1f} steady, {refs} referenced, its runs' step loops "
                  f"{1e3 * res.steady_loop_per_run:.1f} ms", flush=True)
            runs[label].append({"rate": res.ran / res.wall_time, "steady": res.steady_rate,
                                "quarter_s": res.quarter_time, "ran": res.ran, "failed": res.failed,
                                "referenced": refs, "driver_cpu_per_run": res.steady_cpu_per_run,
                                "loop_per_run": res.steady_loop_per_run})
    one, two, dask = (runs[label] for label in labels)
    ratios = {"sweep_limit_s": statistics.median(limits),
              "sweep_vs_limit_1": statistics.median(r["steady"] * h for r, h in zip(one, limits, strict=True)),
              "sweep_vs_limit_2": statistics.median(r["steady"] * h / 2 for r, h in zip(two, limits, strict=True)),
              # against the runs' own step loops (step_loop_s, the steady part's mean): the share of the workers'
              # time that stepped, in the same runs and moments as their throughput
              "sweep_own_loop_1_s": statistics.median(r["loop_per_run"] for r in one),
              "sweep_own_loop_2_s": statistics.median(r["loop_per_run"] for r in two),
              "sweep_vs_own_1": statistics.median(r["steady"] * r["loop_per_run"] for r in one),
              "sweep_vs_own_2": statistics.median(r["steady"] * r["loop_per_run"] / 2 for r in two),
              "dask_vs_local": statistics.median(d["steady"] / r["steady"] for d, r in zip(dask, two, strict=True)),
              "dask_vs_local_whole": statistics.median(d["rate"] / r["rate"] for d, r in zip(dask, two, strict=True))}
    table = {label: sorted(runs[label], key=lambda r: r["steady"])[(repeats - 1) // 2] for label in labels}
    return table, ratios


def resume_time(native_ssp, rows=100_000):
    """Whole process, start to exit: `carcosim sweep` resuming a sweep whose runs.csv holds ``rows`` finished runs
    (generated: their sampled values the spec's, the rest random), the summary of those rows made once before (the
    first resume checks every row's values against the spec's draws; the later ones find the file unchanged)."""
    import random
    import subprocess

    from carcosim.io.results import write_json_atomic
    from carcosim.sweep import columns_of, load_spec, plan_runs
    from carcosim.sweep.driver import _input_digests
    from carcosim.sweep.runlog import _line

    with tempfile.TemporaryDirectory() as d:
        spec_path = Path(d) / "big.toml"
        text = (ROOT / "sweeps" / "paper-robustness.toml").read_text(encoding="utf-8")
        spec_path.write_text(text.replace("samples = 200", f"samples = {rows // 2}"), encoding="utf-8")
        spec = load_spec(spec_path)
        out = Path(d) / "out"
        out.mkdir()
        cols = columns_of(spec)
        rng = random.Random(1)
        with open(out / "runs.csv", "w", encoding="utf-8", newline="\n") as f:
            f.write(",".join(cols) + "\n")
            for r in plan_runs(spec):  # each with the values its realization draws (a resume checks them)
                row = {c: rng.random() for c in cols}
                row.update(run=r.run, realization=r.realization, mode=r.mode, status="ok", error="",
                           checks_pass=True, **dict(r.values))
                f.write(_line(cols, row))
        write_json_atomic(out / "sweep.json", {"spec": spec.source, "fingerprint": spec.fingerprint(),
                                               "name": spec.name, "inputs": _input_digests(spec, native_ssp)})
        cmd = [sys.executable, "-m", "carcosim.cli", "sweep", str(spec_path), "--ssp", str(native_ssp), "--out",
               str(out), "--quiet"]
        subprocess.run(cmd, capture_output=True, check=True)  # the first resume summarizes the rows
        best = math.inf
        for _ in range(3):
            t0 = time.perf_counter()
            subprocess.run(cmd, capture_output=True, check=True)
            best = min(best, time.perf_counter() - t0)
    print(f"  resuming a sweep of {rows} finished rows (whole process): {best:.2f} s", flush=True)
    return best


def accuracy(ssp):
    """Max position error of the co-simulation against the continuous-time reference, for each h."""
    from carcosim.reference import simulate_continuous
    from carcosim.scenarios import BUILTIN

    h_min = min(STEPS_H)
    table, failures = {}, {}
    for name in ("nominal", "paper-vc"):
        cont = simulate_continuous(BUILTIN[name].with_settings(step=h_min))
        for h in STEPS_H:
            stride = int(round(h / h_min))
            ref_x, ref_y = cont["plant.x"][::stride], cont["plant.y"][::stride]
            cols, err = {}, {}
            for coupling in ("gauss-seidel", "jacobi"):
                from carcosim.errors import SimulationError
                from carcosim.cosim import RunSettings, run_scenario

                try:
                    res = run_scenario(BUILTIN[name], ssp, None, RunSettings(coupling=coupling, step=h))
                except SimulationError as e:  # a diverging sampled-data loop is a measurement, not a crash
                    # the error names the call, time and quantity; the FMU's own log line (its "[DISCARD] ..."
                    # prefix and all) stays out of the table
                    failures[(name, h, coupling)] = str(e).splitlines()[0]
                    err[coupling] = float("nan")
                    continue
                cols[coupling] = v = res.columns
                err[coupling] = float(np.max(np.hypot(v["plant.x"] - ref_x, v["plant.y"] - ref_y)))
            gs_j = (float(np.max(np.hypot(cols["gauss-seidel"]["plant.x"] - cols["jacobi"]["plant.x"],
                                          cols["gauss-seidel"]["plant.y"] - cols["jacobi"]["plant.y"])))
                    if len(cols) == 2 else float("nan"))
            table[(name, h)] = (err["gauss-seidel"], err["jacobi"], gs_j)
            print(f"  accuracy {name} h = {1e3 * h:g} ms: GS {err['gauss-seidel']:.3e} m, "
                  f"Jacobi {err['jacobi']:.3e} m, GS-Jacobi {gs_j:.3e} m", flush=True)
    return table, failures


def order(table, name, col):
    """Observed order between consecutive step sizes: log(e(h1)/e(h2)) / log(h1/h2)."""
    out = []
    for h1, h2 in zip(STEPS_H, STEPS_H[1:], strict=False):
        e1, e2 = table[(name, h1)][col], table[(name, h2)][col]
        good = e1 > 0 and e2 > 0 and math.isfinite(e1) and math.isfinite(e2)
        out.append(math.log(e1 / e2) / math.log(h1 / h2) if good else float("nan"))
    return out


def plot_accuracy(table, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5))
    hs = np.array(STEPS_H)
    for name, marker in (("nominal", "o"), ("paper-vc", "s")):
        for col, label, style in ((0, "Gauss-Seidel", "-"), (1, "Jacobi", "--")):
            ax.loglog(1e3 * hs, [table[(name, h)][col] for h in STEPS_H], style + marker,
                      label=f"{name}, {label}")
    e_ref = table[("paper-vc", STEPS_H[-1])][0]
    ax.loglog(1e3 * hs, e_ref * hs / hs[-1], "k:", label="slope 1")
    ax.set(xlabel="communication step h [ms]", ylabel="max position error vs continuous time [m]",
           title="co-simulation error against the continuous-time reference")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def native_lines(times, calls, sweep) -> list:
    """The markdown of the native FMUs' figures, with their targets."""

    def mn(label):
        return min(times[label]) if times.get(label) else float("nan")

    lines = ["", "## Native FMUs (build/native/CarIsmc.ssp): the same equations in C", "",
             "| master | min [s] | median [s] |", "|---|---|---|"]
    for label, v in times.items():
        lines.append(f"| {label} | {min(v):.4f} | {statistics.median(v):.4f} |" if v
                     else f"| {label} | not installed | |")
    plant = calls[("plant", "fmi2DoStep")]
    ctrl = sum(calls[("controller", c)] for c in ("fmi2SetReal", "fmi2GetReal", "fmi2DoStep"))
    speedup = mn("carcosim GS, pythonfmu FMUs") / mn("carcosim GS, native FMUs")
    rows = [("native plant fmi2DoStep", plant, "<=", TARGETS["native_plant_us"], " µs"),
            ("native controller: set pose + get outputs + fmi2DoStep", ctrl, "<=", TARGETS["native_controller_us"],
             " µs"),
            ("carcosim GS: pythonfmu FMUs / native FMUs", speedup, ">=", TARGETS["native_speedup"], "x"),
            ("carcosim GS native / libcosim native", mn("carcosim GS, native FMUs") / mn("libcosim, native FMUs"),
             "<=", TARGETS["vs_libcosim"], ""),
            ("carcosim GS native / ecos native", mn("carcosim GS, native FMUs") / mn("ecos, native FMUs"), "<=",
             TARGETS["vs_ecos"], "")]
    lines += ["", "| figure | measured | target | |", "|---|---|---|---|"]
    for name, value, op, limit, unit in rows:
        ok = value <= limit if op == "<=" else value >= limit
        lines.append(f"| {name} | {value:.3g}{unit} | {op} {limit:g}{unit} | {'met' if ok else '**missed**'} |")
    per_step_native = 1e6 * mn("carcosim GS, native FMUs") / 20000
    lines += ["", f"The native loop costs {per_step_native:.2f} µs per step, nearly all of it inside the two FMUs' "
              "calls (median per call, timed run: "
              + ", ".join(f"{i} {c} {v:.3f} µs" for (i, c), v in calls.items()) + "). "
              "The speed-up over the pythonfmu FMUs is bounded by that: the pythonfmu FMUs' own cost per step over "
              "the natives' cost per step."]
    return lines


def native_run_ratios(f: dict) -> dict:
    """The ratios of the targets around one native run, by their TARGETS names, from ``f`` (figures.json's keys):
    the table of results.md and the README's paragraph both take them from here."""
    return {"c_reference_speedup": f["ref_py_s"] / f["ref_c_s"],
            "whole_native_vs_libcosim": f["whole_native_s"] / f["whole_libcosim_native_s"],
            "whole_native_vs_floor": f["whole_native_s"] / (f["import_floor_s"] + f["native_csv_s"])}


def around_run_figures(f: dict) -> list:
    """(figure, measured, op, target, unit) of the work around a native run, from ``f`` (figures.json's keys)."""
    r = native_run_ratios(f)
    rows = [("monolithic reference: Python / C (the same bits: "
             f"{'yes' if f['ref_same'] else '**no**'})", r["c_reference_speedup"], ">=",
             TARGETS["c_reference_speedup"], "x"),
            ("carcosim run --native (whole process) / libcosim's whole process, native .ssp",
             r["whole_native_vs_libcosim"], "<=", TARGETS["whole_native_vs_libcosim"], "x"),
            ("carcosim run --native (whole process) / (Python importing numpy and fmpy + its step loop writing "
             "results.csv)", r["whole_native_vs_floor"], "<=", TARGETS["whole_native_vs_floor"], "x")]
    if f.get("sweep_local1") is not None:  # medians of ratios measured side by side (native_sweeps)
        rows += [("sweep, every run referenced, 1 worker, steady runs/s / (1 / the best of 5 step loops beside it)",
                  f["sweep_vs_limit_1"], ">=", TARGETS["sweep_vs_limit"], "x"),
                 ("sweep, every run referenced, 2 workers, steady runs/s / (2 / the best of 5 step loops beside it)",
                  f["sweep_vs_limit_2"], ">=", TARGETS["sweep_vs_limit"], "x"),
                 ("the same, 1 worker, / (1 / its runs' own mean step loop)", f["sweep_vs_own_1"], ">=",
                  TARGETS["sweep_vs_limit"], "x"),
                 ("the same, 2 workers, / (2 / its runs' own mean step loop)", f["sweep_vs_own_2"], ">=",
                  TARGETS["sweep_vs_limit"], "x"),
                 ("sweep on Dask, 2 local workers / local pool, 2 workers, steady runs/s",
                  f["dask_vs_local"], ">=", TARGETS["dask_vs_local"], "x"),
                 ("resuming a sweep of 100 000 finished rows (whole process)", f["resume_s"], "<=",
                  TARGETS["resume_s"], " s")]
    return rows


def million_run_estimate(f: dict) -> str:
    """A written estimate of a 1 000 000-run sweep of paper-robustness's runs on N workers, from measured costs."""
    per_run = 2.0 / f["sweep_local2"]  # a worker's wall time per run with every core busy, everything included
    # the parent's CPU time per run over the steady part of the Dask sweep (its scheduler, client, result stream
    # and runs.csv; not the cluster's start, not the summary): the share of a run that does not spread over workers
    driver = f["driver_cpu_dask"]
    n_max = per_run / driver
    hours = ", ".join(f"{n} workers {max(1e6 * per_run / n, 1e6 * driver) / 3600:.2f} h" for n in (2, 16, 64, 256))
    return (f"A run of paper-robustness costs a worker {1e3 * per_run:.1f} ms with every core of this machine "
            f"busy (2 workers), of which {1e3 * f['sweep_own_loop_2_s']:.1f} ms are the co-simulation's step loop "
            "(its step_loop_s) and the rest its reference, metrics, checks and loading. In the steady part of the "
            f"Dask sweep the parent process spent {1e3 * driver:.2f} ms of CPU per run (its scheduler, client, "
            "result stream and runs.csv; the cluster's start and the summary not counted): the serial share of a "
            f"run. So 1 000 000 runs take about max(1e6 x {per_run:.4f} s / N, 1e6 x {driver:.5f} s): {hours}; "
            f"scaling stops near N = {n_max:.0f} workers, where that serial share equals a worker's (beyond it: "
            "larger batches than the 16 runs a task, or a second driver).")


def validation_lines(validation, target, checks, starts=None) -> list:
    """The validators' section of results.md, with its target, and the start of its isolated child."""
    lines = ["", "## Validating the FMUs (whole processes, min over the repeats)", "",
             "| command | min [s] |", "|---|---|"] + [f"| {k} | {v:.3f} |" for k, v in validation.items()]
    if starts:
        lines += ["", "| start and reap, an empty task | mean [ms] |", "|---|---|"]
        lines += [f"| {k} | {v:.1f} |" for k, v in starts.items()]
        lines += ["", "The validator starts one child per FMU and interface it runs: a fresh interpreter, never a fork "
                  "of a process that may have threads."]
    ours, theirs = (validation.get("carcosim validate, the 4 FMUs in one call"),
                    validation.get("fmpy validate, each of the 4 FMUs"))
    if ours and theirs:
        del checks[:]
        target("carcosim validate / fmpy validate, the same 4 FMUs", ours / theirs, TARGETS["validate_vs_fmpy"], "x")
        with_refs = validation.get("carcosim validate, the 4 FMUs and their shipped references")
        if with_refs:
            target(f"carcosim validate with the shipped references / before the reference checks "
                   f"({VALIDATE_BEFORE_S} s)", with_refs / VALIDATE_BEFORE_S,
                   TARGETS["validate_references_vs_before"], "x")
        lines += ["", "| figure | measured | target | |", "|---|---|---|---|"] + checks
    lines += ["", "fmpy validates the model description only; carcosim validate also runs each FMU (10 000 steps "
              "of 1 ms from the DefaultExperiment) in a child process with a time and a memory limit."]
    return lines


README_BEGIN = "<!-- benchmark figures: written by `python benchmarks/run.py --record`; do not edit -->"
README_END = "<!-- end of benchmark figures -->"


def readme_block(f: dict) -> str:
    """The README's benchmark paragraphs, every number from ``f`` (figures.json of one benchmark run): the README
    and benchmarks/results.md are written by the same run and cannot drift apart."""

    def ms(x):
        return f"{1e3 * x:.1f} ms"

    def met(value, target, op="<="):
        return "met" if (value <= target if op == "<=" else value >= target) else "missed"

    t = TARGETS
    paragraphs = [
        f"Last figures of record (`python benchmarks/run.py --record --repeats {f['repeats']}`, {f['date']}, on "
        f"{f['machine']}; compare ratios, not seconds, across machines and runs; every figure from the same run as "
        "[benchmarks/results.md](benchmarks/results.md)):",
        f"`carcosim validate` on the four built FMUs (both flavours) in one call took {f['validate_s']:.2f} s "
        f"against {f['fmpy_validate_s']:.2f} s for `fmpy validate` on each of them "
        f"({f['validate_s'] / f['fmpy_validate_s']:.2f}x; target {t['validate_vs_fmpy']:g}x: "
        f"{met(f['validate_s'] / f['fmpy_validate_s'], t['validate_vs_fmpy'])}), though it also smoke-runs each "
        "FMU (10 000 steps) in a child process.",
        f"paper-ismc steps in {f['gs_s']:.2f} s with carcosim's Gauss-Seidel master on the pythonfmu FMUs "
        f"({f['jacobi_s']:.2f} s Jacobi, which evaluates the controller's law twice a step; {f['python_loop_s']:.2f} s "
        f"with the Python loop, {f['python_loop_s'] / f['gs_s']:.1f}x; {f['csv_s']:.2f} s writing results.csv), "
        f"{f['libcosim_s']:.2f} s with libcosim, {f['ecos_s']:.2f} s with ecos, {f['simulate_ssp_s']:.2f} s with "
        f"fmpy's simulate_ssp; the in-process floor is {f['floor_s']:.2f} s. So carcosim is "
        f"{f['gs_s'] / f['libcosim_s']:.2f}x libcosim and {f['gs_s'] / f['ecos_s']:.2f}x ecos (targets "
        f"{t['vs_libcosim']:g}x: {met(f['gs_s'] / max(f['libcosim_s'], f['ecos_s']), t['vs_libcosim'])}) and "
        f"{f['gs_s'] / f['floor_s']:.2f}x the floor (target {t['vs_floor']:g}x: "
        f"{met(f['gs_s'] / f['floor_s'], t['vs_floor'])}). The master's own time is {f['overhead_us']:.2f} µs per "
        f"step (target {t['overhead_us']:g} µs: {met(f['overhead_us'], t['overhead_us'])}); the rest is inside "
        f"the FMU calls. results.csv is formatted by the C kernel (`_rowformat.cpp`: repr's bytes, "
        f"{f['fmt_c_ns']:.0f} ns a value against repr's {f['fmt_repr_ns']:.0f} ns).",
        f"On the native FMUs the same master steps paper-ismc in {ms(f['native_gs_s'])} "
        f"({1e6 * f['native_gs_s'] / 20000:.2f} µs per step: plant doStep {f['native_plant_us']:.2f} µs, the "
        f"controller's set, get and doStep {f['native_ctrl_us']:.2f} µs; targets {t['native_plant_us']:g} and "
        f"{t['native_controller_us']:g} µs: {met(f['native_plant_us'], t['native_plant_us'])} and "
        f"{met(f['native_ctrl_us'], t['native_controller_us'])}), {ms(f['native_fmi3_s'])} through their FMI 3.0 "
        f"twins, against {f['native_libcosim_s']:.2f} s for libcosim and {ms(f['native_ecos_s'])} for ecos on the "
        f"same native FMUs ({f['native_gs_s'] / f['native_libcosim_s']:.3f}x and "
        f"{f['native_gs_s'] / f['native_ecos_s']:.2f}x). That is {f['gs_s'] / f['native_gs_s']:.0f}x the pythonfmu "
        f"FMUs in the same master (target {t['native_speedup']:g}x: "
        f"{met(f['gs_s'] / f['native_gs_s'], t['native_speedup'], '>=')}; the native calls alone take "
        f"{f['native_plant_us'] + f['native_ctrl_us']:.2f} µs a step, so no master can go far below that).",
    ]
    paragraphs.append(
        f"Whole processes, start to exit (the best of {f.get('process_repeats', f['repeats'])} interleaved runs "
        f"of each): `carcosim run paper-ismc` takes {f['whole_s']:.2f} s on the pythonfmu "
        f"FMUs, {f['whole_s'] / f['whole_libcosim_s']:.2f}x libcosim's process on the same .ssp "
        f"({f['whole_libcosim_s']:.2f} s; target {t['whole_vs_libcosim']:g}x: "
        f"{met(f['whole_s'] / f['whole_libcosim_s'], t['whole_vs_libcosim'])}), and "
        f"{f['whole_s'] / f['csv_s']:.1f}x its own step loop writing results.csv (target {t['whole_vs_loop']:g}x: "
        f"{met(f['whole_s'] / f['csv_s'], t['whole_vs_loop'])}). A Python that only imports numpy and fmpy takes "
        f"{f['import_floor_s']:.2f} s.")
    r = native_run_ratios(f)
    paragraphs.append(
        f"Around a native run: the monolithic reference of the check `agrees_with_reference` is computed in C "
        f"from the native FMUs' own equations, in {ms(f['ref_c_s'])} against {f['ref_py_s']:.2f} s in Python, "
        f"with the same bits ({r['c_reference_speedup']:.0f}x; target {t['c_reference_speedup']:g}x: "
        f"{met(r['c_reference_speedup'], t['c_reference_speedup'], '>=')}). `carcosim run paper-ismc "
        f"--native` takes {f['whole_native_s']:.2f} s, {r['whole_native_vs_libcosim']:.2f}x "
        f"libcosim's process on the same native .ssp ({f['whole_libcosim_native_s']:.2f} s; target "
        f"{t['whole_native_vs_libcosim']:g}x: {met(r['whole_native_vs_libcosim'], t['whole_native_vs_libcosim'])}) "
        f"and {r['whole_native_vs_floor']:.2f}x the import floor plus its own step loop writing results.csv "
        f"({ms(f['native_csv_s'])}; target {t['whole_native_vs_floor']:g}x: "
        f"{met(r['whole_native_vs_floor'], t['whole_native_vs_floor'])}).")
    if f.get("sweep_local1") is not None:
        r1, r2, rd = f["sweep_vs_limit_1"], f["sweep_vs_limit_2"], f["dask_vs_local"]
        paragraphs.append(
            f"A sweep of paper-robustness (400 runs) on the native FMUs, every run with its metrics and all its "
            f"checks, the reference's included, does {f['sweep_local1']:.1f} runs/s on 1 worker and "
            f"{f['sweep_local2']:.1f} on 2 once a quarter of its runs are done (the steady throughput a long sweep "
            f"sees, medians of {f['repeats']} interleaved repeats; {f['sweep_local1_whole']:.1f} and "
            f"{f['sweep_local2_whole']:.1f} over the whole 400-run sweep, the workers' start included): {r1:.2f}x "
            f"and {r2:.2f}x what workers that only stepped would do, against the best of 5 step loops, "
            f"{ms(f['sweep_limit_s'])}, measured beside each repeat (target {t['sweep_vs_limit']:g}x: "
            f"{met(r1, t['sweep_vs_limit'], '>=')} and {met(r2, t['sweep_vs_limit'], '>=')}). Against the runs' "
            f"own step loops (their rows' step_loop_s: {ms(f['sweep_own_loop_1_s'])} and "
            f"{ms(f['sweep_own_loop_2_s'])} a run in the steady part), the workers spent "
            f"{100 * f['sweep_vs_own_1']:.0f} % and {100 * f['sweep_vs_own_2']:.0f} % of their time stepping, "
            f"{f['sweep_vs_own_1']:.2f}x and {f['sweep_vs_own_2']:.2f}x (target {t['sweep_vs_limit']:g}x: "
            f"{met(f['sweep_vs_own_1'], t['sweep_vs_limit'], '>=')} and "
            f"{met(f['sweep_vs_own_2'], t['sweep_vs_limit'], '>=')}): the two ways differ by how much slower "
            "this machine stepped in the sweeps' runs than at its best moment beside them. One worker computes "
            "each run's C reference on a thread of its own, on the core it leaves free; with every core busy a "
            "run's reference, metrics and checks take their own share of the cores. On a Dask LocalCluster of 2 "
            f"workers it does {f['sweep_dask2']:.1f} runs/s steady, {rd:.2f}x the local pool (target "
            f"{t['dask_vs_local']:g}x: {met(rd, t['dask_vs_local'], '>=')}); over the whole sweep "
            f"{f['sweep_dask2_whole']:.1f} runs/s, {f['dask_vs_local_whole']:.2f}x, the cluster's start "
            f"({f['dask2_quarter_s']:.1f} s to the first quarter of the rows) included. Resuming a sweep whose "
            f"runs.csv holds 100 000 finished rows takes {f['resume_s']:.2f} s, whole process (target "
            f"{t['resume_s']:g} s: {met(f['resume_s'], t['resume_s'])}). " + million_run_estimate(f)
            + f" On the pythonfmu FMUs a sweep of 8 paper-ismc runs does {f['sweep_rate_1']:.1f} runs/s on 1 "
            f"worker, {f['sweep_rate_2']:.1f} on 2.")
    if f.get("acc_vc_gs_mm") is not None:
        paragraphs.append(
            f"The co-simulation error against continuous time is first order in h (paper-vc at 1 ms: "
            f"{f['acc_vc_gs_mm']:.2f} mm with Gauss-Seidel, {f['acc_vc_j_mm']:.2f} mm with Jacobi; the table and "
            "figure in results.md).")
    return "\n\n".join([README_BEGIN, *paragraphs, README_END])


def write_readme_block(readme: Path, figures: dict) -> None:
    """Replace the README's benchmark block (between :data:`README_BEGIN` and :data:`README_END`) by
    :func:`readme_block` of ``figures``."""
    text = readme.read_text(encoding="utf-8")
    head, rest = text.split(README_BEGIN, 1)
    _old, tail = rest.split(README_END, 1)
    readme.write_text(head + readme_block(figures) + tail, encoding="utf-8")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--build", default=str(ROOT / "build"), help="folder of the built FMUs and .ssp")
    ap.add_argument("--skip-accuracy", action="store_true")
    ap.add_argument("--skip-sweep", action="store_true")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "out" / "results.md"),
                    help="where this run's results.md and accuracy.png go (default benchmarks/out/, not tracked)")
    ap.add_argument("--record", action="store_true",
                    help="write the figures of record instead: benchmarks/results.md and accuracy.png (tracked)")
    ap.add_argument("--only-validate", action="store_true", help="time the validators only, print, write nothing")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")
    if args.record:
        args.out = str(ROOT / "benchmarks" / "results.md")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    build = Path(args.build)
    ssp = build / "CarIsmc.ssp"
    native_ssp = build / "native" / "CarIsmc.ssp"
    if not (ssp.is_file() and native_ssp.is_file()):
        from carcosim.system import build_system

        print(f"building the FMUs (both flavours) into {build}/", flush=True)
        build_system(build, native=True)
    print(f"machine: {machine()}", flush=True)
    print("validators:", flush=True)
    validation = validation_times(build, args.repeats)
    starts = child_starts(args.repeats)
    if args.only_validate:
        return 0
    print("wall times (paper-ismc, 20 000 steps of 1 ms):", flush=True)
    times, missing, timed, csv = wall_times(ssp, args.repeats)
    calls_gs, over_gs = per_call(timed["gauss-seidel"])
    calls_j, over_j = per_call(timed["jacobi"])
    calls_py, over_py = per_call(timed["python"])
    over_gs_untimed = untimed_overhead(times["carcosim Gauss-Seidel"], timed["gauss-seidel"])
    over_j_untimed = untimed_overhead(times["carcosim Jacobi"], timed["jacobi"])
    over_py_untimed = untimed_overhead(times["carcosim Gauss-Seidel, Python loop"], timed["python"])
    rates = {} if args.skip_sweep else sweep_rates(ssp)
    print("native FMUs:", flush=True)
    n_times, n_calls = native_figures(ssp, native_ssp, args.repeats)
    print("the monolithic reference, Python and C:", flush=True)
    ref_times, ref_same = reference_engines(args.repeats)
    n_sweeps, sweep_ratios = (None, {}) if args.skip_sweep else native_sweeps(native_ssp, args.repeats)
    resume_s = None if args.skip_sweep else resume_time(native_ssp)
    print("whole processes:", flush=True)
    process_repeats = max(args.repeats, PROCESS_REPEATS)
    # the native run writing results.csv that the whole native process is compared with, in the same rounds
    processes, native_csv = whole_processes(
        ssp, native_ssp, process_repeats,
        beside=lambda out: carcosim_run(native_ssp, "gauss-seidel", out_dir=out).wall_time)
    formatting, fmt_shape, fmt_same = row_formatting(ssp, args.repeats)
    acc, failures = ({}, {}) if args.skip_accuracy else accuracy(ssp)

    def stat(label):
        v = times[label]
        return (min(v), statistics.median(v)) if v else (float("nan"), float("nan"))

    gs = stat("carcosim Gauss-Seidel")[0]
    date = time.strftime("%Y-%m-%d")
    lines = ["# carcosim benchmarks", "",
             f"Measured {date} by `python benchmarks/run.py --repeats {args.repeats}` on: "
             f"{machine()}. Every tool stepped the same build/CarIsmc.ssp in one run, interleaved repeat by repeat. "
             "carcosim's rows run the step loop in its C kernel, except the one marked Python loop (the fallback "
             "without a C compiler; same results to the bit).",
             "", "## Wall time, paper-ismc (20 000 steps of 1 ms)", "",
             "| master | min [s] | median [s] | carcosim GS / this (min) |", "|---|---|---|---|"]
    for label in times:
        if label in missing:
            lines.append(f"| {label} | {missing[label]} | | |")
            continue
        mn, md = stat(label)
        lines.append(f"| {label} | {mn:.3f} | {md:.3f} | {gs / mn:.2f} |")
    lines.append(f"| carcosim Gauss-Seidel, writing results.csv | {min(csv):.3f} | {statistics.median(csv):.3f} "
                 f"| {gs / min(csv):.2f} |")
    checks = []

    def target(name, value, limit, unit=""):
        ok = value <= limit
        checks.append(f"| {name} | {value:.3g}{unit} | <= {limit:g}{unit} | {'met' if ok else '**missed**'} |")

    if "libcosim (simulate_until)" not in missing:
        target("carcosim GS / libcosim", gs / stat("libcosim (simulate_until)")[0], TARGETS["vs_libcosim"])
    if "ecos (step_until)" not in missing:
        target("carcosim GS / ecos", gs / stat("ecos (step_until)")[0], TARGETS["vs_ecos"])
    target("carcosim GS / in-process floor", gs / stat("in-process reference (floor, no FMU)")[0],
           TARGETS["vs_floor"])
    target("master's own time per step, GS (timed run: loop - time inside FMU calls)", over_gs,
           TARGETS["overhead_us"], " µs")
    lines += ["", "## Targets", "", "| figure | measured | target | |", "|---|---|---|---|"] + checks
    below = " (below 0: the timers cost more than the master)" if over_gs_untimed < 0 else ""
    lines += ["", "The timed run's figure is an upper bound: it counts part of the timers' own cost. The untimed "
              "loop minus the timed run's time inside FMU calls is a lower bound (the timers inflate the latter): "
              f"{over_gs_untimed:.2f} µs for Gauss-Seidel{below}. "
              f"Jacobi: {over_j:.2f} µs (timed run), {over_j_untimed:.2f} µs (lower bound). Gauss-Seidel with the "
              f"Python loop: {over_py:.2f} µs (timed run), {over_py_untimed:.2f} µs (lower bound).",
              "", "## Cost of one FMI call (median of the timed runs)", "",
              "| instance | loop | fmi2SetReal [µs] | fmi2GetReal [µs] | fmi2DoStep [µs] |",
              "|---|---|---|---|---|"]
    for inst in ("plant", "controller"):
        for loop, calls in (("GS, C kernel", calls_gs), ("GS, Python (ctypes)", calls_py),
                            ("Jacobi, C kernel", calls_j)):
            lines.append(f"| {inst} | {loop} | {calls[(inst, 'fmi2SetReal')]:.2f} | "
                         f"{calls[(inst, 'fmi2GetReal')]:.2f} | {calls[(inst, 'fmi2DoStep')]:.2f} |")
    lines += ["", "In Gauss-Seidel the controller's law is evaluated inside its fmi2GetReal (the outputs for the pose "
              "just set); its fmi2DoStep only advances its states. In Jacobi the law is evaluated twice a step: in "
              "fmi2GetReal after the step (the outputs with the previous pose, which is what Jacobi exchanges) and "
              "in fmi2DoStep (the pose set since). A call from the Python loop also pays ctypes and a hand-over of "
              "the Python lock, which the C kernel keeps across its chunk of steps."]
    lines += native_lines(n_times, n_calls, None)
    lines += ["", f"## Whole processes, start to exit (paper-ismc; {process_repeats} interleaved repeats)", "",
              "| process | min [s] | median [s] |", "|---|---|---|"]
    lines += [f"| {label} | {min(v):.3f} | {statistics.median(v):.3f} |" if v else f"| {label} | failed | |"
              for label, v in processes.items()]
    whole = processes["carcosim run paper-ismc, pythonfmu FMUs"]
    lib = processes["libcosim process, pythonfmu FMUs"]
    if whole and lib:
        checks = []
        target("carcosim run (whole process) / its step loop writing results.csv", min(whole) / min(csv),
               TARGETS["whole_vs_loop"], "x")
        target("carcosim run (whole process) / libcosim's whole process", min(whole) / min(lib),
               TARGETS["whole_vs_libcosim"])
        lines += ["", "| figure | measured | target | |", "|---|---|---|---|"] + checks
    lines += ["", "`carcosim run` writes results.csv (the shortest round-trip repr of every value, formatted by the "
              "C kernel on two threads while the FMUs step), metrics.json and checks.json; the monolithic reference "
              "of its check `agrees_with_reference` is computed in C on a thread of its own while the FMUs step (in "
              "Python, in a second process, when the C kernel is not built). The libcosim process writes nothing. "
              "Outside its step loop a run pays the interpreter's start, the imports (numpy, fmpy: the last row of "
              "the table above is that floor alone), reading the .ssp and instantiating the FMUs. The command line "
              "ends its process once its files are written, its atexit handlers have run and its output is flushed, "
              "without the interpreter's teardown, which the other processes here pay (the floor's included). "
              "carcosim's modules are byte-compiled before these processes run, as an installed wheel has them "
              "(with PYTHONDONTWRITEBYTECODE set, an editable install compiles them at every start)."]
    if formatting:
        lines += ["", f"Formatting paper-ismc's rows for results.csv ({fmt_shape[0]} x {fmt_shape[1]} values, best of "
                  f"{args.repeats}): " + ", ".join(f"{k} {v:.0f} ns per value" for k, v in formatting.items())
                  + (f" ({formatting['Python repr'] / formatting['C kernel (_rowformat.cpp)']:.1f}x)"
                     if len(formatting) == 2 else "")
                  + ("; the same bytes." if fmt_same else "; **the bytes differ**.")]
    lines += validation_lines(validation, target, checks, starts)
    if rates:
        lines += ["", "## Sweep throughput (8 full paper-ismc runs, each co-simulated and checked)", "",
                  "| local workers | runs/s |", "|---|---|"]
        lines += [f"| {w} | {r:.3f} |" for w, r in rates.items()]
        lines += ["", f"Speed-up with 2 workers: {rates[2] / rates[1]:.2f}x. Each run includes its checks, among them "
                  "the in-process reference of the same scenario."]
    if acc:
        plot_accuracy(acc, Path(args.out).parent / "accuracy.png")
        lines += ["", "## Accuracy against the continuous-time reference", "",
                  "Max position error over the run, co-simulation by carcosim's master against solve_ivp (DOP853, "
                  "rtol 1e-10) of the continuous closed loop; observed order between consecutive h.", "",
                  "| scenario | h [ms] | GS error [m] | GS order | Jacobi error [m] | Jacobi order | GS - Jacobi [m] |",
                  "|---|---|---|---|---|---|---|"]
        for name in ("nominal", "paper-vc"):
            o_gs, o_j = [float("nan")] + order(acc, name, 0), [float("nan")] + order(acc, name, 1)
            for i, h in enumerate(STEPS_H):
                e_gs, e_j, d = acc[(name, h)]
                lines.append(f"| {name} | {1e3 * h:g} | {e_gs:.3e} | {o_gs[i]:.2f} | {e_j:.3e} | {o_j[i]:.2f} | "
                             f"{d:.3e} |")
        if failures:
            lines += ["", "Runs that failed (no error figure):", ""]
            lines += [f"- {n}, h = {1e3 * h:g} ms, {c}: {msg}" for (n, h, c), msg in failures.items()]
        lines += ["", "![accuracy](accuracy.png)"]

    def best(values):
        return min(values) if values else float("nan")

    figures = {
        "date": date, "machine": machine(), "repeats": args.repeats, "process_repeats": process_repeats,
        "validate_s": validation.get("carcosim validate, the 4 FMUs in one call", float("nan")),
        "fmpy_validate_s": validation.get("fmpy validate, each of the 4 FMUs", float("nan")),
        "gs_s": gs, "jacobi_s": stat("carcosim Jacobi")[0],
        "python_loop_s": stat("carcosim Gauss-Seidel, Python loop")[0], "csv_s": min(csv),
        "libcosim_s": stat("libcosim (simulate_until)")[0], "ecos_s": stat("ecos (step_until)")[0],
        "simulate_ssp_s": stat("fmpy simulate_ssp (whole run)")[0],
        "floor_s": stat("in-process reference (floor, no FMU)")[0], "overhead_us": over_gs,
        "fmt_c_ns": formatting.get("C kernel (_rowformat.cpp)", float("nan")),
        "fmt_repr_ns": formatting.get("Python repr", float("nan")),
        "native_gs_s": best(n_times["carcosim GS, native FMUs"]),
        "native_fmi3_s": best(n_times["carcosim GS, native FMI 3.0 FMUs"]),
        "native_libcosim_s": best(n_times["libcosim, native FMUs"]),
        "native_ecos_s": best(n_times["ecos, native FMUs"]),
        "native_plant_us": n_calls[("plant", "fmi2DoStep")],
        "native_ctrl_us": sum(n_calls[("controller", c)] for c in ("fmi2SetReal", "fmi2GetReal", "fmi2DoStep")),
        "native_csv_s": min(native_csv), "ref_py_s": ref_times["python"], "ref_c_s": ref_times["c"],
        "ref_same": ref_same,
        "sweep_local1": n_sweeps["local, 1 worker"]["steady"] if n_sweeps else None,
        "sweep_local2": n_sweeps["local, 2 workers"]["steady"] if n_sweeps else None,
        "sweep_dask2": n_sweeps["Dask LocalCluster, 2 workers"]["steady"] if n_sweeps else None,
        "sweep_local1_whole": n_sweeps["local, 1 worker"]["rate"] if n_sweeps else None,
        "sweep_local2_whole": n_sweeps["local, 2 workers"]["rate"] if n_sweeps else None,
        "sweep_dask2_whole": n_sweeps["Dask LocalCluster, 2 workers"]["rate"] if n_sweeps else None,
        "dask2_quarter_s": n_sweeps["Dask LocalCluster, 2 workers"]["quarter_s"] if n_sweeps else None,
        "driver_cpu_dask": n_sweeps["Dask LocalCluster, 2 workers"]["driver_cpu_per_run"] if n_sweeps else None,
        **sweep_ratios,
        "resume_s": resume_s,
        "sweep_rate_1": rates.get(1), "sweep_rate_2": rates.get(2),
        "whole_s": best(processes["carcosim run paper-ismc, pythonfmu FMUs"]),
        "whole_native_s": best(processes["carcosim run paper-ismc, native FMUs"]),
        "whole_libcosim_s": best(processes["libcosim process, pythonfmu FMUs"]),
        "whole_libcosim_native_s": best(processes["libcosim process, native FMUs"]),
        "import_floor_s": best(processes["python importing numpy and fmpy (nothing else)"]),
        "acc_vc_gs_mm": 1e3 * acc[("paper-vc", 0.001)][0] if acc else None,
        "acc_vc_j_mm": 1e3 * acc[("paper-vc", 0.001)][1] if acc else None,
    }
    lines += ["", "## Around a native run: the reference in C, whole processes, sweeps, resuming", "",
              f"The monolithic reference of paper-ismc: {ref_times['python']:.3f} s in Python, "
              f"{1e3 * ref_times['c']:.1f} ms in C. A native run writing results.csv: "
              f"{1e3 * min(native_csv):.1f} ms (in this process, once in each round of the whole processes, "
              "best of them).", "", "| figure | measured | target | |", "|---|---|---|---|"]
    for name, value, op, limit, unit in around_run_figures(figures):
        ok = value <= limit if op == "<=" else value >= limit
        lines.append(f"| {name} | {value:.3g}{unit} | {op} {limit:g}{unit} | {'met' if ok else '**missed**'} |")
    if n_sweeps:
        lines += ["", "| sweep paper-robustness, native FMUs | runs/s, steady | runs/s, whole sweep | first quarter "
                  "[s] | runs | failed | referenced | parent CPU per run, steady [ms] | a run's step loop, steady "
                  "[ms] |", "|---|---|---|---|---|---|---|---|---|"]
        lines += [f"| {k} | {v['steady']:.1f} | {v['rate']:.1f} | {v['quarter_s']:.2f} | {v['ran']} | {v['failed']} "
                  f"| {v['referenced']} | {1e3 * v['driver_cpu_per_run']:.2f} | {1e3 * v['loop_per_run']:.1f} |"
                  for k, v in n_sweeps.items()]
        lines += ["", million_run_estimate(figures)]
    text = "\n".join(lines) + "\n"
    Path(args.out).write_text(text, encoding="utf-8")

    figures_path = Path(args.out).parent / "figures.json"
    figures_path.write_text(json.dumps(figures, indent=1) + "\n", encoding="utf-8")
    if args.record:
        write_readme_block(ROOT / "README.md", figures)
        print(f"wrote {figures_path} and the README's benchmark paragraphs")
    print()
    print(text)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
