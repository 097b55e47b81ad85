"""Run-time side: load compiled controllers and simulate (no SymPy, SciPy or matplotlib here).

Subpackages, each importing only those before it: ``compiled`` (the library and its contract)
-> ``paths`` (trajectories, limits, reference tables, exciting paths) -> ``results`` (the run's
record, plots, files) -> ``identification`` (logs, least squares) -> ``simulation`` (spec, prepare, the loop, sensors, engine) -> ``media`` (videos) ->
``standalone`` (the C export).
"""
from codegen.errors import ConfigError, ModelError, SimulationError, ToolchainError

from .compiled import metrics
from .compiled.dynamics import Dynamics, dynamics
from .compiled.signature import Signature
from .paths.excitation import Excitation, excitation
from .paths.limits import plant_limits as limits
from .paths.trajectory import Trajectory
from .identification.fit import Identified, identify
from .results.record import Run
from .simulation.controller import Controller, initial_state, load_controller
from .simulation.prepare import Prepared, prepare
from .simulation.simulate import Plan, StepSizeWarning, preflight, run, simulate
from .simulation.spec import RunSpec, SimOptions
from .standalone.export import export

__all__ = ["dynamics", "Dynamics", "load_controller", "simulate", "prepare", "run", "initial_state", "Controller", "Run",
           "Prepared", "RunSpec", "SimOptions", "Signature", "ToolchainError", "ConfigError",
           "ModelError", "SimulationError", "StepSizeWarning", "preflight", "Plan", "metrics",
           "Trajectory", "limits", "export", "excitation", "Excitation", "identify", "Identified"]
