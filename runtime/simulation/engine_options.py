"""The options of engine = "mujoco" (one number for all joints or one per joint), checked.

What each option means: `runtime.simulation.mujoco_plant`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from codegen.limits import check_substeps
from codegen.plant.config import ENGINE_KEYS, ConfigError


INTEGRATORS = {"rk4": "mjINT_RK4", "euler": "mjINT_EULER", "implicitfast": "mjINT_IMPLICITFAST"}
PER_JOINT = ENGINE_KEYS[:6]
FLAGS = ("limits", "contact")
KEYS = tuple(k for k in ENGINE_KEYS if k != "mjcf")     # a run's options (mjcf is the plant file's)


@dataclass(frozen=True)
class EngineOptions:
    """Validated ``[engine]`` options: per-joint arrays for the left-out effects (one value per
    link), the integrator's name and the substeps per sample."""
    values: dict = field(default_factory=dict)
    limits: bool = False
    contact: bool = False
    integrator: str = "rk4"
    substeps: int | None = None    # None: the plant's rule (runtime.simulation.substeps)
    floor: float = 0.0             # [m] the floor's height under the arm (with contact)
    plant: str | None = None       # another plant file's model as the engine (a rigid law's elastic arm)

    def as_dict(self) -> dict:
        """The options as plain numbers and lists (a run's metadata)."""
        return {**{k: list(map(float, v)) for k, v in self.values.items()}, "limits": self.limits,
                "contact": self.contact, "integrator": self.integrator, "substeps": self.substeps,
                "floor": self.floor, **({"plant": self.plant} if self.plant else {})}


def parse_options(options, links, where: str = "engine_options") -> EngineOptions:
    """Check ``options`` (a mapping of `KEYS`) for a plant with these links."""
    options = dict(options or {})
    bad = set(options) - set(KEYS)
    if bad:
        raise ConfigError(f"{where}: unknown option(s) {sorted(bad)}; options: {list(KEYS)}")
    values = {}
    for k in PER_JOINT:
        if k not in options:
            continue
        v = options[k]
        arr = [v] * len(links) if not isinstance(v, (list, tuple)) else list(v)
        if len(arr) != len(links):
            raise ConfigError(f"{where} {k}: one number for all joints or one per link ({len(links)}: "
                              f"{links}), got {len(arr)}")
        out = []
        for j, x in zip(links, arr):
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x < 0:
                raise ConfigError(f"{where} {k} of {j}: must be a finite number >= 0, got {x!r}")
            out.append(float(x))
        values[k] = np.array(out)
    flags = {}
    for k in FLAGS:
        v = options.get(k, False)
        if not isinstance(v, bool):
            raise ConfigError(f"{where} {k}: must be true or false, got {v!r}")
        flags[k] = v
    floor = options.get("floor", 0.0)
    if isinstance(floor, bool) or not isinstance(floor, (int, float)) or not math.isfinite(floor):
        raise ConfigError(f"{where} floor: a height [m], got {floor!r}")
    integ = options.get("integrator", "rk4")
    if integ not in INTEGRATORS:
        raise ConfigError(f"{where} integrator: one of {list(INTEGRATORS)}, got {integ!r}")
    sub = options.get("substeps")
    if sub is not None:
        check_substeps(sub, f"{where} substeps")
    plant = options.get("plant")
    if plant is not None and not isinstance(plant, str):
        raise ConfigError(f"{where} plant: a plant name or plant file, got {plant!r}")
    return EngineOptions(values, flags["limits"], flags["contact"], integ, sub, float(floor), plant)


def resolve_engine(cfg, engine=None, engine_options=None) -> tuple[str, dict]:
    """(engine name, options) of a run: the run's, else the plant file's ``[engine]``; the
    run's options over the file's, the file's over its ``[friction]`` (MuJoCo takes the plant's
    friction by default: `friction_options`)."""
    table = dict(cfg.engine)
    name = engine or table.pop("name", "model")
    table.pop("name", None)
    table.pop("mjcf", None)                 # the plant's model file, not an option
    if name != "mujoco":
        return name, dict(engine_options or {})
    chosen = {**table, **(engine_options or {})}
    truth = cfg
    if isinstance(chosen.get("plant"), str):        # another plant file is the engine: its friction
        from codegen.plant.config import load
        truth = load(chosen["plant"])
    return name, {**friction_options(truth), **chosen}


def friction_options(cfg) -> dict:
    """MuJoCo's options for the plant's ``[friction]`` truth, one value per link: ``friction``
    (frictionloss, a dry Coulomb friction) and ``damping`` on the link joints, ``motor_friction``
    and ``motor_damping`` on the rotor of each elastic joint ({} without friction)."""
    fr = cfg.friction
    if fr is None:
        return {}
    motor_of = {tr["link"]: tr["motor"] for tr in cfg.model.get("transmissions", [])}
    none = {"coulomb": 0.0, "viscous": 0.0}
    out = {}
    for key, side, f in (("friction", False, "coulomb"), ("damping", False, "viscous"),
                         ("motor_friction", True, "coulomb"), ("motor_damping", True, "viscous")):
        vals = [fr.truth.get(motor_of.get(link) if side else link, none)[f] for link in cfg.links]
        if any(vals):
            out[key] = vals
    return out
