"""Validating any FMU (FMI 2.0 or 3.0; co-simulation, model exchange, scheduled execution): static checks in this
process, then a smoke run per interface in an isolated child that the FMU cannot take down. The model
description is streamed here, and read by fmpy in an isolated child too when it is large
(:mod:`~carcosim.fmu.description`): this process holds its bytes, never fmpy's objects of a large one.

Each check is ``{"check": name, "status": "pass" | "warn" | "fail" | "skip", "pass": bool, "detail": text}``
(``pass`` is ``status != "fail"``), plus ``"log"``, the lines the FMU printed during that check, when it printed any.
A warning does not fail the FMU (``strict`` makes it): it says what could not be checked here and why.

What fails an FMU, and what is a warning:

- the archive beyond carcosim's limits, a model description that fmpy's validation refuses (schema, names,
  ModelStructure, start values, units), whose ModelStructure points at no variable, or whose reading needs more
  than the memory limit: fail (the first 100 problems of a check said, the rest counted);
- a modelIdentifier that is no C identifier, or no binary under it for this platform: fail, naming the platforms
  the FMU has; with ``smoke=False`` (static checks only, for an FMU built for another platform) a warning;
  a source FMU (C sources under ``sources/``) can be compiled for this platform with ``compile_sources``
  (fmpy's build, cmake), and is then smoke-run on the binary it gave;
- in the smoke run: a crash (the signal and the FMI call), a hang beyond ``timeout`` (the call and the time), the
  memory limit reached, an FMI call returning error or fatal, a non-finite float output (variable, value
  reference, time): fail; an FMU that returns discard or asks to terminate early ends the run with a warning;
- scheduled execution and FMI 1.0 have no smoke run (skip, saying so).
"""

from __future__ import annotations

import json
import math
import shutil
import tempfile
from pathlib import Path, PurePosixPath

import numpy as np

from ..errors import SspError
from ..interrupts import HeldInterrupt
from ..io.archives import extract_archive, open_archive
from ..io.tempdirs import temp_prefix
from .crosscheck import CrossCheck
from .description import (FMPY_IMPORTS, IN_PROCESS_BYTES, Description, fmpy_reading, read_description, read_fmpy,
                          read_isolated)
from .isolation import DEFAULT_MEMORY, DEFAULT_TIMEOUT, Outcome, run_isolated
from .library import identifier_problem, platform_folder

__all__ = ["Checks", "ValidateOptions", "check_fmu", "validate_fmu", "platform_folder", "failed"]

_SUFFIX = {"linux": ".so", "darwin": ".dylib", "windows": ".dll"}


class ValidateOptions:
    """How :func:`check_fmu` checks: ``smoke`` runs the FMU, ``timeout`` (s) and ``memory_mib`` bound that run,
    ``compile_sources`` builds a binary for this platform from a source FMU's C sources; ``crosscheck`` its results
    against a reference (:mod:`~carcosim.fmu.crosscheck`: the files given, or with ``find_references`` those beside
    the FMU), ``write_reference`` writes them instead."""

    def __init__(self, smoke: bool = True, timeout: float = DEFAULT_TIMEOUT, memory_mib: int = DEFAULT_MEMORY,
                 compile_sources: bool = False, crosscheck: CrossCheck | None = None, find_references: bool = True,
                 write_reference: bool = False):
        self.smoke = smoke
        self.timeout = timeout
        self.memory_mib = memory_mib
        self.compile_sources = compile_sources
        self.crosscheck = crosscheck
        self.find_references = find_references
        self.write_reference = write_reference


class Checks(list):
    """The checks of a file, in order (see the module's documentation)."""

    def add(self, name: str, status: str, detail: str, log: list | None = None) -> bool:
        """Add the check ``name`` with ``status`` (and its rule, :func:`~carcosim.fmu.rules.rule_for`); returns
        whether it did not fail."""
        from .rules import rule_for

        entry = {"check": name, "status": status, "pass": status != "fail", "detail": detail, "rule": rule_for(name)}
        if log:
            entry["log"] = list(log)
        self.append(entry)
        return status != "fail"

    def record(self, name: str, problems: list, ok_detail: str) -> bool:
        """Add the check ``name``: passed with ``ok_detail`` when ``problems`` is empty, else failed with them."""
        return self.add(name, "fail" if problems else "pass", "; ".join(problems) or ok_detail)

    def archive(self, path: Path, what: str, read, ok_detail) -> tuple:
        """Add the check ``archive``: ``path`` opens as a zip archive within the limits (``what`` names it in the
        message, "an FMU"), and ``read(zipfile)`` reads what the other checks need from it.

        Returns
        -------
        tuple
            ``(passed, what read returned)``; ``ok_detail(that)`` gives the detail of a pass.
        """
        try:
            with open_archive(path, what) as z:
                got = read(z)
        except SspError as e:
            return self.record("archive", [str(e)], ""), None
        return self.record("archive", [], ok_detail(got)), got


