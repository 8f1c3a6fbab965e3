"""What the two FMU slave adapters share: parameters as FMI variables, validation into a model, FMU state.

Standard library only (bundled into the FMUs with the rest of the core). pythonfmu's classes are passed in by
the slave, so this module never imports pythonfmu. A slave using these helpers keeps its model in
``slave.model`` (None until the parameters have been validated) and its last error in ``slave.error``.
"""

from __future__ import annotations

from .params import InvalidParameter

__all__ = ["register_parameters", "ensure_model", "require_model", "save_state", "restore_state"]


def register_parameters(slave, table, defaults, kinds, causality, variability) -> tuple:
    """Register every row ``(name, kind, unit, description)`` of ``table`` as a parameter of ``slave``.

    ``kinds`` maps "Real"/"Integer"/"Boolean" to pythonfmu's variable classes. Setting a parameter discards the
    model, which :func:`ensure_model` rebuilds (and validates) before it is next used. Returns the names.
    """
    for name, kind, _unit, desc in table:
        setattr(slave, name, defaults[name])
        slave.register_variable(kinds[kind](name, causality=causality, variability=variability, description=desc,
                                            setter=_invalidating_setter(slave, name)))
    return tuple(name for name, *_ in table)


def _invalidating_setter(slave, name):
    def setter(value):
        setattr(slave, name, value)
        slave.model = None
    return setter


def ensure_model(slave, names, make_params, make_model, error_status):
    """``slave.model``, built from the parameters ``names`` if needed; None (and a logged error) if invalid.

    ``make_params(values)`` validates (raising :class:`InvalidParameter`), ``make_model(params)`` builds.
    The logged message names the variable and the value.
    """
    if slave.model is None:
        try:
            params = make_params({n: getattr(slave, n) for n in names})
        except InvalidParameter as e:
            slave.error = f"invalid parameter {e.name.split('.')[-1]} = {e.value!r}: {e}"
            slave.log(slave.error, error_status)
            return None
        slave.model = make_model(params)
        slave.error = None
    return slave.model


def require_model(model, slave) -> None:
    """Fail (initialization) when the parameters did not validate; the error was logged by :func:`ensure_model`."""
    if model is None:
        raise ValueError(slave.error)


def save_state(slave, names) -> dict:
    """The FMU state: the values of ``names`` (parameters and inputs) and the model's hidden state."""
    state = {name: getattr(slave, name) for name in names}
    state["__model__"] = slave.model.get_state() if slave.model is not None else None
    return state


def restore_state(slave, state, names, rebuild) -> None:
    """Undo :func:`save_state`: restore ``names``, rebuild the model with ``rebuild()`` and restore its state."""
    for name in names:
        setattr(slave, name, state[name])
    slave.model = None
    if state["__model__"] is not None:
        rebuild().set_state(state["__model__"])
