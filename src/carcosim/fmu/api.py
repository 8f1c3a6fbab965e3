"""The functions an FMU's binary must export for the interfaces its model description declares, and the check of
them (in the validator's isolated child: loading a library runs its code).

FMI 2.0 (section 2.1, "FMI Application Programming Interface"; 3.2 model exchange, 4.2 co-simulation): the common
functions and those of each interface declared, every one exported even where a capability flag says the FMU does
not support what it does (it returns fmi2Error then); an FMU that offers only co-simulation need not export the
model-exchange functions, and the other way round. FMI 3.0 (section 2.3, "Application Programming Interface"): the
common functions (less the instantiate functions of the interfaces not declared) and each declared interface's
own (3.2 model exchange, 4.2 co-simulation, 5.2 scheduled execution). The lists are the standards' headers, in their
order (``tests/test_crosscheck.py`` holds them to fmpy's copies of the headers).
"""

from __future__ import annotations

__all__ = ["FUNCTIONS", "required_functions", "missing_exports", "misuse_run", "deep_run", "CYCLES",
           "LEAK_PER_CYCLE"]

_FMI2_COMMON = (
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate", "fmi2FreeInstance",
    "fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate",
    "fmi2Reset", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal",
    "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate",
    "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative")
_FMI2_ME = (
    "fmi2EnterEventMode", "fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode", "fmi2CompletedIntegratorStep",
    "fmi2SetTime", "fmi2SetContinuousStates", "fmi2GetDerivatives", "fmi2GetEventIndicators",
    "fmi2GetContinuousStates", "fmi2GetNominalsOfContinuousStates")
_FMI2_CS = (
    "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives", "fmi2DoStep", "fmi2CancelStep", "fmi2GetStatus",
    "fmi2GetRealStatus", "fmi2GetIntegerStatus", "fmi2GetBooleanStatus", "fmi2GetStringStatus")
_FMI3_TYPES = ("Float32", "Float64", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64",
               "Boolean", "String", "Binary", "Clock")
_FMI3_INSTANTIATE = {"modelExchange": "fmi3InstantiateModelExchange", "coSimulation": "fmi3InstantiateCoSimulation",
                     "scheduledExecution": "fmi3InstantiateScheduledExecution"}
_FMI3_COMMON = (
    "fmi3GetVersion", "fmi3SetDebugLogging", *_FMI3_INSTANTIATE.values(), "fmi3FreeInstance",
    "fmi3EnterInitializationMode", "fmi3ExitInitializationMode", "fmi3EnterEventMode", "fmi3Terminate", "fmi3Reset",
    *(f"fmi3Get{t}" for t in _FMI3_TYPES), *(f"fmi3Set{t}" for t in _FMI3_TYPES),
    "fmi3GetNumberOfVariableDependencies", "fmi3GetVariableDependencies", "fmi3GetFMUState", "fmi3SetFMUState",
    "fmi3FreeFMUState", "fmi3SerializedFMUStateSize", "fmi3SerializeFMUState", "fmi3DeserializeFMUState",
    "fmi3GetDirectionalDerivative", "fmi3GetAdjointDerivative", "fmi3EnterConfigurationMode",
    "fmi3ExitConfigurationMode", "fmi3GetIntervalDecimal", "fmi3GetIntervalFraction", "fmi3GetShiftDecimal",
    "fmi3GetShiftFraction", "fmi3SetIntervalDecimal", "fmi3SetIntervalFraction", "fmi3SetShiftDecimal",
    "fmi3SetShiftFraction", "fmi3EvaluateDiscreteStates", "fmi3UpdateDiscreteStates")
_FMI3_ME = (
    "fmi3EnterContinuousTimeMode", "fmi3CompletedIntegratorStep", "fmi3SetTime", "fmi3SetContinuousStates",
    "fmi3GetContinuousStateDerivatives", "fmi3GetEventIndicators", "fmi3GetContinuousStates",
    "fmi3GetNominalsOfContinuousStates", "fmi3GetNumberOfEventIndicators", "fmi3GetNumberOfContinuousStates")