def failed(checks, strict: bool = False) -> list:
    """The checks that fail (with ``strict``, the warnings too).

    Parameters
    ----------
    checks : list of dict
        As :func:`check_fmu` returns them.
    strict : bool, optional
        Warnings fail too.

    Returns
    -------
    list of dict
        Those checks.
    """
    bad = {"fail", "warn"} if strict else {"fail"}  # (a waived check is neither)
    return [c for c in checks if c.get("status", "pass" if c["pass"] else "fail") in bad]


def _suffix() -> str:
    import fmpy

    return _SUFFIX.get(fmpy.system, ".so")


# --- the model description ------------------------------------------------------------------------------------

def fmpy_description(path):
    """fmpy's ModelDescription of the FMU ``path``, read as :func:`check_fmu` reads it: within the archive limits,
    from a copy without a hostile number of comments (fmpy's own reading of the archive keeps them all).

    Raises
    ------
    SspError
        The FMU has no readable model description (:func:`check_fmu` says why).
    """
    _version, problems, data = read_description(Path(path))
    if data is None or problems:
        raise SspError(f"{path}: {'; '.join(problems)}")
    return read_fmpy(data)


def _fmpy_check(data: bytes, options: ValidateOptions, variables: bool) -> tuple:
    """``(problems, Description or None)``: fmpy's validation and reading of the model description ``data``
    (:func:`~carcosim.fmu.description.fmpy_reading`), in this process when it is small, else in an isolated child
    under ``options``' time and memory limits (its objects, about 20 times the file's size, are never made in the
    validator's own process: :mod:`~carcosim.fmu.description`)."""
    if len(data) <= IN_PROCESS_BYTES:
        got = fmpy_reading(lambda _text: None, data, variables)
    else:
        got, why = read_isolated(fmpy_reading, data, variables, what="reading it", timeout=options.timeout,
                                 memory_mib=options.memory_mib)
        if not isinstance(got, dict):
            return [f"{why or 'fmpy gave no answer'}: a model description of {len(data) >> 20} MiB"], None
    problems = [str(p) for p in got.get("problems") or []]
    if problems or not isinstance(got.get("description"), dict):
        return problems or ["fmpy's reading gave no description"], None
    return [], Description.from_json(data, got["description"])


# --- binaries ---------------------------------------------------------------------------------------------------

def _platforms(names) -> list:
    """The platform folders under ``binaries/`` that hold a file, and ``sources`` when there are C sources."""
    found = sorted({PurePosixPath(n).parts[1] for n in names
                    if n.startswith("binaries/") and len(PurePosixPath(n).parts) > 2 and not n.endswith("/")})
    if any(n.startswith("sources/") and n.endswith(".c") for n in names):
        found.append("sources")
    return found


def _compile(marker, unzipdir: str) -> dict:
    """In the isolated child: fmpy's build of a source FMU for this platform (its output goes to the log)."""
    from fmpy.build import build_platform_binary  # lazy: only when asked

    marker("compiling the FMU's sources (fmpy.build, cmake)")
    build = Path(unzipdir).with_name(Path(unzipdir).name + "-cmake")
    build.mkdir(mode=0o700)
    build_platform_binary(unzipdir, build)
    return {"status": "pass"}


# --- the checks ---------------------------------------------------------------------------------------------------

