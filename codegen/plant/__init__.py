"""Stage 1, plant files: a TOML plant file (and the URDF it names) in, a validated, typed
:class:`~codegen.plant.config.PlantConfig` out. Numbers, names and keys are checked here; no
SymPy or CasADi is imported, so the runtime reads plant files through this stage alone."""
