"""Names of a package imported from its modules on first use (PEP 562), so that a command loads only the modules
it needs: ``carcosim run`` never imports the FMU builder or the report."""

from __future__ import annotations

import importlib
import sys

__all__ = ["lazy_exports"]


def lazy_exports(package: str, modules: dict[str, tuple[str, ...]]):
    """``__getattr__`` and ``__dir__`` for ``package``, each name of ``modules[m]`` coming from ``package.m``.

    A name is looked up (and kept in the package) the first time it is asked for; a name that is also one of the
    package's modules would be shadowed by that module once imported, so none may be.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    modules : dict
        ``{module: (name, ...)}``, the module relative to the package.

    Returns
    -------
    tuple
        ``(__getattr__, __dir__)`` to assign in the package's ``__init__``.
    """
    where = {name: module for module, names in modules.items() for name in names}
    clash = set(where) & set(modules)
    if clash:
        raise AssertionError(f"{package}: {sorted(clash)} would be shadowed by the module of the same name")

    def __getattr__(name: str):
        module = where.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{module}"), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__():
        return sorted(set(vars(sys.modules[package])) | set(where))

    return __getattr__, __dir__