def check_fmu(path, options: ValidateOptions | None = None) -> Checks:
    """Every check of an FMU, passed or not (see the module's documentation for what each one means).

    In order, a failed one stopping those that need it: ``archive``, ``model description`` (well-formed, an
    FMI version, ModelStructure pointing at variables), ``fmpy validation``, ``interfaces``, ``binary`` (for this
    platform, per interface), then ``smoke run (co-simulation)`` and ``smoke run (model exchange)`` for the
    interfaces it has, or a skip for scheduled execution and FMI 1.0.

    Parameters
    ----------
    path : path
        The .fmu.
    options : ValidateOptions, optional
        Smoke run or not, its time and memory limits, compiling source FMUs (default: smoke run, 60 s, 2 GiB).

    Returns
    -------
    Checks
        ``{check, status, pass, detail[, log]}`` in order.
    """
    options = options or ValidateOptions()
    path = Path(path)
    out = Checks()
    opened, names = out.archive(path, "an FMU", lambda z: z.namelist(),
                                 lambda names: f"zip archive, {len(names)} members within the limits")
    if not opened:
        return out
    version, problems, data = read_description(path)
    if not out.record("model description", problems, f"FMI {version}, well-formed, ModelStructure points at "
                                                      "declared variables"):
        return out
    assert data is not None  # (read, or a problem said)
    cross = _crosscheck_of(path, options)
    fmpy_problems, md = _fmpy_check(data, options, variables=cross is not None or options.write_reference)
    if not out.record("fmpy validation", fmpy_problems, "schema, variable names, ModelStructure, start values and "
                                                        "units valid"):
        return out
    assert md is not None  # (read, or a problem said)
    interfaces = md.interfaces
    id_problems = [f"{label}: {p}" for _key, label, mid in interfaces if (p := identifier_problem(mid))]
    if not interfaces:
        id_problems.append("the model description declares no interface (CoSimulation, ModelExchange or "
                           "ScheduledExecution)")
    listed = ", ".join(f"{label} ({mid})" for _k, label, mid in interfaces)
    if not out.record("interfaces", id_problems, listed):
        return out
    if version == "1.0":
        out.add("smoke run", "skip", "FMI 1.0: static checks only (fmpy's validation above); no smoke run")
        return out
    folder, suffix = platform_folder(version), _suffix()
    present = set(names)
    missing = [(label, mid) for _key, label, mid in interfaces if f"binaries/{folder}/{mid}{suffix}" not in present]
    runnable = [(key, label, mid) for key, label, mid in interfaces if key != "scheduledExecution"]
    has = _platforms(names)
    compile_now = bool(missing) and options.compile_sources and "sources" in has and options.smoke
    if missing and not compile_now:
        where = ", ".join(has) if has else "no binaries and no sources"
        text = "; ".join(f"{label}: no binaries/{folder}/{mid}{suffix} (the binary for this platform)"
                         for label, mid in missing)
        hint = (" It carries C sources: '--compile' builds a binary for this platform from them (fmpy's build, "
                "cmake)." if "sources" in has else "")
        status = "warn" if not options.smoke else "fail"
        out.add("binary", status, f"{text}; the FMU has: {where}.{hint}"
                + (" Static checks only, so nothing needs to run here." if status == "warn" else ""))
        if status == "fail" or not options.smoke:
            return out
    elif not compile_now:
        out.add("binary", "pass", ", ".join(sorted({f"binaries/{folder}/{mid}{suffix}" for _k, _l, mid in interfaces})))
    for key, _label, _mid in interfaces:
        if key == "scheduledExecution":
            out.add("smoke run (scheduled execution)", "skip", "scheduled execution is driven by a scheduler "
                    "carcosim does not have: static checks only")
    if not options.smoke or not runnable:
        if cross is not None or options.write_reference:
            out.add("reference", "skip", "the reference check simulates the FMU: nothing runs here (--no-smoke, or no "
                                         "co-simulation or model-exchange interface)")
        return out
    work = Path(tempfile.mkdtemp(prefix=temp_prefix("validate")))  # private; the FMU and the children's logs
    try:
        unzipdir = work / "fmu"
        unzipdir.mkdir(mode=0o700)
        try:
            extract_archive(path, unzipdir)
        except SspError as e:
            out.add("smoke run", "fail", f"could not extract it: {e}")
            return out
        except OSError as e:  # (a full disk): named without the private folder's path
            out.add("smoke run", "fail", f"could not extract it: {e.strerror or type(e).__name__}")
            return out
        if compile_now:
            outcome = run_isolated(_compile, str(unzipdir), scratch=work, timeout=max(options.timeout, 300.0),
                                   memory_mib=0)
            ok = outcome.ok and all((unzipdir / "binaries" / folder / f"{mid}{suffix}").is_file()
                                    for _l, mid in missing)
            out.add("binary", "pass" if ok else "fail",
                    ("compiled for this platform from its sources (fmpy's build)" if ok
                     else f"compiling its sources failed: {_describe(outcome, 'the build')}"),
                    outcome.log if not ok else None)
            if not ok:
                return out
        exports = _export_jobs(md, version, interfaces, unzipdir, folder, suffix)
        if not any(key == "coSimulation" for key, _l, _m in runnable):  # else looked up in the co-simulation's child
            from .api import missing_exports

            outcome = run_isolated(missing_exports, [(b, lib, names) for b, _k, lib, names in exports], scratch=work,
                                   timeout=options.timeout, memory_mib=options.memory_mib)
            _export_check(out, version, exports, outcome.result if outcome.ok and isinstance(outcome.result, dict)
                          else None, outcome)
        from .smoke import smoke_run

        prepared = Checks()  # what reading the reference files found wrong, said in its place below
        job = (_reference_job(prepared, path, md, work, runnable, cross, options)
               if cross is not None or options.write_reference else None)
        ran_reference = None  # the outcome of the child that ran the reference run too
        for key, label, _mid in runnable:
            if key == "coSimulation":  # the smoke run, the state and misuse checks, the reference run: one child
                ran_reference = _co_simulation_checks(out, md, str(unzipdir), work, options,
                                                      job if job and job["interface"] == key else None,
                                                      version, exports)
                continue
            outcome = run_isolated(smoke_run, str(unzipdir), md, key, scratch=work, timeout=options.timeout,
                                   memory_mib=options.memory_mib, imports=FMPY_IMPORTS)
            if outcome.ok and isinstance(outcome.result, dict):
                status, detail = outcome.result.get("status", "fail"), outcome.result.get("detail", "")
            else:
                status, detail = "fail", _describe(outcome, "the smoke run")
            out.add(f"smoke run ({label})", status, detail, outcome.log)
        if cross is not None or options.write_reference:
            if any(c["status"] == "fail" for c in out):
                out.add("reference", "skip", "not simulated against a reference: a check above failed")
            elif job is None:  # a file was wrong
                out.extend(prepared)
            else:
                _reference_checks(out, path, md, str(unzipdir), work, job, options, ran_reference)
    finally:
        with HeldInterrupt():  # a signal delivered inside rmtree would leave the folder half removed
            shutil.rmtree(work, ignore_errors=True)
    return out


