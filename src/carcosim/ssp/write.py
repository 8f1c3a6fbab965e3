"""Writing the system CarIsmc as SSP 1.0 (data in, files out): SystemStructure.ssd, the .ssv parameter sets and
the reproducible .ssp archive."""

from __future__ import annotations

from pathlib import Path

from ..fmu import FMUS, UNITS
from ..fmu.specs import fmi_text
from ..io.archives import write_zip

__all__ = ["SYSTEM_NAME", "NS", "COMPONENTS", "CONNECTIONS", "ssd_text", "ssv_text", "ssv_name", "source_files",
           "write_ssp"]

SYSTEM_NAME = "CarIsmc"
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
}

# instance name -> FMU model; listed in the order of the results columns
COMPONENTS = (("plant", "CarPlant"), ("controller", "IsmcController"))
CONNECTIONS = tuple(("plant", n, "controller", n) for n in ("x", "y", "theta", "phi")) + tuple(
    ("controller", n, "plant", n) for n in ("u1", "u2"))


def _esc(text: str) -> str:
    return (text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;"))


def _connectors(model: str):
    """The connectors of a component: the connected inputs and every output, with their units."""
    spec = FMUS[model]
    connected = {(e, c) for s, _, e, c in CONNECTIONS} | {(s, c) for s, c, _, _ in CONNECTIONS}
    inst = next(i for i, m in COMPONENTS if m == model)
    ins = [(n, "input", u) for n, u, _ in spec.inputs if (inst, n) in connected]
    outs = [(n, "output", u) for n, u, _ in spec.outputs]
    return outs + ins if model == "CarPlant" else ins + outs


def _value_element(kind: str, value) -> str:
    return f'<ssv:{kind} value="{fmi_text(kind, value)}"/>'


def ssv_text(parameter_set: str, instance: str, values: dict) -> str:
    """An SSP parameter set for one component: names relative to the component.

    Parameters
    ----------
    parameter_set : str
        Its name.
    instance : str
        The component.
    values : dict
        ``{parameter: value}``.

    Returns
    -------
    str
        The .ssv.
    """
    model = dict(COMPONENTS)[instance]
    kinds = {n: k for n, k, *_ in FMUS[model].parameters}
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<ssv:ParameterSet xmlns:ssv="{NS["ssv"]}" xmlns:ssc="{NS["ssc"]}" version="1.0" '
             f'name="{_esc(parameter_set)}">',
             "  <ssv:Parameters>"]
    for name, _kind, *_ in FMUS[model].parameters:
        lines.append(f'    <ssv:Parameter name="{name}">{_value_element(kinds[name], values[name])}</ssv:Parameter>')
    lines += ["  </ssv:Parameters>", "</ssv:ParameterSet>", ""]
    return "\n".join(lines)


def ssv_name(parameter_set: str, instance: str) -> str:
    """The file name of one component's parameter set.

    Parameters
    ----------
    parameter_set : str
        The set.
    instance : str
        The component.

    Returns
    -------
    str
        ``<set>.<instance>.ssv``.
    """
    return f"{parameter_set}.{instance}.ssv"


