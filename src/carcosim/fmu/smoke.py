"""The smoke run of one FMU by itself, by FMI version and interface; meant for the child of
:func:`~carcosim.fmu.isolation.run_isolated`, which survives whatever the FMU does.

- Co-simulation (FMI 2.0 and 3.0): instantiate, initialize and step over the DefaultExperiment (from its start to
  its stop with its step size; 1 s and 1 ms where it gives none; at most :data:`MAX_STEPS` steps), reading every
  output before each step with the call of its type (fmi2GetReal, fmi2GetInteger, fmi2GetBoolean, fmi2GetString;
  fmi3GetFloat64, fmi3GetInt32, ... fmi3GetString, fmi3GetBinary), then terminate and free the instance.
- Model exchange: fmpy's own model-exchange simulation (``simulate_fmu``, CVode) over the same span, at most
  :data:`ME_SPAN` seconds.

A non-finite floating-point output is a finding naming the variable, its value reference and the time. An FMI
call that returns fmi2Error/fmi3Error or fatal is a finding naming the call and the time; discard (the FMU asks
to stop) ends the run with a warning. Every call is announced to the parent's marker first, so that a crash or a
hang inside it is reported with its name.
"""

from __future__ import annotations

import math

__all__ = ["smoke_run", "state_run", "MAX_STEPS", "ME_SPAN", "DEFAULT_SPAN", "DEFAULT_STEP", "STATE_STEPS"]

MAX_STEPS = 10_000  # communication steps of a co-simulation smoke run
DEFAULT_SPAN = 1.0  # s, without a DefaultExperiment stopTime
DEFAULT_STEP = 1e-3  # s, without a DefaultExperiment stepSize
ME_SPAN = 1.0  # s at most, of a model-exchange run

_FMI2_GETTERS = {"Real": "getReal", "Integer": "getInteger", "Enumeration": "getInteger",
                 "Boolean": "getBoolean", "String": "getString"}
_FMI3_GETTERS = {t: f"get{t}" for t in ("Float32", "Float64", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32",
                                        "Int64", "UInt64", "Boolean", "String", "Binary")}
_FMI3_GETTERS["Enumeration"] = "getInt64"
_FLOATS = {"Real", "Float32", "Float64"}


def experiment(md) -> tuple:
    """``(start, stop, step, n_steps, capped)`` of a co-simulation smoke run of the model ``md``."""
    de = md.defaultExperiment
    start = _number(getattr(de, "startTime", None), 0.0)
    step = _number(getattr(de, "stepSize", None), DEFAULT_STEP)
    if step <= 0:
        step = DEFAULT_STEP
    stop = _number(getattr(de, "stopTime", None), start + DEFAULT_SPAN)
    if stop <= start:
        stop = start + DEFAULT_SPAN
    n = max(1, round((stop - start) / step))
    return start, stop, step, min(n, MAX_STEPS), n > MAX_STEPS


def _number(text, default: float) -> float:
    try:
        v = float(text) if text is not None else default
    except (TypeError, ValueError):
        return default
    return v if math.isfinite(v) else default


def _outputs(md):
    """Output variables grouped by type: ``{type: [variables]}``; arrays of unknown size left out (their names)."""
    groups: dict = {}
    skipped = []
    for v in md.modelVariables:
        if v.causality != "output" or v.type == "Clock":
            continue
        if v.shape is not None and any(not isinstance(d, int) for d in v.shape):
            skipped.append(v.name)
            continue
        groups.setdefault(v.type, []).append(v)
    return groups, skipped


def _size(v) -> int:
    n = 1
    for d in v.shape or ():
        n *= d
    return n


class _Finding(Exception):
    """A smoke run's finding, with its status ("fail" or "warn")."""

    def __init__(self, status: str, text: str):
        super().__init__(text)
        self.status = status