def _co_simulation_checks(out: Checks, md, unzipdir: str, work: Path, options: ValidateOptions,
                          job: dict | None = None, version: str = "2.0", exports=()) -> Outcome | None:
    """The checks ``smoke run (co-simulation)``, then (unless it failed) ``FMU state``
    (:func:`~carcosim.fmu.smoke.state_run`), ``calls out of their state`` (each answered with an error; one
    answered OK is a warning: the standard's state machine allows no such call, and an importer relies on the
    error) and ``instantiate and free`` (the process does not grow with the instances), from one isolated child
    (:func:`~carcosim.fmu.api.deep_run`): a crash or a hang fails the check it came in, named with the call; the
    checks after it are not made. With ``job`` (:func:`_reference_job`), the child also makes the reference run, last:
    its outcome is returned for :func:`_reference_checks` (None without a job)."""
    from .api import CYCLES, LEAK_PER_CYCLE, deep_run

    results = work / "deep.jsonl"
    results.unlink(missing_ok=True)
    reference = None
    if job is not None:
        job["results"].unlink(missing_ok=True)
        reference = (job["options"], job["known"], job["inputs"], str(job["results"]))
    lookups = [(b, lib, names) for b, _k, lib, names in exports]
    outcome = run_isolated(deep_run, unzipdir, md, str(results), reference, lookups, scratch=work,
                           timeout=options.timeout, memory_mib=options.memory_mib, imports=FMPY_IMPORTS)
    got: dict = {}
    try:
        for line in results.read_text(encoding="utf-8").splitlines()[:4]:
            entry = json.loads(line)
            if isinstance(entry, dict):
                got.update({k: v for k, v in entry.items() if k in ("exports", "smoke", "state", "misuse")
                            and isinstance(v, dict)})
    except (OSError, ValueError, UnicodeDecodeError):
        pass
    if exports:
        _export_check(out, version, list(exports), got.get("exports"), outcome)
    failed = None if outcome.ok else _describe(outcome, "the smoke run")
    smoke = got.get("smoke")
    if smoke is None:
        out.add("smoke run (co-simulation)", "fail", failed or "the smoke run gave no answer", outcome.log)
        return None
    out.add("smoke run (co-simulation)", str(smoke.get("status", "fail")), str(smoke.get("detail", "")),
            outcome.log)
    if smoke.get("status") == "fail":
        return None
    failed = None if outcome.ok else _describe(outcome, "the check")
    state = got.get("state")
    if state is None:
        out.add("FMU state", "fail", failed or "the state check gave no answer", outcome.log)
        return None
    out.add("FMU state", str(state.get("status", "fail")), str(state.get("detail", "")))
    misuse = got.get("misuse")
    if misuse is None:
        out.add("calls out of their state", "fail", failed or "the calls out of their state gave no answer",
                outcome.log)
        return None
    accepted = [str(a) for a in misuse.get("accepted") or []]
    if accepted:
        out.add("calls out of their state", "warn", "answered OK where the state machine allows no such call: "
                + "; ".join(accepted) + " (an importer that relies on the error status computes on)")
    else:
        out.add("calls out of their state", "pass", f"each of {misuse.get('answered', 0)} answered with an error "
                "status: a step before initialization and after termination, a value reference no variable has")
    growth = int(misuse.get("growth") or 0)
    cycles = int(misuse.get("cycles") or CYCLES)
    leaks = growth > LEAK_PER_CYCLE * cycles
    out.add("instantiate and free", "fail" if leaks else "pass",
            f"{cycles} instantiate/free cycles grew the process by {growth >> 10} KiB"
            + (f", more than {LEAK_PER_CYCLE >> 10} KiB an instance: each leaves memory behind" if leaks else ""))
    _host_check(out, outcome)
    return outcome if job is not None else None


