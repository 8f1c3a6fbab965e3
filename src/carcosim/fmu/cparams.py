"""The native FMUs' parameter structures and message catalogue in C, generated from the declarations of
:mod:`carcosim.core.params` and :mod:`carcosim.core.messages`.

Each dataclass of parameters becomes a C struct of the same name with ``Cc`` before it (``PlantParams`` becomes
``CcPlantParams``), one member per field in declaration order (float as double, int and bool as int, a group as
its own struct): ``fmu_src/native/carcosim_params.h``, committed so that the C core compiles on its own, and checked
against this generator by tests/test_native.py (``python -m carcosim.fmu.cparams`` rewrites it). Each native FMU's
generated ``variables.h`` gets the converter from its values by value reference to its struct
(:func:`params_of_source`), the C twin of ``params_from_values``. ``fmu_src/contract/carcosim_messages.h``
(:func:`messages_header`) holds each catalogued message's category and printf format, committed and checked the
same way.
"""

from __future__ import annotations

import ctypes
import sys
from pathlib import Path

from ..core.messages import CATALOGUE
from ..errors import CarcosimError
from ..core.params import ControllerParams, PlantParams, declared_fields

__all__ = ["STRUCTS", "c_struct_name", "ctypes_struct", "ctypes_params", "params_header", "params_of_source",
           "write_params_header", "messages_header", "c_literal"]

STRUCTS = (PlantParams, ControllerParams)  # the top structures; their groups come before them
_C_TYPES = {"Real": "double", "Integer": "int", "Boolean": "int"}
_ARRAYS = {"Real": "real", "Integer": "integer", "Boolean": "boolean"}  # Instance's arrays by value reference


def c_struct_name(cls) -> str:
    """The C struct of the dataclass ``cls``: ``Cc`` and its name."""
    return "Cc" + cls.__name__


def _structs_in_order(classes) -> list:
    """Each dataclass once, its groups before it."""
    out: list = []

    def visit(cls):
        for _f, kind in declared_fields(cls):
            if isinstance(kind, type):
                visit(kind)
        if cls not in out:
            out.append(cls)

    for cls in classes:
        visit(cls)
    return out


def params_header() -> str:
    """The text of ``carcosim_params.h``.

    Returns
    -------
    str
    """
    lines = ["/* The parameter structures of carcosim's C core, generated from the declarations of",
             " * src/carcosim/core/params.py by carcosim.fmu.cparams (python -m carcosim.fmu.cparams); do not edit. */",
             "#ifndef CARCOSIM_PARAMS_H", "#define CARCOSIM_PARAMS_H", ""]
    for cls in _structs_in_order(STRUCTS):
        lines.append(f"typedef struct {{ /* {cls.__name__} */")
        for f, kind in declared_fields(cls):
            if isinstance(kind, type):
                lines.append(f"    {c_struct_name(kind)} {f.name};")
            else:
                unit, fmu = f.metadata["unit"], f.metadata.get("fmu")
                note = (f"{unit}: " if unit else "") + f.metadata["description"] \
                    + (f" (the FMU variable {fmu})" if fmu else "")
                lines.append(f"    {_C_TYPES[kind]} {f.name}; /* {note.replace('*/', '* /')} */")
        lines += [f"}} {c_struct_name(cls)};", ""]
    lines += ["#endif", ""]
    return "\n".join(lines)


def params_of_source(cls) -> str:
    """C of ``carcosim_params_of``: the struct of ``cls`` from an FMU's values by value reference (the ``VR_*`` of
    its variables.h), as ``params_from_values`` builds the dataclass.

    Parameters
    ----------
    cls : type
        PlantParams or ControllerParams.

    Returns
    -------
    str
    """
    lines = [f"static inline void carcosim_params_of(const double *real, const int *integer, const int *boolean, "
             f"{c_struct_name(cls)} *p) {{ /* params_from_values */"]

    def assign(group, prefix):
        for f, kind in declared_fields(group):
            if isinstance(kind, type):
                assign(kind, f"{prefix}{f.name}.")
            else:
                lines.append(f"    p->{prefix}{f.name} = {_ARRAYS[kind]}[VR_{f.metadata.get('fmu') or f.name}];")

    assign(cls, "")
    lines += ["    (void)real, (void)integer, (void)boolean;", "}"]
    return "\n".join(lines)