class _FloatReader:
    """The floating-point outputs of one type, read through the FMI function itself into arrays made once and
    checked by numpy (20 000 outputs took 59 of the 60 s default in per-value Python)."""

    def __init__(self, fmu, prefix: str, typ: str, variables: list):
        import ctypes
        import functools

        import numpy as np

        self.np, self.variables = np, variables
        sizes = [_size(v) for v in variables]
        self.ends = np.cumsum(sizes)
        single = typ == "Float32"
        vrs = (ctypes.c_uint32 * len(variables))(*[v.valueReference for v in variables])
        values = ((ctypes.c_float if single else ctypes.c_double) * sum(sizes))()
        self.array = np.frombuffer(memoryview(values), dtype=np.float32 if single else np.float64)
        if prefix == "fmi3":
            self.call = functools.partial(getattr(fmu, f"fmi3Get{typ}"), fmu.component, vrs, len(variables), values,
                                          sum(sizes))
        else:
            self.call = functools.partial(fmu.fmi2GetReal, fmu.component, vrs, len(variables), values)

    def __call__(self, t) -> None:
        self.call()
        bad = ~self.np.isfinite(self.array)
        if bad.any():
            first = int(self.np.flatnonzero(bad)[0])
            v = self.variables[int(self.np.searchsorted(self.ends, first, side="right"))]
            raise _Finding("fail", f"output {v.name} (valueReference {v.valueReference}) is "
                                   f"{float(self.array[first])!r} at t = {t!r} s: a non-finite value")


class _Reader:
    """The outputs of one other type, through fmpy's getter (every output read; nothing to check)."""

    def __init__(self, fmu, prefix: str, getter: str, variables: list):
        self.fn, self.fmi3 = getattr(fmu, getter), prefix == "fmi3"
        self.vrs = [v.valueReference for v in variables]
        self.n_values = sum(_size(v) for v in variables)

    def __call__(self, t) -> None:
        if self.fmi3:
            self.fn(self.vrs, nValues=self.n_values)
        else:
            self.fn(self.vrs)


def _readers(fmu, groups, getters, prefix) -> list:
    """``[(typ, getter's name, read(t))]``, one per type of output, each reading every output of its type with one
    call; a non-finite float is a :class:`_Finding`."""
    return [(typ, getters[typ], _FloatReader(fmu, prefix, typ, variables) if typ in _FLOATS
             else _Reader(fmu, prefix, getters[typ], variables))
            for typ, variables in groups.items() if typ in getters]


def _read_outputs(readers, t, marker, prefix):
    """Read every output with the getter of its type (:func:`_readers`); a non-finite float is a finding."""
    for typ, getter, read in readers:
        marker(f"{prefix}{getter[0].upper()}{getter[1:]} ({typ}) at t = {t!r} s")
        read(t)


def _call_failed(e, t) -> _Finding:
    """An fmpy FMICallException as a finding: discard is a warning (the FMU asked to stop), the rest a failure."""
    status = getattr(e, "status", None)
    function = getattr(e, "function", "an FMI call")
    label = {2: "discard", 3: "error", 4: "fatal", 5: "pending"}.get(status if isinstance(status, int) else -1,
                                                                     f"status {status}")
    if status == 2:
        return _Finding("warn", f"{function} returned discard at t = {t!r} s (the FMU asked to stop); the run "
                                "ended there")
    return _Finding("fail", f"{function} returned {label} at t = {t!r} s")


def smoke_run(marker, unzipdir: str, md, interface: str) -> dict:
    """The smoke run of the extracted FMU ``unzipdir`` through ``interface``; runs in the isolated child.

    Parameters
    ----------
    marker : callable
        ``marker(text)`` before each FMI call (:class:`~carcosim.fmu.isolation.Marker`).
    unzipdir : str
        The extracted FMU.
    md : fmpy.model_description.ModelDescription or Description
        Its model description (a :class:`~carcosim.fmu.description.Description` is read here).
    interface : str
        ``"coSimulation"`` or ``"modelExchange"``.

    Returns
    -------
    dict
        ``{"status": "pass" | "warn" | "fail", "detail": text}``.
    """
    from .description import loaded

    md = loaded(md, marker)
    try:
        if interface == "modelExchange":
            return _model_exchange(marker, unzipdir, md)
        return _co_simulation(marker, unzipdir, md)
    except _Finding as f:
        return {"status": f.status, "detail": str(f)}


