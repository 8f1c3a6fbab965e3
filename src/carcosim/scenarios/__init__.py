"""Scenarios: the built-in cases and user scenario files (TOML or .ssv).

A :class:`Scenario` is the complete, validated description of one closed-loop run: the plant's and the
controller's parameters, the communication step and the stop time. Built-in scenarios:

- ``paper-ismc``: perturbation (36), robot starting at (2 m, 2 m, 10 deg, 0), ISMC (the paper's Figs. 8-12);
- ``paper-vc``: the same with v_c alone (Figs. 5-7);
- ``nominal``: no perturbation, no initial error, ISMC;
- ``matched-ismc``, ``matched-vc``: on the reference, (36) off, the matched disturbance delta2 on the steering
  rate u2 (not in the paper), ISMC and v_c alone.

A scenario file is either a TOML file::

    base = "paper-ismc"          # a built-in scenario name (default paper-ismc)
    step = 0.001                 # s, optional
    stop = 20.0                  # s, optional
    [set]
    "plant.a1" = 3.0             # INSTANCE.PARAM = value, FMU variable names
    "controller.M1" = 80.0

or an SSP parameter set (``.ssv``) whose parameter names are ``plant.NAME`` / ``controller.NAME``, applied on
top of ``paper-ismc``.

Modules: :mod:`~carcosim.scenarios.model` (:class:`Scenario`, the variable tables), :mod:`~carcosim.scenarios.names`
(the one ``INSTANCE.PARAM`` parser and coercer, overrides), :mod:`~carcosim.scenarios.builtin` (the built-in
scenarios), :mod:`~carcosim.scenarios.files` (scenario files, a scenario by name or path).
"""

from .builtin import BUILTIN, MATCHED_DISTURBANCE
from .files import get_scenario, load_scenario
from .model import INSTANCES, MAX_STEPS, VARIABLE_TYPES, Scenario
from .names import apply_overrides, check_name, coerce_typed, coerce_value, parse_override, split_name, user_name

__all__ = ["Scenario", "BUILTIN", "MATCHED_DISTURBANCE", "get_scenario", "load_scenario", "apply_overrides",
           "parse_override", "split_name", "check_name", "coerce_value", "coerce_typed", "user_name", "INSTANCES",
           "VARIABLE_TYPES", "MAX_STEPS"]
