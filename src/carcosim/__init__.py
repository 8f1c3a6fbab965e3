"""carcosim: co-simulation of a car-like robot under flatness-based integral sliding mode control.

Layers: :mod:`carcosim.core` (the pure equations, standard library only, bundled into the FMUs),
:mod:`carcosim.scenarios`, :mod:`carcosim.reference` (monolithic simulation), :mod:`carcosim.fmus` (building and
validating the FMUs), :mod:`carcosim.ssp` (the SSP 1.0 system), :mod:`carcosim.master` (the fmpy-driven master),
:mod:`carcosim.analysis` (metrics, checks, plots, report) and :mod:`carcosim.cli`.
"""

__version__ = "0.1.0"
