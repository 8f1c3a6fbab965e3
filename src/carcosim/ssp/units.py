"""The units of an SSP system and what a connection does to a value: the unit conversion between its two ends
(SSP 1.0, 5.3.5: automatic unless the connection suppresses it) followed by its ``LinearTransformation``, as one
affine map ``target = k * source + c``.

A unit is known by its definition: the SystemStructure.ssd's ``ssd:Units`` or the FMU's ``UnitDefinitions``, each a
``BaseUnit`` of SI exponents with a factor and an offset (a value ``v`` in the unit is ``factor * v + offset`` in SI).
Two units convert into one another when their exponents are the same. The unit of a connection's end is its FMU
variable's where the variable declares one, else the connector's (the Reference FMUs declare none); where both
declare one, they must be the same or convertible. The master (:class:`~carcosim.cosim.Execution`) and
``carcosim validate`` judge a connection by the same function, :func:`connection_map`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import SspError

__all__ = ["Unit", "BASE_UNITS", "KINDS", "ssd_units", "fmu_units", "variable_unit", "end_unit", "connection_map",
           "connection_link", "check_connection_units", "IDENTITY"]

BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
IDENTITY = (1.0, 0.0)


@dataclass(frozen=True)
class Unit:
    """A unit's definition: SI exponents (in :data:`BASE_UNITS` order), factor and offset to SI."""

    name: str
    exponents: tuple
    factor: float = 1.0
    offset: float = 0.0


def _unit(name: str, base, where: str) -> Unit:
    """A :class:`Unit` from a BaseUnit-like element or object (``get`` for XML, attributes for fmpy's)."""
    def attr(key, default):
        value = base.get(key) if hasattr(base, "get") else getattr(base, key, None)
        return default if value is None else value

    try:
        exponents = tuple(int(attr(k, 0)) for k in BASE_UNITS)
        factor, offset = float(attr("factor", 1.0)), float(attr("offset", 0.0))
    except (TypeError, ValueError):
        raise SspError(f"{where}: unit {name!r} has a BaseUnit that is not numbers") from None
    if not (math.isfinite(factor) and factor != 0.0 and math.isfinite(offset)):
        raise SspError(f"{where}: unit {name!r} has the BaseUnit factor {factor!r} and offset {offset!r}: the "
                       "factor must be finite and non-zero, the offset finite")
    return Unit(name, exponents, factor, offset)


def ssd_units(root, ns: dict, where: str) -> dict:
    """``{name: Unit}`` of a SystemStructureDescription element's ``ssd:Units`` (a unit without a BaseUnit is left
    out: it is a name, convertible to nothing but itself).

    Parameters
    ----------
    root : lxml element
        The SystemStructureDescription.
    ns : dict
        The SSP namespaces (``ssd``, ``ssc``).
    where : str
        The file, for messages.

    Returns
    -------
    dict
        ``{name: Unit}``.

    Raises
    ------
    SspError
        A BaseUnit that is not numbers, a zero or non-finite factor, a non-finite offset.
    """
    units = {}
    for u in root.iterfind("ssd:Units/ssc:Unit", ns):
        base = u.find("ssc:BaseUnit", ns)
        if base is not None and u.get("name"):
            units[u.get("name")] = _unit(u.get("name"), base, where)
    return units


def fmu_units(model_description, where: str) -> dict:
    """``{name: Unit}`` of an FMU's unit definitions.

    Parameters
    ----------
    model_description : fmpy ModelDescription
        The FMU's.
    where : str
        The component, for messages.

    Returns
    -------
    dict
        ``{name: Unit}``.

    Raises
    ------
    SspError
        As :func:`ssd_units`.
    """
    units = {}
    for u in getattr(model_description, "unitDefinitions", None) or ():
        if getattr(u, "baseUnit", None) is not None and u.name:
            units[u.name] = _unit(u.name, u.baseUnit, where)
    return units


