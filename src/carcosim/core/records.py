"""The methods carcosim's frozen dataclasses share, written once: :class:`Record`.

``@dataclass(frozen=True, repr=False, eq=False)`` on a subclass of :class:`Record` generates what depends on the
class (its ``__init__``, and the frozen ``__setattr__`` and ``__delattr__``); :class:`Record` gives the
``__repr__``, ``__eq__`` and ``__hash__`` that ``@dataclass(frozen=True)`` would generate, from the fields.
Python 3.11's dataclass compiles each method it generates from source text, 1.3 ms a class measured, 19 ms of a
``carcosim run``'s start for the thirteen dataclasses it loads; these three methods are about a third of that.
tests/test_equations.py proves them equal to the generated ones.
"""

from __future__ import annotations

from dataclasses import Field, fields
from typing import Any

__all__ = ["Record"]


class Record:
    """``__repr__``, ``__eq__`` and ``__hash__`` of a frozen dataclass, as ``@dataclass(frozen=True)`` makes them:
    ``Name(field=repr, ...)`` over the fields with ``repr``; equal to an instance of the same class whose compared
    fields are equal (``NotImplemented`` for any other class); the hash of the tuple of the hashed fields."""

    __slots__ = ()

    def __repr__(self) -> str:
        shown = ", ".join(f"{f.name}={getattr(self, f.name)!r}" for f in _fields(self) if f.repr)
        return f"{self.__class__.__qualname__}({shown})"

    def __eq__(self, other):
        if other.__class__ is self.__class__:
            return _values(self, "compare") == _values(other, "compare")
        return NotImplemented

    def __hash__(self) -> int:
        return hash(_values(self, "hash"))


def _values(record, which: str) -> tuple:
    """The values of the fields ``record`` compares (``which="compare"``) or hashes (``"hash"``: a field's ``hash``,
    else its ``compare``), in order."""
    if which == "compare":
        return tuple(getattr(record, f.name) for f in _fields(record) if f.compare)
    return tuple(getattr(record, f.name) for f in _fields(record) if (f.compare if f.hash is None else f.hash))


def _fields(record: Any) -> tuple[Field, ...]:
    """The dataclass fields of ``record`` (a subclass of Record is a dataclass; Record alone is none)."""
    return fields(record)
