"""What the endpoints study (issue 44) adds to `carcosim study`'s run time on the native FMUs.

    python benchmarks/study.py [--repeats 3] [--build build]

Times, interleaved repeat by repeat so the machine's noise hits all alike, the best of ``--repeats``:

- the study as it was before the endpoints: the channel grid and the boundary-layer sweep run the way they ran
  then (each run reading the .ssp again) and their two figures;
- the same part with the system read once, as the study runs it now;
- the whole study now (``run_study``: the part above, the bisections, the runs near the ends, four figures).

Prints the times and the ratio of the whole study to the study before (target: within 2x). Nothing is asserted.
"""

from __future__ import annotations

import argparse
import platform
import sys
import tempfile
import time
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--build", default="build", help="the folder 'carcosim build --native' wrote")
    args = ap.parse_args(argv)
    ssp = Path(args.build) / "native" / "CarIsmc.ssp"
    if not ssp.is_file():
        print(f"benchmarks/study.py: no {ssp}: run 'carcosim build --native' first", file=sys.stderr)
        return 2

    from carcosim.analysis.study import _plots, channel_grid, matched_bound, recommend_width, run_study, width_sweep
    from carcosim.scenarios import BUILTIN
    from carcosim.ssp import read_system

    def before(source, out):
        grid = channel_grid(source)
        widths = width_sweep(source)
        width, _why, knees = recommend_width(widths)
        _plots(out, grid, widths, matched_bound(BUILTIN["matched-ismc"]), width, knees)

    times: dict[str, list[float]] = {"before (the .ssp read each run)": [], "before (the system read once)": [],
                                     "the whole study now": []}
    with tempfile.TemporaryDirectory(prefix="carcosim-bench-study-") as tmp:
        for k in range(args.repeats):
            out = Path(tmp) / str(k)
            out.mkdir()
            t = time.perf_counter()
            before(ssp, out)
            times["before (the .ssp read each run)"].append(time.perf_counter() - t)
            system = read_system(ssp)
            try:
                t = time.perf_counter()
                before(system, out)
                times["before (the system read once)"].append(time.perf_counter() - t)
            finally:
                system.close()
            t = time.perf_counter()
            run_study(ssp, out / "study", progress=False)
            times["the whole study now"].append(time.perf_counter() - t)
    best = {k: min(v) for k, v in times.items()}
    print(f"carcosim study on the native FMUs, best of {args.repeats} interleaved repeats, "
          f"{platform.processor() or platform.machine()}, Python {platform.python_version()}:")
    for k, v in best.items():
        print(f"  {k:34s} {v:7.2f} s")
    ratio = best["the whole study now"] / best["before (the .ssp read each run)"]
    print(f"  the whole study now / the study before: {ratio:.2f}x (target 2x: {'met' if ratio <= 2 else 'missed'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