def _instance(md, unzipdir, marker):
    """fmpy's FMU2Slave or FMU3Slave of the co-simulation interface (its library loaded, every function bound)."""
    mid = md.coSimulation.modelIdentifier
    prefix = "fmi3" if md.fmiVersion.startswith("3") else "fmi2"
    marker(f"loading the library and binding its {prefix} functions")
    try:
        if prefix == "fmi3":
            from fmpy.fmi3 import FMU3Slave  # lazy: only in the child

            fmu = FMU3Slave(guid=md.instantiationToken, unzipDirectory=unzipdir, modelIdentifier=mid,
                            instanceName="smoke")
        else:
            from fmpy.fmi2 import FMU2Slave  # lazy: only in the child

            fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=mid, instanceName="smoke")
    except AttributeError as e:  # ctypes: "undefined symbol: fmi2Xxx"
        raise _Finding("fail", f"the binary does not export every function of the {prefix} co-simulation "
                               f"interface, which the standard requires: {e}") from None
    except OSError as e:
        raise _Finding("fail", f"the binary cannot be loaded: {e}") from None
    from .library import guard_pythonfmu_exit

    guard_pythonfmu_exit(fmu.dll)
    return fmu, prefix


def initialize(fmu, prefix: str, start: float, marker) -> None:
    """Set up and initialize an instantiated co-simulation slave (fmpy's FMU2Slave or FMU3Slave), each call
    announced: FMI 2.0's fmi2SetupExperiment and initialization mode, or FMI 3.0's initialization mode."""
    if prefix == "fmi2":
        marker("fmi2SetupExperiment")
        fmu.setupExperiment(startTime=start)
        marker("fmi2EnterInitializationMode")
        fmu.enterInitializationMode()
    else:
        marker("fmi3EnterInitializationMode")
        fmu.enterInitializationMode(startTime=start)
    marker(f"{prefix}ExitInitializationMode")
    fmu.exitInitializationMode()


def _co_simulation(marker, unzipdir, md) -> dict:
    from fmpy.fmi1 import FMICallException  # lazy: only in the child

    fmu, prefix = _instance(md, unzipdir, marker)
    start, stop, step, n, capped = experiment(md)
    groups, skipped = _outputs(md)
    getters = _FMI3_GETTERS if prefix == "fmi3" else _FMI2_GETTERS
    t = start
    steps = 0
    ended = ""
    try:
        marker(f"{prefix}Instantiate" + ("CoSimulation" if prefix == "fmi3" else ""))
        try:
            fmu.instantiate()
        except FMICallException as e:
            raise _call_failed(e, t) from None
        except Exception as e:  # fmpy: "Failed to instantiate FMU" for a NULL instance
            raise _Finding("fail", f"{prefix}Instantiate returned no instance ({e})") from None
        try:
            initialize(fmu, prefix, start, marker)
            readers = _readers(fmu, groups, getters, prefix)
            for k in range(n):
                t = start + k * step
                _read_outputs(readers, t, marker, prefix)
                marker(f"{prefix}DoStep at t = {t!r} s")
                if prefix == "fmi3":
                    terminate = fmu.doStep(currentCommunicationPoint=t, communicationStepSize=step)[1]
                else:
                    fmu.doStep(currentCommunicationPoint=t, communicationStepSize=step)
                    terminate = False
                steps = k + 1
                if terminate:
                    ended = f"; the FMU asked to terminate at t = {start + steps * step!r} s"
                    break
            t = start + steps * step
            if not ended:
                _read_outputs(readers, t, marker, prefix)
            marker(f"{prefix}Terminate")
            fmu.terminate()
        except FMICallException as e:
            raise _call_failed(e, t) from None
    finally:
        marker(f"{prefix}FreeInstance")
        try:
            fmu.freeInstance()
        except Exception:  # noqa: BLE001 - the finding that got here matters more
            pass
    types = ", ".join(f"{len(v)} {typ}" for typ, v in sorted(groups.items())) or "no outputs"
    detail = (f"instantiated, initialized, {steps} step(s) of {step!r} s from t = {start!r} s"
              f"{' (the DefaultExperiment goes further; capped at ' + str(MAX_STEPS) + ')' if capped else ''}"
              f"{ended}; outputs read by type ({types}), every float finite")
    if skipped:
        return {"status": "warn", "detail": f"{detail}; not read (arrays of a size set at run time): "
                                            f"{', '.join(skipped)}"}
    return {"status": "pass", "detail": detail}


