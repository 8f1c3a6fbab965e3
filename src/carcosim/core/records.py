"""carcosim's frozen dataclasses without a method compiled per class: :func:`record` and :class:`Record`.

A record is declared as ``@record(frozen=True, repr=False, eq=False)`` on a subclass of :class:`Record`, which reads
(and, to a type checker, is) ``@dataclass(frozen=True, repr=False, eq=False)``. At run time :func:`record` makes the
class a dataclass that generates nothing (``init=False``: its fields, ``fields()``, ``replace()`` and ``asdict()``
as before), and :class:`Record` gives what ``@dataclass(frozen=True)`` would have generated, written once for every
record, from the fields: ``__init__`` (positional or keyword arguments in field order, defaults and default
factories, then ``__post_init__``), the frozen ``__setattr__`` and ``__delattr__`` (FrozenInstanceError), and
``__repr__``, ``__eq__`` and ``__hash__``.

Why: Python 3.11's dataclass compiles each method it generates from source text, about 0.4 ms a frozen class
measured (AMD EPYC), 4 to 5 ms of a ``carcosim run``'s start for the ten records it loads, for the same six methods
every time. tests/test_equations.py proves Record's methods equal to the generated ones.
"""

from __future__ import annotations

import dataclasses
from dataclasses import MISSING, Field, FrozenInstanceError, fields
from typing import TYPE_CHECKING, Any

__all__ = ["Record", "record"]

if TYPE_CHECKING:  # a type checker sees the dataclass the record stands for (its __init__ signature included)
    from dataclasses import dataclass as record
else:
    _AS_DATACLASS = {"frozen": True, "repr": False, "eq": False}

    def record(**options):
        """``@dataclass(frozen=True, repr=False, eq=False)`` for a subclass of :class:`Record`, which supplies the
        methods: the only options accepted are those three (the ones the methods are written for)."""
        if options != _AS_DATACLASS:
            raise TypeError(f"record() takes exactly frozen=True, repr=False, eq=False, not {options}")

        def make(cls):
            if not issubclass(cls, Record):
                raise TypeError(f"@record: {cls.__qualname__} must subclass Record")
            for name in ("__init__", "__setattr__", "__delattr__"):
                if name in cls.__dict__:
                    raise TypeError(f"@record: {cls.__qualname__} defines {name}, which a frozen record may not")
            cls = dataclasses.dataclass(init=False, repr=False, eq=False)(cls)
            for f in fields(cls):
                if not f.init or f.kw_only:
                    raise TypeError(f"@record: {cls.__qualname__}.{f.name}: init=False and kw_only fields are not "
                                    "supported")
            return cls

        return make


class Record:
    """What ``@dataclass(frozen=True)`` generates, from the fields (see the module's docstring):

    - ``__init__``: the fields in order, each given positionally or by keyword, else its default or a call of its
      default factory; then ``__post_init__()`` if the class has one. The errors are Python's for a function
      with those parameters (TypeError: too many positional arguments, one missing, unexpected or given twice).
    - ``__setattr__`` and ``__delattr__``: FrozenInstanceError, as a frozen dataclass raises for its own class.
    - ``__repr__``: ``Name(field=repr, ...)`` over the fields with ``repr``; ``__eq__``: equal to an instance of
      the same class whose compared fields are equal (``NotImplemented`` for any other class); ``__hash__``: the
      hash of the tuple of the hashed fields.
    """

    __slots__ = ()

    def __init__(self, *args, **kwargs):
        names, defaults, factories, post_init = _plan(type(self))
        if len(args) > len(names):
            raise TypeError(f"{_qualname(self)}.__init__() takes {_takes(names, defaults, factories)} positional "
                            f"arguments but {len(args) + 1} were given")
        put = object.__setattr__
        for name, value in zip(names, args, strict=False):  # len(args) <= len(names), checked above
            if name in kwargs:
                raise TypeError(f"{_qualname(self)}.__init__() got multiple values for argument {name!r}")
            put(self, name, value)
        missing = []
        for name in names[len(args):]:
            if name in kwargs:
                put(self, name, kwargs.pop(name))
            elif name in defaults:
                put(self, name, defaults[name])
            elif name in factories:
                put(self, name, factories[name]())
            else:
                missing.append(name)
        if missing:
            raise TypeError(f"{_qualname(self)}.__init__() missing {len(missing)} required positional "
                            f"argument{'s' if len(missing) > 1 else ''}: {_listed(missing)}")
        if kwargs:
            raise TypeError(f"{_qualname(self)}.__init__() got an unexpected keyword argument {next(iter(kwargs))!r}")
        if post_init:
            self.__post_init__()  # type: ignore[attr-defined]

    def __setattr__(self, name: str, value) -> None:
        raise FrozenInstanceError(f"cannot assign to field {name!r}")

    def __delattr__(self, name: str) -> None:
        raise FrozenInstanceError(f"cannot delete field {name!r}")

    def __repr__(self) -> str:
        shown = ", ".join(f"{f.name}={getattr(self, f.name)!r}" for f in _fields(self) if f.repr)
        return f"{self.__class__.__qualname__}({shown})"

    def __eq__(self, other):
        if other.__class__ is self.__class__:
            return _values(self, "compare") == _values(other, "compare")
        return NotImplemented

    def __hash__(self) -> int:
        return hash(_values(self, "hash"))


_PLANS: dict = {}  # record class -> (field names, {name: default}, {name: default factory}, has __post_init__)


def _plan(cls) -> tuple:
    """How ``cls.__init__`` fills the fields, worked out once per class."""
    plan = _PLANS.get(cls)
    if plan is None:
        fs = fields(cls)
        plan = _PLANS[cls] = (tuple(f.name for f in fs),
                              {f.name: f.default for f in fs if f.default is not MISSING},
                              {f.name: f.default_factory for f in fs if f.default_factory is not MISSING},
                              hasattr(cls, "__post_init__"))
    return plan


def _qualname(obj) -> str:
    return type(obj).__qualname__


def _takes(names: tuple, defaults: dict, factories: dict) -> str:
    """``6`` or ``from 1 to 6``: the positional arguments ``__init__`` takes, ``self`` counted, as Python says it."""
    required = sum(1 for n in names if n not in defaults and n not in factories)
    return str(len(names) + 1) if required == len(names) else f"from {required + 1} to {len(names) + 1}"


def _listed(names: list) -> str:
    """``'a'``, ``'a' and 'b'``, ``'a', 'b', and 'c'``: as Python lists missing arguments."""
    quoted = [repr(n) for n in names]
    if len(quoted) <= 2:
        return " and ".join(quoted)
    return ", ".join(quoted[:-1]) + ", and " + quoted[-1]


def _values(rec, which: str) -> tuple:
    """The values of the fields ``rec`` compares (``which="compare"``) or hashes (``"hash"``: a field's ``hash``,
    else its ``compare``), in order."""
    if which == "compare":
        return tuple(getattr(rec, f.name) for f in _fields(rec) if f.compare)
    return tuple(getattr(rec, f.name) for f in _fields(rec) if (f.compare if f.hash is None else f.hash))


def _fields(rec: Any) -> tuple[Field, ...]:
    """The dataclass fields of ``rec`` (a subclass of Record is a dataclass; Record alone is none)."""
    return fields(rec)
