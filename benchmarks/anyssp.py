"""carcosim on a system nobody here wrote the master for: an integrator into a gain in a loop (tests/data/foreign/
foreign.c compiled here, FMI 2.0 co-simulation, x' = k u and y = k u), 100 000 steps of 1 ms, Jacobi, against
libcosim, ecos and fmpy's simulate_ssp on the same .ssp.

    python benchmarks/anyssp.py [--repeats 5] [--record]

Prints the step loop of each master (instantiation and initialization excluded; fmpy's simulate_ssp cannot be split
and is timed whole) and whole processes (carcosim run writing results.csv, run.json and checks; a libcosim process
stepping the same .ssp and writing nothing), interleaved repeat by repeat, with the ratios and their targets (step
loop <= 0.1x libcosim's, whole process <= 0.5x libcosim's). With --record, writes benchmarks/anyssp.md. Nothing is
asserted: a missed target is printed as missed.
"""

from __future__ import annotations

import argparse
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))  # the test FMUs' builder (foreign_fmus) and the .ssp writer (systems)
sys.path.insert(0, str(ROOT / "benchmarks"))

STEPS = 100_000
STEP = 0.001
TARGETS = {"loop_vs_libcosim": 0.1, "process_vs_libcosim": 0.5}


def build(folder: Path) -> Path:
    """The two FMUs and the .ssp of the loop: dq.x -> ft.u, ft.x -> dq.u, ft.k = -1 (x' = -x from x = 0, u = 1)."""
    import foreign_fmus
    from systems import connector, write_ssp

    integrator = foreign_fmus.build(folder, "Integrator", edit=foreign_fmus.outputs_on_states_only)
    gain = foreign_fmus.build(folder, "Gain", defines=["GAIN"], edit=foreign_fmus.gain)
    xu = [connector("x", "output"), connector("u", "input")]
    return write_ssp(folder / "loop.ssp", {"dq": (integrator, xu, {}), "ft": (gain, xu, {"k": -1.0})},
                     [("dq", "x", "ft", "u"), ("ft", "x", "dq", "u")], step=STEP, stop=STEPS * STEP)


def carcosim_loop(ssp) -> float:
    from carcosim.cosim import RunSettings, run_scenario
    from carcosim.analysis.anysystem import system_scenario
    from carcosim.ssp import read_system

    system = read_system(ssp)
    try:
        res = run_scenario(system_scenario(system, ssp), system, None, RunSettings(coupling="jacobi"))
    finally:
        system.close()
    return res.loop_time


def libcosim_loop(ssp) -> float:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(ssp))
    t0 = time.perf_counter()
    if not ex.simulate_until(int(STEPS * STEP * 1e9)):
        raise RuntimeError("libcosim: simulate_until failed")
    wall = time.perf_counter() - t0
    del ex
    return wall


def ecos_loop(ssp) -> float:
    from ecospy import EcosSimulation

    from run import ecos_scratch

    with ecos_scratch():
        sim = EcosSimulation(step_size=STEP, ssp_path=str(ssp))
        sim.init()
        t0 = time.perf_counter()
        sim.step_until(STEPS * STEP)
        wall = time.perf_counter() - t0
        if not math.isfinite(sim.get_real("dq::x")):
            raise RuntimeError("ecos: non-finite result")
        sim.terminate()
    return wall


def fmpy_whole(ssp) -> float:
    from fmpy.ssp.simulation import simulate_ssp

    t0 = time.perf_counter()
    simulate_ssp(str(ssp), stop_time=STEPS * STEP, step_size=STEP)
    return time.perf_counter() - t0


LIBCOSIM_PROCESS = """
import sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
log_output_level(CosimLogLevel.ERROR)
ex = CosimExecution.from_ssp_file(sys.argv[1])
assert ex.simulate_until(int(float(sys.argv[2]) * 1e9))
"""


def process(cmd) -> float | None:
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    return wall if proc.returncode == 0 else None


def main(argv=None) -> int:
    from run import machine

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--record", action="store_true", help="write benchmarks/anyssp.md (tracked)")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")
    print(f"machine: {machine()}", flush=True)
    with tempfile.TemporaryDirectory(prefix="carcosim-bench-anyssp-") as d:
        ssp = build(Path(d))
        loops = {"carcosim (Jacobi, C kernel)": carcosim_loop, "libcosim (simulate_until)": libcosim_loop,
                 "ecos (step_until)": ecos_loop, "fmpy simulate_ssp (whole run)": fmpy_whole}
        processes = {
            "carcosim run --ssp (writes results.csv, run.json, checks)":
                [sys.executable, "-m", "carcosim.cli", "run", "--ssp", str(ssp), "--coupling", "jacobi", "--quiet",
                 "--out", str(Path(d) / "run")],
            "libcosim process (writes nothing)": [sys.executable, "-c", LIBCOSIM_PROCESS, str(ssp),
                                                  str(STEPS * STEP)],
        }
        times: dict = {k: [] for k in [*loops, *processes]}
        for r in range(args.repeats):
            for label, fn in loops.items():
                try:
                    times[label].append(fn(ssp))
                except ImportError:
                    continue
                print(f"  repeat {r + 1}: {label}: {times[label][-1]:.4f} s", flush=True)
            for label, cmd in processes.items():
                wall = process(cmd)
                if wall is not None:
                    times[label].append(wall)
                print(f"  repeat {r + 1}: {label}: {wall if wall is not None else 'failed'}", flush=True)

    def best(label):
        return min(times[label]) if times[label] else math.nan

    lines = ["# carcosim on a system of others' FMUs", "",
             f"Measured {time.strftime('%Y-%m-%d')} by `python benchmarks/anyssp.py --repeats {args.repeats}` on: "
             f"{machine()}. The system: an integrator into a gain in a loop (tests/data/foreign/foreign.c, FMI 2.0, "
             f"compiled here), {STEPS} steps of {STEP * 1000:g} ms, Jacobi, the same .ssp for every tool.", "",
             "| master | min [s] | median [s] | per step [us] |", "|---|---|---|---|"]
    for label, v in times.items():
        if v:
            lines.append(f"| {label} | {min(v):.4f} | {statistics.median(v):.4f} | {min(v) / STEPS * 1e6:.2f} |")
        else:
            lines.append(f"| {label} | not run | | |")
    loop_ratio = best("carcosim (Jacobi, C kernel)") / best("libcosim (simulate_until)")
    process_ratio = (best("carcosim run --ssp (writes results.csv, run.json, checks)")
                     / best("libcosim process (writes nothing)"))
    lines += ["", "| ratio (min) | value | target | |", "|---|---|---|---|"]
    for name, value, limit in (("carcosim step loop / libcosim's", loop_ratio, TARGETS["loop_vs_libcosim"]),
                               ("carcosim run, whole process / libcosim's", process_ratio,
                                TARGETS["process_vs_libcosim"])):
        lines.append(f"| {name} | {value:.3g} | <= {limit:g} | {'met' if value <= limit else '**missed**'} |")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.record:
        (ROOT / "benchmarks" / "anyssp.md").write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