def _model_exchange(marker, unzipdir, md) -> dict:
    from fmpy import simulate_fmu  # lazy: only in the child
    from fmpy.fmi1 import FMICallException

    start, stop, _step, _n, _capped = experiment(md)
    stop = min(stop, start + ME_SPAN)
    groups, skipped = _outputs(md)
    names = [v.name for variables in groups.values() for v in variables]
    floats = [v for typ, variables in groups.items() if typ in _FLOATS for v in variables if not v.shape]

    def finished(time, _recorder):
        marker(f"fmpy's model-exchange simulation (CVode) at t = {time!r} s")
        return True

    marker("fmpy's model-exchange simulation: instantiate and initialize")
    try:
        result = simulate_fmu(unzipdir, validate=False, fmi_type="ModelExchange", start_time=start,
                              stop_time=stop, output=names, step_finished=finished,
                              model_description=md)
    except FMICallException as e:
        raise _call_failed(e, float("nan")) from None
    except Exception as e:  # noqa: BLE001 - fmpy raises plain exceptions (solver failures among them)
        raise _Finding("fail", f"fmpy's model-exchange simulation failed: {e}") from None
    for v in floats:
        column = result[v.name]
        for time, x in zip(result["time"], column, strict=True):
            if not math.isfinite(x):
                raise _Finding("fail", f"output {v.name} (valueReference {v.valueReference}) is {float(x)!r} at "
                                       f"t = {float(time)!r} s: a non-finite value")
    detail = (f"fmpy's model-exchange simulation from t = {start!r} to {stop!r} s ({len(result)} rows); "
              f"{len(names)} output(s) recorded, every float finite")
    if skipped:
        return {"status": "warn", "detail": f"{detail}; not recorded: {', '.join(skipped)}"}
    return {"status": "pass", "detail": detail}


STATE_STEPS = 200  # communication steps of the state check at most: half before the state is taken, half after


def _numeric_outputs(md) -> list:
    """``[(getter, [variables])]`` of the scalar Real, Integer and Boolean outputs (their FMI 2.0 or 3.0 getter)."""
    fmi3 = md.fmiVersion.startswith("3")
    getters = ({"Float64": "getFloat64", "Float32": "getFloat32", "Int32": "getInt32", "Boolean": "getBoolean"}
               if fmi3 else {"Real": "getReal", "Integer": "getInteger", "Boolean": "getBoolean"})
    groups: dict = {}
    for v in md.modelVariables:
        if v.causality == "output" and not v.shape and v.type in getters:
            groups.setdefault(getters[v.type], []).append(v)
    return list(groups.items())


