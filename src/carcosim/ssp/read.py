"""Reading an .ssp from outside and checking it: fmpy's schema validation, then what fmpy ignores (the default
experiment, connector types, bindings), with the archive limits of :mod:`carcosim.archives`."""

from __future__ import annotations

import re
import tempfile
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree as ET

from ..interrupts import HeldInterrupt
from ..io.archives import copy_member, open_archive, read_member
from ..core.params import InvalidParameter, check_parameter
from ..errors import SspError
from ..fmu import FMUS
from .write import NS

__all__ = ["read_ssv", "read_system", "System", "Component", "COMPONENT_NAME"]

COMPONENT_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def read_ssv(path_or_bytes, origin: str = "") -> dict:
    """Parameter values of an .ssv file: ``{name: value}`` with Python bool/int/float values.

    Parameters
    ----------
    path_or_bytes : path or bytes
        The .ssv.
    origin : str, optional
        Where it came from, for messages.

    Returns
    -------
    dict
        ``{name: value}``, values of their declared SSP type.

    Raises
    ------
    SspError
        Malformed, or a value that does not parse.
    """
    try:
        if isinstance(path_or_bytes, (bytes, bytearray)):
            root = ET.fromstring(path_or_bytes)
        else:
            origin = origin or str(path_or_bytes)
            root = ET.parse(path_or_bytes).getroot()
    except (ET.ParseError, OSError) as e:
        raise SspError(f"{origin}: not a readable parameter set (.ssv): {e}") from None
    if root.tag != f"{{{NS['ssv']}}}ParameterSet":
        raise SspError(f"{origin}: root element must be ssv:ParameterSet, got {root.tag}")
    values = {}
    for p in root.iter(f"{{{NS['ssv']}}}Parameter"):
        name = p.get("name")
        if not name or len(p) == 0:
            raise SspError(f"{origin}: a parameter without a name or a value")
        v = p[0]
        values[name] = _ssv_value(v.tag.split("}")[-1], v.get("value"), name, origin)
    return values


def _ssv_value(tag: str, raw, name: str, origin):
    """An SSP parameter value (text) of type ``tag`` as a Python bool/int/float."""
    try:
        if tag == "Real":
            return float(raw)
        if tag == "Integer":
            return int(raw)
        if tag == "Boolean":
            if raw not in ("true", "false", "1", "0"):
                raise ValueError(raw)
            return raw in ("true", "1")
    except (TypeError, ValueError):
        raise SspError(f"{origin}: parameter {name!r} has the invalid {tag} value {raw!r}") from None
    raise SspError(f"{origin}: parameter {name!r} has the unsupported type {tag}")


@dataclass
class Component:
    name: str
    fmu: Path  # extracted .fmu file
    connectors: list  # (name, kind, type)
    parameters: dict  # values bound by the SSP
    parameter_set: str | None = None  # the name of the (last) bound ParameterSet


@dataclass
class System:
    """An .ssp read back: components (with their FMUs unpacked in ``workdir``), connections and experiment."""

    name: str
    components: list
    connections: list  # (start element, start connector, end element, end connector)
    start: float
    stop: float
    step: float | None
    workdir: tempfile.TemporaryDirectory

    def component(self, name) -> Component:
        for c in self.components:
            if c.name == name:
                return c
        raise SspError(f"the system has no component {name!r}")

    def close(self):
        with HeldInterrupt():  # a signal delivered inside rmtree would leave the folder half removed
            self.workdir.cleanup()