def _host_check(out, outcome: Outcome) -> None:
    """Whether the FMU left its host process alone through every call of the isolated child: the file descriptors
    it did not open, and no signal sent to its parent (which, in the child, is the warden that notes it)."""
    problems = []
    if outcome.lost_descriptor_in:
        problems.append(f"it closed or replaced a file descriptor it never opened (the validator's answer pipe) in "
                        f"{outcome.lost_descriptor_in}: in a host process it would take the host's own files")
    if outcome.signalled:
        problems.append("it sent its host process " + "; ".join(outcome.signalled) + ": a host would have been "
                        "stopped by it")
    if problems:
        out.add("host process", "fail", "; ".join(problems) + "; the checks before it stand")
    else:
        out.add("host process", "pass", "every file descriptor the FMU did not open was still the host's after each "
                "of its calls, and it sent its host no signal")


def _export_jobs(md, version: str, interfaces, unzipdir: Path, folder: str, suffix: str) -> list:
    """``[(binary, the interfaces it serves, its library's path, the functions it must export)]``, one per
    modelIdentifier (:mod:`~carcosim.fmu.api`)."""
    from .api import required_functions

    major = 3 if version.startswith("3") else 2
    served: dict[str, set] = {}  # the binary of each modelIdentifier, and the interfaces it serves
    for key, _label, mid in interfaces:
        served.setdefault(mid, set()).add(key)
    return [(f"{mid}{suffix}", keys, str(unzipdir / "binaries" / folder / f"{mid}{suffix}"),
             required_functions(major, keys)) for mid, keys in served.items()]


def _export_check(out: Checks, version: str, jobs: list, missing: dict | None, outcome: Outcome | None) -> None:
    """The check ``exports`` from the lookups' answer ``missing`` (``{library: [functions]}``; None: the child
    gave none, ``outcome`` says why)."""
    major = 3 if version.startswith("3") else 2
    problems = []
    for binary, keys, _lib, _names in jobs:
        if missing is None or not isinstance(missing.get(binary), list):
            problems.append(f"{binary}: {_describe(outcome, 'loading it') if outcome else 'no answer'}")
            continue
        gone = [str(n) for n in missing[binary]]
        if gone:
            what = " and ".join(k for k in ("modelExchange", "coSimulation", "scheduledExecution") if k in keys)
            problems.append(f"{binary} does not export {', '.join(gone[:10])}"
                            f"{f' and {len(gone) - 10} more' if len(gone) > 10 else ''}, which FMI {major}.0 "
                            f"requires of a binary that serves {what} (every function, also where a capability "
                            "flag says it is not supported: it returns an error then)")
    counted = sum(len(names) for *_rest, names in jobs)
    out.record("exports", problems, f"every function of the FMI {major}.0 API for the interfaces declared ({counted})")