_CTYPES = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int}
_CTYPES_STRUCTS: dict = {}


def ctypes_struct(cls) -> type:
    """The ctypes Structure of the C struct of ``cls`` (the layout of :func:`params_header`), made once.

    Parameters
    ----------
    cls : type
        A dataclass of :mod:`carcosim.core.params`.

    Returns
    -------
    type
        A ``ctypes.Structure`` subclass.
    """
    if cls not in _CTYPES_STRUCTS:
        members = [(f.name, ctypes_struct(kind) if isinstance(kind, type) else _CTYPES[kind])
                   for f, kind in declared_fields(cls)]
        _CTYPES_STRUCTS[cls] = type(c_struct_name(cls), (ctypes.Structure,), {"_fields_": members})
    return _CTYPES_STRUCTS[cls]


def ctypes_params(cls, values):
    """The C struct of ``cls`` filled from ``values``: a dataclass instance, or a mapping of its parameters' flat
    (FMU) names, not validated (the C checks may be what is tested).

    Parameters
    ----------
    cls : type
        The dataclass.
    values : object or mapping
        An instance of ``cls``, or ``{name: value}``.

    Returns
    -------
    ctypes.Structure
    """
    out = ctypes_struct(cls)()
    for f, kind in declared_fields(cls):
        if isinstance(kind, type):
            setattr(out, f.name, ctypes_params(kind, getattr(values, f.name) if isinstance(values, cls) else values))
        else:
            setattr(out, f.name, getattr(values, f.name) if isinstance(values, cls)
                    else values[f.metadata.get("fmu") or f.name])
    return out


def write_params_header(path: Path) -> None:
    """Write :func:`params_header` to ``path``."""
    path.write_text(params_header(), encoding="utf-8")


def c_literal(text: str) -> str:
    """``text`` as a C string literal, for the generated headers; only printable text without quotes or
    backslashes (the tables' names and messages have none; anything else is refused, never escaped).

    Parameters
    ----------
    text : str
        A name or a message.

    Returns
    -------
    str
        The literal.

    Raises
    ------
    CarcosimError
        Text that is not fit for it.
    """
    if any(ch in text for ch in '"\\') or not text.isprintable():
        raise CarcosimError(f"a name or message unfit for C: {text!r}")
    return f'"{text}"'


def messages_header() -> str:
    """The text of ``carcosim_messages.h``: for each message of :data:`~carcosim.core.messages.CATALOGUE`, its
    category (``CC_MSG_<NAME>_CATEGORY``, the FMI log category it is logged under) and its printf format
    (``CC_MSG_<NAME>``, the template's fields in order: text ``%s``, doubles ``%.17g``, counts ``%llu``).

    Returns
    -------
    str
    """
    lines = ["/* carcosim's message catalogue for the FMUs' C parts, generated from src/carcosim/core/messages.py by",
             " * carcosim.fmu.cparams (python -m carcosim.fmu.cparams); do not edit. Each message: its FMI log",
             " * category, and its printf format (text fields %s: a model's numbers as cc_repr writes them;",
             " * doubles %.17g; counts %llu of an unsigned long long). */",
             "#ifndef CARCOSIM_MESSAGES_H", "#define CARCOSIM_MESSAGES_H", ""]
    for m in CATALOGUE:
        lines += [f"/* {m.code}, {m.status}: {m.description}; fields {', '.join(m.fields)} */",
                  f"#define CC_MSG_{m.name}_CATEGORY {c_literal(m.category)}",
                  f"#define CC_MSG_{m.name} {c_literal(m.c_format())}", ""]
    lines += ["#endif", ""]
    return "\n".join(lines)


if __name__ == "__main__":  # python -m carcosim.fmu.cparams: rewrite the committed headers
    from .specs import find_fmu_src

    target = find_fmu_src() / "native" / "carcosim_params.h"
    write_params_header(target)
    messages = find_fmu_src() / "contract" / "carcosim_messages.h"
    messages.write_text(messages_header(), encoding="utf-8")
    print(f"wrote {target} and {messages}", file=sys.stderr)