def read_system(ssp_path) -> System:
    """Read and check an .ssp archive from outside.

    Parameters
    ----------
    ssp_path : path
        The .ssp file.

    Returns
    -------
    System
        Components (their FMUs extracted into a private folder: call :meth:`System.close`), connections, the
        default experiment and the bound parameter values.

    Raises
    ------
    SspError
        Naming the file and the culprit: not an archive, a member outside the archive or over its limits, an invalid
        SystemStructure.ssd, a component name that is not an identifier, a missing FMU or parameter set, a dangling
        or mistyped connection, an input with two drivers, a bound value outside its domain.
    """
    from fmpy.ssp.ssd import read_ssd  # lazy: start-up time

    ssp_path = Path(ssp_path)
    with open_archive(ssp_path, "an SSP archive") as z:
        names = set(z.namelist())
        if "SystemStructure.ssd" not in names:
            raise SspError(f"{ssp_path}: no SystemStructure.ssd at the root of the archive")
        ssd_bytes = read_member(z, "SystemStructure.ssd", ssp_path)  # bounded before fmpy reads it whole
        try:
            ssd = read_ssd(str(ssp_path), validate=True)
        except Exception as e:  # fmpy raises plain exceptions (schema, XML)
            raise SspError(f"{ssp_path}: SystemStructure.ssd is not valid SSP 1.0: {e}") from None
        root = ET.fromstring(ssd_bytes)
        start, stop, step = 0.0, None, None
        de = root.find("ssd:DefaultExperiment", NS)
        if de is not None:
            start = float(de.get("startTime", "0"))
            stop_text = de.get("stopTime")
            stop = float(stop_text) if stop_text is not None else None
            fs = de.find(".//osp:FixedStepAlgorithm", NS)
            step_text = fs.get("baseStepSize") if fs is not None else None
            if step_text:
                step = float(step_text)
        workdir = tempfile.TemporaryDirectory(prefix="carcosim-ssp-")
        components = []
        try:
            seen = set()
            for i, el in enumerate(ssd.system.elements):
                if not isinstance(el.name, str) or not COMPONENT_NAME.fullmatch(el.name):
                    raise SspError(f"{ssp_path}: component name {el.name!r} must be an identifier (a letter or _, "
                                   "then letters, digits or _; carcosim names columns and parameters INSTANCE.NAME)")
                if el.name in seen:
                    raise SspError(f"{ssp_path}: two components are named {el.name!r}")
                seen.add(el.name)
                src = el.source
                if src is None or src not in names:
                    raise SspError(f"{ssp_path}: component {el.name!r}: FMU {src!r} is missing from the archive")
                fmu_file = Path(workdir.name) / f"component{i}-{el.name}.fmu"  # a name checked above, never a path
                copy_member(z, src, fmu_file, ssp_path)
                connectors = []
                for c in el.connectors:
                    connectors.append((c.name, c.kind, _connector_type(root, el.name, c.name)))
                params: dict = {}
                set_name = None
                for b in el.parameterBindings or []:
                    if b.source:
                        ref = b.source
                        if ref not in names:
                            raise SspError(f"{ssp_path}: component {el.name!r}: parameter set {ref!r} is missing")
                        data = read_member(z, ref, ssp_path)
                        params.update(read_ssv(data, origin=f"{ssp_path}!{ref}"))
                        set_name = ET.fromstring(data).get("name") or set_name
                    elif b.parameterValues is not None:
                        for p in b.parameterValues.parameters:
                            params[p.name] = _ssv_value(p.type, p.value, p.name, f"{ssp_path}: {el.name}")
                components.append(Component(el.name, fmu_file, connectors, params, set_name))
        except BaseException:
            workdir.cleanup()
            raise
    connections = [(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections]
    system = System(ssd.system.name or ssp_path.stem, components, connections, start,
                    stop if stop is not None else 20.0, step, workdir)
    try:
        _check_connections(ssp_path, system)
        for c in system.components:
            _check_bindings(ssp_path, c)
    except BaseException:
        system.close()
        raise
    return system


def _model_name(fmu: Path) -> str | None:
    """The modelName of an FMU's model description (read with the archive limits), None when unreadable."""
    try:
        with open_archive(fmu, "an FMU") as z:
            root = ET.fromstring(read_member(z, "modelDescription.xml", fmu))
    except (SspError, ET.ParseError):
        return None
    return root.get("modelName")


def _check_bindings(ssp_path, component: Component) -> None:
    """The parameter values an .ssp binds on one of carcosim's FMUs: known names, values in their domains."""
    spec = FMUS.get(_model_name(component.fmu) or "")
    if spec is None or not component.parameters:
        return
    for name, value in component.parameters.items():
        try:
            check_parameter(spec.parameters, spec.domains, name, value)
        except InvalidParameter as e:
            raise SspError(f"{ssp_path}: component {component.name!r} binds {component.name}.{name} = {value!r}: "
                           f"{e.reason}") from None


def _connector_type(root, element: str, connector: str) -> str | None:
    for comp in root.iterfind(".//ssd:Component", NS):
        if comp.get("name") == element:
            for con in comp.iterfind("ssd:Connectors/ssd:Connector", NS):
                if con.get("name") == connector:
                    return con[0].tag.split("}")[-1] if len(con) else None
    return None


def _check_connections(ssp_path, system: System) -> None:
    by_name = {c.name: {n: (k, t) for n, k, t in c.connectors} for c in system.components}
    drivers: dict[tuple[str, str], str] = {}
    for s, sc, e, ec in system.connections:
        if (e, ec) in drivers:
            raise SspError(f"{ssp_path}: input {e}.{ec} has two drivers ({drivers[e, ec]} and {s}.{sc}); an input "
                           "takes its value from one output")
        drivers[e, ec] = f"{s}.{sc}"
        for elem, con, role in ((s, sc, "start"), (e, ec, "end")):
            if elem not in by_name:
                raise SspError(f"{ssp_path}: connection {s}.{sc} -> {e}.{ec}: unknown {role} element {elem!r}")
            if con not in by_name[elem]:
                raise SspError(f"{ssp_path}: connection {s}.{sc} -> {e}.{ec}: {elem!r} has no connector {con!r}")
        (sk, st), (ek, et) = by_name[s][sc], by_name[e][ec]
        if st != et:
            raise SspError(f"{ssp_path}: connection {s}.{sc} -> {e}.{ec}: type mismatch ({st} -> {et})")
        if sk not in ("output", "calculatedParameter") or ek != "input":
            raise SspError(f"{ssp_path}: connection {s}.{sc} -> {e}.{ec} must go from an output ({sk}) to an "
                           f"input ({ek})")