def state_run(marker, unzipdir: str, md) -> dict:
    """In the isolated child: the FMU state of a co-simulation FMU that declares it (canGetAndSetFMUstate, and
    canSerializeFMUstate), tried as a master that rolls back uses it. Steps to half the run, gets the state, steps on
    recording every Real, Integer and Boolean output; sets the state back and steps again: the outputs must be the
    same bits. With serialization: the state serialized, the instance freed, a new one instantiated and initialized,
    the state deserialized and set, the same steps: the same bits again.

    Parameters
    ----------
    marker : callable
        Announces each FMI call (:class:`~carcosim.fmu.isolation.Marker`).
    unzipdir : str
        The extracted FMU.
    md : fmpy.model_description.ModelDescription
        Its model description.

    Returns
    -------
    dict
        ``{"status": "pass" | "fail" | "skip", "detail": text}``.
    """
    from fmpy.fmi1 import FMICallException  # lazy: only in the child

    cs = md.coSimulation
    if not cs.canGetAndSetFMUstate:
        return {"status": "skip", "detail": "the FMU declares no FMU state (canGetAndSetFMUstate is false)"}
    start, _stop, step, n, _capped = experiment(md)
    n = max(2, min(n, STATE_STEPS))
    k = n // 2
    groups = _numeric_outputs(md)
    prefix = "fmi3" if md.fmiVersion.startswith("3") else "fmi2"
    state_name = "FMUState" if prefix == "fmi3" else "FMUstate"

    def begin(fmu):
        marker(f"{prefix}Instantiate")
        fmu.instantiate()
        initialize(fmu, prefix, start, marker)

    def steps(fmu, first: int, count: int) -> list:
        rows = []
        for j in range(first, first + count):
            t = start + j * step
            marker(f"{prefix}DoStep at t = {t!r} s")
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=step)
            row = []
            for getter, variables in groups:
                marker(f"{prefix}{getter[0].upper()}{getter[1:]} at t = {t + step!r} s")
                row += [float(x) for x in getattr(fmu, getter)([v.valueReference for v in variables])]
            rows.append(row)
        return rows

    names = [v.name for _g, variables in groups for v in variables]

    def differ(a: list, b: list, how: str) -> dict | None:
        for j, (ra, rb) in enumerate(zip(a, b, strict=True)):
            for name, x, y in zip(names, ra, rb, strict=True):
                if not (x == y or (x != x and y != y)):
                    t = start + (k + j + 1) * step
                    return {"status": "fail", "detail": f"{how}, {name} at t = {t!r} s is {y!r} where the run from "
                                                        f"the state taken at t = {start + k * step!r} s gave {x!r}: "
                                                        "the state was not restored"}
        return None

    fmu, _prefix = _instance(md, unzipdir, marker)
    state = None
    try:
        try:
            begin(fmu)
            steps(fmu, 0, k)
            marker(f"{prefix}Get{state_name} at t = {start + k * step!r} s")
            state = fmu.getFMUState()
            first = steps(fmu, k, n - k)
            marker(f"{prefix}Set{state_name} back to t = {start + k * step!r} s")
            fmu.setFMUState(state)
            again = steps(fmu, k, n - k)
            found = differ(first, again, f"after {prefix}Set{state_name} back")
            if found is not None:
                return found
            if not cs.canSerializeFMUstate:
                return {"status": "pass", "detail": f"set back to t = {start + k * step!r} s, {n - k} steps gave the "
                                                    f"same bits in {len(names)} output(s); no serialization declared"}
            marker(f"{prefix}Serialize{state_name}")
            blob = fmu.serializeFMUState(state)
            marker(f"{prefix}Free{state_name}")
            fmu.freeFMUState(state)
            state = None
        except FMICallException as e:
            return {"status": "fail", "detail": f"{getattr(e, 'function', 'an FMI call')} failed although the FMU "
                                                f"declares FMU states: {e}"}
    finally:
        if state is not None:
            try:
                fmu.freeFMUState(state)
            except Exception:  # noqa: BLE001 - the finding that got here matters more
                pass
        marker(f"{prefix}FreeInstance")
        fmu.freeInstance()
    second, _prefix = _instance(md, unzipdir, marker)
    try:
        try:
            begin(second)
            marker(f"{prefix}Deserialize{state_name} ({len(blob)} bytes) into a new instance")
            restored = second.deserializeFMUState(blob)
            marker(f"{prefix}Set{state_name}")
            second.setFMUState(restored)
            third = steps(second, k, n - k)
            marker(f"{prefix}Free{state_name}")
            second.freeFMUState(restored)
        except FMICallException as e:
            return {"status": "fail", "detail": f"{getattr(e, 'function', 'an FMI call')} failed although the FMU "
                                                f"declares serializable FMU states: {e}"}
    finally:
        marker(f"{prefix}FreeInstance")
        second.freeInstance()
    found = differ(first, third, f"through {prefix}Serialize{state_name}, a new instance and "
                                 f"{prefix}Deserialize{state_name}")
    return found or {"status": "pass", "detail": f"set back to t = {start + k * step!r} s, and through "
                                                 f"serialization ({len(blob)} bytes) into a new instance: {n - k} "
                                                 f"steps gave the same bits in {len(names)} output(s) both times"}
