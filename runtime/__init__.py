"""Run-time side: load compiled controllers and simulate (no SymPy on this path)."""
from codegen.errors import ConfigError, ModelError, SimulationError, ToolchainError

from .simulate import Controller, Run, load_controller, simulate

__all__ = ["load_controller", "simulate", "Controller", "Run", "ToolchainError", "ConfigError",
           "ModelError", "SimulationError"]
