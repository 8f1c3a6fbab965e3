"""Model descriptions of carcosim's FMUs in another FMI version: the FMI 3.0 model description of an FMU from its FMI
2.0 one (the same variables, typed as FMI 3.0 types them), for both flavours' FMI 3.0 twins."""

from __future__ import annotations

from xml.etree import ElementTree as ET

from ..errors import CarcosimError

__all__ = ["GUID_PLACEHOLDER", "fmi3_model_description"]

GUID_PLACEHOLDER = "{00000000-0000-0000-0000-000000000000}"  # the GUID until the archive's digest gives it

_FMI3_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}


def _copy_attributes(src, dest, keys) -> None:
    for key in keys:
        value = src.get(key)
        if value is not None:
            dest.set(key, value)


def fmi3_model_description(fmi2_md: bytes) -> bytes:
    """The FMI 3.0 model description of an FMU (either flavour), from its FMI 2.0 one: the same variables, value
    references, causalities, variabilities, units, descriptions, start values and min/max, typed Float64, Int32
    and Boolean, and the independent variable ``time`` after them; the ModelStructure's indices turned into value
    references; the instantiation token :data:`GUID_PLACEHOLDER`. No event mode, clocks or intermediate updates.

    Parameters
    ----------
    fmi2_md : bytes
        The native FMU's FMI 2.0 modelDescription.xml.

    Returns
    -------
    bytes
        The FMI 3.0 modelDescription.xml.

    Raises
    ------
    CarcosimError
        A variable of a type the native layer does not have.
    """
    src = ET.fromstring(fmi2_md)
    root = ET.Element("fmiModelDescription")
    root.set("fmiVersion", "3.0")
    _copy_attributes(src, root, ("modelName", "description", "author", "version", "generationTool",
                                 "variableNamingConvention"))
    root.set("instantiationToken", GUID_PLACEHOLDER)
    cs2 = src.find("CoSimulation")
    if cs2 is None:
        raise CarcosimError("the model description has no CoSimulation element")
    ET.SubElement(root, "CoSimulation", modelIdentifier=cs2.get("modelIdentifier", ""), needsExecutionTool="false",
                  canBeInstantiatedOnlyOncePerProcess="false", canGetAndSetFMUState="true",
                  canSerializeFMUState="true", canHandleVariableCommunicationStepSize="true",
                  hasEventMode="false", providesIntermediateUpdate="false",
                  canReturnEarlyAfterIntermediateUpdate="false")
    units = src.find("UnitDefinitions")
    if units is None:
        units = ET.Element("UnitDefinitions")
    if not any(u.get("name") == "s" for u in units):  # the unit of time, the independent variable below
        second = ET.Element("Unit", name="s")
        ET.SubElement(second, "BaseUnit", s="1")
        units.append(second)
        units[:] = sorted(units, key=lambda u: u.get("name", ""))
    root.append(units)
    for tag in ("LogCategories", "DefaultExperiment"):
        element = src.find(tag)
        if element is not None:
            root.append(element)
    for category in root.iter("Category"):
        category.set("description", category.get("description", "").replace("fmi2", "fmi3"))
    variables = ET.SubElement(root, "ModelVariables")
    vr_of_index = {}
    for i, sv in enumerate(src.findall("ModelVariables/*"), start=1):  # (an element's truth is its children's)
        typed = sv[0]
        if typed.tag not in _FMI3_TYPES:
            raise CarcosimError(f"variable {sv.get('name')}: FMI 2.0 type {typed.tag} has no FMI 3.0 counterpart here")
        v = ET.SubElement(variables, _FMI3_TYPES[typed.tag])
        _copy_attributes(sv, v, ("name", "valueReference", "description", "causality", "variability", "initial"))
        _copy_attributes(typed, v, ("unit", "min", "max", "start"))
        vr_of_index[str(i)] = sv.get("valueReference", "")
    # FMI 3.0 declares the independent variable; its value reference follows the others' (0 .. n-1), as the layer
    # answers it (fmi3_layer.c: time after the model's variables)
    ET.SubElement(variables, "Float64", name="time", valueReference=str(len(vr_of_index)),
                  description="simulation time", causality="independent", variability="continuous", unit="s")
    structure = ET.SubElement(root, "ModelStructure")
    for group, tag in (("Outputs", "Output"), ("InitialUnknowns", "InitialUnknown")):
        for unknown in src.findall(f"ModelStructure/{group}/*"):
            entry = ET.SubElement(structure, tag, valueReference=vr_of_index[unknown.get("index", "")])
            deps = unknown.get("dependencies")
            if deps is not None:
                entry.set("dependencies", " ".join(vr_of_index[d] for d in deps.split()))
            _copy_attributes(unknown, entry, ("dependenciesKind",))
    ET.indent(root, space="  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="UTF-8",
                                                                      xml_declaration=False) + b"\n"
