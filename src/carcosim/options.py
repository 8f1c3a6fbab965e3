"""The choices of a run, as enumerations checked at every entry point: the coupling and the step-loop engine.

Both are :class:`enum.StrEnum`, so a member equals its text (``Coupling.JACOBI == "jacobi"``) and is written as
it in run.json and results; :func:`choice` turns what a user or a caller wrote into a member, or raises
:class:`~carcosim.errors.CarcosimError` naming the value and the choices (a misspelt ``"gauss_seidel"`` was
accepted by one entry point as Jacobi and by another as Gauss-Seidel).
"""

from __future__ import annotations

from enum import StrEnum
from typing import TypeVar

from .errors import CarcosimError

__all__ = ["Coupling", "Engine", "choice"]


class Coupling(StrEnum):
    """How the slaves exchange values at a communication point."""

    GAUSS_SEIDEL = "gauss-seidel"  # in dependency order, each slave sees the outputs just computed (zero delay)
    JACOBI = "jacobi"  # every slave sees the values of the previous point (what libcosim and ecos do)


class Engine(StrEnum):
    """Where the master's step loop runs."""

    AUTO = "auto"  # the C kernel when it is built, else Python
    C = "c"
    PYTHON = "python"


E = TypeVar("E", Coupling, Engine)


def choice(kind: type[E], value, what: str | None = None) -> E:
    """``value`` as a member of ``kind``; :class:`CarcosimError` naming it and the choices otherwise.

    Parameters
    ----------
    kind : type
        The enum (Coupling, Engine).
    value : object
        A member or its value.
    what : str, optional
        What it is, for the message.

    Returns
    -------
    enum member
        The member.

    Raises
    ------
    CarcosimError
        Not one of the members, listing them.
    """
    try:
        return kind(value)
    except ValueError:
        names = ", ".join(m.value for m in kind)
        raise CarcosimError(f"unknown {what or kind.__name__.lower()} {value!r}: expected one of {names}") from None
