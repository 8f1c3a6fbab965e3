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

__all__ = ["FUNCTIONS", "required_functions", "missing_exports"]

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


def missing_exports(marker, library: str, names: list) -> dict:
    """In the isolated child: load ``library`` and say which of ``names`` it does not export.

    Parameters
    ----------
    marker : callable
        Announces the load (a crash in the library's constructors is reported with it).
    library : str
        The shared library.
    names : list of str
        The functions it must export.

    Returns
    -------
    dict
        ``{"missing": [names]}``.
    """
    import ctypes

    marker(f"loading {library.rsplit('/', 1)[-1]} to look up its {len(names)} functions")
    lib = ctypes.CDLL(library)
    return {"missing": [n for n in names if not hasattr(lib, n)]}