def _crosscheck_of(path: Path, options: ValidateOptions) -> CrossCheck | None:
    """The reference check of the FMU ``path``: the files given, else (``find_references``) those beside it, else
    None; the files given replace those found one by one."""
    from dataclasses import replace

    from .crosscheck import crosscheck_files

    given = options.crosscheck
    found = crosscheck_files(path) if options.find_references else {}
    if options.write_reference:  # the reference is what gets written; the inputs and options beside it are used
        found.pop("reference", None)
    elif given is None and "reference" not in found:
        return None
    cross = given or CrossCheck()
    cross = replace(cross, reference=cross.reference or found.get("reference"),
                    inputs=cross.inputs or found.get("inputs"), opt=cross.opt or found.get("opt"))
    return cross if cross.reference is not None or options.write_reference else None


MAX_REFERENCE_ROWS = 10_000_000  # results the reference run may make (StopTime - StartTime) / StepSize + 1


def _run_options(md, times, cross: CrossCheck) -> dict:
    """StartTime, StopTime, StepSize, RelTol of the reference run: the command line's, else the .opt file's, else
    the DefaultExperiment's, else the reference's span and its smallest step (to 12 digits; 1e-3 s without a
    reference), RelTol 1e-6."""
    from .crosscheck import CrossCheckError, read_opt

    de = md.experiment
    steps = np.diff(times) if times is not None and len(times) > 1 else np.array([])
    steps = steps[steps > 0]

    def declared(name):
        try:
            value = float(de[name]) if de.get(name) is not None else None
        except (TypeError, ValueError):
            return None
        return value if value is not None and math.isfinite(value) else None

    start, stop = declared("startTime"), declared("stopTime")
    opts = {"StartTime": start if start is not None else (float(times[0]) if times is not None else 0.0),
            "StopTime": stop if stop is not None else (float(times[-1]) if times is not None else 1.0),
            # (the reference's smallest step, to 12 digits: its times are sums of a step, 0.30000000000000004)
            "StepSize": declared("stepSize") or (float(f"{np.min(steps):.12g}") if len(steps) else 1e-3),
            "RelTol": declared("tolerance") or 1e-6}
    if cross.opt is not None:
        opts.update(read_opt(cross.opt))
    opts.update(cross.given)
    if opts["StopTime"] <= opts["StartTime"] or opts["StepSize"] <= 0:
        raise CrossCheckError(f"the reference run from {opts['StartTime']!r} to {opts['StopTime']!r} s at a step of "
                              f"{opts['StepSize']!r} s is empty")
    if (opts["StopTime"] - opts["StartTime"]) / opts["StepSize"] + 1 > MAX_REFERENCE_ROWS:
        raise CrossCheckError(f"the reference run from {opts['StartTime']!r} to {opts['StopTime']!r} s at "
                              f"{opts['StepSize']!r} s makes more than {MAX_REFERENCE_ROWS} rows")
    return opts


