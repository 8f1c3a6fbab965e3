# carcosim as a pre-commit hook: other repositories validate the FMUs and SSP systems they keep
# (every check of 'carcosim validate', the smoke runs isolated; exit 1 on a finding).
- id: carcosim-validate
  name: carcosim validate (FMUs and SSP systems)
  description: Check FMI 2.0/3.0 FMUs and SSP 1.0 systems, each FMU smoke-run in a child process with limits.
  entry: carcosim validate
  language: python
  files: '\.(fmu|ssp)$'
  types: [file]