def variable_unit(variable) -> str | None:
    """The unit an fmpy model variable declares (itself, or through its declared type), None without one.

    Parameters
    ----------
    variable : fmpy model variable
        The variable.

    Returns
    -------
    str or None
        Its unit.
    """
    unit = getattr(variable, "unit", None)
    if not unit and getattr(variable, "declaredType", None) is not None:
        unit = getattr(variable.declaredType, "unit", None)
    return unit or None


def end_unit(connector_unit: str | None, variable, units: dict, where: str) -> str | None:
    """The unit of one end of a connection: its FMU variable's when it declares one (the value the FMU reads or
    writes is in it), else its connector's.

    Parameters
    ----------
    connector_unit : str or None
        The unit its connector declares.
    variable : fmpy model variable or None
        The FMU variable it names.
    units : dict
        ``{name: Unit}`` known.
    where : str
        ``INSTANCE.CONNECTOR``, for messages.

    Returns
    -------
    str or None
        The unit, None without one.

    Raises
    ------
    SspError
        Both declare units that do not convert into one another.
    """
    declared = variable_unit(variable) if variable is not None else None
    if declared and connector_unit and declared != connector_unit:
        _factor(connector_unit, declared, units, f"{where}: the connector's unit {connector_unit!r} and its FMU "
                f"variable's unit {declared!r}")
    return declared or connector_unit


def _factor(a: str, b: str, units: dict, what: str) -> tuple[float, float]:
    """``(k, c)`` with ``value in b = k * (value in a) + c``."""
    ua, ub = units.get(a), units.get(b)
    missing = [n for n, u in ((a, ua), (b, ub)) if u is None]
    if ua is None or ub is None:
        raise SspError(f"{what}: unknown unit {', '.join(repr(n) for n in missing)} (defined neither in the "
                       "SystemStructure.ssd's Units nor in the FMU's UnitDefinitions), so it converts to nothing")
    if ua.exponents != ub.exponents:
        def dims(u):
            return " ".join(f"{k}^{e}" for k, e in zip(BASE_UNITS, u.exponents, strict=True) if e) or "1"
        raise SspError(f"{what}: {a!r} ({dims(ua)}) and {b!r} ({dims(ub)}) are not of one dimension")
    k = ua.factor / ub.factor
    return k, (ua.offset - ub.offset) / ub.factor


def connection_map(name: str, start_unit: str | None, end_unit_: str | None, units: dict, linear=None,
                   suppress: bool = False) -> tuple[float, float]:
    """What a connection does to a value, ``(k, c)`` for ``target = k * source + c``: the unit conversion from
    ``start_unit`` to ``end_unit_`` (none when either end has no unit, both are the same, or ``suppress``), then the
    ``LinearTransformation`` ``linear = (factor, offset)`` (SSP 1.0: ``target = factor * source + offset``, the
    source already converted). :data:`IDENTITY` when it does nothing.

    Parameters
    ----------
    name : str
        The connection, for messages.
    start_unit, end_unit_ : str or None
        The units of its ends (:func:`end_unit`).
    units : dict
        ``{name: Unit}``: the definitions that are known (the system's and both FMUs').
    linear : tuple of 2 float, optional
        Its LinearTransformation.
    suppress : bool, optional
        Its ``suppressUnitConversion``.

    Returns
    -------
    tuple of 2 float
        ``(k, c)``.

    Raises
    ------
    SspError
        An unknown unit or units of two dimensions, naming the connection.
    """
    k, c = IDENTITY
    if not suppress and start_unit and end_unit_ and start_unit != end_unit_:
        k, c = _factor(start_unit, end_unit_, units, f"connection {name}")
    if linear is not None:
        factor, offset = linear
        if (k, c) == IDENTITY:
            k, c = float(factor), float(offset)
        else:
            k, c = factor * k, factor * c + offset
    if not (math.isfinite(k) and math.isfinite(c)):
        raise SspError(f"connection {name}: its transformation target = {k!r} * source + {c!r} is not finite")
    return k, c


# the FMI types the master exchanges, by the kind it exchanges them as (FMI 3.0's Float64 and Int32 are FMI 2.0's
# Real and Integer)
KINDS = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean", "Float64": "Real", "Int32": "Integer"}


