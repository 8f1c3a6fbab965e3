"""Reading an .ssp from outside and checking it: every member read once, with the archive limits of
:mod:`carcosim.io.archives`; SystemStructure.ssd and its .ssv files validated against the SSP 1.0 schemas, then the
default experiment, connectors and their types, bindings and connections checked."""

from __future__ import annotations

import math
import re
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from ..interrupts import HeldInterrupt
from ..io.archives import MAX_XML_BYTES, copy_member, open_archive, read_member
from ..io.atomic import file_identity
from ..io.bounded import excerpt, read_bounded
from ..core.params import InvalidParameter, check_parameter
from ..errors import SspError
from ..fmu import FMUS
from ..io.tempdirs import temp_prefix
from .units import check_connection_units, ssd_units
from .write import NS

__all__ = ["read_ssv", "read_system", "check_system", "require_applied", "require_carcosim_system",
           "require_runnable", "model_name", "System", "Component", "COMPONENT_NAME"]

COMPONENT_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
MAX_MAP_ENTRIES = 10_000  # entries of a connection's mapping transformation


def _xml(data: bytes):
    """The root element of the XML ``data``, parsed by lxml, as fmpy parses these files (so no second XML library
    is loaded for them): comments and processing instructions dropped (as ElementTree drops them), nothing read
    from the network, no external entity loaded. A parser per call: lxml's are not to be shared between threads.
    Malformed XML raises ``etree.XMLSyntaxError``."""
    return etree.fromstring(data, etree.XMLParser(remove_comments=True, remove_pis=True, resolve_entities=False,
                                                  no_network=True))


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
    if not isinstance(path_or_bytes, (bytes, bytearray)):
        origin = origin or str(path_or_bytes)
    return _ssv_values(_ssv_root(path_or_bytes, origin), origin)


def _ssv_root(path_or_bytes, origin: str):
    """The root element of an .ssv (a path, read with the XML limit, or its bytes)."""
    try:
        if isinstance(path_or_bytes, (bytes, bytearray)):
            return _xml(bytes(path_or_bytes))
        return _xml(read_bounded(path_or_bytes, MAX_XML_BYTES, "a parameter set (.ssv)", SspError))
    except (etree.XMLSyntaxError, OSError) as e:
        raise SspError(f"{origin}: not a readable parameter set (.ssv): {e}") from None


