"""Run-time side: load compiled controllers and simulate (no SymPy, SciPy or matplotlib here)."""
from codegen.errors import ConfigError, ModelError, SimulationError, ToolchainError

from .prepare import Prepared, initial_state, prepare
from .signature import Signature
from .simulate import Controller, Run, StepSizeWarning, load_controller, run, simulate
from .spec import RunSpec, SimOptions

__all__ = ["load_controller", "simulate", "prepare", "run", "initial_state", "Controller", "Run",
           "Prepared", "RunSpec", "SimOptions", "Signature", "ToolchainError", "ConfigError",
           "ModelError", "SimulationError", "StepSizeWarning"]