def connection_link(system, ends, start_md, end_md) -> tuple:
    """What the connection ``ends`` of ``system`` does to a value: ``(kind, how)``, ``kind`` the exchange type of
    both ends (:data:`KINDS`), ``how`` for a Real ``(k, c)`` of :func:`connection_map` (its units resolved against
    the .ssd's unit definitions and those of the FMUs at its ends, ``start_md`` and ``end_md``, fmpy's model
    descriptions; each end's unit checked against its FMU variable's, :func:`end_unit`), for an Integer or a
    Boolean the ``{source: target}`` of its MappingTransformation, or None. What the master applies and what
    ``carcosim validate`` reports, by one function.

    Parameters
    ----------
    system : System
        As :func:`~carcosim.ssp.read_system` returns it.
    ends : tuple
        ``(start element, start connector, end element, end connector)``.
    start_md, end_md : fmpy ModelDescription
        The FMUs of the start and the end.

    Returns
    -------
    tuple
        ``(kind, how)``.

    Raises
    ------
    SspError
        Ends of two kinds (or one the master does not exchange), a transformation that does not fit the kind, an
        unknown unit or units of two dimensions; naming the connection.
    """
    src, sc, dst, dc = ends
    name = f"{src}.{sc} -> {dst}.{dc}"
    start_vars = {v.name: v for v in start_md.modelVariables}
    end_vars = start_vars if end_md is start_md else {v.name: v for v in end_md.modelVariables}
    a, b = start_vars.get(sc), end_vars.get(dc)
    if a is None or b is None:
        raise SspError(f"connection {name}: the FMU of {src if a is None else dst!r} has no variable "
                       f"{sc if a is None else dc!r}")
    ka, kb = KINDS.get(a.type), KINDS.get(b.type)
    if ka is None or kb is None or ka != kb:
        raise SspError(f"connection {name} joins an FMI {a.type} to an FMI {b.type}: the master connects a Real "
                       "(Float64), Integer (Int32) or Boolean to one of its own kind")
    mapping = system.mappings.get(ends)
    if ka != "Real":
        if ends in system.linear:
            raise SspError(f"connection {name} joins two {ka}s through a LinearTransformation: SSP 1.0 transforms "
                           "continuous values so")
        if mapping is not None and mapping[0] != ka:
            raise SspError(f"connection {name} joins {ka}s through a {mapping[0]}MappingTransformation: a mapping "
                           "applies to connections of its type")
        return ka, (mapping[1] if mapping is not None else None)
    if mapping is not None:
        raise SspError(f"connection {name} joins Reals through a {mapping[0]}MappingTransformation: a mapping "
                       "applies to connections of its type")
    units = {**system.unit_defs, **fmu_units(start_md, src), **fmu_units(end_md, dst)}
    start = end_unit(system.connector_units.get((src, sc)), a, units, f"{src}.{sc}")
    end = end_unit(system.connector_units.get((dst, dc)), b, units, f"{dst}.{dc}")
    return ka, connection_map(name, start, end, units, system.linear.get(ends), ends in system.suppressed)


def check_connection_units(system, descriptions=None) -> list:
    """The problems of every connection (:func:`connection_link`: kinds, transformations, units), each naming the
    connection: what ``carcosim validate`` lists, and what the commands that run a system refuse before their
    first step.

    Parameters
    ----------
    system : System
        As read.
    descriptions : dict, optional
        ``{component: fmpy ModelDescription}`` already read (else read here, with the archive limits; the
        connections of a component whose description is unreadable are not judged here: loading it fails, naming
        the component).

    Returns
    -------
    list of str
        Empty when every connection converts.
    """
    from ..fmu.validate import fmpy_description  # lazy: start-up time

    if descriptions is None:  # a component whose description cannot be read is left to the run, which names it
        descriptions = {}
        for c in system.components:
            try:
                descriptions[c.name] = fmpy_description(c.fmu)
            except SspError:
                continue
    problems = []
    for ends in system.connections:
        if ends[0] in descriptions and ends[2] in descriptions:
            try:
                connection_link(system, ends, descriptions[ends[0]], descriptions[ends[2]])
            except SspError as e:
                problems.append(str(e))
    return problems
