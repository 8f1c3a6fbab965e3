"""The private internals of dependencies that carcosim needs, in one place, each with why no public API serves.

tests/test_private.py checks that every one of them still exists in the installed versions, so that a dependency
that changes one fails there, loudly, and not as a silent fallback somewhere in a sweep.
"""

from __future__ import annotations

__all__ = ["kill_pool_workers", "release_scheduler_workdir", "format_fmi2_messages", "run_exit_handlers", "blake2b",
           "fmi_schema", "fmpy_wrapper_class"]


def kill_pool_workers(pool) -> None:
    """Kill the worker processes of a ``concurrent.futures.ProcessPoolExecutor`` now (an interrupted sweep stops
    its workers instead of waiting for their runs).

    Python 3.14 has ``ProcessPoolExecutor.kill_workers``; before it, only the pool's private ``_processes`` (its
    ``{pid: Process}``) reaches them.

    Parameters
    ----------
    pool : concurrent.futures.ProcessPoolExecutor
        The pool.
    """
    kill = getattr(pool, "kill_workers", None)
    if kill is not None:
        kill()
        return
    for proc in list((pool._processes or {}).values()):
        proc.kill()


def release_scheduler_workdir(cluster) -> None:
    """Release the scratch folder of a Dask ``LocalCluster``'s scheduler (``distributed.diskutils.WorkDir``) before
    carcosim removes its own temporary folder: Dask removes it when the scheduler is collected, perhaps only as
    the process exits, and logs an error if it is gone by then. Dask keeps it as the scheduler's private
    ``_workdir``; no public call releases it.

    Parameters
    ----------
    cluster : distributed.LocalCluster
        The closed cluster.
    """
    workdir = getattr(cluster.scheduler, "_workdir", None)
    if workdir is not None:
        workdir.release()


def format_fmi2_messages(callbacks) -> bool:
    """Make the logger of the ``fmpy.fmi2.fmi2CallbackFunctions`` ``callbacks`` a printf-formatting proxy: an FMI 2.0
    logger is variadic (``"%s", message``), which a ctypes callback cannot read, so fmpy ships a small C proxy
    that formats the message and forwards it to the Python function. It is ``fmpy.logging.addLoggerProxy``, a
    module fmpy does not document as API.

    Parameters
    ----------
    callbacks : fmpy.fmi2.fmi2CallbackFunctions
        Whose ``logger`` the proxy replaces (it keeps calling the original).

    Returns
    -------
    bool
        Whether the messages are formatted now (False: fmpy's proxy is missing; the FMUs' messages then arrive
        as their format strings).
    """
    import ctypes

    try:
        from fmpy.logging import addLoggerProxy  # lazy: start-up time
    except ImportError:
        return False
    addLoggerProxy(ctypes.byref(callbacks))
    return True


def run_exit_handlers() -> None:
    """Run the :mod:`atexit` handlers now, last registered first, as the interpreter's exit does, and unregister
    them: for a process that then ends with ``os._exit`` (carcosim's command line, :func:`carcosim.cli.main`).
    The atexit module runs them only from the interpreter's exit; CPython's ``atexit._run_exitfuncs`` is that
    same call, kept for the interpreter's own tests and not documented.
    """
    import atexit

    atexit._run_exitfuncs()


def blake2b(data: bytes = b""):
    """``hashlib.blake2b(data, digest_size=32)`` without importing :mod:`hashlib`, whose import loads OpenSSL's
    libcrypto (7 ms measured of a 0.4 s ``carcosim run --native``; a run hashes two FMUs and the kernel's sources,
    OpenSSL serves none of it). hashlib takes blake2b from CPython's built-in ``_blake2`` module, which no public
    name reaches without hashlib; where that module is missing, hashlib's own serves (the same digest).

    Parameters
    ----------
    data : bytes, optional
        The first bytes to hash.

    Returns
    -------
    hash object
        With ``update``, ``digest`` and ``hexdigest``: 32 bytes, 64 hex digits.
    """
    try:
        from _blake2 import blake2b as built_in
    except ImportError:  # pragma: no cover - an interpreter without it
        from hashlib import blake2b as built_in
    return built_in(data, digest_size=32)


