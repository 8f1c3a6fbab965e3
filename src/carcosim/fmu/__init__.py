"""Building and validating the two FMUs: CarPlant.fmu and IsmcController.fmu.

:func:`build_fmus` stages each slave of ``fmu_src/`` next to a copy of :mod:`carcosim.core` renamed to a package
unique to that FMU (``carplant_core``, ``ismccontroller_core``), runs ``pythonfmu build`` in a subprocess (so
this process never imports the staged modules) for the slave's archive, then replaces pythonfmu's model description
by carcosim's own, generated from the declarations (:mod:`~carcosim.fmu.descriptions`: units, ``ModelStructure``
with its dependencies, min/max of the parameters whose domain is an interval, exact start values, the message
catalogue's log categories), with a GUID derived from the content and a reproducible zip (sorted entries, fixed
timestamps). Building twice gives the same bytes.

The linux64 binary is not pythonfmu's C++ wrapper but carcosim's runtime (fmu_src/python_runtime/python_model.c, the
Python implementation of the FMU contract of fmu_src/contract, with its FMI 2.0 layer), compiled here with the
machine's C compiler against the FMI 2.0 headers of fmu_src/fmi2_headers and this Python's headers; the same with the
FMI 3.0 layer is the binary of their FMI 3.0 twins (:func:`~carcosim.fmu.build.build_fmus3`, ``build/fmi3``). It
links this Python's libpython by name and path and starts that Python itself in a host without one (see the
runtime's readme). pythonfmu bundles its own package under ``resources/``, so the FMUs need no pythonfmu
installed where they run. The requirements of the binary (glibc symbol versions, libraries) are measured from it
and written into the FMU's documentation.

Modules: :mod:`~carcosim.fmu.specs` (what each FMU is: model, variable tables, sources),
:mod:`~carcosim.fmu.descriptions` (the model descriptions, one generator per FMI version),
:mod:`~carcosim.fmu.build` (pythonfmu, the runtime, reproducible archive; the FMI 3.0 twins),
:mod:`~carcosim.fmu.runtime` (compiling and measuring the FMI runtime binary), :mod:`~carcosim.fmu.library`
(loading an FMU's library safely), :mod:`~carcosim.fmu.validate`.
"""

from typing import TYPE_CHECKING

from .._lazy import lazy_exports

NATIVE_FOLDER = "native"  # build/native/: the native FMUs and their .ssp
FMI3_FOLDER = "fmi3"  # build/native/fmi3/: the FMI 3.0 FMUs and their .ssp (here, not in .native: a run needs the
# names, not the native builder)

_EXPORTS = {
    "build": ("build_fmu", "build_fmus"),
    "library": ("binary_path", "guard_pythonfmu_exit"),
    "runtime": ("PythonRuntime", "binary_requirements", "compile_python_runtime"),
    "specs": ("FMUS", "UNITS", "FmuSpec", "find_fmu_src", "stage_sources"),
    "validate": ("validate_fmu",),
}
# imported on first use: a run loads the FMUs' specs and library, not the builder (pythonfmu, the compiler)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = ["NATIVE_FOLDER", "FMI3_FOLDER",
           "FmuSpec", "FMUS", "build_fmu", "build_fmus", "stage_sources", "validate_fmu", "find_fmu_src", "UNITS",
           "guard_pythonfmu_exit", "binary_path", "compile_python_runtime", "binary_requirements", "PythonRuntime"]

if TYPE_CHECKING:
    from .build import build_fmu, build_fmus
    from .library import binary_path, guard_pythonfmu_exit
    from .runtime import PythonRuntime, binary_requirements, compile_python_runtime
    from .specs import FMUS, UNITS, FmuSpec, find_fmu_src, stage_sources
    from .validate import validate_fmu
