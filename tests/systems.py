"""SSP 1.0 systems of any FMUs, written here by hand (not by carcosim's writer) for the any-system tests: components
with their connectors and inline parameter bindings, connections with their transformations, unit definitions,
a default experiment with the OSP step annotation that libcosim reads."""

from __future__ import annotations

import zipfile
from pathlib import Path

NS = ('xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
      'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
      'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
      'xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations"')


def connector(name: str, kind: str, unit: str | None = None, type_: str = "Real") -> str:
    unit_attr = f' unit="{unit}"' if unit else ""
    return f'<ssd:Connector name="{name}" kind="{kind}"><ssc:{type_}{unit_attr}/></ssd:Connector>'


def binding(values: dict, prefix: str = "", wrapped: bool = True) -> str:
    """An inline parameter binding of ``{name: value}`` (Real for floats, Integer for ints, Boolean for bools),
    wrapped in ssd:ParameterBindings (or not, to list several)."""
    def typed(v):
        if isinstance(v, bool):
            return f'<ssv:Boolean value="{str(v).lower()}"/>'
        if isinstance(v, int):
            return f'<ssv:Integer value="{v}"/>'
        return f'<ssv:Real value="{v!r}"/>'
    params = "".join(f'<ssv:Parameter name="{n}">{typed(v)}</ssv:Parameter>' for n, v in values.items())
    attr = f' prefix="{prefix}"' if prefix else ""
    one = (f'<ssd:ParameterBinding{attr}><ssd:ParameterValues><ssv:ParameterSet version="1.0" name="set">'
           f'<ssv:Parameters>{params}</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>')
    return f"<ssd:ParameterBindings>{one}</ssd:ParameterBindings>" if wrapped else one


def write_ssp(path, components: dict, connections, units: dict | None = None, step: float | None = 0.01,
              stop: float = 1.0, extra_elements: str = "", name: str = "anysystem", system_connectors=(),
              system_bindings=()) -> Path:
    """Write the .ssp ``path``.

    ``components``: ``{instance: (fmu path, [connector xml, ...], {parameter: value})}``; ``connections``:
    ``(start, start connector, end, end connector[, inner xml[, attributes]])`` (a transformation as inner xml);
    ``units``: ``{name: {"m": 1, ..., "factor": f, "offset": o}}``; ``extra_elements``: more elements as written;
    ``system_connectors``: the system's own connectors (xml); ``system_bindings``: its bindings
    (:func:`binding` with ``wrapped=False``)."""
    elements = []
    for inst, (fmu, connectors, params) in components.items():
        bind = binding(params) if params else ""
        elements.append(f'<ssd:Component name="{inst}" source="resources/{Path(fmu).name}"><ssd:Connectors>'
                        f'{"".join(connectors)}</ssd:Connectors>{bind}</ssd:Component>')
    lines = []
    for c in connections:
        s, sc, e, ec = c[:4]
        inner = c[4] if len(c) > 4 else ""
        attributes = c[5] if len(c) > 5 else ""
        ends = (f'{f"startElement={chr(34)}{s}{chr(34)} " if s else ""}startConnector="{sc}" '
                f'{f"endElement={chr(34)}{e}{chr(34)} " if e else ""}endConnector="{ec}"')
        lines.append(f'<ssd:Connection {ends}{attributes}>{inner}</ssd:Connection>' if inner else
                     f'<ssd:Connection {ends}{attributes}/>')
    unit_xml = ""
    if units:
        unit_xml = "<ssd:Units>" + "".join(
            f'<ssc:Unit name="{n}"><ssc:BaseUnit {" ".join(f"{k}={chr(34)}{v}{chr(34)}" for k, v in base.items())}/>'
            "</ssc:Unit>" for n, base in units.items()) + "</ssd:Units>"
    algorithm = (f'<ssd:Annotations><ssc:Annotation type="com.opensimulationplatform"><osp:Algorithm>'
                 f'<osp:FixedStepAlgorithm baseStepSize="{step!r}"/></osp:Algorithm></ssc:Annotation>'
                 '</ssd:Annotations>' if step is not None else "")
    own = (f'<ssd:Connectors>{"".join(system_connectors)}</ssd:Connectors>' if system_connectors else "") + (
        f'<ssd:ParameterBindings>{"".join(system_bindings)}</ssd:ParameterBindings>' if system_bindings else "")
    ssd = (f'<?xml version="1.0" encoding="UTF-8"?>\n<ssd:SystemStructureDescription {NS} version="1.0" '
           f'name="{name}">\n  <ssd:System name="{name}">{own}\n    <ssd:Elements>{"".join(elements)}{extra_elements}'
           f'</ssd:Elements>\n    <ssd:Connections>{"".join(lines)}</ssd:Connections>\n  </ssd:System>\n'
           f'  {unit_xml}\n  <ssd:DefaultExperiment startTime="0" stopTime="{stop!r}">{algorithm}'
           '</ssd:DefaultExperiment>\n</ssd:SystemStructureDescription>\n')
    path = Path(path)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ssd)
        for fmu, _c, _p in {str(v[0]): v for v in components.values()}.values():
            z.writestr(f"resources/{Path(fmu).name}", Path(fmu).read_bytes())
    return path


def libcosim_values(ssp, n_steps: int, variables):
    """libcosim's values of ``variables`` (``[(instance, variable), ...]``, Reals) after each of ``n_steps`` steps of
    the .ssp as is (its own step, Jacobi), a row per step."""
    import numpy as np
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(ssp))
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    index = {name: ex.slave_index_from_instance_name(name) for name, _v in variables}
    refs = {name: {v.name.decode(): v.reference for v in ex.slave_variables(i)} for name, i in index.items()}
    rows = []
    for _ in range(n_steps):
        assert ex.step(1)
        rows.append([obs.last_real_values(index[name], [refs[name][var]])[0] for name, var in variables])
    return np.array(rows)