def ssd_text(parameter_set: str = "paper-ismc", step: float = 1e-3, start: float = 0.0, stop: float = 20.0) -> str:
    """SystemStructure.ssd of ``CarIsmc``, binding the parameter set ``parameter_set`` on each component.

    Parameters
    ----------
    parameter_set : str, optional
        The parameter set the components bind.
    step, start, stop : float, optional
        The default experiment.

    Returns
    -------
    str
        SystemStructure.ssd.
    """
    units = set()
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<ssd:SystemStructureDescription xmlns:ssd="{NS["ssd"]}" xmlns:ssc="{NS["ssc"]}" '
           f'xmlns:ssv="{NS["ssv"]}" xmlns:osp="{NS["osp"]}" xmlns:oms="{NS["oms"]}" version="1.0" '
           f'name="{SYSTEM_NAME}">',
           f'  <ssd:System name="{SYSTEM_NAME}" description="car-like robot (CarPlant) in closed loop with the '
           'flatness-based ISMC controller (IsmcController)">',
           "    <ssd:Elements>"]
    for inst, model in COMPONENTS:
        out.append(f'      <ssd:Component name="{inst}" source="resources/{model}.fmu" '
                   'type="application/x-fmu-sharedlibrary">')
        out.append("        <ssd:Connectors>")
        for name, kind, unit in _connectors(model):
            units.add(unit)
            out.append(f'          <ssd:Connector name="{name}" kind="{kind}"><ssc:Real unit="{unit}"/>'
                       "</ssd:Connector>")
        out.append("        </ssd:Connectors>")
        out.append("        <ssd:ParameterBindings>")
        out.append(f'          <ssd:ParameterBinding source="resources/{ssv_name(parameter_set, inst)}"/>')
        out.append("        </ssd:ParameterBindings>")
        out.append("      </ssd:Component>")
    out.append("    </ssd:Elements>")
    out.append("    <ssd:Connections>")
    for s, sc, e, ec in CONNECTIONS:
        out.append(f'      <ssd:Connection startElement="{s}" startConnector="{sc}" endElement="{e}" '
                   f'endConnector="{ec}"/>')
    out.append("    </ssd:Connections>")
    # OMSimulator's command line runs an .ssp only with its own master named here (a plain one: "[NewSystem]
    # internal error"); fmpy, libcosim and ecos ignore it
    out.append("    <ssd:Annotations>")
    out.append('      <ssc:Annotation type="org.openmodelica">')
    out.append("        <oms:Annotations><oms:SimulationInformation>")
    out.append(f'          <oms:FixedStepMaster description="oms-ma" stepSize="{step!r}" relativeTolerance="0.0001"/>')
    out.append("        </oms:SimulationInformation></oms:Annotations>")
    out.append("      </ssc:Annotation>")
    out.append("    </ssd:Annotations>")
    out.append("  </ssd:System>")
    out.append("  <ssd:Units>")
    for u in sorted(units):
        base = " ".join(f'{k}="{v}"' for k, v in UNITS[u].items())
        out.append(f'    <ssc:Unit name="{u}"><ssc:BaseUnit {base}/></ssc:Unit>')
    out.append("  </ssd:Units>")
    out.append(f'  <ssd:DefaultExperiment startTime="{start!r}" stopTime="{stop!r}">')
    out.append("    <ssd:Annotations>")
    out.append('      <ssc:Annotation type="com.opensimulationplatform">')
    out.append(f'        <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{step!r}"/></osp:Algorithm>')
    out.append("      </ssc:Annotation>")
    out.append("    </ssd:Annotations>")
    out.append("  </ssd:DefaultExperiment>")
    out.append("</ssd:SystemStructureDescription>")
    return "\n".join(out) + "\n"


def source_files(parameter_sets: dict) -> dict:
    """The files of ``ssp/``: the .ssd and one .ssv per parameter set and component.

    ``parameter_sets`` maps a set's name to ``{instance: {parameter: value}}`` (a scenario's ``values()``).
    """
    files = {"SystemStructure.ssd": ssd_text()}
    for name, values in parameter_sets.items():
        for inst, _model in COMPONENTS:
            files[f"parameters/{ssv_name(name, inst)}"] = ssv_text(name, inst, values[inst])
    return files


def write_ssp(path, fmu_paths: dict, parameter_sets: dict, parameter_set: str = "paper-ismc") -> Path:
    """Write the .ssp archive: SystemStructure.ssd at the root (binding ``parameter_set``), the FMUs and every
    parameter set under resources/, reproducibly (sorted entries, fixed timestamps).

    Parameters
    ----------
    path : path
        The .ssp to write.
    fmu_paths : dict
        ``{"CarPlant": path, "IsmcController": path}`` (either flavour).
    parameter_sets : dict
        ``{set name: {instance: {parameter: value}}}``, one .ssv per set and instance.
    parameter_set : str, optional
        The set the system structure binds.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    files = source_files(parameter_sets)
    files["SystemStructure.ssd"] = ssd_text(parameter_set)
    members = [("SystemStructure.ssd", files.pop("SystemStructure.ssd"))]
    members += [(f"resources/{model}.fmu", Path(fmu_paths[model]).read_bytes()) for _inst, model in COMPONENTS]
    members += [("resources/" + rel.split("/", 1)[1], files[rel]) for rel in sorted(files)]
    write_zip(path, [(name, data, 0o644) for name, data in members])
    return path
