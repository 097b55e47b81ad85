"""A run request as objects: what to run (`RunSpec`) and how (`SimOptions`).

Both validate themselves on construction (types, names, enums, numbers); what
needs the plant's library (lengths of gains and vectors, parameter names) is
checked once, in `runtime.prepare`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from codegen.plant.config import ENGINES, LAW_GAINS, ConfigError, check_name, is_real, number
from codegen.derive.names import MEASUREMENTS, MODES, REGISTRY, UPDATES, algorithm as algorithm_of, mode as mode_of

from .engine_options import PER_JOINT, parse_options

DIFFERENCES = ("held", "stage")      # the variable-step mode's stages and the approximated memory

def _flag(value, what):
    if type(value).__name__ not in ("bool", "bool_"):
        raise ConfigError(f"{what} must be True or False, got {value!r}")
    return bool(value)


def _mapping(value, what):
    if value is None:
        return None
    if not isinstance(value, dict):
        raise ConfigError(f"{what} must be a mapping (name -> value), got {type(value).__name__}")
    for k in value:
        if not isinstance(k, str):
            raise ConfigError(f"{what}: keys must be names, got {k!r}")
    return value


@dataclass(frozen=True)
class RunSpec:
    """What to run: the plant, the controller variant and every number that overrides the plant file.

    Parameters
    ----------
    plant : str
        A plant name or the path of a plant file.
    algorithm : {"exact", "approximated"}
        The ACTCRC's algorithm (a rigid plant: Slotine and Li's law).
    adaptive : bool
        The adaptive law, or the fixed CTCRC.
    params : dict, optional
        The controller model's physical parameters [SI], by name.
    plant_params : dict, optional
        The true plant's (default ``params``).
    gains : dict, optional
        ``Lambda`` (per link) [1/s], ``kappa`` (per coordinate), ``Gamma`` (per estimate).
    trajectory : dict, optional
        The desired path's parameters, by name.
    saturation : dict, optional
        Input name -> limit of its magnitude [N or Nm].
    estimate : list of str, optional
        Physical parameters to estimate instead of the plant file's parameterization.
    plant_variation : dict, optional
        Name -> ``(a, omega)`` (P (1 + a cos(omega t))) or ``{"change", "at", "over"}`` (a step
        or ramp added to the true parameter at ``at`` [s]).
    measurement : {"plant", "model"}
        The exact algorithm's qdd_l, q3_l: the true plant's (ideal) or the model's at p_hat.
    config_dir : path, optional
        Where plant names are looked up.
    projection : dict, optional
        Estimate -> ``(low, high)``: a box the estimates stay in (a remedy).
    freeze : bool
        Hold the estimates while an input is clipped (a remedy).
    lowpass : float, optional
        Cut-off [Hz] of a first-order low-pass on the approximated algorithm's differences.
    remedies : bool
        Run the variant generated with the remedies even when none is switched on (as the
        export does); a run that asks for one runs it anyway (``guarded``).
    reference : Trajectory or path, optional
        The desired path as data (the plant's table library).
    adaptation : str, optional
        The adaptive law: ``gradient``, ``sigma``, ``e_modification``, ``desired_compensation``,
        ``composite``, ``least_squares`` (default the plant file's ``[adaptation] law``).
    observer : bool
        The deployed controller reads the state an observer gives from a sensor set
        (``sensors["measured"]``, `runtime.simulation.sensors`).
    friction : {"none", "model", "adaptive"}, optional
        What the law does with the plant's ``[friction]`` (default the file's ``compensate``):
        nothing, cancel the friction of its model (``[friction.model]``, else the truth's), or
        estimate the rotors' Coulomb and viscous coefficients online (from zero, gains
        ``[gains.friction] Gamma``; an adaptive run).
    """
    plant: str
    algorithm: str = "exact"
    adaptive: bool = False
    params: dict | None = None
    plant_params: dict | None = None
    gains: dict | None = None
    trajectory: dict | None = None
    saturation: dict | None = None
    estimate: tuple | None = None
    plant_variation: dict | None = None
    measurement: str = "plant"
    config_dir: Any = None
    projection: dict | None = None
    freeze: bool = False
    lowpass: float | None = None
    remedies: bool = False
    reference: Any = None
    adaptation: str | None = None        # the adaptive law (None: the plant file's [adaptation] law)
    observer: bool = False               # the controller reads an observer's state (issue 32)
    friction: str | None = None          # compensate: "none" | "model" | "adaptive" (None: the file's)

    @property
    def guarded(self) -> bool:
        """Whether the run needs the variant generated with its remedies."""
        return bool(self.remedies or self.projection or self.freeze or self.lowpass is not None)

    def __post_init__(self):
        if not isinstance(self.plant, str) or not self.plant:
            raise ConfigError(f"plant must be a name or a path to a TOML file, got {self.plant!r}")
        if self.algorithm not in REGISTRY:
            raise ConfigError(f"algorithm must be one of {list(REGISTRY)}, got {self.algorithm!r}")
        object.__setattr__(self, "adaptive", _flag(self.adaptive, "adaptive"))
        if self.measurement not in MEASUREMENTS:
            raise ConfigError(f"measurement must be 'plant' or 'model', got {self.measurement!r}")
        if self.measurement == "model" and not algorithm_of(self.algorithm).measured:
            raise ConfigError("model-based measurements belong to the exact algorithm")
        for key in ("params", "plant_params", "gains", "trajectory", "saturation", "plant_variation",
                    "projection"):
            _mapping(getattr(self, key), key)
        object.__setattr__(self, "freeze", _flag(self.freeze, "freeze"))
        object.__setattr__(self, "observer", _flag(self.observer, "observer"))
        if self.friction is not None:
            from codegen.plant.friction import check_compensate
            check_compensate(self.friction, "friction")
        if self.adaptation is not None:
            if self.adaptation not in LAW_GAINS:
                raise ConfigError(f"adaptation must be one of {list(LAW_GAINS)}, got {self.adaptation!r}")
            if not self.adaptive and self.adaptation != "gradient":
                raise ConfigError(f"adaptation={self.adaptation!r} names the adaptive law; the run is not adaptive")
        if self.reference is not None:
            from ..paths.reference import resolve
            object.__setattr__(self, "reference", resolve(self.reference))
            if self.trajectory:
                raise ConfigError("trajectory parameters belong to the plant's expression path; a run "
                                  "with a reference takes its path from the reference alone")
        object.__setattr__(self, "remedies", _flag(self.remedies, "remedies"))
        if (self.projection or self.freeze) and not self.adaptive:
            raise ConfigError("projection and freeze are remedies of the adaptive law; the run is "
                              "not adaptive")
        if self.lowpass is not None:
            if not algorithm_of(self.algorithm).differences:
                raise ConfigError("lowpass filters the approximated algorithm's two-point "
                                  "differences; the exact algorithm has none")
            object.__setattr__(self, "lowpass", number(self.lowpass, "lowpass (cut-off, Hz)",
                                                       positive=True))
        if self.estimate is not None:
            if not isinstance(self.estimate, (list, tuple)) or not self.estimate:
                raise ConfigError(f"estimate must be a non-empty list of parameter names, got "
                                  f"{self.estimate!r}")
            est = tuple(check_name(n, "estimate") for n in self.estimate)
            if len(set(est)) != len(est):
                raise ConfigError(f"estimate names a parameter twice: {list(est)}")
            object.__setattr__(self, "estimate", est)


@dataclass(frozen=True)
class SimOptions:
    """How to run.

    Parameters
    ----------
    T, h : float, optional
        Length and step [s] (default the plant file's ``[simulation]``).
    mode : {"sampled", "continuous", "deployed", "variable"}
        See `simulate`.
    q0, qd0 : dict or array_like, optional
        The plant's start [rad or m, and per s].
    p_hat0 : array_like, optional
        The estimates' start (default the plant file's ``[estimate.start]``).
    bound, input_bound : float
        A state, an input beyond these stops the run.
    extra : dict
        Options of the compiled loop passed through (internal).
    rtol, atol, max_step, max_steps : float, float, float, int
        The variable-step mode's tolerances (default rtol 1e-3), largest step [s] and step
        budget; ``h`` is then the output grid.
    sensors : dict, optional
        The deployed mode's measured set, noise, quantum, delay and observer
        (`runtime.simulation.sensors`).
    differences : {"held", "stage"}, optional
        The variable mode's two-point differences: formed at accepted steps and held
        (default), or formed anew in every stage.
    update : {"euler", "ab2"}, optional
        How the deployed controller advances its own states between samples: Euler (default)
        or second-order Adams-Bashforth.
    engine : {"model", "mujoco"}, optional
        The plant the loop closes on (MuJoCo: the deployed mode).
    engine_options : dict, optional
        What MuJoCo adds that the model leaves out (`runtime.simulation.engine`).
    plant_substeps : int, optional
        The plant's RK4 substeps per sample (default the plant file's ``[simulation]
        plant_substeps``, else the rule of `runtime.simulation.substeps`); fixed-step modes.
    """
    T: float | None = None
    h: float | None = None
    mode: str = "sampled"
    q0: Any = None
    qd0: Any = None
    p_hat0: Any = None
    bound: float = 1e6
    input_bound: float = 1e9
    extra: dict = field(default_factory=dict)
    rtol: float | None = None
    atol: float | None = None
    max_step: float | None = None
    max_steps: int = 10_000_000
    sensors: dict | None = None
    differences: str | None = None
    update: str | None = None
    engine: str | None = None
    engine_options: dict | None = None
    plant_substeps: int | None = None

    def __post_init__(self):
        if self.engine is not None and self.engine not in ENGINES:
            raise ConfigError(f"engine must be one of {list(ENGINES)}, got {self.engine!r}")
        if self.engine == "mujoco" and self.mode != "deployed":
            raise ConfigError("engine 'mujoco' closes the loop as the deployed mode does: pass "
                              f"mode='deployed' (the run's mode is {self.mode!r})")
        if self.engine_options is not None and self.engine not in (None, "mujoco"):
            raise ConfigError("engine_options belong to engine='mujoco'")   # (None: the plant file's)
        if self.engine_options is not None:        # what needs no links, checked before any build
            if not isinstance(self.engine_options, dict):
                raise ConfigError(f"engine_options must be a mapping, got {type(self.engine_options).__name__}")
            parse_options({k: v for k, v in self.engine_options.items() if k not in PER_JOINT}, [])
        if self.mode not in MODES:
            raise ConfigError(f"mode must be one of {list(MODES)}, got {self.mode!r}")
        if self.plant_substeps is not None:
            from codegen.limits import check_substeps
            check_substeps(self.plant_substeps)
            if mode_of(self.mode).variable_step:
                raise ConfigError("plant_substeps: the variable-step mode controls its own step")
        for key in ("T", "h"):
            v = getattr(self, key)
            if v is not None:
                object.__setattr__(self, key, number(v, key, positive=True))
        object.__setattr__(self, "bound", number(self.bound, "bound", positive=True))
        object.__setattr__(self, "input_bound", number(self.input_bound, "input_bound", positive=True))
        tol = dict(rtol=self.rtol, atol=self.atol, max_step=self.max_step)
        if self.differences is not None and self.differences not in DIFFERENCES:
            raise ConfigError(f"differences must be one of {list(DIFFERENCES)}, got {self.differences!r}")
        tol["differences"] = self.differences
        variable = mode_of(self.mode).variable_step
        if not variable and any(v is not None for v in tol.values()):
            given = [k for k, v in tol.items() if v is not None]
            raise ConfigError(f"{', '.join(given)}: options of mode='variable' (the run's mode is "
                              f"{self.mode!r})")
        if variable:
            rtol = 1e-6 if self.rtol is None else number(self.rtol, "rtol", positive=True)
            atol = 1e-3 * rtol if self.atol is None else number(self.atol, "atol", positive=True)
            if not 1e-14 <= rtol <= 0.1:
                raise ConfigError(f"rtol must be between 1e-14 and 0.1, got {rtol:g}")
            object.__setattr__(self, "rtol", rtol)
            object.__setattr__(self, "atol", atol)
            if self.max_step is not None:
                object.__setattr__(self, "max_step", number(self.max_step, "max_step", positive=True))
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, int) or self.max_steps < 1:
            raise ConfigError(f"max_steps must be a positive whole number, got {self.max_steps!r}")
        if self.sensors is not None and not mode_of(self.mode).deployed:
            raise ConfigError("sensors degrade what the deployed controller reads: use "
                              f"mode='deployed' (the run's mode is {self.mode!r})")
        if self.update is not None:
            if self.update not in UPDATES:
                raise ConfigError(f"update must be one of {list(UPDATES)}, got {self.update!r}")
            if not mode_of(self.mode).deployed:
                raise ConfigError("update is how the deployed controller advances its own states: "
                                  f"use mode='deployed' (the run's mode is {self.mode!r})")
        _mapping(self.sensors, "sensors")
        _mapping(self.engine_options, "engine_options")
        for key in ("q0", "qd0", "p_hat0"):
            v = getattr(self, key)
            if v is not None and (isinstance(v, (str, bytes, dict)) or is_real(v)):
                raise ConfigError(f"{key} must be a list of numbers, got {v!r}")


def check_combination(spec: RunSpec, opts: SimOptions):
    """A spec and options that cannot run together, refused before anything is built."""
    modes = algorithm_of(spec.algorithm).modes
    if opts.mode not in modes:
        why = (f"{opts.mode} mode evaluates the exact algorithm in every RK4 stage; the {spec.algorithm} "
               "algorithm is defined on samples only" if algorithm_of(spec.algorithm).differences
               and not mode_of(opts.mode).held_input else
               f"the {spec.algorithm} algorithm runs in the modes {list(modes)}")
        raise ConfigError(why)
    if mode_of(opts.mode).deployed and spec.measurement != "plant":
        raise ConfigError("the deployed controller reads measured accelerations (measurement="
                          "'plant'); the model-based variant is not deployed")
    if opts.p_hat0 is not None and not spec.adaptive:
        raise ConfigError("p_hat0 is given, but the run is not adaptive")