_SCHEMAS: dict = {}  # FMI major version, or an SSP schema's file name -> the lxml XMLSchema of fmpy's copy of it


def fmi_schema(fmi_version: str):
    """The XML schema of an FMI ``fmi_version`` model description, as ``fmpy.read_model_description(...,
    validate=True)`` checks it (fmpy's own copy of the standard's .xsd files, in its package as
    ``fmpy/schema/fmi1|fmi2|fmi3``), parsed once per process: fmpy parses it again at every call, about 2.5 ms a
    model description. fmpy has no public name for the schema or its folder.

    Parameters
    ----------
    fmi_version : str
        The model description's fmiVersion ("1.0", "2.0", "3.0", ...).

    Returns
    -------
    lxml.etree.XMLSchema or None
        None for a version fmpy has no schema of.
    """
    major = {"1.0": "1", "2.0": "2"}.get(fmi_version, "3" if fmi_version.startswith("3.") else None)
    if major is None:
        return None
    schema = _SCHEMAS.get(major)
    if schema is None:
        import os

        import fmpy
        from lxml import etree

        name = "fmiModelDescription.xsd" if major == "1" else f"fmi{major}ModelDescription.xsd"
        schema = _SCHEMAS[major] = etree.XMLSchema(
            file=os.path.join(os.path.dirname(fmpy.__file__), "schema", f"fmi{major}", name))
    return schema


SSP_SCHEMAS = ("SystemStructureDescription.xsd", "SystemStructureParameterValues.xsd")


def ssp_schema(name: str):
    """The XML schema ``name`` of SSP 1.0 (one of :data:`SSP_SCHEMAS`), as ``fmpy.ssp.ssd.read_ssd(...,
    validate=True)`` checks a SystemStructure.ssd and its .ssv files (fmpy's own copy of the standard's .xsd files,
    in its package as ``fmpy/ssp/schema``), parsed once per process: fmpy parses the schema again for every file it
    validates (2 ms for the .ssd, 0.7 ms for each .ssv measured). fmpy has no public name for the folder.

    Parameters
    ----------
    name : str
        The schema's file name.

    Returns
    -------
    lxml.etree.XMLSchema
    """
    if name not in SSP_SCHEMAS:
        raise ValueError(f"not an SSP 1.0 schema carcosim reads: {name!r}")
    schema = _SCHEMAS.get(name)
    if schema is None:
        import os

        import fmpy.ssp
        from lxml import etree

        schema = _SCHEMAS[name] = etree.XMLSchema(
            file=os.path.join(os.path.dirname(fmpy.ssp.__file__), "schema", name))
    return schema


KEPT_COMMENTS = 10_000  # comments a model description may hold and fmpy still read it as it is


def without_comments(data: bytes) -> bytes:
    """The XML ``data`` as it is when it holds at most :data:`KEPT_COMMENTS` comments, else written again without
    them (parsed by lxml without comments, processing instructions or external entities, its DOCTYPE kept).

    For the model descriptions fmpy parses: its parser keeps comments in the tree (1.4 GB measured for a file of
    60 MB of empty comments, and it parses a file twice when it validates it). A file as it is keeps fmpy's line
    numbers exact; one written again loses the lines its comments spanned (a file of that many comments is no
    FMU's own). Malformed XML is returned as it is, for its reader to say what is wrong with it.

    Parameters
    ----------
    data : bytes
        An XML document.

    Returns
    -------
    bytes
    """
    if data.count(b"<!--") <= KEPT_COMMENTS:
        return data
    from lxml import etree

    try:
        root = etree.fromstring(data, etree.XMLParser(remove_comments=True, remove_pis=True, resolve_entities=False,
                                                      no_network=True))
    except etree.XMLSyntaxError:
        return data
    return etree.tostring(root.getroottree(), xml_declaration=True, encoding="UTF-8")


def fmpy_model_view(data: bytes):
    """A zip in memory holding only the model description ``data`` (:func:`without_comments` applied): what
    ``fmpy.read_model_description`` and ``fmpy.validation.validate_fmu`` read instead of the FMU (both take a file
    object as a zip), so that fmpy's tree holds no hostile number of comment nodes.

    Parameters
    ----------
    data : bytes
        The bytes of a modelDescription.xml, read within the archive limits.

    Returns
    -------
    io.BytesIO
        At its start.
    """
    import io
    import zipfile

    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as z:
        z.writestr("modelDescription.xml", without_comments(data))
    out.seek(0)
    return out


