"""Scenario files (TOML or an SSP parameter set) and a scenario by name or path."""

from __future__ import annotations

import re
from pathlib import Path

from ..errors import OverrideError, ScenarioError
from ..ssp import COMPONENTS, read_ssv
from .builtin import BUILTIN
from .model import Scenario
from .names import apply_overrides, split_name

INSTANCES = tuple(name for name, _model in COMPONENTS)  # the components of carcosim's system

SCENARIO_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9 _.+-]{0,99}")  # it names results and figures

__all__ = ["get_scenario", "load_scenario"]


def get_scenario(name_or_path) -> Scenario:
    """A built-in scenario by name, or a scenario file (.toml or .ssv) by path."""
    key = str(name_or_path)
    if key in BUILTIN:
        return BUILTIN[key]
    path = Path(key)
    if path.suffix.lower() in (".toml", ".ssv") or path.exists():
        return load_scenario(path)
    raise ScenarioError(
        f"unknown scenario {key!r}: expected one of {', '.join(sorted(BUILTIN))} or a .toml/.ssv scenario file")


def load_scenario(path) -> Scenario:
    """Read a scenario file: TOML (base, step, stop, [set]) or an SSP parameter set (.ssv)."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"scenario file {str(path)!r} does not exist")
    if path.suffix.lower() == ".ssv":
        values = read_ssv(path)
        # a component's parameter set (SSP's convention, as ssp/parameters/ holds them) names its parameters bare,
        # and says whose they are in its file name: SET.INSTANCE.ssv
        owner = path.stem.rsplit(".", 1)[1] if "." in path.stem else None
        overrides = []
        try:
            for full, v in values.items():
                if "." not in full and owner in INSTANCES:
                    overrides.append((owner, full, v))
                elif "." not in full:
                    raise OverrideError(f"parameter {full!r} must be named INSTANCE.PARAM, or the file named "
                                        f"SET.INSTANCE.ssv (INSTANCE one of {', '.join(INSTANCES)}) for a "
                                        "component's parameter set with bare names")
                else:
                    overrides.append(split_name(full) + (v,))
            return apply_overrides(BUILTIN["paper-ismc"], overrides, name=path.stem)
        except OverrideError as e:
            raise ScenarioError(f"{path}: {e}") from None
    from ..io.bounded import read_toml  # lazy: a built-in scenario needs no TOML parser

    data = read_toml(path, "a valid TOML scenario file", ScenarioError)
    unknown = set(data) - {"base", "step", "stop", "set", "name"}
    if unknown:
        raise ScenarioError(f"{path}: unknown key(s) {', '.join(sorted(unknown))}; "
                            "expected base, name, step, stop and a [set] table")
    base_name = data.get("base", "paper-ismc")
    if base_name not in BUILTIN:
        raise ScenarioError(f"{path}: unknown base scenario {base_name!r}: expected one of "
                            f"{', '.join(sorted(BUILTIN))}")
    table = data.get("set", {})
    if not isinstance(table, dict):
        raise ScenarioError(f"{path}: [set] must be a table of \"INSTANCE.PARAM\" = value")
    overrides = []
    for key, v in table.items():
        if isinstance(v, dict):  # [set.plant] a1 = 3.0 style
            overrides.extend((key, p, pv) for p, pv in v.items())
        else:
            overrides.append(split_name(key) + (v,))
    name = data.get("name", path.stem)
    if "name" in data and (not isinstance(name, str) or not SCENARIO_NAME.fullmatch(name)):
        from ..io.bounded import excerpt

        raise ScenarioError(f"{path}: name must be 1-100 letters, digits, spaces or '_.+-', starting with a letter or "
                            f"digit; got {excerpt(name)}")
    try:
        sc = apply_overrides(BUILTIN[base_name], overrides, name=name)
    except OverrideError as e:
        raise ScenarioError(f"{path}: {e}") from None
    return sc.with_settings(step=data.get("step"), stop=data.get("stop"))
