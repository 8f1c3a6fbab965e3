"""``INSTANCE.PARAM``: the one parser and coercer of carcosim's parameter names (CLI, scenario files, .ssv files,
sweeps), and overrides applied to a scenario."""

from __future__ import annotations

import math
from dataclasses import replace

from ..core.params import InvalidParameter, controller_params_from_values, plant_params_from_values
from ..errors import OverrideError
from .model import INSTANCES, VARIABLE_TYPES, Scenario

__all__ = ["split_name", "check_name", "parse_override", "coerce_value", "coerce_typed", "apply_overrides", "user_name"]


def split_name(name: str, what: str = "parameter") -> tuple[str, str]:
    """``INSTANCE.PARAM`` as ``(instance, param)``: the one parser of carcosim's parameter names (CLI, scenario
    files, .ssv files, sweeps). Raises :class:`OverrideError` naming ``what`` when there is no instance.

    Parameters
    ----------
    name : str
        ``INSTANCE.PARAM``.
    what : str, optional
        What it names, for the message.

    Returns
    -------
    tuple of 2 str
        ``(instance, param)``.

    Raises
    ------
    OverrideError
        No instance part.
    """
    name = str(name).strip()
    inst, dot, param = name.partition(".")
    if not dot or not inst or not param:
        raise OverrideError(f"{what} {name!r} must be named INSTANCE.PARAM (instances: {', '.join(INSTANCES)})")
    return inst, param


def check_name(instance: str, param: str) -> str:
    """The FMI type of ``instance.param``; :class:`OverrideError` naming it (and what exists) if there is none.

    Parameters
    ----------
    instance : str
        ``plant`` or ``controller``.
    param : str
        The parameter.

    Returns
    -------
    str
        Its FMI type.

    Raises
    ------
    OverrideError
        An unknown instance or parameter, listing what exists.
    """
    if instance not in VARIABLE_TYPES:
        raise OverrideError(f"unknown instance {instance!r} in {instance}.{param}: "
                            f"expected one of {', '.join(INSTANCES)}")
    types = VARIABLE_TYPES[instance]
    if param not in types:
        raise OverrideError(f"unknown parameter {instance}.{param}: {instance} has no parameter {param!r}; its "
                            f"parameters: {', '.join(types)}")
    return types[param]


def parse_override(text: str):
    """Split ``INSTANCE.PARAM=VALUE`` into ``(instance, param, raw_value)``."""
    if "=" not in text:
        raise OverrideError(f"override {text!r} must have the form INSTANCE.PARAM=VALUE")
    lhs, raw = text.split("=", 1)
    inst, param = split_name(lhs, "override")
    return inst, param, raw.strip()


def coerce_value(instance: str, param: str, value):
    """Check that ``instance.param`` exists and convert ``value`` (a string or a number) to its FMI type.

    Parameters
    ----------
    instance, param : str
        The parameter.
    value : object
        A string as typed, or a number or bool.

    Returns
    -------
    bool, int or float
        The value in the parameter's FMI type.

    Raises
    ------
    OverrideError
        A value of the wrong type.
    """
    return coerce_typed(f"{instance}.{param}", check_name(instance, param), value)


_INTEGERS = ("Integer", "Int8", "Int16", "Int32", "Int64", "UInt8", "UInt16", "UInt32", "UInt64")  # FMI 2.0, 3.0
_REALS = ("Real", "Float32", "Float64")


def coerce_typed(name: str, kind: str, value, finite: bool = False):
    """``value`` (a string as typed, a number or a bool) as a value of the FMI type ``kind`` (FMI 2.0's or 3.0's
    names): the one conversion of a value given to an FMU variable, carcosim's (:func:`coerce_value`) or any
    FMU's (``carcosim run --ssp`` on any system, its scenario files and sweeps).

    Parameters
    ----------
    name : str
        ``INSTANCE.VARIABLE``, for the message.
    kind : str
        Its type: Boolean, Real / Float64 / Float32, Integer / Int32 / ...
    value : object
        What was given.
    finite : bool, optional
        Refuse a Real that is not finite (a value for an FMU whose domain carcosim does not know).

    Returns
    -------
    bool, int or float

    Raises
    ------
    OverrideError
        A value that is not of the type, or a type to which carcosim gives no value.
    """
    if kind == "Boolean":
        if isinstance(value, bool):
            return value
        text = value.strip().lower() if isinstance(value, str) else None
        if text in ("true", "1", "yes", "on"):
            return True
        if text in ("false", "0", "no", "off"):
            return False
        raise OverrideError(f"{name} is a Boolean; {value!r} is not one of true/false")
    article = "an" if kind[0] in "AEIOU" else "a"
    if isinstance(value, bool):
        raise OverrideError(f"{name} is {article} {kind}; got the Boolean {value!r}")
    if kind in _INTEGERS:
        try:
            if isinstance(value, float) and value.is_integer():
                return int(value)
            return value if isinstance(value, int) else int(str(value).strip(), 10)
        except ValueError:
            raise OverrideError(f"{name} is {article} {kind}; {value!r} is not one") from None
    if kind not in _REALS:
        raise OverrideError(f"{name} has the type {kind}, to which carcosim gives no value")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise OverrideError(f"{name} is {article} {kind}; {value!r} is not a number") from None
    if finite and not math.isfinite(number):
        raise OverrideError(f"{name} = {value!r}: a value given to an FMU must be finite")
    return number


def apply_overrides(scenario: Scenario, overrides, name=None) -> Scenario:
    """A new scenario with ``overrides`` applied: an iterable of ``(instance, param, value)``.

    Values are type-checked against the FMU variable tables; the result is validated again, so a value outside
    its domain raises :class:`InvalidParameter` naming it as the user does (``controller.tf``, ``plant.a1``).

    Parameters
    ----------
    scenario : Scenario
        The scenario to start from.
    overrides : iterable of (str, str, object)
        ``(instance, param, value)``; a value may be a string as typed on the command line.
    name : str, optional
        The new scenario's name (default: the old one's).

    Returns
    -------
    Scenario
        Validated.

    Raises
    ------
    OverrideError
        An unknown instance or parameter, or a value of the wrong type.
    InvalidParameter
        A value outside its domain, named ``instance.param``.
    """
    values = scenario.values()
    for inst, param, raw in overrides:
        values[inst][param] = coerce_value(inst, param, raw)
    try:
        plant = plant_params_from_values(values["plant"])
        controller = controller_params_from_values(values["controller"])
    except InvalidParameter as e:
        raise InvalidParameter(user_name(e.name), e.value, e.reason) from None
    return replace(scenario, plant=plant, controller=controller, name=name or scenario.name)


# the core's parameter sets nest the path in the controller and the perturbation in the plant; users name FMU
# variables, INSTANCE.PARAM
_USER_NAMES = {"perturbation.enabled": "plant.perturbation"}
_USER_PREFIXES = (("path.", "controller."), ("perturbation.", "plant."))


def user_name(name: str) -> str:
    """The INSTANCE.PARAM a user writes for a parameter the core names ``path.tf`` or ``perturbation.a1``."""
    if name in _USER_NAMES:
        return _USER_NAMES[name]
    for core, user in _USER_PREFIXES:
        if name.startswith(core):
            return user + name[len(core):]
    return name