_FMI3_CS = ("fmi3EnterStepMode", "fmi3GetOutputDerivatives", "fmi3DoStep")
_FMI3_SE = ("fmi3ActivateModelPartition",)

# {FMI major version: {"common" | interface: (function, ...)}}, the header's order
FUNCTIONS = {2: {"common": _FMI2_COMMON, "modelExchange": _FMI2_ME, "coSimulation": _FMI2_CS},
             3: {"common": _FMI3_COMMON, "modelExchange": _FMI3_ME, "coSimulation": _FMI3_CS,
                 "scheduledExecution": _FMI3_SE}}


def required_functions(version: int, interfaces) -> list:
    """The functions a binary that serves ``interfaces`` must export, in the header's order.

    Parameters
    ----------
    version : int
        2 or 3.
    interfaces : iterable of str
        ``coSimulation``, ``modelExchange``, ``scheduledExecution`` (the model description's keys).

    Returns
    -------
    list of str
        The function names.
    """
    table = FUNCTIONS[version]
    interfaces = set(interfaces)
    common = [f for f in table["common"] if version == 2 or f not in _FMI3_INSTANTIATE.values()
              or any(_FMI3_INSTANTIATE[i] == f for i in interfaces)]
    return common + [f for i in ("modelExchange", "coSimulation", "scheduledExecution") if i in interfaces
                     for f in table.get(i, ())]


def missing_exports(marker, lookups: list) -> dict:
    """In the isolated child: load each library and say which of its functions it does not export.

    Parameters
    ----------
    marker : callable
        Announces each load (a crash in a library's constructors is reported with it).
    lookups : list
        ``[(binary name, library path, [functions])]``.

    Returns
    -------
    dict
        ``{binary name: [missing functions]}``.
    """
    import ctypes

    out = {}
    for binary, library, names in lookups:
        marker(f"loading {binary} to look up its {len(names)} functions")
        lib = ctypes.CDLL(library)
        out[binary] = [n for n in names if not hasattr(lib, n)]
    return out


CYCLES = 200  # instantiate/free cycles measured (after WARM_UP ones)
WARM_UP = 20
LEAK_PER_CYCLE = 64 << 10  # bytes of resident memory an instance may leave behind, on average, before it is a finding


def _rss() -> int:
    """This process's resident memory in bytes (Linux /proc; 0 elsewhere: nothing measured)."""
    import os

    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


