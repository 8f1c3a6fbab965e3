"""Pure equations of carcosim, standard library only; bundled into the FMUs under FMU-unique names.

Modules import each other only relatively, so a copy of this package under another name runs unchanged.
"""