def _ssv_values(root, origin: str) -> dict:
    """The ``{name: value}`` of an .ssv's root element."""
    if root.tag != f"{{{NS['ssv']}}}ParameterSet":
        raise SspError(f"{origin}: root element must be ssv:ParameterSet, got {root.tag}")
    values = {}
    for p in root.iter(f"{{{NS['ssv']}}}Parameter"):
        name = p.get("name")
        if not name or len(p) == 0:
            raise SspError(f"{origin}: a parameter without a name or a value")
        if name in values:  # which one counts would be up to the reader: the last, silently, before
            raise SspError(f"{origin}: parameter {excerpt(name)} is bound twice in this parameter set")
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
        if tag in ("String", "Enumeration") and isinstance(raw, str):  # an enumeration binds its item's name
            return raw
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
    # connections with the system's own connectors at one end (SSP: no startElement or endElement), as in connections
    boundary: list = field(default_factory=list)
    # elements that are no FMU (a nested ssd:System, a nested .ssp, a signal dictionary): (name, what it is)
    unsupported: list = field(default_factory=list)
    # what the .ssp asks that carcosim's master does not do, each naming the file and where: a mapping
    # transformation on a connection, a parameter mapping, a connection into a parameter (an execution refuses it)
    unapplied: list = field(default_factory=list)
    # (component, connector) -> the unit its SystemStructure.ssd declares; the units the .ssd defines ({name: Unit})
    connector_units: dict = field(default_factory=dict)
    unit_defs: dict = field(default_factory=dict)
    # a connection's ends -> its LinearTransformation (factor, offset); the ends of those that suppress unit conversion
    linear: dict = field(default_factory=dict)
    suppressed: set = field(default_factory=set)
    # a connection's ends -> its Integer or Boolean MappingTransformation: (kind, {source value: target value})
    mappings: dict = field(default_factory=dict)
    stop_declared: bool = True  # False: the DefaultExperiment gives no stopTime (stop holds carcosim's 20 s)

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

    The archive is opened once and every member it names is read with the limits of
    :mod:`carcosim.io.archives`: SystemStructure.ssd and each .ssv bound by a component are validated against the
    SSP 1.0 schemas (fmpy's copies of the standard's .xsd files, as ``fmpy.ssp.ssd.read_ssd`` validates them, each
    parsed once per process), then read. What the .ssp asks and carcosim's master does not do (an enumeration
    mapping on a connection, a parameter mapping on a binding, a connection into a parameter) is listed in
    :attr:`System.unapplied`: ``carcosim validate`` warns of it and an execution refuses to run the system.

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
        SystemStructure.ssd or .ssv, a component name that is not an identifier, a missing FMU or parameter set, a
        dangling or mistyped connection, an input with two drivers, a bound value outside its domain.
    """
    ssp_path = Path(ssp_path)
    with open_archive(ssp_path, "an SSP archive") as z:
        names = set(z.namelist())
        if "SystemStructure.ssd" not in names:
            raise SspError(f"{ssp_path}: no SystemStructure.ssd at the root of the archive")
        root = _valid_xml(read_member(z, "SystemStructure.ssd", ssp_path), "SystemStructureDescription.xsd",
                          f"{ssp_path}: SystemStructure.ssd is not valid SSP 1.0")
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
            if not math.isfinite(start) or (stop is not None and not (math.isfinite(stop) and stop > start)):
                raise SspError(f"{ssp_path}: the DefaultExperiment runs from startTime {start!r} to stopTime "
                               f"{stop!r}: its stop must lie after its start (both finite)")
        top = root.find("ssd:System", NS)  # the schema requires it
        unapplied: list = []
        system_values, _set = _bound_values(z, ssp_path, names, top, unapplied, what="system")
        all_connections = []
        transformed = {}  # a connection's ends -> a transformation not applied (a MappingTransformation)
        linear = {}  # a connection's ends -> its LinearTransformation's (factor, offset)
        mappings = {}  # a connection's ends -> ("Integer" or "Boolean", {source value: target value})
        suppressed = set()  # the ends of the connections with suppressUnitConversion="true"
        for c in top.iterfind("ssd:Connections/ssd:Connection", NS):
            ends = (c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
            all_connections.append(ends)
            if c.get("suppressUnitConversion") in ("true", "1"):
                suppressed.add(ends)
            for t in c:
                kind = etree.QName(t).localname
                if kind == "LinearTransformation":
                    linear[ends] = _linear(t, ssp_path, ends)
                elif kind in ("IntegerMappingTransformation", "BooleanMappingTransformation"):
                    mappings[ends] = _mapping(t, kind, ssp_path, ends)
                elif kind.endswith("Transformation"):
                    transformed[ends] = kind
        unit_defs = ssd_units(root, NS, str(ssp_path))
        with HeldInterrupt():  # made and its clean-up registered in one piece
            workdir = tempfile.TemporaryDirectory(prefix=temp_prefix("ssp"))
        components = []
        unsupported = []
        units: dict = {}  # (component, connector) -> the unit its SystemStructure.ssd declares
        try:
            seen = set()
            for i, el in enumerate(top.iterfind("ssd:Elements/*", NS)):
                name = el.get("name")
                what = _unsupported_element(el)
                if what:
                    unsupported.append((name, what))
                    continue
                if not isinstance(name, str) or not COMPONENT_NAME.fullmatch(name):
                    raise SspError(f"{ssp_path}: component name {name!r} must be an identifier (a letter or _, "
                                   "then letters, digits or _; carcosim names columns and parameters INSTANCE.NAME)")
                if name in seen:
                    raise SspError(f"{ssp_path}: two components are named {name!r}")
                seen.add(name)
                src = el.get("source")
                if src is None or src not in names:
                    raise SspError(f"{ssp_path}: component {name!r}: FMU {src!r} is missing from the archive")
                fmu_file = Path(workdir.name) / f"component{i}-{name}.fmu"  # a name checked above, never a path
                copy_member(z, src, fmu_file, ssp_path)
                params, set_name = _bound_values(z, ssp_path, names, el, unapplied)
                components.append(Component(name, fmu_file, _connectors(el), params, set_name))
                units.update({(name, con): unit for con, unit in _connector_units(el).items()})
        except BaseException:
            workdir.cleanup()
            raise
    skipped = {name for name, _what in unsupported}
    touches = [c for c in all_connections if c[0] in skipped or c[2] in skipped]
    unapplied += [f"{ssp_path}: connection {_connection_name(c)} has a {kind}" for c, kind in transformed.items()
                  if c not in touches]
    boundary = [c for c in all_connections if c not in touches and (c[0] is None or c[2] is None)]
    connections = [c for c in all_connections if c not in touches and c not in boundary]
    kinds = {c.name: {n: k for n, k, _t in c.connectors} for c in components}
    for c in connections:
        start_kind, end_kind = kinds.get(c[0], {}).get(c[1]), kinds.get(c[2], {}).get(c[3])
        if end_kind == "parameter" or start_kind in ("parameter", "calculatedParameter"):
            unapplied.append(f"{ssp_path}: connection {_connection_name(c)} joins a {start_kind} to a {end_kind} (a "
                             "connected parameter takes its value at initialization; the master exchanges outputs "
                             "and inputs at each step only)")
    system = System(top.get("name") or ssp_path.stem, components, connections, start,
                    stop if stop is not None else 20.0, step, workdir, boundary, unsupported, unapplied,
                    units, unit_defs, linear, suppressed, mappings, stop is not None)
    system_connectors = {n: (k, t) for n, k, t in _connectors(top)}
    try:
        _check_connections(ssp_path, system, system_connectors)
        _apply_system_values(ssp_path, system, system_values, system_connectors)
        for c in system.components:
            _check_bindings(ssp_path, c)
    except BaseException:
        system.close()
        raise
    return system


def _linear(element, ssp_path, ends) -> tuple[float, float]:
    """The ``(factor, offset)`` of a connection's LinearTransformation (SSP 1.0 defaults 1 and 0), finite."""
    try:
        factor, offset = float(element.get("factor", "1")), float(element.get("offset", "0"))
    except ValueError:
        factor = offset = math.nan
    if not (math.isfinite(factor) and math.isfinite(offset)):
        raise SspError(f"{ssp_path}: connection {_connection_name(ends)}: its LinearTransformation's factor "
                       f"{element.get('factor')!r} and offset {element.get('offset')!r} must be finite numbers")
    return factor, offset


