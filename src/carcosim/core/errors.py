"""The root of carcosim's exceptions, here so that the pure core (standard library only, bundled into the FMUs)
raises members of the same hierarchy as the rest of carcosim: callers catch :class:`CarcosimError` alone."""

from __future__ import annotations

__all__ = ["CarcosimError", "InvalidParameter", "SingularControl", "LossOfControl"]


class CarcosimError(Exception):
    """Base class of every error carcosim raises on purpose; each names its culprit."""


class InvalidParameter(CarcosimError, ValueError):
    """A parameter outside its domain. ``name`` is the parameter, ``value`` the offending value."""

    def __init__(self, name: str, value, reason: str):
        self.name = name
        self.value = value
        self.reason = reason
        super().__init__(f"{name} {reason}, got {value!r}")


class SingularControl(CarcosimError, ArithmeticError):
    """The linearizing feedback (18) is singular: ``w1 = 0`` (the car stands still in sigma-time)."""


class LossOfControl(CarcosimError):
    """The closed loop left the domain where the law is defined (see ``control.loss_of_control``): ``time`` is
    the sample, ``reason`` names the quantity, its value and the bound."""

    def __init__(self, time: float, reason: str):
        self.time = time
        self.reason = reason
        super().__init__(f"loss of control at t = {time!r} s: {reason}")
