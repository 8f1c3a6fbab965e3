"""The model descriptions of carcosim's FMUs, generated from one declaration: the FMU's spec (:mod:`.specs`: its
variable tables, defaults and domains from :mod:`carcosim.core.params`), the FMU-level declarations of the core
(author, description, default experiment) and the message catalogue's log categories. One generator per FMI
version: :func:`fmi2_model_description` and :func:`fmi3_model_description`. Both flavours of an FMU get the same
one, but for the generation tool and the native flavour's ``<SourceFiles>``; pythonfmu's own XML is compared with
the generated one by the tests, never patched."""

from __future__ import annotations

from xml.etree import ElementTree as ET

from .. import __version__
from ..core.messages import CATALOGUE
from ..core.params import FMU_AUTHOR, FMU_DEFAULT_EXPERIMENT
from .specs import UNITS, FmuSpec, fmi_text

__all__ = ["GUID_PLACEHOLDER", "fmi2_model_description", "fmi3_model_description", "model_variables",
           "log_categories"]

GUID_PLACEHOLDER = "{00000000-0000-0000-0000-000000000000}"  # the GUID until the archive's digest gives it

_FMI3_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}


# the log categories every FMU declares (FMI's usual ones by status, worded for FMI 2.0), then the catalogue's
_STATUS_CATEGORIES = (("logStatusWarning", "Log messages with fmi2Warning status."),
                      ("logStatusDiscard", "Log messages with fmi2Discard status."),
                      ("logStatusError", "Log messages with fmi2Error status."),
                      ("logStatusFatal", "Log messages with fmi2Fatal status."),
                      ("logAll", "Log all messages."))


def log_categories() -> tuple:
    """``(name, description)`` of every log category the FMUs declare: the status categories, then each message
    of the catalogue's (:mod:`carcosim.core.messages`).

    Returns
    -------
    tuple
        The pairs, in order.
    """
    return _STATUS_CATEGORIES + tuple((m.category, f"{m.code}: {m.description}") for m in CATALOGUE)


def model_variables(spec: FmuSpec) -> list:
    """The FMU's variables in value-reference order (parameters, inputs, outputs, numbered from 0 as the slave
    registers them): dicts of ``name``, ``valueReference``, ``description``, ``causality``, ``variability``
    (parameters: fixed), ``initial`` (outputs: calculated), ``type`` (Real, Integer, Boolean), ``start``, ``unit``,
    ``min``, ``max`` (absent when None).

    Parameters
    ----------
    spec : FmuSpec
        The FMU.

    Returns
    -------
    list of dict
        One per variable.
    """
    rows = []
    for name, kind, unit, desc in spec.parameters:
        domain = spec.domains.get(name)
        rows.append({"name": name, "description": desc, "causality": "parameter", "variability": "fixed",
                     "type": kind, "start": fmi_text(kind, spec.defaults[name]),
                     "unit": (unit or None) if kind == "Real" else None,
                     "min": fmi_text(kind, domain.fmi_min) if domain and domain.fmi_min is not None else None,
                     "max": fmi_text(kind, domain.fmi_max) if domain and domain.fmi_max is not None else None})
    for name, unit, desc in spec.inputs:
        rows.append({"name": name, "description": desc, "causality": "input", "type": "Real", "start": "0.0",
                     "unit": unit or None})
    for name, unit, desc in spec.outputs:
        rows.append({"name": name, "description": desc, "causality": "output", "initial": "calculated",
                     "type": "Real", "unit": unit or None})
    for vr, row in enumerate(rows):
        row["valueReference"] = vr
    return rows


def _structure(spec: FmuSpec, key) -> tuple:
    """``((output, dependencies), ...)`` of the Outputs, then of the InitialUnknowns, each variable given by
    ``key(name)``."""
    inputs = [n for n, *_ in spec.inputs]
    outputs = tuple((key(n), [key(i) for i in inputs] if spec.feedthrough else []) for n, *_ in spec.outputs)
    everything = inputs + [n for n, *_ in spec.parameters]
    initial = tuple((key(n), sorted(key(k) for k in (spec.initial_dependencies[n] if spec.initial_dependencies
                                                      is not None else everything))) for n, *_ in spec.outputs)
    return outputs, initial


def _units(variables, extra=()) -> ET.Element:
    units = ET.Element("UnitDefinitions")
    for u in sorted({v["unit"] for v in variables if v.get("unit")} | set(extra)):
        unit = ET.SubElement(units, "Unit", name=u)
        ET.SubElement(unit, "BaseUnit", UNITS[u])
    return units


def _text(root: ET.Element) -> bytes:
    ET.indent(root, space="  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="UTF-8",
                                                                      xml_declaration=False) + b"\n"