def _mapping(element, kind: str, ssp_path, ends) -> tuple[str, dict]:
    """``(kind, {source: target})`` of an Integer or Boolean MappingTransformation: its MapEntry elements (the
    schema requires at least one), a source mapped once."""
    typ = "Integer" if kind.startswith("Integer") else "Boolean"
    table: dict = {}
    for k, entry in enumerate(element.iterfind("ssc:MapEntry", NS)):
        if k == MAX_MAP_ENTRIES:  # the step loop looks a value up in the table at every step
            raise SspError(f"{ssp_path}: connection {_connection_name(ends)}: its {kind} has more than "
                           f"{MAX_MAP_ENTRIES} entries")
        try:
            src, dst = (_ssv_value(typ, entry.get(k), k, ssp_path) for k in ("source", "target"))
        except SspError:
            raise SspError(f"{ssp_path}: connection {_connection_name(ends)}: its {kind} maps "
                           f"{excerpt(str(entry.get('source')))} to {excerpt(str(entry.get('target')))}: not "
                           f"{typ} values") from None
        if src in table:
            raise SspError(f"{ssp_path}: connection {_connection_name(ends)}: its {kind} maps {src!r} twice")
        table[src] = dst
    return typ, table


def _valid_xml(data: bytes, schema_name: str, what: str):
    """The root element of ``data`` (:func:`_xml`), valid against the SSP 1.0 schema ``schema_name``; else
    :class:`SspError` starting with ``what``, naming the first problems and their lines."""
    from .._private import ssp_schema

    try:
        root = _xml(data)
    except etree.XMLSyntaxError as e:
        raise SspError(f"{what}: {e}") from None
    schema = ssp_schema(schema_name)
    if not schema.validate(root):
        errors = list(schema.error_log)
        listed = "; ".join(f"line {e.line}, column {e.column}: {e.message}" for e in errors[:3])
        raise SspError(f"{what}: {listed}{f' (and {len(errors) - 3} more)' if len(errors) > 3 else ''}")
    return root


