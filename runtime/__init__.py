"""Run-time side: load compiled controllers and simulate (no SymPy, SciPy or matplotlib here)."""
from codegen.errors import ConfigError, ModelError, SimulationError, ToolchainError

from . import metrics
from .controller import Controller, initial_state, load_controller
from .dynamics import Dynamics, dynamics
from .prepare import Prepared, prepare
from .signature import Signature
from .results import Run
from .simulate import Plan, StepSizeWarning, preflight, run, simulate
from .spec import RunSpec, SimOptions
from .trajectory import Trajectory, plant_limits as limits

__all__ = ["dynamics", "Dynamics", "load_controller", "simulate", "prepare", "run", "initial_state", "Controller", "Run",
           "Prepared", "RunSpec", "SimOptions", "Signature", "ToolchainError", "ConfigError",
           "ModelError", "SimulationError", "StepSizeWarning", "preflight", "Plan", "metrics",
           "Trajectory", "limits"]
