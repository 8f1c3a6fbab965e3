"""What the two FMU slave adapters share: parameters as FMI variables, validation into a model, FMU state.

Standard library only (bundled into the FMUs with the rest of the core). pythonfmu's classes are passed in by
the slave, so this module never imports pythonfmu. A slave using these helpers keeps its model in
``slave.model`` (None until the parameters have been validated as a whole).

Refusals are :class:`SlaveError`: carcosim's FMU runtime (fmu_src/python_runtime) returns its ``fmi2_status``
(fmi2Error) from the FMI call and logs its message; the instance stays usable. A value outside its parameter's
domain is refused by the fmi2Set* call that sets it; conditions between parameters (tf > t0, Hurwitz gains, ...)
when the set is next used, at fmi2EnterInitializationMode or fmi2ExitInitializationMode at the latest.
"""

from __future__ import annotations

import math

from .errors import CarcosimError, InvalidParameter
from .messages import CATALOGUE, INVALID_PARAMETER, INVALID_STATE_VALUE, Message
from .params import check_parameter

__all__ = ["SlaveError", "SlaveBase", "register_parameters", "ensure_model", "save_state", "restore_state",
           "check_state", "real_list", "state_reader", "refuse_step", "with_catalogue"]

FMI2_ERROR = 3


class SlaveError(CarcosimError, ValueError):
    """A refused call or value; the FMU returns ``fmi2_status`` (fmi2Error), logs the message (under ``category``,
    a category of the message catalogue, when it is one of its messages), stays usable."""

    fmi2_status = FMI2_ERROR

    def __init__(self, message: str, category: str | None = None):
        super().__init__(message)
        self.category = category


def _invalid(name, value, reason) -> SlaveError:
    """The catalogue's INVALID_PARAMETER as a refusal."""
    return SlaveError(INVALID_PARAMETER.text(name=name, value=repr(value), reason=reason), INVALID_PARAMETER.category)


def _invalid_state(name) -> SlaveError:
    """The catalogue's INVALID_STATE_VALUE as a refusal."""
    return SlaveError(INVALID_STATE_VALUE.text(name=name), INVALID_STATE_VALUE.category)


def refuse_step(slave, message: Message, status, **fields) -> bool:
    """Log the catalogued ``message`` with its ``fields`` as the refusal of a step, under its category, and return
    False (what ``do_step`` returns for a refused step).

    Parameters
    ----------
    slave : Fmi2Slave
        The slave.
    message : Message
        Its entry in :mod:`.messages`.
    status : Fmi2Status
        pythonfmu's discard status.
    **fields
        The template's fields.

    Returns
    -------
    bool
        False.
    """
    slave.log(message.text(**fields), status, category=message.category)
    return False


def with_catalogue(categories: dict) -> dict:
    """A slave's ``log_categories``: ``categories`` (pythonfmu's) and each message of the catalogue's, so that the
    model description declares every category the FMU logs under.

    Parameters
    ----------
    categories : dict
        ``{name: description}``.

    Returns
    -------
    dict
        The same with the catalogue's.
    """
    return {**categories, **{m.category: f"{m.code}: {m.description}" for m in CATALOGUE}}


class SlaveBase:
    """Mixed in before pythonfmu's Fmi2Slave by both slaves (``class CarPlant(SlaveBase, Fmi2Slave)``): the model is
    built (and the parameters validated as a whole) when initialization is entered and left, and a step uses the
    model there is, or builds it. The slave defines ``_ensure_model``."""

    model = None

    def _ensure_model(self):
        raise NotImplementedError

    def current_model(self):
        """The model, built now if a parameter changed since it was last built."""
        return self.model if self.model is not None else self._ensure_model()

    def value_references(self, names) -> list:
        """The value references of the variables ``names``, in that order (for the fast paths of get/set)."""
        by_name = {v.name: vr for vr, v in self.vars.items()}  # type: ignore[attr-defined]  # Fmi2Slave's
        return [by_name[n] for n in names]

    def enter_initialization_mode(self):
        self._ensure_model()

    def exit_initialization_mode(self):
        self._ensure_model()


def register_parameters(slave, table, domains, defaults, kinds, causality, variability) -> tuple:
    """Register every row ``(name, kind, unit, description)`` of ``table`` as a parameter of ``slave``.

    ``kinds`` maps "Real"/"Integer"/"Boolean" to pythonfmu's variable classes, ``domains`` the names to their
    :class:`~.params.Domain`. Setting a parameter checks the value (kind and domain; a bad one is refused with a
    :class:`SlaveError` naming the variable and the value) and discards the model, which :func:`ensure_model`
    rebuilds (and validates as a whole) before it is next used. Returns the names.

    Parameters
    ----------
    slave : Fmi2Slave
        The pythonfmu slave.
    table : tuple
        Rows ``(name, kind, unit, description)``.
    domains : dict
        ``{name: Domain}``.
    defaults : dict
        ``{name: value}``.
    kinds : dict
        pythonfmu's variable classes by kind.
    causality, variability
        pythonfmu's enumerations for all of them.

    Returns
    -------
    tuple of str
        The names.
    """
    for name, kind, _unit, desc in table:
        setattr(slave, name, defaults[name])
        slave.register_variable(kinds[kind](name, causality=causality, variability=variability, description=desc,
                                            setter=_validating_setter(slave, table, domains, name)))
    return tuple(name for name, *_ in table)