def _connectors(owner) -> list:
    """``(name, kind, type)`` of the connectors of a component or system element; ``type`` is the local name of its
    type element (``Real``, ``Integer``, ...), None when it has none."""
    out = []
    for con in owner.iterfind("ssd:Connectors/ssd:Connector", NS):
        kinds = [etree.QName(t).localname for t in con if t.tag.startswith(f"{{{NS['ssc']}}}")]
        out.append((con.get("name"), con.get("kind"), next((k for k in kinds if k in _CONNECTOR_TYPES), None)))
    return out


_CONNECTOR_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")


def _connector_units(owner) -> dict:
    """``{connector: unit}`` of the connectors of a component element that declare a unit on their type."""
    units = {}
    for con in owner.iterfind("ssd:Connectors/ssd:Connector", NS):
        if len(con) and con[0].get("unit"):
            units[con.get("name")] = con[0].get("unit")
    return units


def _bound_values(z, ssp_path, names: set, el, unapplied: list, what: str = "component") -> tuple[dict, str | None]:
    """The parameter values the bindings of the component (or system) ``el`` give (each binding's prefix prepended
    to its names), from a bound .ssv (validated against the SSP 1.0 schema) or inline, and the name of the last
    parameter set bound."""
    name = el.get("name")
    params: dict = {}
    set_name = None
    for b in el.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        prefix = b.get("prefix") or ""
        ref = b.get("source")
        if ref is not None:
            if ref not in names:
                raise SspError(f"{ssp_path}: {what} {name!r}: parameter set {ref!r} is missing")
            origin = f"{ssp_path}!{ref}"
            sets = [_valid_xml(read_member(z, ref, ssp_path), "SystemStructureParameterValues.xsd",
                               f"{origin}: not a valid SSP 1.0 parameter set (.ssv)")]
        else:  # inline: ssd:ParameterValues holding an ssv:ParameterSet
            origin = f"{ssp_path}: {what} {name!r}, inline binding"
            sets = b.findall("ssd:ParameterValues/ssv:ParameterSet", NS)
        for ps in sets:
            params.update(_prefixed(_ssv_values(ps, origin), prefix))
            set_name = ps.get("name") or set_name
        if b.find("ssd:ParameterMapping", NS) is not None:
            unapplied.append(f"{ssp_path}: {what} {name!r}: a ParameterMapping on a parameter binding")
    return params, set_name


def _apply_system_values(ssp_path, system: System, values: dict, connectors: dict) -> None:
    """The values the system's own parameter bindings give, onto its components (over their own bindings: the
    system that holds a component parametrizes it): a value bound to a connector of the system reaches every
    component connector it is connected to (a system input or parameter held at that value); a name
    ``COMPONENT.VARIABLE`` reaches that component's variable."""
    by_name = {c.name: c for c in system.components}
    for name, value in values.items():
        if name in connectors:
            for s, sc, e, ec in system.boundary:
                if s is None and sc == name and e in by_name:
                    by_name[e].parameters[ec] = value
            continue
        element, dot, rest = name.partition(".")
        if not dot or element not in by_name:
            raise SspError(f"{ssp_path}: the system binds {excerpt(name)}, which is neither one of its connectors "
                           f"({', '.join(connectors) or 'none'}) nor COMPONENT.VARIABLE of one of its components "
                           f"({', '.join(by_name) or 'none'})")
        by_name[element].parameters[rest] = value


def _connection_name(ends: tuple) -> str:
    s, sc, e, ec = ends
    return f"{s + '.' if s else ''}{sc} -> {e + '.' if e else ''}{ec}"


