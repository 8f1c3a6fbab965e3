"""Validating any SSP 1.0 system check by check: the archive, the system structure, every FMU (isolated), every
connector against its FMU's variable, every connection, units, parameter bindings (the last three against fmpy's
descriptions of the FMUs, read in an isolated child when one is large: :mod:`~carcosim.fmu.description`)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from ..errors import SspError
from ..fmu.description import IN_PROCESS_BYTES, capped, description_size, read_isolated
from ..fmu.validate import Checks, ValidateOptions, check_fmu, failed, fmpy_description
from ..io.archives import read_member
from .read import read_system
from .units import check_connection_units, end_unit, fmu_units

__all__ = ["check_ssp", "judge_descriptions"]

# an SSP connector type and the FMI types that it may stand for (SSP 1.0, 5.3.4)
_TYPES = {"Real": {"Real", "Float64", "Float32"},
          "Integer": {"Integer", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64"},
          "Boolean": {"Boolean"}, "String": {"String"}, "Enumeration": {"Enumeration"}, "Binary": {"Binary"}}
# a connector's kind and the causalities of the FMU variable it may name (SSP 1.0, 5.3.4: "inout" is none of FMI's)
_CAUSALITIES = {"input": {"input"}, "output": {"output"}, "parameter": {"parameter", "structuralParameter"},
                "calculatedParameter": {"calculatedParameter"}, "inout": {"input", "output"}}
_BINDABLE = {"parameter", "structuralParameter", "input"}  # a binding sets a start value: a parameter or an input


def _connector_problems(component, variables: dict) -> list:
    """Each connector of ``component`` against the FMU variable of its name: exists, causality, type."""
    problems = []
    for name, kind, typ in component.connectors:
        where = f"component {component.name!r}, connector {name!r}"
        v = variables.get(name)
        if v is None:
            problems.append(f"{where}: its FMU has no variable {name!r} (SSP 1.0, 5.3.4: a connector names a "
                            "variable of the FMU)")
            continue
        vr = f"valueReference {v.valueReference}"
        if v.causality not in _CAUSALITIES.get(kind, set()):
            problems.append(f"{where} is declared {kind!r}, but the FMU's variable ({vr}) is {v.causality!r}")
        if typ is not None and v.type not in _TYPES.get(typ, {typ}):
            problems.append(f"{where} is declared {typ}, but the FMU's variable ({vr}) is {v.type}")
    return problems


def check_ssp(path, options: ValidateOptions | None = None) -> Checks:
    """Every check of an .ssp, passed or not: ``[{"check", "status", "pass", "detail"[, "log"]}, ...]``.

    In order (a failed one stops those that need it): the archive within carcosim's limits; the system structure
    (SSP 1.0 schema, every component's FMU present, every connection's ends present, from a source to a sink and of
    one type, one driver per input, parameter bindings readable in both forms, a ``.ssv`` file or inline, and the
    values bound on carcosim's own FMUs within their domains); every FMU (:func:`~carcosim.fmu.validate.check_fmu`,
    its smoke run isolated); every connector against its FMU's variable (name, causality, type); the units of
    every connector against its FMU's variable and of both ends of every connection; the names of every parameter
    binding against the FMU's parameters. Elements that are no FMU (a nested system) are a warning, and so is what
    carcosim's master does not apply (a transformation on a connection, a parameter mapping, the system's own
    bindings).

    Parameters
    ----------
    path : path
        The .ssp.
    options : ValidateOptions, optional
        How its FMUs are checked (default: with a smoke run each).

    Returns
    -------
    Checks
        ``{check, status, pass, detail[, log]}`` in order.
    """
    options = options or ValidateOptions()
    path = Path(path)
    out = Checks()
    opened, ssd = out.archive(
        path, "an SSP archive",
        lambda z: read_member(z, "SystemStructure.ssd", path) if "SystemStructure.ssd" in z.namelist() else b"",
        lambda _ssd: "zip archive within the limits")
    if not opened:
        return out
    try:
        system = read_system(path)
    except SspError as e:
        out.record("system structure", [str(e)], "")
        return out
    try:
        out.record("system structure", [], f"SSP 1.0 schema; {len(system.components)} components, "
                   f"{len(system.connections) + len(system.boundary)} connections from sources to sinks, one "
                   "driver per input, bindings readable")
        if system.unsupported:
            out.add("elements", "warn", "not checked, carcosim checks FMU components only: " + ", ".join(
                f"{name!r} ({what})" for name, what in system.unsupported))
        if system.unapplied:  # valid SSP 1.0, which carcosim's master would not compute as described
            out.add("not applied", "warn", "valid SSP, but carcosim's master does not apply it and refuses to run "
                    "the system: " + "; ".join(u.removeprefix(f"{path}: ") for u in system.unapplied))
        passed = []
        for c in system.components:
            checks = check_fmu(c.fmu, options)
            bad = failed(checks)
            warned = [c for c in checks if c.get("status") == "warn"]
            log = [line for x in checks for line in x.get("log", ())]
            if bad:
                out.add(f"component {c.name}", "fail", "; ".join(f"{x['check']}: {x['detail']}" for x in bad), log)
            elif warned:
                out.add(f"component {c.name}", "warn", "; ".join(f"{x['check']}: {x['detail']}" for x in warned), log)
            else:
                out.add(f"component {c.name}", "pass", f"{len(checks)} FMU checks passed", log)
            if not bad:
                passed.append(c.name)
        out.extend(_against_descriptions(system, passed, options))
    finally:
        system.close()
    return out


def _against_descriptions(system, passed: list, options: ValidateOptions) -> list:
    """The checks ``connectors``, ``units`` and ``parameter bindings`` of ``system``, which read the model
    descriptions of the components ``passed`` (their FMU checks did not fail) with fmpy: in this process when each
    is small, else in an isolated child under ``options``' time and memory limits, so that fmpy's objects of a large
    description are never made in the validator's own process (:mod:`~carcosim.fmu.description`)."""
    if all(description_size(c.fmu) <= IN_PROCESS_BYTES for c in system.components if c.name in passed):
        return judge_descriptions(lambda _text: None, system, passed)
    got, why = read_isolated(_judged_into, replace(system, workdir=None), passed,
                             what="reading the FMUs' model descriptions", timeout=options.timeout,
                             memory_mib=options.memory_mib)
    if isinstance(got, list) and all(isinstance(c, dict) for c in got):
        return got
    out = Checks()
    out.add("connectors", "fail", f"{why}; connectors, units and parameter bindings not checked")
    return out


