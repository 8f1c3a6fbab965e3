"""``INSTANCE.PARAM``: the one parser and coercer of carcosim's parameter names (CLI, scenario files, .ssv files,
sweeps), and overrides applied to a scenario."""

from __future__ import annotations

from dataclasses import replace

from ..core.params import InvalidParameter, controller_params_from_values, plant_params_from_values
from ..errors import OverrideError
from .model import INSTANCES, VARIABLE_TYPES, Scenario

__all__ = ["split_name", "check_name", "parse_override", "coerce_value", "apply_overrides", "user_name"]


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
    kind = check_name(instance, param)
    name = f"{instance}.{param}"
    if kind == "Boolean":
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "1", "yes", "on"):
            return True
        if isinstance(value, str) and value.lower() in ("false", "0", "no", "off"):
            return False
        raise OverrideError(f"{name} is a Boolean; {value!r} is not one of true/false")
    if kind == "Integer":
        if isinstance(value, bool):
            raise OverrideError(f"{name} is an Integer; got the Boolean {value!r}")
        try:
            if isinstance(value, float) and value.is_integer():
                return int(value)
            return int(str(value), 10)
        except ValueError:
            raise OverrideError(f"{name} is an Integer; {value!r} is not one") from None
    if isinstance(value, bool):
        raise OverrideError(f"{name} is a Real; got the Boolean {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise OverrideError(f"{name} is a Real; {value!r} is not a number") from None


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