def model_name(fmu: Path) -> str | None:
    """The modelName of an FMU's model description, None when unreadable: read from its root element's start tag
    alone (the archive opened within its limits, the member read as a stream up to that tag; a description of
    200 000 variables made a tree of 200 MB for this one attribute).

    Parameters
    ----------
    fmu : path
        The .fmu.

    Returns
    -------
    str or None
        Its modelName.
    """
    try:
        with open_archive(fmu, "an FMU") as z, z.open("modelDescription.xml") as f:
            for _event, root in etree.iterparse(f, events=("start",), remove_comments=True, remove_pis=True,
                                                resolve_entities=False, no_network=True):
                return root.get("modelName")
    except (SspError, KeyError, OSError, zipfile.BadZipFile, etree.XMLSyntaxError):
        return None
    return None


def _check_bindings(ssp_path, component: Component) -> None:
    """The parameter values an .ssp binds on one of carcosim's FMUs: known names, values in their domains."""
    spec = FMUS.get(model_name(component.fmu) or "")
    if spec is None or not component.parameters:
        return
    for name, value in component.parameters.items():
        try:
            check_parameter(spec.parameters, spec.domains, name, value)
        except InvalidParameter as e:
            raise SspError(f"{ssp_path}: component {component.name!r} binds {component.name}.{name} = {value!r}: "
                           f"{e.reason}") from None


def _unsupported_element(el) -> str | None:
    """What an element of the system is when it is not an FMU component (None for an FMU)."""
    kind = etree.QName(el).localname
    if kind != "Component":
        return "a nested system" if kind == "System" else f"a {kind}"
    implementation = el.get("type") or "application/x-fmu-sharedlibrary"
    return None if implementation == "application/x-fmu-sharedlibrary" else f"a component of type {implementation!r}"


def _prefixed(values: dict, prefix: str) -> dict:
    """The names of a binding as they resolve: SSP 1.0 prepends the binding's ``prefix`` to every name of its
    parameter source (a set of bare names bound at system level with ``prefix="element."`` targets that element)."""
    return {prefix + name: value for name, value in values.items()} if prefix else values


_SOURCES = ("output", "calculatedParameter", "parameter", "inout")  # a connection's start (SSP 1.0, 5.3.5)
_SINKS = ("input", "parameter", "inout")  # and its end
_SYSTEM_SOURCES = ("input", "parameter", "inout")  # the system's own connectors, seen from inside
_SYSTEM_SINKS = ("output", "calculatedParameter", "inout")


def _check_connections(ssp_path, system: System, system_connectors: dict | None = None) -> None:
    """Every connection's ends exist, go from a source to a sink (SSP 1.0, 5.3.5), agree in type, and an input
    has one driver. The system's own connectors (an end without element) count as sources when they are its
    inputs and as sinks when they are its outputs."""
    by_name: dict = {c.name: {n: (k, t) for n, k, t in c.connectors} for c in system.components}
    by_name[None] = system_connectors or {}
    drivers: dict[tuple, str] = {}
    for s, sc, e, ec in system.connections + system.boundary:
        name = _connection_name((s, sc, e, ec))
        if (e, ec) in drivers:
            raise SspError(f"{ssp_path}: input {e}.{ec} has two drivers ({drivers[e, ec]} and {s}.{sc}); an input "
                           "takes its value from one output")
        drivers[e, ec] = f"{s}.{sc}"
        for elem, con, role in ((s, sc, "start"), (e, ec, "end")):
            if elem not in by_name:
                raise SspError(f"{ssp_path}: connection {name}: unknown {role} element {elem!r}")
            if con not in by_name[elem]:
                owner = "the system" if elem is None else repr(elem)
                raise SspError(f"{ssp_path}: connection {name}: {owner} has no connector {con!r}")
        (sk, st), (ek, et) = by_name[s][sc], by_name[e][ec]
        if st is not None and et is not None and st != et:
            raise SspError(f"{ssp_path}: connection {name}: type mismatch ({st} -> {et})")
        sources, sinks = (_SYSTEM_SOURCES if s is None else _SOURCES), (_SYSTEM_SINKS if e is None else _SINKS)
        if sk not in sources or ek not in sinks:
            raise SspError(f"{ssp_path}: connection {name} must go from an output to an input (SSP 1.0, 5.3.5: "
                           f"from a source connector to a sink), not from {sk!r} to {ek!r}")


