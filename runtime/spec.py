"""A run request as objects: what to run (:class:`RunSpec`) and how (:class:`SimOptions`).

Both validate themselves on construction (types, names, enums, numbers); what
needs the plant's library (lengths of gains and vectors, parameter names) is
checked once, in :func:`runtime.prepare.prepare`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from codegen.config import ConfigError, check_name, is_real, number
from codegen.names import ALGORITHMS, MEASUREMENTS

MODES = ("sampled", "continuous", "deployed")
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
    """What to run: plant, controller variant and every number that overrides the config.

    ``params``: the controller model's physical parameters; ``plant_params``: the true
    plant's (default ``params``); ``gains``: Lambda (per link), kappa (per coordinate),
    Gamma (per estimate); ``saturation``: input name -> limit; ``estimate``: physical
    parameters to estimate instead of the default parameterization; ``plant_variation``:
    {name: (a, omega)}, a true parameter P (1 + a cos(omega t)); ``measurement``:
    "plant" (ideal) or "model" (qdd_l, q3_l from p_hat).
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

    def __post_init__(self):
        if not isinstance(self.plant, str) or not self.plant:
            raise ConfigError(f"plant must be a name or a path to a TOML file, got {self.plant!r}")
        if self.algorithm not in ALGORITHMS:
            raise ConfigError(f"algorithm must be 'exact' or 'approximated', got {self.algorithm!r}")
        object.__setattr__(self, "adaptive", _flag(self.adaptive, "adaptive"))
        if self.measurement not in MEASUREMENTS:
            raise ConfigError(f"measurement must be 'plant' or 'model', got {self.measurement!r}")
        if self.measurement == "model" and self.algorithm != "exact":
            raise ConfigError("model-based measurements belong to the exact algorithm")
        for key in ("params", "plant_params", "gains", "trajectory", "saturation", "plant_variation"):
            _mapping(getattr(self, key), key)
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
    """How to run: length ``T`` [s] and step ``h`` [s] (None: the config's ``[simulation]``),
    ``mode``, the initial state and the stop bounds."""
    T: float | None = None
    h: float | None = None
    mode: str = "sampled"
    q0: Any = None
    qd0: Any = None
    p_hat0: Any = None
    bound: float = 1e6
    input_bound: float = 1e9
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.mode not in MODES:
            raise ConfigError(f"mode must be one of {list(MODES)}, got {self.mode!r}")
        for key in ("T", "h"):
            v = getattr(self, key)
            if v is not None:
                object.__setattr__(self, key, number(v, key, positive=True))
        object.__setattr__(self, "bound", number(self.bound, "bound", positive=True))
        object.__setattr__(self, "input_bound", number(self.input_bound, "input_bound", positive=True))
        for key in ("q0", "qd0", "p_hat0"):
            v = getattr(self, key)
            if v is not None and (isinstance(v, (str, bytes, dict)) or is_real(v)):
                raise ConfigError(f"{key} must be a list of numbers, got {v!r}")
