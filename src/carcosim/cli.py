"""The ``carcosim`` command line: thin adapters from arguments to library calls.

Every error of the library (a bad parameter, a malformed file, a failed FMU call) is reported as one line on
stderr with exit status 2 (bad input) or 1 (a failed simulation or check); no traceback.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .errors import CarcosimError, InvalidParameter, SingularControl

__all__ = ["main"]


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (v > 0.0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text!r}")
    return v


def _finite_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if v != v or v in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return v


def _scenario(args):
    from .scenarios import apply_overrides, get_scenario, parse_override

    sc = get_scenario(args.scenario)
    overrides = [parse_override(s) for s in getattr(args, "set", None) or ()]
    if overrides:
        sc = apply_overrides(sc, overrides)
    return sc.with_settings(step=getattr(args, "step", None), stop=getattr(args, "stop", None))


def cmd_reference(args) -> int:
    from .reference import simulate_continuous, simulate_sampled
    from .results import ResultWriter

    sc = _scenario(args)
    out = Path(args.out)
    if args.continuous:
        cols = simulate_continuous(sc)
        with ResultWriter(out) as w:
            for row in zip(*cols.values()):
                w.write(tuple(float(v) for v in row))
    else:
        simulate_sampled(sc, out_dir=out)
    print(f"carcosim: wrote {out / 'results.csv'} ({sc.n_steps + 1} rows, scenario {sc.name})")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="carcosim", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def scenario_args(sp, default_out):
        sp.add_argument("scenario", metavar="SCENARIO",
                        help="paper-ismc, paper-vc, nominal, or a scenario file (.toml, .ssv)")
        sp.add_argument("--out", default=default_out, help=f"output folder (default {default_out})")
        sp.add_argument("--step", type=_positive_float, help="communication step h in s (default 0.001)")
        sp.add_argument("--stop", type=_finite_float, help="stop time in s (default: the controller's tf)")
        sp.add_argument("--set", action="append", metavar="INSTANCE.PARAM=VALUE",
                        help="override a parameter, e.g. plant.L=1.2 (repeatable)")

    sp = sub.add_parser("reference", help="run the monolithic reference simulation (no FMU)")
    scenario_args(sp, "out/reference")
    sp.add_argument("--continuous", action="store_true",
                    help="integrate in continuous time with solve_ivp instead of the sampled-data loop")
    sp.set_defaults(func=cmd_reference)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (InvalidParameter, CarcosimError, SingularControl) as e:
        from .errors import SimulationError

        print(f"carcosim: error: {e}", file=sys.stderr)
        return 1 if isinstance(e, SimulationError) else 2
    except KeyboardInterrupt:
        print("carcosim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
