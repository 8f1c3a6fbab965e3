"""The rules ``carcosim validate`` checks: each check's stable ID, a one-line statement and what it enforces (the
section of the FMI or SSP standard, or "carcosim" where it goes beyond them). ``carcosim validate --rules``
prints them; every finding names its rule (text, JSON, JUnit); ``--ignore RULE`` waives one, said in the output.

The sections are FMI 2.0's and FMI 3.0's (fmi-standard.org); SSP 1.0 is cited by the part of the standard (the
SSD, the SSV); the reference results follow the FMI cross-check rules (github.com/modelica/fmi-cross-check).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Rule", "RULES", "rule_for", "NOT_CHECKED", "waive"]


@dataclass(frozen=True)
class Rule:
    """A rule: its ``id`` (stable: users waive it by name), the check names it covers (``check``, or every check
    whose name starts with ``prefix``), what it says and what it enforces."""

    id: str
    check: str
    statement: str
    source: str
    prefix: bool = False


RULES = (
    Rule("file", "file", "The file given exists.", "carcosim"),
    Rule("archive", "archive", "The FMU or .ssp is a zip archive within carcosim's limits (size, members, ratio), "
         "every member's path inside it, no path named twice.", "FMI 2.0 §2.3, FMI 3.0 §2.5, SSP 1.0's .ssp "
         "archive; the limits: carcosim"),
    Rule("model-description", "model description", "modelDescription.xml is well-formed, names an FMI version, and "
         "its ModelStructure refers to declared variables.", "FMI 2.0 §2.2, FMI 3.0 §2.4"),
    Rule("fmpy-validation", "fmpy validation", "The model description passes fmpy's validation: the schema, variable "
         "names, ModelStructure, start values, units.", "FMI 2.0 §2.2, FMI 3.0 §2.4"),
    Rule("interfaces", "interfaces", "An interface is declared, each with a modelIdentifier that is a C identifier.",
         "FMI 2.0 §2.2, FMI 3.0 §2.4"),
    Rule("binary", "binary", "A binary for this platform under the modelIdentifier (or C sources it is compiled "
         "from, with --compile).", "FMI 2.0 §2.3, FMI 3.0 §2.5"),
    Rule("exports", "exports", "The binary exports every function of the interfaces declared, also where a "
         "capability flag says it is not supported.", "FMI 2.0 §2.1, §3.2, §4.2; FMI 3.0 §2.2, §3.2, §4.2, §5.2"),
    Rule("smoke-run", "smoke run", "The FMU instantiates, initializes and runs over its DefaultExperiment (at most "
         "10,000 steps; model exchange 1 s), every call answered OK, every float output finite.", "FMI 2.0 §2.1, "
         "§3.2, §4.2; FMI 3.0 §2.2, §3.2, §4.2; finite outputs: carcosim", prefix=True),
    Rule("fmu-state", "FMU state", "A declared FMU state restores the run bit for bit when set back, and through "
         "serialization into a new instance.", "FMI 2.0 §2.1.8, FMI 3.0 §2.2"),
    Rule("state-machine", "calls out of their state", "A call the state machine does not allow (a step before "
         "initialization or after termination) and a value reference no variable has are answered with an error "
         "(OK is a warning; a crash a finding).", "FMI 2.0 §2.1, §4.2; FMI 3.0 §2.3"),
    Rule("host", "host process", "The FMU leaves its host process alone: none of its calls closes or replaces a "
         "file descriptor it did not open, or sends its host a signal.", "carcosim"),
    Rule("instances", "instantiate and free", "Instantiating and freeing the FMU again and again does not grow the "
         "process (at most 64 KiB an instance).", "carcosim"),
    Rule("reference-files", "reference", "The reference results (and inputs, options) are readable, name variables "
         "of the FMU, and its reference run completes.", "FMI cross-check rules; carcosim's reading of them"),
    Rule("reference-signal", "reference ", "Each variable the reference names stays inside its tolerance tube "
         "(atol + rtol x its largest magnitude; events as duplicate rows).", "FMI cross-check rules; the tube: "
         "carcosim", prefix=True),
    Rule("write-reference", "write reference", "The reference run writes NAME_ref.csv (and NAME_ref.opt) beside "
         "the FMU, replacing none.", "carcosim"),
    Rule("system-structure", "system structure", "SystemStructure.ssd is valid SSP 1.0; its connections go from "
         "sources to sinks, one driver per input, ends that exist.", "SSP 1.0, the SSD schema and its rules"),
    Rule("ssp-elements", "elements", "Elements that are no FMU component (nested systems, other types) are said: "
         "carcosim checks FMU components only.", "carcosim"),
    Rule("ssp-not-applied", "not applied", "What valid SSP asks and carcosim's master does not apply is said.",
         "carcosim"),
    Rule("ssp-component", "component ", "Each component's FMU passes the FMU rules.", "SSP 1.0, the SSD's "
         "Component", prefix=True),
    Rule("ssp-connectors", "connectors", "Each connector names a variable of its FMU, with a matching causality "
         "and type.", "SSP 1.0, the SSD's Connector"),
    Rule("ssp-units", "units", "Connected units are the same or convertible (the .ssd's and the FMUs' unit "
         "definitions), as carcosim's master converts them.", "SSP 1.0, the SSD's Units and unit conversion"),
    Rule("ssp-bindings", "parameter bindings", "Bound values name parameters of their FMUs and lie in their "
         "domains.", "SSP 1.0, the SSD's ParameterBinding and the SSV"),
)

NOT_CHECKED = (
    "FMI 1.0 beyond fmpy's static checks (no smoke run), and scheduled execution's runs (no scheduler here)",
    "model exchange beyond fmpy's CVode run of at most 1 s: event iteration, the continuous-time mode's rules",
    "directional and adjoint derivatives, clocks, early return and intermediate updates of FMI 3.0",
    "binaries for other platforms (their presence only; a win64 DLL under wine is a test of carcosim's own FMUs)",
    "the FMU's own documentation, icons and terminals; layered standards (fmi-ls-*) inside the FMU",
    "the SSP's signal dictionaries and nested systems (said, not followed), and the SSV's units beyond the bound "
    "values' domains",
)


def rule_for(check: str) -> str:
    """The ID of the rule a check of this name belongs to ("" for none).

    Parameters
    ----------
    check : str
        The check's name, as in the output (``smoke run (co-simulation)``, ``reference x``).

    Returns
    -------
    str
        The rule's ID.
    """
    for rule in RULES:
        if check == rule.check or (rule.prefix and check.startswith(rule.check)):
            return rule.id
    return ""


def waive(checks: list, ignored) -> list:
    """``checks`` with every failed or warned check of an ``ignored`` rule waived: status ``waived`` (not a
    failure), its detail kept after what waived it.

    Parameters
    ----------
    checks : list of dict
        As the validators return them.
    ignored : iterable of str
        Rule IDs (``--ignore``).

    Returns
    -------
    list of dict
        The same checks, the waived ones changed in place.
    """
    ignored = set(ignored)
    for c in checks:
        if c.get("rule") in ignored and c.get("status") in ("fail", "warn"):
            c["detail"] = f"waived (--ignore {c['rule']}), it was {c['status']}: {c['detail']}"
            c["status"], c["pass"] = "waived", True
    return checks