def fmi2_model_description(spec: FmuSpec, generation_tool: str, source_files=(), guid: str = GUID_PLACEHOLDER,
                           version: str = __version__) -> bytes:
    """The FMI 2.0 co-simulation model description of ``spec.model``.

    Parameters
    ----------
    spec : FmuSpec
        The FMU.
    generation_tool : str
        Its ``generationTool``.
    source_files : sequence of str, optional
        The C files of ``<SourceFiles>`` (the native flavour's), in compilation order.
    guid : str, optional
        The GUID (default :data:`GUID_PLACEHOLDER`, which the archive's digest replaces).
    version : str, optional
        The model's version (carcosim's).

    Returns
    -------
    bytes
        The XML.
    """
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": spec.model, "guid": guid, "generationTool": generation_tool,
        "variableNamingConvention": "structured", "description": spec.description, "author": FMU_AUTHOR,
        "version": version})
    cs = ET.SubElement(root, "CoSimulation", {
        "needsExecutionTool": "false", "canHandleVariableCommunicationStepSize": "true",
        "canInterpolateInputs": "false", "canBeInstantiatedOnlyOncePerProcess": "false",
        "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true", "modelIdentifier": spec.model,
        "canNotUseMemoryManagementFunctions": "true"})
    if source_files:
        files = ET.SubElement(cs, "SourceFiles")
        for name in source_files:
            ET.SubElement(files, "File", name=name)
    variables = model_variables(spec)
    root.append(_units(variables))
    categories = ET.SubElement(root, "LogCategories")
    for name, description in log_categories():
        ET.SubElement(categories, "Category", name=name, description=description)
    start, stop, step = FMU_DEFAULT_EXPERIMENT
    ET.SubElement(root, "DefaultExperiment", startTime=repr(start), stopTime=repr(stop), stepSize=repr(step))
    model_vars = ET.SubElement(root, "ModelVariables")
    for v in variables:
        sv = ET.SubElement(model_vars, "ScalarVariable", {k: str(v[k]) for k in (
            "name", "valueReference", "description", "causality", "variability", "initial") if v.get(k) is not None})
        ET.SubElement(sv, v["type"], {k: v[k] for k in ("start", "unit", "min", "max") if v.get(k) is not None})
    index = {v["name"]: v["valueReference"] + 1 for v in variables}  # FMI 2.0 counts ScalarVariables from 1
    outputs, initial = _structure(spec, index.get)
    structure = ET.SubElement(root, "ModelStructure")
    for group, unknowns in (("Outputs", outputs), ("InitialUnknowns", initial)):
        element = ET.SubElement(structure, group)
        for i, deps in unknowns:
            ET.SubElement(element, "Unknown", {"index": str(i), "dependencies": " ".join(map(str, deps))})
    return _text(root)


def fmi3_model_description(spec: FmuSpec, generation_tool: str, token: str = GUID_PLACEHOLDER,
                           version: str = __version__) -> bytes:
    """The FMI 3.0 co-simulation model description of ``spec.model``: the variables of
    :func:`fmi2_model_description` (the same value references, causalities, variabilities, units, descriptions,
    start values and min/max), typed Float64, Int32 and Boolean, with the independent variable ``time`` after them
    (the FMI 3.0 layer answers it: fmu_src/contract/fmi3_layer.c); no event mode, clocks or intermediate updates.

    Parameters
    ----------
    spec : FmuSpec
        The FMU.
    generation_tool : str
        Its ``generationTool``.
    token : str, optional
        The instantiation token (default :data:`GUID_PLACEHOLDER`).
    version : str, optional
        The model's version.

    Returns
    -------
    bytes
        The XML.
    """
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0", "modelName": spec.model, "description": spec.description, "author": FMU_AUTHOR,
        "version": version, "generationTool": generation_tool, "variableNamingConvention": "structured",
        "instantiationToken": token})
    ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": spec.model, "needsExecutionTool": "false", "canBeInstantiatedOnlyOncePerProcess": "false",
        "canGetAndSetFMUState": "true", "canSerializeFMUState": "true",
        "canHandleVariableCommunicationStepSize": "true", "hasEventMode": "false",
        "providesIntermediateUpdate": "false", "canReturnEarlyAfterIntermediateUpdate": "false"})
    variables = model_variables(spec)
    root.append(_units(variables, extra=("s",)))  # s: the unit of time, the independent variable
    categories = ET.SubElement(root, "LogCategories")
    for name, description in log_categories():
        ET.SubElement(categories, "Category", name=name, description=description.replace("fmi2", "fmi3"))
    start, stop, step = FMU_DEFAULT_EXPERIMENT
    ET.SubElement(root, "DefaultExperiment", startTime=repr(start), stopTime=repr(stop), stepSize=repr(step))
    model_vars = ET.SubElement(root, "ModelVariables")
    for v in variables:
        attrs = {k: str(v[k]) for k in ("name", "valueReference", "description", "causality", "variability",
                                        "initial", "unit", "min", "max", "start") if v.get(k) is not None}
        ET.SubElement(model_vars, _FMI3_TYPES[v["type"]], attrs)
    ET.SubElement(model_vars, "Float64", name="time", valueReference=str(len(variables)),
                  description="simulation time", causality="independent", variability="continuous", unit="s")
    vr = {v["name"]: v["valueReference"] for v in variables}
    outputs, initial = _structure(spec, vr.get)
    structure = ET.SubElement(root, "ModelStructure")
    for tag, unknowns in (("Output", outputs), ("InitialUnknown", initial)):
        for r, deps in unknowns:
            ET.SubElement(structure, tag, {"valueReference": str(r), "dependencies": " ".join(map(str, deps))})
    return _text(root)