def _validating_setter(slave, table, domains, name):
    def setter(value):
        try:
            check_parameter(table, domains, name, value)
        except InvalidParameter as e:
            raise _invalid(name, value, str(e)) from None
        setattr(slave, name, value)
        slave.model = None
    return setter


def ensure_model(slave, names, make_params, make_model):
    """``slave.model``, built from the parameters ``names`` if needed.

    ``make_params(values)`` validates (raising :class:`InvalidParameter`), ``make_model(params)`` builds. An
    invalid set raises :class:`SlaveError` whose message names the variable and the value.

    Parameters
    ----------
    slave : Fmi2Slave
        The slave, holding ``model`` and the parameter values as attributes.
    names : tuple of str
        The parameters.
    make_params : callable
        Values to a validated parameter set.
    make_model : callable
        A parameter set to the model.

    Returns
    -------
    object
        ``slave.model``.

    Raises
    ------
    SlaveError
        An invalid set, naming the variable and the value.
    """
    if slave.model is None:
        try:
            params = make_params({n: getattr(slave, n) for n in names})
        except InvalidParameter as e:
            raise _invalid(e.name.split('.')[-1], e.value, str(e)) from None
        slave.model = make_model(params)
    return slave.model


def save_state(slave, names) -> dict:
    """The FMU state: the values of ``names`` (parameters and inputs) and the model's hidden state.

    Parameters
    ----------
    slave : Fmi2Slave
        The slave.
    names : tuple of str
        Its parameters and inputs.

    Returns
    -------
    dict
        Their values and ``__model__``, the model's state (None before it was built).
    """
    state = {name: getattr(slave, name) for name in names}
    state["__model__"] = slave.model.get_state() if slave.model is not None else None
    return state


def real_list(value, n: int) -> bool:
    """Whether ``value`` is a list of ``n`` finite numbers (no booleans): the shape of a model's saved state.

    Parameters
    ----------
    value : object
        What a state holds.
    n : int
        The length it must have.

    Returns
    -------
    bool
        True for such a list.
    """
    return (isinstance(value, list) and len(value) == n
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in value))


def check_state(state, table, domains, input_names, make_params, model_state_problem, extra=None) -> None:
    """Refuse an FMU state (a deserialized one comes from outside) before any of it is applied: a JSON object with
    exactly the keys :func:`save_state` writes, every parameter of its kind and within its domain, the set valid as
    a whole, every input a number, the model's state of its shape.

    Parameters
    ----------
    state : object
        The candidate state.
    table : tuple
        The parameter rows ``(name, kind, unit, description)``.
    domains : dict
        ``{name: Domain}``.
    input_names : tuple of str
        The inputs it holds.
    make_params : callable
        Values to a validated parameter set (raises :class:`InvalidParameter`).
    model_state_problem : callable
        ``model_state_problem(saved)`` says what is wrong with a model's saved state (None when nothing is).
    extra : dict, optional
        ``{key: problem(value)}`` for the slave's own keys.

    Raises
    ------
    SlaveError
        Naming the first culprit, as the native FMUs do ("the state holds an invalid value of L").
    """
    extra = extra or {}
    names = tuple(n for n, *_ in table)
    expected = set(names) | set(input_names) | {"__model__"} | set(extra)
    if not isinstance(state, dict) or set(state) != expected:
        raise SlaveError("not a state of this FMU")
    for name in names:
        try:
            check_parameter(table, domains, name, state[name])
        except InvalidParameter:
            raise _invalid_state(name) from None
    for name in input_names:
        v = state[name]
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            raise _invalid_state(name)
    for key, problem in extra.items():
        if problem(state[key]):
            raise _invalid_state(key)
    try:
        make_params({n: state[n] for n in names})
    except InvalidParameter as e:
        raise SlaveError(f"the state holds an invalid parameter set: {e}") from None
    if state["__model__"] is not None and model_state_problem(state["__model__"]):
        raise SlaveError(f"the state holds an invalid model state: {model_state_problem(state['__model__'])}")


def restore_state(slave, state, names, rebuild) -> None:
    """Undo :func:`save_state`: restore ``names``, rebuild the model with ``rebuild()`` and restore its state.

    Check the state first (:func:`check_state`): this applies it whole, and is not meant for one from outside.

    Parameters
    ----------
    slave : Fmi2Slave
        The slave.
    state : dict
        From :func:`save_state`.
    names : tuple of str
        Its parameters and inputs.
    rebuild : callable
        Builds the model from the restored values.
    """
    for name in names:
        setattr(slave, name, state[name])
    slave.model = None
    if state["__model__"] is not None:
        rebuild().set_state(state["__model__"])


def state_reader(parse, check):
    """A slave's ``_fmu_state_from_bytes``: ``parse`` (pythonfmu's) then ``check`` the whole state, so that a
    serialized state from outside is refused at fmi2DeSerializeFMUstate, before anything uses it.

    Parameters
    ----------
    parse : callable
        Bytes to the state (pythonfmu's JSON reading).
    check : callable
        Raises :class:`SlaveError` for a state that is not whole and valid.

    Returns
    -------
    callable
        ``from_bytes(data) -> state``.
    """
    def from_bytes(data):
        state = parse(data)
        check(state)
        return state
    return from_bytes