def require_applied(system: System) -> None:
    """Refuse a system with what carcosim's master does not apply (:attr:`System.unapplied`): run without it, the
    system would compute something else than its .ssp describes. The master refuses it so (``Execution``), and so do
    the commands that run it many times, before their first run (:func:`check_system`).

    Raises
    ------
    SspError
        Naming each part not applied, and where.
    """
    unapplied = system.unapplied + [f"element {name!r}, {what}" for name, what in system.unsupported]
    if unapplied:
        raise SspError("; ".join(unapplied) + ": carcosim's master does not apply "
                       f"{'this' if len(unapplied) == 1 else 'these'}, so it does not run the system "
                       "('carcosim validate' lists what it does not apply)")


def require_runnable(system: System, ssp_path, carcosim: bool = True) -> None:
    """Refuse a system the master cannot run as its .ssp describes it, before the first step: not carcosim's
    (:func:`require_carcosim_system`, for the commands that run the paper's loop), with what the master does not
    apply (:func:`require_applied`), or a connection whose units do not convert
    (:func:`~carcosim.ssp.units.check_connection_units`, as ``carcosim validate`` judges them).

    Parameters
    ----------
    system : System
        The system read.
    ssp_path : path
        Its .ssp, for messages.
    carcosim : bool, optional
        Require CarIsmc's components (the default: the paper's scenarios, sweeps and the study run on it).

    Raises
    ------
    SspError
        As those do.
    """
    if carcosim:
        require_carcosim_system(system, ssp_path)
    require_applied(system)
    problems = check_connection_units(system)
    if problems:
        raise SspError(f"{ssp_path}: " + "; ".join(problems))


def require_carcosim_system(system: System, ssp_path) -> None:
    """Refuse a system that is not carcosim's (its components must be ``plant`` and ``controller``): a foreign
    .ssp is valid input to ``carcosim run`` and ``carcosim validate``, not to the commands that run the paper's
    scenarios many times (sweep, study).

    Parameters
    ----------
    system : System
        As :func:`read_system` returns it.
    ssp_path : path
        Its file, for the message.

    Raises
    ------
    SspError
        Other components.
    """
    from .write import COMPONENTS  # the system's own definition

    want = sorted(name for name, _model in COMPONENTS)
    have = sorted(c.name for c in system.components)
    if have != want:
        raise SspError(f"{ssp_path}: not a carcosim system: its components are {', '.join(have) or 'none'}, where "
                       "the paper's scenarios, sweeps and study run " + " and ".join(
                           f"{n!r} ({m})" for n, m in COMPONENTS)
                       + "; 'carcosim run --ssp FILE' runs any system, 'carcosim validate' checks any SSP")


def check_system(ssp_path, carcosim: bool = True) -> None:
    """Read the .ssp ``ssp_path`` and check that the master runs it (:func:`require_runnable`: carcosim's system
    unless ``carcosim`` is false, all of it applied, its units convertible), then let it go: what a command that
    runs it many times (a sweep, the study) does before its first run, so that a broken or foreign file is one
    clear refusal, not a table of failed runs.

    Parameters
    ----------
    ssp_path : path
        The .ssp.
    carcosim : bool, optional
        Require CarIsmc's components (the paper's sweeps and the study; a sweep of another system does not).

    Raises
    ------
    SspError
        As :func:`read_system`, a system that is not carcosim's, or one with what the master does not apply.

    A file checked once is not read again in the same process while its identity
    (:func:`~carcosim.io.atomic.file_identity`) stays the same: the CLI checks before it says anything, the sweep or
    study again as it starts.
    """
    identity = _identity(ssp_path)
    if identity is not None and (identity, carcosim) in _CHECKED:
        return
    with HeldInterrupt():  # a short read: a signal waits until its folder is gone again
        system = read_system(ssp_path)
        try:
            require_runnable(system, ssp_path, carcosim)
        finally:
            system.close()
    if identity is not None and identity == _identity(ssp_path):  # unchanged while it was read
        _CHECKED.add((identity, carcosim))


_CHECKED: set = set()  # identities of the .ssp files check_system passed in this process


def _identity(path) -> tuple | None:
    try:
        return file_identity(path)
    except OSError:
        return None  # read_system says why
