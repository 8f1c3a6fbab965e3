"""Validating an .ssp check by check: the archive, the system structure, every referenced FMU, units, bindings."""

from __future__ import annotations

from pathlib import Path
from xml.etree import ElementTree as ET

from ..errors import SspError
from ..fmu.validate import Checks, check_fmu
from ..io.archives import open_archive, read_member
from .read import read_system
from .write import NS

__all__ = ["check_ssp"]


def _ssd_units(ssd: bytes) -> dict:
    """``{(component, connector): unit}`` as SystemStructure.ssd declares them (connectors without a unit left out)."""
    units = {}
    for comp in ET.fromstring(ssd).iterfind(".//ssd:Component", NS):
        for con in comp.iterfind("ssd:Connectors/ssd:Connector", NS):
            if len(con) and con[0].get("unit"):
                units[comp.get("name"), con.get("name")] = con[0].get("unit")
    return units


def check_ssp(path, smoke: bool = False) -> list:
    """Every check of an .ssp, passed or not: ``[{"check": name, "pass": bool, "detail": text}, ...]``.

    In order (a failed one stops those that need it): the archive within carcosim's limits; the system structure
    (SSP 1.0 schema, every component's FMU present, every connection's endpoints and types, one driver per input,
    the bound values of carcosim's FMUs within their domains); every referenced FMU (:func:`check_fmu`, with a
    smoke run when ``smoke``); the units of every connector against its FMU's variable and of both ends of every
    connection; the names of every parameter binding against the FMU's parameters.

    Parameters
    ----------
    path : path
        The .ssp.
    smoke : bool, optional
        Also smoke-run every FMU.

    Returns
    -------
    list of dict
        ``{check, pass, detail}`` in order.
    """
    from fmpy import read_model_description  # lazy: start-up time

    path = Path(path)
    out = Checks()
    record = out.record
    try:
        with open_archive(path, "an SSP archive") as z:
            ssd = read_member(z, "SystemStructure.ssd", path) if "SystemStructure.ssd" in z.namelist() else b""
        problems = []
    except SspError as e:
        problems, ssd = [str(e)], b""
    if not record("archive", problems, "zip archive within the limits"):
        return out
    try:
        system = read_system(path)
    except SspError as e:
        record("system structure", [str(e)], "")
        return out
    try:
        record("system structure", [], f"SSP 1.0 schema; {len(system.components)} components, "
               f"{len(system.connections)} connections, one driver per input, bindings within their domains")
        variables = {}
        for c in system.components:
            checks = check_fmu(c.fmu, smoke)
            failed = [f"{x['check']}: {x['detail']}" for x in checks if not x["pass"]]
            record(f"component {c.name}", failed, f"{len(checks)} FMU checks passed")
            if not failed:
                variables[c.name] = {v.name: v for v in read_model_description(str(c.fmu)).modelVariables}
        declared = _ssd_units(ssd)
        unit_problems = []
        for (comp, con), unit in sorted(declared.items()):
            var = variables.get(comp, {}).get(con)
            if var is not None and (var.unit or "") != unit:
                unit_problems.append(f"{comp}.{con} is declared in {unit!r} but the FMU's variable is in "
                                     f"{var.unit or 'no unit'!r}")
        for src, src_con, dst, dst_con in system.connections:
            a, b = declared.get((src, src_con)), declared.get((dst, dst_con))
            if a != b:
                unit_problems.append(f"connection {src}.{src_con} -> {dst}.{dst_con} joins {a!r} to {b!r}")
        record("units", unit_problems, f"{len(declared)} connectors agree with their FMUs and across connections")
        binding_problems = []
        for c in system.components:
            known = variables.get(c.name)
            if known is None:
                continue
            for name in sorted(c.parameters):
                v = known.get(name)
                if v is None:
                    binding_problems.append(f"{c.name} binds {name!r}, which its FMU does not have")
                elif v.causality != "parameter":
                    binding_problems.append(f"{c.name} binds {name!r}, a {v.causality} of its FMU, not a parameter")
        n = sum(len(c.parameters) for c in system.components)
        record("parameter bindings", binding_problems, f"{n} bound values name parameters of their FMUs")
    finally:
        system.close()
    return out
