"""The ``carcosim`` command line: each command maps its arguments to one library call.

Every error of the library (a bad parameter, a malformed file, a failed FMU call) is reported as one line on
stderr with exit status 2 (bad input) or 1 (a failed simulation or check); no traceback.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import re
import signal
import sys
from pathlib import Path

from . import __version__
from .errors import CarcosimError, OverrideError, ResultError, SimulationError, SspError, Terminated
from .interrupts import STATUS, run_command
from .options import Coupling, Engine

# Each command imports the library it needs inside its function: 'carcosim --help', 'check' or 'validate' start
# without loading the master, the analysis, matplotlib or Dask (start-up time, the one reason for these imports).


__all__ = ["main"]


def _bars(quiet: bool) -> bool:
    """Progress bars: only on a terminal (a log file gets no carriage-return fragments), never with --quiet;
    CARCOSIM_PROGRESS=1 asks for them anywhere."""
    if quiet:
        return False
    return os.environ.get("CARCOSIM_PROGRESS") == "1" or sys.stderr.isatty()


def _override(text: str) -> str:
    """One ``--set`` argument: INSTANCE.PARAM=VALUE in one word (a space instead of '=' is the usual slip)."""
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"takes INSTANCE.PARAM=VALUE in one argument, e.g. plant.L=1.2; got {text!r} "
                                         "(no '=': a space instead of it?)")
    return text


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (v > 0.0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text!r}")
    return v


def _memory_mib(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number of MiB") from None
    if not 0 <= v <= 1 << 30:
        raise argparse.ArgumentTypeError(f"must lie in [0, {1 << 30}] MiB, got {v}")
    return v


_ADDRESS = re.compile(r"(?:(?:tcp|tls|ucx|ws|wss|inproc)://)?[A-Za-z0-9_.\-\[\]:%]+(?::\d{1,5})?/?")


def _scheduler_address(text: str) -> str:
    """A Dask scheduler address (``tcp://host:8786``, ``host:8786``, ``tls://...``), checked before Dask parses it."""
    if len(text) > 300 or not _ADDRESS.fullmatch(text):
        shown = text if len(text) <= 60 else text[:60] + "..."
        raise argparse.ArgumentTypeError(f"{shown!r} is not a Dask scheduler address such as tcp://host:8786")
    return text


def _non_negative_float(text: str) -> float:
    value = _finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return value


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

    if args.scenario is None:  # the .ssp's own parameter set and experiment
        from .system import scenario_of_ssp

        sc = scenario_of_ssp(_default_ssp(args))
    else:
        sc = get_scenario(args.scenario)
    overrides = [parse_override(s) for s in getattr(args, "set", None) or ()]
    if overrides:
        sc = apply_overrides(sc, overrides)
    return sc.with_settings(step=getattr(args, "step", None), stop=getattr(args, "stop", None))


def cmd_reference(args) -> int:
    from .io.lock import output_lock
    from .io.results import ResultWriter, clear_run_files, failed_if_interrupted, write_run_record
    from .reference import simulate_continuous, simulate_sampled

    sc = _scenario(args)
    out = Path(args.out)
    with output_lock(out), failed_if_interrupted(out):
        clear_run_files(out)  # the folder holds this reference only, as for 'carcosim run'
        if args.continuous:
            import numpy as np

            from .cosim.observers import format_rows

            cols = simulate_continuous(sc)
            block = np.column_stack(list(cols.values()))
            with ResultWriter(out) as w:
                w.write_lines(format_rows(block), len(block))
        else:
            simulate_sampled(sc, out_dir=out, engine=args.engine)
        # what 'carcosim check' needs: the reference is then checked like a run (its FMI calls are trivially fine)
        write_run_record(out, sc, "gauss-seidel", True,
                         kind="continuous reference" if args.continuous else "reference")
        print(f"carcosim: wrote {out / 'results.csv'} and run.json ({sc.n_steps + 1} rows, scenario {sc.name})")
    return 0


def cmd_build(args) -> int:
    from .io.lock import output_lock
    from .system import build_system

    with output_lock(args.out):
        paths = build_system(args.out, native=args.native)
    for p in _leaves(paths):
        print(f"carcosim: wrote {p}")
    return 0


def _leaves(tree: dict) -> list:
    """The paths of build_system's ``{name: path or {...}}``, in its order (the flavours nest)."""
    return [p for v in tree.values() for p in (_leaves(v) if isinstance(v, dict) else [v])]


def _crosscheck_args(args):
    """The reference check the command line asks (None: the files beside each FMU, if any)."""
    from .fmu.crosscheck import DEFAULT_ATOL, DEFAULT_RTOL, CrossCheck

    given = {k: v for k, v in (("StartTime", args.start), ("StopTime", args.stop), ("StepSize", args.step))
             if v is not None}
    files = [args.reference, args.input, args.ref_opt]
    if not any(files) and not given and args.rtol is None and args.atol is None and args.plot is None:
        return None
    fmus = [f for f in args.files if not str(f).lower().endswith(".ssp")]
    if any(files) and (len(fmus) != 1 or len(args.files) != 1):
        raise OverrideError("--reference, --input and --ref-opt name the files of one FMU: validate it alone")
    if args.write_reference and args.reference:
        raise OverrideError("--write-reference writes NAME_ref.csv beside the FMU: it takes no --reference")
    return CrossCheck(reference=Path(args.reference) if args.reference else None,
                      inputs=Path(args.input) if args.input else None,
                      opt=Path(args.ref_opt) if args.ref_opt else None,
                      rtol=DEFAULT_RTOL if args.rtol is None else args.rtol,
                      atol=DEFAULT_ATOL if args.atol is None else args.atol,
                      plot_dir=Path(args.plot) if args.plot else None, given=given)


def _print_rules() -> None:
    from .fmu.rules import NOT_CHECKED, RULES

    print("carcosim validate: the rules (ID, what it checks, what it enforces); --ignore ID waives one")
    for r in RULES:
        print(f"  {r.id:<18} {r.statement}\n  {'':<18} ({r.source})")
    print("not checked:")
    for line in NOT_CHECKED:
        print(f"  - {line}")


def cmd_validate(args) -> int:
    from .fmu.rules import RULES
    from .fmu.validate import ValidateOptions, check_fmu, failed
    from .ssp.validate import check_ssp

    if args.rules:
        _print_rules()
        return 0
    if not args.files:
        raise OverrideError("validate: name the .fmu or .ssp files to check (or --rules for what it checks)")
    unknown = [r for r in args.ignore or () if r not in {x.id for x in RULES}]
    if unknown:
        raise OverrideError(f"--ignore {unknown[0]}: no such rule; the rules are "
                            f"{', '.join(x.id for x in RULES)} ('carcosim validate --rules')")

    options = ValidateOptions(smoke=not args.no_smoke, timeout=args.timeout, memory_mib=args.memory,
                              compile_sources=args.compile, crosscheck=_crosscheck_args(args),
                              write_reference=args.write_reference)
    from .fmu.rules import waive

    report = {}
    for f in args.files:
        path = Path(f)
        if not path.is_file():
            checks = [{"check": "file", "status": "fail", "pass": False, "detail": "no such file", "rule": "file"}]
        elif path.suffix.lower() == ".ssp":
            checks = check_ssp(path, options)
        else:
            checks = check_fmu(path, options)
        report[f] = waive(checks, args.ignore or ())
        if not args.json:
            _print_checks(f, checks, args.strict)
    if args.junit:
        from .io.junit import write_junit

        write_junit(args.junit, report, strict=args.strict)
    if args.json:
        print(json.dumps(report, indent=2))
    return 1 if any(failed(checks, args.strict) for checks in report.values()) else 0


_LOG_LINES = 20  # of an FMU's output printed under a check that did not pass (--json and --junit carry it all)


def _print_checks(file: str, checks: list, strict: bool) -> None:
    from .fmu.validate import failed

    bad = failed(checks, strict)
    warnings = sum(c["status"] == "warn" for c in checks)
    waived = sum(c["status"] == "waived" for c in checks)
    print(f"{file}: {'FAILED' if bad else 'OK'} ({len(checks) - len(bad)} of {len(checks)} checks passed"
          f"{f', {warnings} warning(s)' if warnings else ''}{f', {waived} waived' if waived else ''})")
    for c in checks:
        rule = f" [rule {c['rule']}]" if c.get("rule") else ""
        print(f"  {c['status'].upper()} {c['check']}: {c['detail']}{rule}")
        log = c.get("log") or []
        if c["status"] != "pass" and log:
            last = f", the last {_LOG_LINES}" if len(log) > _LOG_LINES else ""
            print(f"    the FMU printed ({len(log)} line(s){last}):")
            for line in log[-_LOG_LINES:]:
                print(f"    | {line[:300]}")


def _default_ssp(args) -> Path:
    if args.ssp:
        return Path(args.ssp)
    fmi3 = getattr(args, "fmi3", False)
    native = getattr(args, "native", False) or fmi3
    build = getattr(args, "build", "build")
    ssp = _system_ssp(Path(build), native, fmi3)
    if not ssp.is_file():
        out = "" if build == "build" else f" --out {build}"
        raise SspError(f"{ssp} does not exist: run 'carcosim build{' --native' if native else ''}{out}' first, pass "
                       "--build with the folder you built into, or --ssp FILE")
    return ssp


def _system_ssp(build: Path, native: bool, fmi3: bool = False) -> Path:
    """build/CarIsmc.ssp, build/native/CarIsmc.ssp for the native FMUs, build/native/fmi3/CarIsmc.ssp for their
    FMI 3.0 twins."""
    from .ssp import SYSTEM_NAME  # lazy: start-up time

    name = f"{SYSTEM_NAME}.ssp"
    if not native:
        return build / name
    from .fmu import FMI3_FOLDER, NATIVE_FOLDER  # not .fmu.native: a run needs the names, not the native builder

    return build / NATIVE_FOLDER / FMI3_FOLDER / name if fmi3 else build / NATIVE_FOLDER / name


def cmd_run(args) -> int:
    from .analysis import evaluate_run
    from .cosim import RunSettings, run_scenario
    from .analysis.anysystem import is_carcosim_system
    from .io.lock import output_lock
    from .io.results import CHECKS_NAME, failed_if_interrupted
    from .reference import BackgroundReference
    from .ssp import read_system, require_runnable

    ssp = _default_ssp(args)
    system = read_system(ssp)  # once: what the system is decides the run; refused before the folder is made
    try:
        if not is_carcosim_system(system):
            return _run_any_system(args, system, ssp)
        if args.record:
            raise OverrideError(f"--record: the paper's checks and metrics of CarIsmc ({ssp}) read every column; "
                                "it selects the columns of another system")
        if args.input:
            raise OverrideError(f"--input: CarIsmc ({ssp}) has no input that no connection drives; an input table "
                                "gives the inputs of another system")
        sc = _scenario(args)
        out = Path(args.out)
        require_runnable(system, ssp)
        # the check agrees_with_reference needs the monolithic reference: in C on a thread of its own while the FMUs
        # step (in Python in a second process meanwhile when the C kernel is not built)
        with output_lock(out), failed_if_interrupted(out), \
                BackgroundReference(sc, args.coupling, args.engine) as reference:
            res = run_scenario(sc, system, out, RunSettings(coupling=args.coupling, progress=_bars(args.quiet),
                                                            engine=args.engine))
            print(f"carcosim: wrote {res.results_path} ({res.steps + 1} rows, scenario {sc.name}, {args.coupling}, "
                  f"{res.wall_time:.2f} s, step loop in {'C' if res.engine == 'c' else 'Python'})")
            result = evaluate_run(out, sc, coupling=args.coupling, fmi_calls_ok=res.fmi_calls_ok,
                                  columns=res.columns, reference=reference.result())
    finally:
        system.close()
    print(_checks_line(result, out / CHECKS_NAME))
    return 0 if all(c["pass"] for c in result) else 1


def _run_any_system(args, system, ssp) -> int:
    """``carcosim run --ssp FILE`` on a system that is not CarIsmc: its own experiment, ``--set`` on any component's
    parameters and inputs, the checks that apply to every system."""
    from .cosim import RunSettings, run_scenario
    from .analysis.metrics import metrics_record
    from .analysis.anysystem import (declared_checks, load_system_scenario, no_system_scenario, select_columns,
                                     system_checks, system_scenario, tracking_metrics)
    from .io.lock import output_lock
    from .io.results import CHECKS_NAME, METRICS_NAME, failed_if_interrupted, write_json_atomic
    from .scenarios import parse_override
    from .ssp import require_runnable

    scenario = no_system_scenario()
    if args.scenario is not None:
        if not str(args.scenario).lower().endswith(".toml"):
            raise OverrideError(f"{ssp}: the system {system.name!r} has the components "
                                f"{', '.join(c.name for c in system.components)}; a scenario ({args.scenario!r}) "
                                "sets the parameters of carcosim's plant and controller: run this system with a "
                                "scenario file of its own (.toml), or --set INSTANCE.VARIABLE=VALUE, --step and "
                                "--stop")
        scenario = load_system_scenario(args.scenario, system)
    require_runnable(system, ssp, carcosim=False)
    overrides = scenario["overrides"] + [parse_override(s) for s in args.set or ()]
    step = args.step if args.step is not None else scenario["step"]
    stop = args.stop if args.stop is not None else scenario["stop"]
    sc = system_scenario(system, ssp, overrides, step=step, stop=stop, name=scenario["name"],
                         checks=scenario["checks"], inputs=args.input or scenario["input"])
    patterns = (scenario["record"] or []) + (args.record or [])
    record = tuple(select_columns(system, patterns)) if patterns else None
    unrecorded = [c["variable"] for c in sc.checks if record is not None and c["variable"] not in record]
    if unrecorded:
        raise OverrideError(f"record: a declared check reads {unrecorded[0]}, which the selection does not record")
    out = Path(args.out)
    with output_lock(out), failed_if_interrupted(out):
        res = run_scenario(sc, system, out, RunSettings(coupling=args.coupling, progress=_bars(args.quiet),
                                                        engine=args.engine, record=record))
        print(f"carcosim: wrote {res.results_path} ({res.steps + 1} rows, system {sc.name}, {args.coupling}, "
              f"{res.wall_time:.2f} s, step loop in {'C' if res.engine == 'c' else 'Python'})")
        result = system_checks(res.columns or {}, sc, res.fmi_calls_ok) + declared_checks(res.columns or {},
                                                                                          sc.checks)
        write_json_atomic(out / CHECKS_NAME, result)
        controller, figures, note = tracking_metrics(system, res.columns or {})
        if figures is not None:
            write_json_atomic(out / METRICS_NAME, {**metrics_record(figures), "controller": controller})
            print(f"carcosim: {note}: rms position error {figures['rms_position_error_m']:.3g} m from t = "
                  f"{figures['steady_window_from_s']:g} s, final {figures['final_position_error_m']:.3g} m "
                  f"({out / METRICS_NAME})")
        elif controller is not None:
            print(f"carcosim: no tracking metrics: {note}")
    print(_checks_line(result, out / CHECKS_NAME))
    return 0 if all(c["pass"] for c in result) else 1


def _checks_line(result: list, path: Path) -> str:
    """``carcosim: checks: all 6 passed`` or ``carcosim: checks: 2 of 6 FAILED (a, b)``."""
    failed = [c["name"] for c in result if not c["pass"]]
    if not failed:
        return f"carcosim: checks: all {len(result)} passed ({path})"
    return f"carcosim: checks: {len(failed)} of {len(result)} FAILED ({', '.join(failed)}; {path})"


def cmd_check(args) -> int:
    from .analysis import check_dir
    from .io.lock import output_lock

    if not Path(args.dir).is_dir():
        raise ResultError(f"{args.dir}: no such folder")
    with output_lock(args.dir, shared=True):  # not while a command writes it; beside other checks
        result = check_dir(args.dir)
    for c in result:
        if c.get("applies", True):
            print(f"{'PASS' if c['pass'] else 'FAIL'} {c['name']}: value {c['value']!r}, threshold {c['threshold']!r}")
        else:
            print(f"N/A  {c['name']}: {c['note']}")
    return 0 if all(c["pass"] for c in result) else 1


def cmd_plot(args) -> int:
    from .analysis import plot_dir
    from .io.lock import output_lock

    if not Path(args.dir).is_dir():
        raise ResultError(f"{args.dir}: no such folder")
    with output_lock(args.dir):
        written = plot_dir(args.dir)
    for f in written:
        print(f"carcosim: wrote {f}")
    return 0


def cmd_study(args) -> int:
    from .analysis.study import failed_runs, run_study, study_runs

    ssp = _default_ssp(args)
    out = Path(args.out)
    result = run_study(ssp, out, progress=_bars(args.quiet))  # holds the folder (one writer)
    _print_study(result, out)
    failed = failed_runs(result)
    if failed:  # the predictions stand on runs that did not run: the study failed
        print(f"carcosim: error: {len(failed)} of {study_runs(result)} study runs and searches failed "
              f"(not a loss of control): {_shortened(failed[0].get('reason', ''))}", file=sys.stderr)
        return 1
    return 0


def _print_study(result: dict, out: Path) -> None:
    from .demo import study_lines

    for line in study_lines(result, out):
        print(line)


def cmd_demo(args) -> int:
    from .demo import run_demo
    from .io.lock import output_lock
    from .system import build_system

    build = Path(args.build)
    ssp = _system_ssp(build, args.native)
    native_ssp = _system_ssp(build, True)  # the study's many runs go through the native FMUs
    if args.rebuild or not ssp.is_file() or not native_ssp.is_file():
        print(f"carcosim: building the FMUs (pythonfmu and native) into {build}/")
        with output_lock(build):
            build_system(build, native=True)
    with output_lock(args.out):
        spec = None
        if args.sweep:
            from .sweep import load_spec

            spec = load_spec(args.sweep)
        result = run_demo(args.out, ssp, native_ssp, sweep_spec=spec, progress=_bars(args.quiet),
                          run_sweep_folder=lambda spec, ssp, folder: _sweep(spec, ssp, folder, args.workers,
                                                                            quiet=args.quiet))
    return 0 if result.all_checks_passed else 1


BUILTIN_NAMES = ("paper-ismc", "paper-vc", "nominal", "matched-ismc", "matched-vc")  # as scenarios.BUILTIN (a test
# checks): spelt out so that 'carcosim --help' need not import the library

MAX_WORKERS = 256  # local worker processes of a sweep (each loads its own copy of the FMUs)


def _folder(text: str) -> str:
    """An output folder's name: not empty (``--out ""``, an unset variable in a script, wrote into the working
    folder and replaced a results.csv there) and not only spaces."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"{text!r} names no folder")
    return text


def _workers(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if not 1 <= n <= MAX_WORKERS:
        raise argparse.ArgumentTypeError(f"must lie in [1, {MAX_WORKERS}], got {n}")
    return n


def _sweep(spec, ssp, out, workers, scheduler=None, dask_local=False, quiet=False):
    """Run a sweep, saying where it runs and writes, and how it went; returns the SweepResult."""
    from .ssp import check_system
    from .sweep import run_sweep

    # before saying anything of the sweep: a broken .ssp (or a foreign one for the paper's sweep) is refused first
    check_system(ssp, carcosim=not spec.any_system)
    where = (f"Dask scheduler {scheduler}" if scheduler else
             f"a Dask LocalCluster of {workers}" if dask_local else f"{workers} local process(es)")
    print(f"carcosim: sweep {spec.name}: {len(spec.modes)} mode(s) x {spec.realizations} realization(s) on {where}, "
          f"rows in {out / 'runs.csv'} (re-running resumes)")
    res = run_sweep(spec, ssp, out, workers=workers, scheduler=scheduler, dask_local=dask_local, progress=_bars(quiet))
    rate = res.ran / res.wall_time if res.wall_time > 0 and res.ran else 0.0
    print(f"carcosim: {res.ran} run(s) in {res.wall_time:.1f} s ({rate:.2f} runs/s), {res.skipped} already done, "
          f"{res.failed} failed" + (f"; the runs took {res.run_time:.1f} s in their workers, of which their step "
                                    f"loops {res.loop_time:.1f} s ({100 * res.loop_time / res.run_time:.0f} %)"
                                    if res.run_time > 0 else ""))
    return res


def cmd_sweep(args) -> int:
    from .analysis import summary_markdown
    from .io.lock import output_lock
    from .sweep import load_spec

    if args.ssp:  # a system the user names may be any: its spec names its components' variables
        from .ssp import read_system

        ssp = _default_ssp(args)
        system = read_system(ssp)
        try:
            spec = load_spec(args.spec, system, ssp)
        finally:
            system.close()
    else:
        spec = load_spec(args.spec)
        ssp = _default_ssp(args)
    out = Path(args.out) if args.out else Path("out") / f"sweep-{spec.name}"
    with output_lock(out):
        res = _sweep(spec, ssp, out, args.workers, args.scheduler, args.dask_local, args.quiet)
    print(summary_markdown(res.summary))
    print(f"carcosim: wrote {out / 'runs.csv'}, {out / 'summary.md'}, {out / 'boxplots.png'}, {out / 'scatter.png'}")
    return 0


_EXIT_STATUS = "Exit status: 0 done, 1 a failed simulation or check, 2 bad input, 130 Ctrl-C, 143 SIGTERM."


def _scenario_args(sp, default_out, ssp_default=False):
    if ssp_default:
        sp.add_argument("scenario", metavar="SCENARIO", nargs="?", default=None,
                        help=f"{', '.join(BUILTIN_NAMES)}, or a scenario file (.toml, .ssv); default: the "
                             "parameter set and experiment the .ssp binds")
    else:
        sp.add_argument("scenario", metavar="SCENARIO",
                        help=f"{', '.join(BUILTIN_NAMES)}, or a scenario file (.toml, .ssv)")
    sp.add_argument("--out", type=_folder, default=default_out, help=f"output folder (default {default_out})")
    sp.add_argument("--step", type=_positive_float, help="communication step h in s (default 0.001)")
    sp.add_argument("--stop", type=_finite_float, help="stop time in s (default: the controller's tf)")
    sp.add_argument("--set", action="append", metavar="INSTANCE.PARAM=VALUE", type=_override,
                    help="override a parameter, e.g. plant.L=1.2 (repeatable)")


def _ssp_args(sp):
    which = sp.add_mutually_exclusive_group()
    which.add_argument("--ssp", help="the SSP archive (default BUILD/CarIsmc.ssp)")
    which.add_argument("--native", action="store_true",
                       help="the native FMUs' BUILD/native/CarIsmc.ssp ('carcosim build --native')")
    which.add_argument("--fmi3", action="store_true",
                       help="the native FMI 3.0 FMUs' BUILD/native/fmi3/CarIsmc.ssp ('carcosim build --native')")
    sp.add_argument("--build", type=_folder, default="build", metavar="BUILD",
                    help="the folder 'carcosim build --out' wrote (default build)")


def _quiet_arg(sp, bars="no progress bar"):
    sp.add_argument("--quiet", action="store_true", help=bars)


def _reference_args(sp):
    _scenario_args(sp, "out/reference")
    sp.add_argument("--continuous", action="store_true",
                    help="integrate in continuous time with solve_ivp instead of the sampled-data loop")
    sp.add_argument("--engine", choices=[e.value for e in Engine], default=Engine.AUTO.value,
                    help="the sampled-data loop: the C reference of the kernel (auto: when built) or Python's; "
                         "same results")


def _build_args(sp):
    sp.add_argument("--out", type=_folder, default="build", help="output folder (default build)")
    sp.add_argument("--native", action="store_true",
                    help="also build the native (C) FMUs and their .ssp into OUT/native/ (no Python where they "
                         "run), and their FMI 3.0 twins into OUT/native/fmi3/")


def _validate_args(sp):
    sp.add_argument("files", nargs="*", metavar="FILE", help="an .fmu or an .ssp (its FMUs are checked too)")
    sp.add_argument("--rules", action="store_true", help="print the rules it checks (IDs, sections), and what it "
                                                         "does not check")
    sp.add_argument("--ignore", action="append", metavar="RULE",
                    help="waive the findings of a rule (repeatable; reported as waived), e.g. for a vendor's FMU you "
                         "cannot fix")
    sp.add_argument("--no-smoke", action="store_true",
                    help="no smoke run (static checks only; an FMU without a binary for this platform then warns)")
    sp.add_argument("--json", action="store_true",
                    help="print the checks as JSON ({file: [checks]}) on stdout, the FMUs' output inside it, for CI")
    sp.add_argument("--junit", metavar="FILE", help="also write the checks as JUnit XML (a suite per file, a case "
                                                    "per check) for GitHub, GitLab or Jenkins")
    sp.add_argument("--strict", action="store_true", help="warnings fail too")
    sp.add_argument("--timeout", type=_positive_float, default=60.0,
                    help="seconds one FMU's smoke run may take before it counts as hung (default 60)")
    sp.add_argument("--memory", type=_memory_mib, default=2048, metavar="MIB",
                    help="MiB one FMU's smoke run may allocate (default 2048; 0: no limit)")
    sp.add_argument("--compile", action="store_true",
                    help="compile a source FMU without a binary for this platform (fmpy's build, needs cmake), "
                         "then smoke-run it")
    ref = sp.add_argument_group("results against a reference (the FMI cross-check files; automatic when "
                                "NAME_ref.csv, NAME_in.csv, NAME_ref.opt sit beside NAME.fmu)")
    ref.add_argument("--reference", metavar="CSV", help="the reference results (time, then one column per variable)")
    ref.add_argument("--input", metavar="CSV", help="the inputs applied during the reference run")
    ref.add_argument("--ref-opt", metavar="OPT", help="the run's options: StartTime, StopTime, StepSize, RelTol")
    ref.add_argument("--start", type=_finite_float, help="StartTime of the reference run (s)")
    ref.add_argument("--stop", type=_finite_float, help="StopTime of the reference run (s)")
    ref.add_argument("--step", type=_positive_float, help="StepSize of the reference run (s): the communication "
                                                          "step, and the interval of the results")
    ref.add_argument("--rtol", type=_non_negative_float, default=None,
                     help="the tube's relative tolerance, of each signal's largest magnitude (default 1e-3)")
    ref.add_argument("--atol", type=_non_negative_float, default=None,
                     help="the tube's absolute tolerance (default 1e-9)")
    ref.add_argument("--plot", metavar="DIR", type=_folder, help="draw each signal outside its tube, with the tube")
    ref.add_argument("--write-reference", action="store_true",
                     help="simulate the FMU (known to be right) and write NAME_ref.csv (every output) and "
                          "NAME_ref.opt beside it, for its reference check from then on")


def _run_args(sp):
    _scenario_args(sp, "out/run", ssp_default=True)
    _ssp_args(sp)
    sp.add_argument("--coupling", choices=[c.value for c in Coupling], default=Coupling.GAUSS_SEIDEL.value,
                    help="gauss-seidel: the controller sees the pose just computed (zero delay, the default); jacobi: "
                         "every FMU sees the values of the previous step (what libcosim and ecos do)")
    sp.add_argument("--engine", choices=[e.value for e in Engine], default=Engine.AUTO.value,
                    help="the C kernel (auto: when built) or Python, for the step loop and the monolithic reference "
                         "of the checks; same results")
    sp.add_argument("--input", metavar="CSV",
                    help="another system than CarIsmc: an input table (time, then a column per input of the system, "
                         "or INSTANCE.VARIABLE of an input nothing drives): Reals interpolated linearly, Integers and "
                         "Booleans held")
    sp.add_argument("--record", action="append", metavar="PATTERN",
                    help="another system than CarIsmc: record only these INSTANCE.VARIABLE columns (besides time), "
                         "a name or a shell pattern such as 'car.*' (repeatable; default every input and output)")
    _quiet_arg(sp)


def _check_args(sp):
    sp.add_argument("dir", metavar="DIR", type=_folder,
                    help="a folder written by 'carcosim run' or 'carcosim reference'")


def _plot_args(sp):
    sp.add_argument("dir", metavar="DIR", type=_folder,
                    help="a folder with results.csv (the figures are written next to it)")


def _sweep_args(sp):
    sp.add_argument("spec", metavar="SPEC", help="the sweep specification (TOML), e.g. sweeps/paper-robustness.toml")
    sp.add_argument("--out", type=_folder, help="output folder (default out/sweep-NAME); re-running into it resumes")
    _ssp_args(sp)
    sp.add_argument("--workers", type=_workers, default=1, help="local worker processes (default 1)")
    where = sp.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="ADDRESS", type=_scheduler_address,
                       help="run on a Dask cluster, e.g. tcp://host:8786")
    where.add_argument("--dask-local", action="store_true", help="run on a Dask LocalCluster of --workers")
    _quiet_arg(sp)


def _study_args(sp):
    sp.add_argument("--out", type=_folder, default="out/study", help="output folder (default out/study)")
    _ssp_args(sp)
    _quiet_arg(sp)


def _demo_args(sp):
    sp.add_argument("--out", type=_folder, default="demo-out", help="output folder (default demo-out)")
    sp.add_argument("--build", type=_folder, default="build", help="where the FMUs and the .ssp are (default build)")
    sp.add_argument("--rebuild", action="store_true", help="rebuild the FMUs even if they exist")
    sp.add_argument("--native", action="store_true", help="run on the native FMUs (BUILD/native/CarIsmc.ssp)")
    sp.add_argument("--sweep", metavar="SPEC", help="also run this sweep and report it, e.g. "
                    "sweeps/paper-robustness.toml")
    sp.add_argument("--workers", type=_workers, default=1,
                    help="local worker processes of the --sweep (default 1, as for 'carcosim sweep')")
    _quiet_arg(sp, "no progress bars")


# (name, its line in the command list, its arguments, the command; extra argparse settings)
_COMMANDS: tuple = (
    ("reference", "run the monolithic reference simulation (no FMU)", _reference_args, "cmd_reference", {}),
    ("build", "build CarPlant.fmu, IsmcController.fmu and CarIsmc.ssp (and their FMI 3.0 twins in OUT/fmi3/)",
     _build_args, "cmd_build", {}),
    ("validate", "validate FMUs (FMI 2.0, 3.0) and SSP 1.0 systems, printing each check", _validate_args,
     "cmd_validate", {
         "description": "Check FMUs and .ssp files: the archive, the model description (fmpy's validation and "
                        "more), the binary for this platform, and a smoke run of each FMU interface in a child "
                        "process with a time and a memory limit, so that a crashing or hanging FMU is a finding, "
                        "not the end of the validator; for an .ssp also every FMU, connector, connection, unit and "
                        "parameter binding.",
         "epilog": "Exit status: 0 every check passed (warnings allowed, unless --strict), 1 a finding, 2 bad usage, "
                   "130 Ctrl-C, 143 SIGTERM."}),
    ("run", "co-simulate a scenario on the FMUs with carcosim's master", _run_args, "cmd_run", {}),
    ("check", "re-evaluate the checks of a saved result folder", _check_args, "cmd_check", {}),
    ("plot", "draw the paper's figures from a saved result folder", _plot_args, "cmd_plot", {}),
    ("sweep", "Monte Carlo / grid robustness study of the FMUs (local processes or Dask)", _sweep_args, "cmd_sweep",
     {}),
    ("study", "which disturbances ISMC rejects and the boundary layer's trade-off: each channel alone over a grid "
              "of amplitudes, v_c against ISMC", _study_args, "cmd_study", {}),
    ("demo", "build if needed, run the five scenarios and the study, write plots and the report (report.md, "
             "report.html)", _demo_args, "cmd_demo", {}),
)


_COMMAND_NAMES = frozenset(name for name, *_ in _COMMANDS)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The argument parser: the commands of :data:`_COMMANDS`, each ``--help`` opening with what it does.

    ``only``: the parser of that one command (what :func:`main` builds when the command comes first, as it
    does in a user's command line: each command's arguments, help and errors are the same; building all nine
    takes 6 ms, the one of `run` alone 1.3 ms, measured warm).
    """
    p = argparse.ArgumentParser(
        prog="carcosim",
        description="Co-simulate a car-like robot under flatness-based integral sliding mode control: build and "
                    "validate its FMI 2.0 FMUs and SSP system, run the paper's scenarios with carcosim's master, "
                    "check and plot the results, and run robustness sweeps.",
        epilog=_EXIT_STATUS)
    p.add_argument("--version", action="version", version=f"carcosim {__version__}")
    p.add_argument("--debug", action="store_true",
                   help="show the traceback behind an error message (also: CARCOSIM_DEBUG=1)")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, line, add_args, func, extra in _COMMANDS:
        if only is not None and name != only:
            continue
        settings = {"description": line[:1].upper() + line[1:] + ".", "epilog": _EXIT_STATUS, **extra}
        sp = sub.add_parser(name, help=line, **settings)
        add_args(sp)
        sp.set_defaults(func=globals()[func])
    return p


def main(argv=None) -> int:
    """The ``carcosim`` command. Exit status: 0 done, 1 a failed simulation or check, 2 bad input, 130 Ctrl-C,
    143 SIGTERM. Set ``CARCOSIM_DEBUG=1`` to see the traceback behind an error. Signals: carcosim.interrupts.

    Without ``argv`` (the process's own command line) the process ends here (:func:`_end_process`); with it (a
    caller's Python), the status is returned."""
    status = run_command(functools.partial(_main, argv), process_exits=argv is None, say_stopped=_say_stopped)
    if argv is None:
        _end_process(status)
    return status


def _end_process(status: int) -> None:
    """End the process with ``status`` once all that a normal exit does for what the command leaves is done: the
    atexit handlers have run (the FMUs' and the sweep's temporary folders removed, pythonfmu's interpreters
    finalized, multiprocessing's and logging's own clean-up), and Python's and the C library's buffered output is
    flushed. What that skips is the interpreter's teardown: every module's objects freed one by one, then the
    loaded libraries' destructors (numpy's, OpenBLAS's threads, the FMUs'; an FMU releases what it holds in
    fmi2FreeInstance, FMI 2.0 2.1.5), 70 to 150 ms measured of a 0.5 s `carcosim run --native`.

    Returns (a normal exit follows) where that would change what happens: on Windows, whose C runtimes an FMU
    may not share; while a thread other than the main one runs (the interpreter's exit waits for it); while
    something watches the interpreter (:func:`_watched`).
    """
    import threading

    if os.name != "posix" or _watched():
        return
    if any(t.is_alive() and not t.daemon for t in threading.enumerate() if t is not threading.main_thread()):
        return
    from ._private import run_exit_handlers

    run_exit_handlers()
    for stream in (sys.stdout, sys.stderr):
        try:
            if stream is not None and not stream.closed:
                stream.flush()
        except BrokenPipeError:  # the reader left ('carcosim ... | head'), as _main says it
            status = status or 141
        except (OSError, ValueError):  # as the interpreter's exit: status 120 when the output could not be written
            status = status or 120
    import ctypes

    ctypes.CDLL(None).fflush(None)  # an FMU's printf to a pipe or a file, still in the C library's buffer
    os._exit(status)


def _watched() -> bool:
    """Whether something may act after the command returns or at the interpreter's own exit, read from public
    interfaces only: a profiler or tracer (``sys.setprofile``/``sys.settrace``, in this thread or set for new
    ones: cProfile before 3.12, pdb, coverage's C tracer), a tool on ``sys.monitoring`` (3.12+: cProfile,
    coverage's sysmon core, debuggers), ``python -i`` (the prompt after the command), development mode (``-X
    dev``: the resource warnings of the teardown). ``-X importtime`` reports as each module is imported, to
    stderr, unbuffered: nothing of it waits for the exit."""
    import threading

    if sys.getprofile() is not None or sys.gettrace() is not None:
        return True
    if threading.getprofile() is not None or threading.gettrace() is not None:
        return True
    monitoring = getattr(sys, "monitoring", None)
    if monitoring is not None and any(monitoring.get_tool(tool) is not None for tool in range(6)):
        return True  # tool ids 0..5 (DEBUGGER_ID, COVERAGE_ID, PROFILER_ID, ..., OPTIMIZER_ID)
    return bool(sys.flags.inspect or os.environ.get("PYTHONINSPECT") or sys.flags.dev_mode)


def _say_stopped(signum: int) -> None:
    print("carcosim: terminated" if signum == signal.SIGTERM else "carcosim: interrupted", file=sys.stderr)


_MAX_WORD, _MAX_MESSAGE = 120, 20000


def _shortened(message: str) -> str:
    """An error message as the terminal should show it: any run of more than 120 characters without a space (a
    name or value echoed from a hostile file) cut to its start and its length, the whole kept under 20000."""
    def cut(m):
        word = m.group(0)
        return f"{word[:60]}...({len(word)} characters)"

    message = re.sub(r"\S{%d,}" % (_MAX_WORD + 1), cut, message)
    return message if len(message) <= _MAX_MESSAGE else message[:_MAX_MESSAGE] + f"... ({len(message)} characters)"


# the commands that allocate block after block of rows in their own process: a run (its formatters' buffers, 1 MB a
# block of results.csv: about 1 100 page faults fewer a 'carcosim run paper-ismc --native', of 17 000), and run after
# run (a sweep of one worker, the study, the demo)
_MANY_BLOCKS = ("run", "sweep", "study", "demo")


def _print_traceback() -> None:
    """The traceback of the exception being handled (--debug)."""
    import traceback  # lazy: start-up time

    traceback.print_exc()


def _main(argv) -> int:
    words = sys.argv[1:] if argv is None else argv
    command = words[0] if words and words[0] in _COMMAND_NAMES else None  # else the whole parser says what's wrong
    parser = build_parser(only=command)
    args = parser.parse_args(argv)
    debug = args.debug or os.environ.get("CARCOSIM_DEBUG") == "1"
    if args.command in _MANY_BLOCKS:  # the rows and buffers freed serve the next block, the next run
        from ._malloc import keep_freed_memory

        keep_freed_memory()
    try:
        return args.func(args)
    except CarcosimError as e:
        if debug:  # the traceback too, and the same exit status as without it
            _print_traceback()
        print(f"carcosim: error: {_shortened(str(e))}", file=sys.stderr)
        return 1 if isinstance(e, SimulationError) else 2
    except BrokenPipeError:  # 'carcosim ... | head': the reader left; say nothing more, as a shell tool does
        try:
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - the interpreter's final flush must not fail
        except OSError:
            pass
        return 141
    except OSError as e:  # an output folder that is a file, unwritable, a full disk: the environment, not a defect
        if debug:
            _print_traceback()
        where = f"{e.filename}: " if e.filename else ""
        print(f"carcosim: error: {where}{e.strerror or e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:
        signum = signal.SIGTERM if isinstance(e, Terminated) else signal.SIGINT
        _say_stopped(signum)
        return STATUS[signum]


if __name__ == "__main__":
    sys.exit(main())
