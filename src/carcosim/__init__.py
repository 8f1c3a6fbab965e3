"""carcosim: co-simulation of a car-like robot under flatness-based integral sliding mode control.

Packages: :mod:`carcosim.core` (the pure equations, standard library only, bundled into the FMUs),
:mod:`carcosim.fmu` (building and validating the FMUs), :mod:`carcosim.ssp` (the SSP 1.0 system),
:mod:`carcosim.cosim` (the fmpy-driven master), :mod:`carcosim.io` (archives, results, atomic writes); modules
:mod:`carcosim.scenarios`, :mod:`carcosim.reference` (monolithic simulation), :mod:`carcosim.analysis` (metrics,
checks, plots, report), :mod:`carcosim.sweep`, :mod:`carcosim.system` and :mod:`carcosim.cli`. The map is in
docs/architecture.md.
"""

__version__ = "0.1.0"