def misuse_run(marker, unzipdir: str, md) -> dict:
    """In the isolated child: what a co-simulation FMU answers to calls out of their state and to an illegal value
    reference, and whether instantiating and freeing it again and again grows the process.

    Each misuse runs on an instance of its own: fmi2DoStep (fmi3DoStep) before initialization, fmi2GetReal
    (fmi3GetFloat64) of a value reference no variable has, fmi2DoStep after fmi2Terminate. The standard's state
    machine does not allow them: an error status is the answer (a crash or a hang is the caller's finding, named
    by the marker). Then :data:`WARM_UP` and :data:`CYCLES` instantiate/free cycles, the resident memory measured
    around the latter.

    Parameters
    ----------
    marker : callable
        Announces each FMI call.
    unzipdir : str
        The extracted FMU.
    md : fmpy.model_description.ModelDescription
        Its model description.

    Returns
    -------
    dict
        ``{"accepted": [misuses answered with OK], "answered": n, "growth": bytes over CYCLES, "cycles": n}``.
    """
    from fmpy.fmi1 import FMICallException

    from .smoke import _instance, experiment, initialize

    fmi3 = md.fmiVersion.startswith("3")
    prefix = "fmi3" if fmi3 else "fmi2"
    start, _stop, step, _n, _capped = experiment(md)
    bad_vr = max([v.valueReference for v in md.modelVariables] or [0]) + 1000

    def begin(fmu):
        initialize(fmu, prefix, start, marker)

    def do_step(fmu):
        fmu.doStep(currentCommunicationPoint=start, communicationStepSize=step)

    def get_bad(fmu):
        (fmu.getFloat64 if fmi3 else fmu.getReal)([bad_vr])

    misuses = [(f"{prefix}DoStep before initialization", lambda f: None, do_step),
               (f"{prefix}{'GetFloat64' if fmi3 else 'GetReal'} of the value reference {bad_vr}, which no variable "
                "has", begin, get_bad),
               (f"{prefix}DoStep after {prefix}Terminate", lambda f: (begin(f), f.terminate()), do_step)]
    accepted = []
    for what, prepare, call in misuses:
        fmu, _prefix = _instance(md, unzipdir, marker)
        marker(f"{prefix}Instantiate, for: {what}")
        fmu.instantiate()
        try:
            prepare(fmu)
            marker(what)
            try:
                call(fmu)
                accepted.append(what)
            except FMICallException:
                pass  # the error status the standard asks for
        finally:
            marker(f"{prefix}FreeInstance after: {what}")
            fmu.freeInstance()
    fmu, _prefix = _instance(md, unzipdir, marker)
    free = getattr(fmu, f"{prefix}FreeInstance")  # (fmpy's freeInstance also unloads the library)
    for _ in range(WARM_UP):
        marker(f"{prefix}Instantiate and {prefix}FreeInstance, warming up")
        fmu.instantiate()
        free(fmu.component)
    before = _rss()
    for i in range(CYCLES):
        marker(f"{prefix}Instantiate and {prefix}FreeInstance, cycle {i + 1} of {CYCLES}")
        fmu.instantiate()
        free(fmu.component)
    return {"accepted": accepted, "answered": len(misuses), "growth": max(0, _rss() - before) if before else 0,
            "cycles": CYCLES}


def deep_run(marker, unzipdir: str, md, results: str, reference=None, exports=()) -> dict:
    """In the isolated child, one after another: the co-simulation smoke run (:func:`~carcosim.fmu.smoke.smoke_run`),
    and after a smoke run that did not fail, the FMU state check (:func:`~carcosim.fmu.smoke.state_run`), the calls
    out of their state and the instantiate/free cycles (:func:`misuse_run`). Each result is appended to
    ``results`` (a JSON line) as soon as it is known, so that a crash in a later one leaves the earlier answers to
    the parent; one child for all of them (a pythonfmu FMU's interpreter costs about 0.3 s a start). With
    ``reference`` (``(options, names, inputs, out)`` of :func:`~carcosim.fmu.crosscheck.simulate`), the reference
    run comes last; with ``exports`` (:func:`missing_exports`' lookups), the lookups come first.

    Parameters
    ----------
    marker : callable
        Announces each FMI call.
    unzipdir : str
        The extracted FMU.
    md : fmpy.model_description.ModelDescription or Description
        Its model description (a :class:`~carcosim.fmu.description.Description` is read here).
    results : str
        The file of the results (the caller's private folder).
    reference : tuple, optional
        The reference run's arguments.
    exports : list, optional
        The binaries' functions to look up.

    Returns
    -------
    dict
        ``{"exports": ..., "smoke": ..., "state": ..., "misuse": ..., "reference": ...}``, those that ran.
    """
    import json

    from .crosscheck import simulate
    from .description import loaded
    from .smoke import smoke_run, state_run

    md = loaded(md, marker)
    out = {}
    phases = [("exports", lambda: missing_exports(marker, list(exports)))] if exports else []
    phases += [("smoke", lambda: smoke_run(marker, unzipdir, md, "coSimulation")),
              ("state", lambda: state_run(marker, unzipdir, md)), ("misuse", lambda: misuse_run(marker, unzipdir, md))]
    if reference is not None:
        phases.append(("reference", lambda: simulate(marker, unzipdir, md, "coSimulation", *reference)))
    for key, run in phases:
        out[key] = run()
        with open(results, "a", encoding="utf-8") as f:
            f.write(json.dumps({key: out[key]}) + "\n")
        if key == "smoke" and out[key].get("status") == "fail":
            break
    return out
