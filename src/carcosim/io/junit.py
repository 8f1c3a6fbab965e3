"""A validation report as JUnit XML, the format GitHub (test-reporting actions), GitLab (``artifacts:reports:junit``)
and Jenkins (the JUnit plugin) display: a test suite per file, a test case per check; a failed check is a
``<failure>`` with its message, a skipped one ``<skipped>``, a warning passes with its text in ``<system-out>``;
what the FMU printed during a check goes to ``<system-err>``."""

from __future__ import annotations

from xml.etree import ElementTree as ET

from .atomic import atomic_file

__all__ = ["junit_xml", "write_junit"]


def _clean(text: str) -> str:
    """``text`` without the characters XML 1.0 cannot carry (an FMU's log may hold any byte)."""
    return "".join(ch if ch in "\t\n\r" or (" " <= ch <= "\ud7ff") or ("\ue000" <= ch <= "\ufffd")
                   or ch >= "\U00010000" else "?" for ch in text)


def junit_xml(report: dict, name: str = "carcosim validate", strict: bool = False) -> bytes:
    """The JUnit XML document of ``report`` (``{file: [checks]}``, as ``carcosim validate --json`` prints it).

    Parameters
    ----------
    report : dict
        ``{file: [{"check", "status", "detail"[, "log"]}, ...]}``.
    name : str, optional
        The ``testsuites`` name.
    strict : bool, optional
        Warnings count as failures.

    Returns
    -------
    bytes
        UTF-8 XML with its declaration.
    """
    root = ET.Element("testsuites", name=name)
    totals = {"tests": 0, "failures": 0, "skipped": 0}
    for file, checks in report.items():
        suite = ET.SubElement(root, "testsuite", name=_clean(str(file)))
        counts = {"tests": 0, "failures": 0, "skipped": 0}
        for c in checks:
            status = c.get("status", "pass" if c.get("pass") else "fail")
            case = ET.SubElement(suite, "testcase", name=_clean(c["check"]), classname=_clean(str(file)))
            if c.get("rule"):  # the rule it enforces (carcosim validate --rules)
                ET.SubElement(ET.SubElement(case, "properties"), "property", name="rule", value=_clean(c["rule"]))
            counts["tests"] += 1
            detail = _clean(str(c.get("detail", "")))
            if status == "fail" or (strict and status == "warn"):
                counts["failures"] += 1
                failure = ET.SubElement(case, "failure", message=detail[:1000], type=status)
                failure.text = detail
            elif status in ("skip", "waived"):
                counts["skipped"] += 1
                ET.SubElement(case, "skipped", message=detail[:1000])
            else:
                ET.SubElement(case, "system-out").text = (f"warning: {detail}" if status == "warn" else detail)
            if c.get("log"):
                ET.SubElement(case, "system-err").text = _clean("\n".join(c["log"]))
        for k, v in counts.items():
            suite.set(k, str(v))
            totals[k] += v
        suite.set("errors", "0")
    for k, v in totals.items():
        root.set(k, str(v))
    root.set("errors", "0")
    return ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n"


def write_junit(path, report: dict, strict: bool = False) -> None:
    """Write :func:`junit_xml` of ``report`` to ``path`` atomically.

    Parameters
    ----------
    path : path
        The XML file.
    report : dict
        As for :func:`junit_xml`.
    strict : bool, optional
        Warnings count as failures.
    """
    with atomic_file(path, "wb") as f:
        f.write(junit_xml(report, strict=strict))