def _reference_job(out: Checks, path: Path, md, work: Path, runnable, cross, options) -> dict | None:
    """What the reference run needs, read and checked in this process: ``{"interface", "options", "names",
    "known", "inputs", "results", "cross", "ref", "times", "text"}``; None (and a failed check said) when a file is
    wrong."""
    from .crosscheck import CrossCheckError, read_table

    variables = {v.name: v for v in md.variables}
    text: list[str] = []  # the reference's columns of text (String, Binary): not compared
    interface = "coSimulation" if any(k == "coSimulation" for k, _l, _m in runnable) else "modelExchange"
    try:
        if options.write_reference:
            target = path.with_name(f"{path.stem}_ref.csv")
            if target.exists():
                raise CrossCheckError(f"{target.name} exists beside the FMU: remove it to write a new reference")
            names = [v.name for v in md.variables if v.causality == "output" and not v.shaped
                     and v.type in ("Real", "Float64", "Float32", "Integer", "Int32", "Boolean")]
            times, ref = None, None
        else:
            names, ref, text = read_table(cross.reference, "the reference")
            times = ref[:, 0]
            numeric = [n for n in text if n in variables and variables[n].type not in ("String", "Binary")]
            if numeric:
                raise CrossCheckError(f"the reference {cross.reference.name}: {', '.join(numeric[:5])} "
                                      f"({variables[numeric[0]].type}) holds text, not numbers")
            if not names:
                raise CrossCheckError(f"the reference {cross.reference.name} has no column of numbers to compare")
        cross = cross or CrossCheck()
        opts = _run_options(md, times, cross)
        inputs = None
        if cross.inputs is not None:
            in_names, in_data, in_text = read_table(cross.inputs, "the inputs")
            if in_text:
                raise CrossCheckError(f"the inputs {cross.inputs.name}: {', '.join(in_text[:5])} holds text; "
                                      "inputs are numbers (and true/false)")
            not_inputs = [n for n in in_names if getattr(variables.get(n), "causality", None) != "input"]
            if not_inputs:
                raise CrossCheckError(f"the inputs {cross.inputs.name} name {', '.join(not_inputs[:5])}, which "
                                      "are no inputs of the FMU")
            inputs = np.zeros(len(in_data), dtype=[("time", float)] + [(n, float) for n in in_names])
            for k, column in enumerate(["time", *in_names]):  # fmpy's Input takes a structured array
                inputs[column] = in_data[:, k]
    except CrossCheckError as e:
        out.add("write reference" if options.write_reference else "reference", "fail", str(e))
        return None
    return {"interface": interface, "options": opts, "names": names, "known": [n for n in names if n in variables],
            "inputs": inputs, "results": work / "reference-run.npy", "cross": cross, "ref": ref, "times": times,
            "text": text}


def _reference_checks(out: Checks, path: Path, md, unzipdir: str, work: Path, job: dict, options,
                      outcome: Outcome | None = None) -> None:
    """The checks ``reference`` (the files and the run) and ``reference VARIABLE`` (one per variable the reference
    names, inside the tolerance tube), or ``write reference``, of the reference run of ``job`` (:func:`_reference_job`):
    its ``outcome`` when the co-simulation child ran it (:func:`_co_simulation_checks`), else run here in a child
    of its own."""
    from .crosscheck import compare_signal, simulate, write_reference

    variables = {v.name: v for v in md.variables}
    interface, opts, names, known = job["interface"], job["options"], job["names"], job["known"]
    cross, ref, times, text, results = job["cross"], job["ref"], job["times"], job["text"], job["results"]
    unknown = [n for n in names if n not in variables]
    if outcome is None:
        outcome = run_isolated(simulate, unzipdir, md, interface, opts, known, job["inputs"], str(results),
                               scratch=work, timeout=options.timeout, memory_mib=options.memory_mib,
                               imports=FMPY_IMPORTS)
    table = None
    if results.is_file():
        try:
            table = np.load(results, allow_pickle=False)
        except (OSError, ValueError) as e:
            outcome.error = f"its results could not be read: {e}"
    if table is None or table.ndim != 2 or table.shape[1] != len(known) + 1:
        out.add("write reference" if options.write_reference else "reference", "fail",
                _describe(outcome, "the reference run") if table is None else "the reference run's results have "
                "another shape than asked", outcome.log)
        return
    how = (f"{'co-simulation' if interface == 'coSimulation' else 'model exchange'} from t = "
           f"{opts['StartTime']!r} to {opts['StopTime']!r} s, step {opts['StepSize']!r} s"
           + (f", inputs from {cross.inputs.name}" if cross.inputs is not None else ""))
    if options.write_reference:
        target = path.with_name(f"{path.stem}_ref.csv")
        write_reference(target, known, table)
        opt = path.with_name(f"{path.stem}_ref.opt")
        if not opt.exists():
            opt.write_text("".join(f"{k}, {opts[k]!r}\n" for k in ("StartTime", "StopTime", "StepSize", "RelTol")))
        out.add("write reference", "pass", f"wrote {target.name} ({len(table)} rows of {len(known)} outputs; "
                                          f"{how}) and {opt.name}")
        return
    out.add("reference", "fail" if unknown else "pass",
            (f"the reference {cross.reference.name} names {', '.join(unknown[:10])}, which the FMU has no variable "
             "of; " if unknown else "") + f"{len(known)} variable(s) compared with {cross.reference.name}: {how}; "
            f"tolerance {cross.atol:g} + {cross.rtol:g} x the signal's largest magnitude"
            + (f"; not compared (text): {', '.join(text[:10])}" if text else ""), outcome.log)
    assert ref is not None and times is not None  # read above when not writing
    for i, name in enumerate(known):
        y_ref = ref[:, 1 + names.index(name)]
        scale = float(np.max(np.abs(y_ref))) if len(y_ref) else 0.0
        found = compare_signal(table[:, 0], table[:, 1 + i], times, y_ref, cross.atol, cross.rtol, scale=scale)
        skipped = f"; {found.skipped} point(s) beside events not compared" if found.skipped else ""
        if found.passed:
            out.add(f"reference {name}", "pass", f"inside the tube at {found.points} reference times (largest "
                                                 f"deviation {found.max_deviation:.3g}){skipped}")
            continue
        if found.points == 0:
            detail = "no reference time lies inside the run"
        else:
            detail = (f"leaves the tube at t = {found.first_outside!r} s by {found.deviation_there:.3g} (tolerance "
                      f"{found.tolerance_there:.3g}); the largest deviation {found.max_deviation:.3g} over "
                      f"{found.points} reference times{skipped}")
        out.add(f"reference {name}", "fail", detail)
        if cross.plot_dir is not None:
            _plot_failure(cross.plot_dir, path.stem, name, table[:, 0], table[:, 1 + i], times, y_ref,
                          cross.atol + cross.rtol * scale, found)


