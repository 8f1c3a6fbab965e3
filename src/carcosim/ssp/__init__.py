"""The system ``CarIsmc`` as SSP 1.0: SystemStructure.ssd, parameter sets (.ssv) and the .ssp archive.

Written for fmpy, libcosim and ecos alike: literal prefixes ``ssd:``/``ssc:``/``ssv:``, ``version="1.0"``, a type
element on every connector, one parameter binding per component (the same ParameterSet name on each), and the OSP
fixed-step annotation inside DefaultExperiment. :func:`read_system` reads an .ssp back (every member within the
archive limits, validated against the SSP 1.0 schemas as fmpy's ``read_ssd`` validates it) and checks it, raising
:class:`SspError` naming the culprit.

:mod:`~carcosim.ssp.write` makes the files from data (the parameter sets come from the caller);
:mod:`~carcosim.ssp.read` reads and checks an .ssp from outside, as hostile input.
"""

from .read import (Component, System, check_system, read_ssv, read_system, require_applied,
                   require_carcosim_system, require_runnable)
from .write import COMPONENTS, CONNECTIONS, NS, SYSTEM_NAME, source_files, ssd_text, ssv_name, ssv_text, write_ssp

__all__ = ["SYSTEM_NAME", "COMPONENTS", "CONNECTIONS", "NS", "ssd_text", "ssv_text", "ssv_name", "source_files",
           "write_ssp", "read_ssv", "read_system", "check_system", "require_applied", "require_carcosim_system",
           "require_runnable", "System", "Component"]
