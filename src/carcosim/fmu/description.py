"""An FMU's model description as the validator reads it: with its own process's memory bounded.

A model description is the largest hostile input the validator reads: up to
:data:`~carcosim.io.archives.MAX_XML_BYTES` of XML, which fmpy turns into an lxml tree and an object per variable,
about 20 times its size (200 000 variables, 34 MB of XML: the validator's own process grew by 1044 MiB once,
holding an ElementTree of it, fmpy's validation and fmpy's description at the same time, with no limit). Now (70
MiB for that file):

- the validator's own process streams the file for its own checks (:func:`read_description`: well-formed, an
  FMI version, ModelStructure pointing at declared variables), holding its bytes and no tree;
- fmpy's validation and fmpy's reading (:func:`fmpy_reading`), and with them the little the validator's own
  process needs (a :class:`Description`: the interfaces, the default experiment and, for a reference check, each
  variable's name, type and causality), run in an isolated child under the smoke run's time and memory limits
  (``--timeout``, ``--memory``) when the file is larger than :data:`IN_PROCESS_BYTES`, in this process when it is
  smaller (a child costs a fresh interpreter, about 0.3 s; a file that small costs this process about 30 MB);
- each isolated child that runs the FMU reads fmpy's description itself from the bytes
  (:meth:`Description.load`), so none of fmpy's objects is made in, or pickled from, the validator's process.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path

from .._private import fmpy_model_view
from ..errors import SspError
from ..io.archives import open_archive, read_member
from ..io.bounded import excerpt

__all__ = ["Description", "Variable", "read_description", "description_size", "read_fmpy", "fmpy_reading", "loaded",
           "read_isolated", "capped", "IN_PROCESS_BYTES", "MAX_PROBLEMS", "FMPY_IMPORTS"]

IN_PROCESS_BYTES = 1 << 20  # a model description up to this size is read by fmpy in the validator's process
MAX_PROBLEMS = 100  # of one check, said one by one; the rest counted
# what a child that reads a description imports before its memory limit is set (run_isolated's imports), so that
# the limit is what the reading and the FMU add (numpy's OpenBLAS ends a process that cannot reserve its buffers)
FMPY_IMPORTS = ("numpy", "fmpy.model_description")


def capped(problems: list, total: int | None = None) -> list:
    """The first :data:`MAX_PROBLEMS` of ``problems`` (of ``total`` found, by default as many as there are), and a
    last line counting the others.

    Parameters
    ----------
    problems : list of str
        What a check found (or its first ones).
    total : int, optional
        How many it found.

    Returns
    -------
    list of str
    """
    total = len(problems) if total is None else total
    kept = problems[:MAX_PROBLEMS]
    return kept + ([f"and {total - len(kept)} more"] if total > len(kept) else [])


# --- this process: the file streamed -------------------------------------------------------------------------------

def read_description(path: Path):
    """``(version, problems, data)`` of the archive ``path``'s modelDescription.xml, read within the archive limits
    and streamed (no tree is kept): ``version`` its fmiVersion ("" when it has none), ``problems`` what the check
    ``model description`` finds (not well-formed, no ``fmiModelDescription``, an unknown FMI version, ModelStructure
    entries that point at no variable), ``data`` its bytes (None when it could not be read).

    Parameters
    ----------
    path : Path
        The .fmu.

    Returns
    -------
    tuple
        ``(str, list of str, bytes or None)``.
    """
    try:
        with open_archive(path, "an FMU") as z:
            if "modelDescription.xml" not in z.namelist():
                return "", ["no modelDescription.xml at the root of the archive"], None
            data = read_member(z, "modelDescription.xml", path)
    except SspError as e:
        return "", [str(e)], None
    version, problems = _scan(data)
    return version, problems, data


def description_size(fmu) -> int:
    """The size of the archive ``fmu``'s modelDescription.xml, as its zip directory says (0 without one).

    Parameters
    ----------
    fmu : path
        The .fmu.

    Returns
    -------
    int
        Bytes.
    """
    with open_archive(Path(fmu), "an FMU") as z:
        return next((i.file_size for i in z.infolist() if i.filename == "modelDescription.xml"), 0)


def _scan(data: bytes) -> tuple:
    """``(version, problems)`` of the model description ``data``, parsed as a stream (lxml with a parser target:
    no tree is made; comments, processing instructions and entities left out).

    ModelStructure (FMI 2.0, section 2.2.8: ``index`` and ``dependencies`` are 1-based positions in
    ModelVariables; FMI 3.0, 2.4.8: ``valueReference`` and ``dependencies`` are value references of declared
    variables): entries that point at no variable, on which fmpy would stop with "list index out of range". Each
    entry is judged as it is read, once every variable is known; a file that declares ModelStructure before its
    variables (out of the schema's order) is read a second time for them."""
    from lxml import etree

    first = _Scanner()
    try:
        etree.fromstring(data, etree.XMLParser(target=first, remove_comments=True, remove_pis=True,
                                               resolve_entities=False, no_network=True))
        if first.early:
            second = _Scanner(first.count, first.refs)
            etree.fromstring(data, etree.XMLParser(target=second, remove_comments=True, remove_pis=True,
                                                   resolve_entities=False, no_network=True))
            first.problems, first.total = second.problems, second.total
    except etree.XMLSyntaxError as e:
        return first.version, [f"modelDescription.xml is not well-formed XML: {e}"]
    version = first.version
    if first.root_tag != "fmiModelDescription":
        return version, [f"modelDescription.xml: the root element is <{first.root_tag}>, not <fmiModelDescription>"]
    if not (version in ("1.0", "2.0") or version.startswith("3.")):
        return version, [f"modelDescription.xml: fmiVersion {version!r} is none of 1.0, 2.0, 3.x"]
    return version, capped(first.problems, first.total)


class _Scanner:
    """The parser target of :func:`_scan`: the root's tag and fmiVersion, the variables declared (FMI 2.0: how many
    ScalarVariables, in every ModelVariables as ElementTree's findall counts them; FMI 3.0: the value references
    of the first ModelVariables' children) and the first ModelStructure's entries judged against them. Given
    ``count`` and ``refs`` (a first reading's), it judges every entry against those."""

    def __init__(self, count: int | None = None, refs: set | None = None):
        self.known = count is not None
        self.count, self.refs = (count or 0), (refs if refs is not None else set())
        self.root_tag, self.version = None, ""
        self.tags: list = []
        self.variables_done = self.known  # the first ModelVariables has ended
        self.in_variables = self.seen_variables = self.in_structure = self.seen_structure = False
        self.early = False  # a ModelStructure entry came before the variables were all read
        self.problems: list = []
        self.total = 0

    def start(self, tag, attrib):
        self.tags.append(tag)
        depth, tags = len(self.tags), self.tags
        if depth == 1:
            self.root_tag, self.version = tag, attrib.get("fmiVersion", "")
        elif depth == 2 and tag == "ModelVariables":
            self.in_variables, self.seen_variables = not self.seen_variables, True
        elif depth == 2 and tag == "ModelStructure":
            self.in_structure, self.seen_structure = not self.seen_structure, True
        elif depth == 3 and tags[1] == "ModelVariables":
            if self.known:
                return
            if tag == "ScalarVariable":
                self.count += 1
            if self.in_variables:
                try:
                    self.refs.add(int(attrib.get("valueReference", "")))
                except ValueError:
                    pass
        elif self.in_structure and ((self.version.startswith("2") and depth == 4 and tag == "Unknown"
                                     and tags[2] in ("Outputs", "Derivatives", "InitialUnknowns"))
                                    or (self.version.startswith("3") and depth == 3)):
            if not self.variables_done:
                self.early = True
                return
            for p in _entry_problems(self.version, tags[2] if depth == 4 else tag, attrib, self.count, self.refs):
                self.total += 1
                if len(self.problems) < MAX_PROBLEMS:
                    self.problems.append(p)

    def end(self, tag):
        if len(self.tags) == 2 and tag == "ModelVariables" and self.in_variables:
            self.in_variables, self.variables_done = False, True
        elif len(self.tags) == 2 and tag == "ModelStructure":
            self.in_structure = False
        self.tags.pop()

    def data(self, _text):
        pass

    def close(self):
        return None


def _entry_problems(version: str, kind: str, attrib: dict, count: int, refs: set):
    """What is wrong with one ModelStructure entry (its tag's ``kind``, its attributes), given the variables
    declared (FMI 2.0: ``count`` of them, numbered from 1; FMI 3.0: their value references ``refs``), one problem
    at a time (an attribute of millions of tokens is read token by token, none of them kept)."""
    if version.startswith("2"):
        entry = f"ModelStructure/{kind}/Unknown index={_quote(attrib.get('index'))}"
        for attr, many in (("index", False), ("dependencies", True)):
            for token in _bad_references(attrib, attr, range(1, count + 1), many):
                yield (f"{entry}: {attr} {_quote(token)} is no variable (the model has {count} ScalarVariables, "
                       "numbered from 1; FMI 2.0, 2.2.8)")
        kinds = attrib.get("dependenciesKind")
        if kinds is not None:
            n_deps, n_kinds = _count_tokens(attrib.get("dependencies") or ""), _count_tokens(kinds)
            if n_kinds != n_deps:
                yield (f"{entry}: {n_deps} dependencies but {n_kinds} dependenciesKind (FMI 2.0, 2.2.8: one kind "
                       "per dependency)")
        return
    entry = f"ModelStructure/{kind} valueReference={_quote(attrib.get('valueReference'))}"
    for attr, many in (("valueReference", False), ("dependencies", True)):
        for token in _bad_references(attrib, attr, refs, many):
            yield f"{entry}: {attr} {_quote(token)} is the value reference of no variable (FMI 3.0, 2.4.8)"


_TOKEN = re.compile(r"\S+")


def _quote(value) -> str:
    """``repr`` of an attribute's value (None as None), a long one shortened (:func:`~carcosim.io.bounded.excerpt`)."""
    return "None" if value is None else excerpt(value)


def _count_tokens(text: str) -> int:
    return sum(1 for _ in _TOKEN.finditer(text))


def _bad_references(attrib: dict, attr: str, valid, many: bool):
    """The tokens of the attribute ``attr`` (one, or with ``many`` a list) that are no integer in ``valid``, one at
    a time."""
    text = attrib.get(attr)
    if text is None:
        return
    for token in (m.group() for m in _TOKEN.finditer(text)) if many else (text,):
        try:
            ok = int(token) in valid
        except ValueError:
            ok = False
        if not ok:
            yield token


# --- fmpy's validation and reading, here or in the isolated child --------------------------------------------------

_INTERFACES = (("coSimulation", "co-simulation"), ("modelExchange", "model exchange"),
               ("scheduledExecution", "scheduled execution"))


@dataclass(frozen=True)
class Variable:
    """What the validator's own process knows of a variable (for the reference check): its ``name``, fmpy's
    ``type`` name (Real, Float64, ...), its ``causality``, and whether it is an array (``shaped``)."""

    name: str
    type: str
    causality: str
    shaped: bool


@dataclass
class Description:
    """What the validator's own process keeps of a model description: its ``data`` (the file's bytes, which each
    isolated child reads with fmpy: :meth:`load`), ``fmiVersion``, ``interfaces`` (``(key, label,
    modelIdentifier)`` of each interface declared, ``key`` fmpy's attribute name), ``experiment`` (the
    DefaultExperiment's startTime, stopTime, stepSize, tolerance as written, or None) and ``variables`` (read only
    for a reference check, else None)."""

    data: bytes = field(repr=False)
    fmiVersion: str
    interfaces: list
    experiment: dict
    variables: list | None = None

    @classmethod
    def from_fmpy(cls, data: bytes, md, variables: bool) -> Description:
        """The description of fmpy's ``md`` read from ``data`` (with its ``variables`` when asked)."""
        de = md.defaultExperiment
        return cls(data=data, fmiVersion=str(md.fmiVersion),
                   interfaces=[(key, label, getattr(md, key).modelIdentifier) for key, label in _INTERFACES
                               if getattr(md, key, None) is not None],
                   experiment={k: (None if de is None or getattr(de, k, None) is None else str(getattr(de, k)))
                               for k in ("startTime", "stopTime", "stepSize", "tolerance")},
                   variables=[Variable(str(v.name), str(v.type), str(v.causality), bool(v.shape))
                              for v in md.modelVariables] if variables else None)

    def to_json(self) -> dict:
        """All but the bytes, JSON-able (:meth:`from_json` with the bytes gives it back)."""
        return {"fmiVersion": self.fmiVersion, "interfaces": [list(i) for i in self.interfaces],
                "experiment": self.experiment,
                "variables": None if self.variables is None else
                [[v.name, v.type, v.causality, v.shaped] for v in self.variables]}

    @classmethod
    def from_json(cls, data: bytes, obj: dict) -> Description:
        """The description :meth:`to_json` gave ``obj`` of, with its bytes ``data``."""
        variables = obj.get("variables")
        return cls(data=data, fmiVersion=str(obj["fmiVersion"]),
                   interfaces=[(str(k), str(label), str(mid)) for k, label, mid in obj["interfaces"]],
                   experiment={k: (None if v is None else str(v)) for k, v in obj["experiment"].items()},
                   variables=None if variables is None else
                   [Variable(str(n), str(t), str(c), bool(s)) for n, t, c, s in variables])

    def load(self):
        """fmpy's ModelDescription of the bytes (in the isolated child that runs the FMU): :func:`read_fmpy`."""
        return read_fmpy(self.data)

    def __getstate__(self):  # to a child: the bytes and the little it is (never the variables)
        return {**self.__dict__, "variables": None}


def loaded(md, marker=None):
    """fmpy's ModelDescription of ``md``: read from its bytes when it is a :class:`Description` (in the isolated
    child that runs the FMU), ``md`` itself when it is fmpy's already.

    Parameters
    ----------
    md : Description or fmpy.model_description.ModelDescription
        The model description.
    marker : callable, optional
        Told that the description is being read.

    Returns
    -------
    fmpy.model_description.ModelDescription
    """
    if not isinstance(md, Description):
        return md
    if marker is not None:
        marker("reading the model description (fmpy)")
    return md.load()


def fmpy_reading(marker, data: bytes, variables: bool, out: str | None = None) -> dict:
    """fmpy's validation of the model description ``data`` (its schema, variable names, ModelStructure, start
    values, units: ``read_model_description`` with every validation on, as ``fmpy.validation.validate_fmu`` calls it
    on a file object), and the :class:`Description` of fmpy's reading of it.

    Run in this process (``marker`` may be any callable then) or in the isolated child, where the answer goes to
    the file ``out`` (it can be larger than the child's answer pipe takes).

    Parameters
    ----------
    marker : callable
        Says what is being done.
    data : bytes
        The file.
    variables : bool
        Read each variable's name, type and causality too.
    out : str, optional
        The file of the answer (JSON); None: returned.

    Returns
    -------
    dict
        ``{"problems": [...]}`` (at most :data:`MAX_PROBLEMS` of them, and a line counting the rest), with
        ``"description"`` (:meth:`Description.to_json`) when there are none; ``{"written": out}`` with ``out``.
    """
    from fmpy.model_description import ValidationError

    marker("fmpy's validation and reading of the model description")
    answer: dict
    try:
        md = read_fmpy(data, validate=True)
    except MemoryError:
        raise  # the child's limit: said as such by the caller
    except Exception as e:  # noqa: BLE001 - fmpy raises plain exceptions on unreadable model descriptions
        problems = [str(p) for p in e.problems] if isinstance(e, ValidationError) else [str(e)[:2000] or
                                                                                         type(e).__name__]
        answer = {"problems": capped(problems)}
    else:
        answer = {"problems": [], "description": Description.from_fmpy(data, md, variables).to_json()}
    if out is None:
        return answer
    Path(out).write_text(json.dumps(answer), encoding="utf-8")
    return {"written": out}


def read_isolated(fn, *args, what: str, timeout: float, memory_mib: int) -> tuple:
    """Run the reading ``fn(marker, *args, out)`` in an isolated child (:func:`~carcosim.fmu.isolation.run_isolated`,
    fmpy's reader imported before its memory limit: :data:`FMPY_IMPORTS`); ``fn`` writes its JSON answer to the
    file ``out`` in a private folder, removed afterwards.

    Parameters
    ----------
    fn : callable
        The reading (a module's function).
    *args
        Its arguments before ``out``.
    what : str
        What it does, for the messages ("reading it").
    timeout : float
        Seconds it may take.
    memory_mib : int
        MiB it may allocate (0: no limit).

    Returns
    -------
    tuple
        ``(answer, None)``, or ``(None, why)`` when it gave none: ``why`` names the memory limit it needed more
        than, its time limit, the signal it died of or its error.
    """
    import shutil
    import tempfile

    from ..interrupts import HeldInterrupt
    from ..io.tempdirs import temp_prefix
    from .isolation import run_isolated

    work = Path(tempfile.mkdtemp(prefix=temp_prefix("validate")))  # private: the child's answer
    try:
        answer = work / "answer.json"
        outcome = run_isolated(fn, *args, str(answer), scratch=work, timeout=timeout, memory_mib=memory_mib,
                               imports=FMPY_IMPORTS)
        try:
            got = json.loads(answer.read_text(encoding="utf-8")) if outcome.ok else None
        except (OSError, ValueError, UnicodeDecodeError):
            got = None
    finally:
        with HeldInterrupt():  # a signal delivered inside rmtree would leave the folder half removed
            shutil.rmtree(work, ignore_errors=True)
    if got is not None:
        return got, None
    if outcome.error == "MemoryError":
        return None, f"{what} takes more than the {outcome.memory_limit >> 20} MiB the validator gives it (--memory)"
    if outcome.hung:
        return None, f"{what} did not finish within its time limit ({outcome.wall_time:.1f} s)"
    if outcome.signal:
        return None, f"{what} crashed the process ({outcome.signal})"
    return None, f"{what} failed: {outcome.error or 'no answer'}"


def read_fmpy(data: bytes, validate: bool = False):
    """fmpy's ModelDescription of the model description ``data`` (:func:`~carcosim._private.fmpy_model_view`: a
    copy without a hostile number of comments), with fmpy's validation of its schema, variable names and
    ModelStructure when ``validate``. An allocation that failed is a ``MemoryError`` (libxml2 reports one as an
    XMLSyntaxError "unknown error").

    Parameters
    ----------
    data : bytes
        The file.
    validate : bool, optional
        fmpy's validation too.

    Returns
    -------
    fmpy.model_description.ModelDescription

    Raises
    ------
    MemoryError
        Out of memory (the isolated child's limit).
    fmpy.model_description.ValidationError, Exception
        What fmpy raises for a description it refuses.
    """
    from fmpy import read_model_description  # lazy: start-up time

    try:
        return read_model_description(fmpy_model_view(data), validate=validate, validate_variable_names=validate,
                                      validate_model_structure=validate)
    except MemoryError:
        raise
    except Exception as e:
        if _out_of_memory(e):
            raise MemoryError from None
        raise


def _out_of_memory(e: Exception) -> bool:
    """Whether ``e`` came of an allocation that failed: libxml2 logged ERR_NO_MEMORY, or this process's address
    space reached its limit (RLIMIT_AS, the isolated child's ``--memory``)."""
    import resource

    if any(getattr(entry, "type_name", "") == "ERR_NO_MEMORY" for entry in getattr(e, "error_log", None) or ()):
        return True
    limit, _hard = resource.getrlimit(resource.RLIMIT_AS)
    if limit == resource.RLIM_INFINITY:
        return False
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            peak = next(int(line.split()[1]) << 10 for line in f if line.startswith("VmPeak:"))
    except (OSError, StopIteration, ValueError):
        return False
    return peak >= limit - (16 << 20)