def _plot_failure(folder: Path, stem: str, name: str, t, y, t_ref, y_ref, tol: float, found) -> None:
    """``folder/STEM.NAME.png``: the reference with its tube, the FMU's signal, where it first leaves the tube."""
    from ..interrupts import pyplot
    from ..io.atomic import save_figure

    plt = pyplot()
    folder.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(8, 4.5), layout="constrained")
    ax.fill_between(t_ref, y_ref - tol, y_ref + tol, color="C0", alpha=0.25, lw=0, label=f"tube (+/- {tol:.3g})")
    ax.plot(t_ref, y_ref, color="C0", lw=1.0, label="reference")
    ax.plot(t, y, color="C3", lw=1.0, ls="--", label="FMU")
    if found.first_outside is not None:
        ax.axvline(found.first_outside, color="k", lw=0.8, ls=":",
                   label=f"first outside, t = {found.first_outside:.6g} s")
    ax.set(xlabel="time [s]", ylabel=name, title=f"{stem}: {name} against its reference")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    safe = "".join(ch if ch.isalnum() or ch in "._-" else "_" for ch in name)[:100]
    save_figure(fig, folder / f"{stem}.{safe}.png", dpi=120)
    plt.close(fig)


def _describe(outcome: Outcome, what: str) -> str:
    """Why an isolated run did not return: the crash, the hang or the exception, and the call it was in."""
    where = f" in {outcome.call}" if outcome.call else ""
    if outcome.hung:
        return f"{what} did not finish within its time limit ({outcome.wall_time:.1f} s): hung{where}"
    limit = outcome.memory_limit
    near_limit = limit and outcome.peak_rss >= 0.8 * limit
    if outcome.signal:
        memory = (f"; its memory peaked at {outcome.peak_rss >> 20} MiB against a limit of {limit >> 20} MiB beyond "
                  "what it started with: memory exhaustion" if near_limit else "")
        return f"the FMU crashed the process ({outcome.signal}){where}{memory}"
    if outcome.error == "MemoryError":
        return f"memory exhausted{where} (limit: {limit >> 20} MiB beyond the validator's own)"
    return f"{what} failed{where}: {outcome.error}"


def validate_fmu(path, smoke: bool = True) -> list:
    """Problems found in an FMU by :func:`check_fmu`, one line each (empty: none).

    Parameters
    ----------
    path : path
        The .fmu file.
    smoke : bool, optional
        Also run it (isolated).

    Returns
    -------
    list of str
        One line per failed check; empty when none failed.
    """
    path = Path(path)
    if not path.is_file():
        return [f"{path}: no such file"]
    return [f"{path.name}: {c['check']}: {c['detail']}" for c in failed(check_fmu(path, ValidateOptions(smoke)))]