_WRAPPER_CLASSES: dict = {}  # fmpy's FMU2Slave or FMU3Slave -> its subclass with the function table of the process


def fmpy_wrapper_class(base):
    """fmpy's ``FMU2Slave`` or ``FMU3Slave`` (``base``), whose instances resolve their library's FMI functions from
    a table made once per process.

    fmpy's ``_loadFunctions`` derives every FMI function's ctypes argument and result types from the signature of
    its wrapper method, with :mod:`inspect`, at every instance: 3 ms an FMU measured of a run's start, the same
    result for every instance of the class. The subclass makes the table once per process, by the same rule read
    straight off the methods' code and annotations (:func:`_fmi_table`, 0.2 ms; fmpy's own ``_loadFunctions`` when
    a method is not a plain annotated function), and every instance sets what it holds on its own library's
    functions (``argnames``, ``argtypes``, ``restype``, in fmpy's private ``_functions``). FMI 2.0 and 3.0 name
    their C functions as the methods (FMI 1.0's carry the model identifier: not for this). fmpy has no public way
    to skip the derivation; tests/test_private.py proves the table equal to fmpy's.

    Parameters
    ----------
    base : type
        ``fmpy.fmi2.FMU2Slave`` or ``fmpy.fmi3.FMU3Slave``.

    Returns
    -------
    type
        Its subclass, of the same name (fmpy tells the FMI version by the class's name).
    """
    cls = _WRAPPER_CLASSES.get(base)
    if cls is None:
        table: list = []  # (method name, C function name, argnames, argtypes, restype)

        def _loadFunctions(self):
            if not table:
                made = _fmi_table(base, "fmi" + base.__name__[3])  # FMU2Slave: "fmi2", FMU3Slave: "fmi3"
                if made is None:  # not derivable from the code: fmpy's own derivation, kept
                    base._loadFunctions(self)
                    made = [(name, f.__name__, f.argnames, f.argtypes, f.restype)
                            for name, f in self._functions.items()]
                if not table:  # a second thread that made it meanwhile made the same
                    table.extend(made)
            for name, c_name, argnames, argtypes, restype in table:
                function = getattr(self.dll, c_name)
                function.argnames, function.argtypes, function.restype = argnames, argtypes, restype
                self._functions[name] = function

        cls = _WRAPPER_CLASSES[base] = type(base.__name__, (base,), {"_loadFunctions": _loadFunctions,
                                                                      "__module__": __name__})
    return cls


def _fmi_table(cls, prefix: str) -> list | None:
    """fmpy's ``_loadFunctions`` rule, read off the methods of ``cls`` whose names start with ``prefix``, in name
    order: each names its C function; the arguments after ``self`` give ``argnames`` and, from their annotations,
    ``argtypes`` (the first member of a union); the return annotation gives ``restype`` (``bytes`` as
    ``c_char_p``, ``int`` as ``c_int``). Rows ``(method, C function, argnames, argtypes, restype)``; None when a
    method is not a plain function with every annotation an object (fmpy's own derivation then decides)."""
    import ctypes
    import types
    import typing

    rows = []
    for name in sorted(dir(cls)):
        if not name.startswith(prefix):
            continue
        fn = getattr(cls, name)
        code = getattr(fn, "__code__", None)
        if code is None or hasattr(fn, "__wrapped__") or code.co_kwonlyargcount or code.co_flags & 0x0C:
            return None  # not a plain function of positional arguments (0x0C: *args, **kwargs)
        argnames = list(code.co_varnames[1:code.co_argcount])
        notes = getattr(fn, "__annotations__", {})
        if any(n not in notes or isinstance(notes[n], str) for n in [*argnames, "return"]):
            return None
        argtypes = [typing.get_args(notes[n])[0] if isinstance(notes[n], types.UnionType) else notes[n]
                    for n in argnames]
        restype = {bytes: ctypes.c_char_p, int: ctypes.c_int}.get(notes["return"], notes["return"])
        rows.append((name, name, argnames, argtypes, restype))
    return rows