def judge_descriptions(marker, system, passed: list) -> Checks:
    """The checks ``connectors``, ``units`` and ``parameter bindings`` of ``system`` against the model descriptions
    of its components named in ``passed``, each read here with fmpy (in the isolated child for large ones:
    :func:`check_ssp`).

    Parameters
    ----------
    marker : callable
        Says what is being read.
    system : System
        As :func:`~carcosim.ssp.read_system` gave it (its FMUs extracted).
    passed : list of str
        The components whose FMU checks did not fail.

    Returns
    -------
    Checks
        The three checks.
    """
    checks = Checks()
    variables = {}
    descriptions = {}
    for c in system.components:
        if c.name in passed:
            marker(f"reading the model description of {c.name}")
            descriptions[c.name] = fmpy_description(c.fmu)
            variables[c.name] = {v.name: v for v in descriptions[c.name].modelVariables}
    connector_problems = [p for c in system.components if c.name in variables
                          for p in _connector_problems(c, variables[c.name])]
    n = sum(len(c.connectors) for c in system.components if c.name in variables)
    checks.record("connectors", capped(connector_problems), f"{n} connectors name variables of their FMUs, with "
                  "their causality and type")
    # judged as the master judges them (carcosim.ssp.units): a connector's unit against its FMU variable's
    # (the same, or convertible), and every connection's ends convertible into one another
    declared = system.connector_units
    unit_problems = []
    for (comp, con), unit in sorted(declared.items()):
        if comp in descriptions:
            units = {**system.unit_defs, **fmu_units(descriptions[comp], comp)}
            try:
                end_unit(unit, variables[comp].get(con), units, f"{comp}.{con}")
            except SspError as e:
                unit_problems.append(str(e))
    unit_problems += check_connection_units(system, descriptions)
    checks.record("units", capped(list(dict.fromkeys(unit_problems))), f"{len(declared)} connectors agree with "
                  "their FMUs and every connection's units convert")
    binding_problems = []
    for c in system.components:
        known = variables.get(c.name)
        if known is None:
            continue
        for name in sorted(c.parameters):
            v = known.get(name)
            if v is None:
                binding_problems.append(f"{c.name} binds {name!r}, which its FMU does not have")
            elif v.causality not in _BINDABLE or v.variability == "constant":
                binding_problems.append(f"{c.name} binds {name!r} (valueReference {v.valueReference}), a "
                                        f"{v.variability} {v.causality} of its FMU: a binding sets the start "
                                        "value of a parameter or an input")
    n = sum(len(c.parameters) for c in system.components)
    checks.record("parameter bindings", capped(binding_problems), f"{n} bound values name parameters of their FMUs")
    return checks


def _judged_into(marker, system, passed: list, out: str) -> dict:
    """In the isolated child: :func:`judge_descriptions`, written to the file ``out`` (JSON)."""
    Path(out).write_text(json.dumps(judge_descriptions(marker, system, passed)), encoding="utf-8")
    return {"written": out}
