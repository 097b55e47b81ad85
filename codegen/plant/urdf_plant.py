"""A plant file whose ``[model]`` names a URDF (a spatial serial arm with elastic joints).

    [model]
    urdf = "example-robot-data:robots/panda_description/urdf/panda.urdf"   # or a path
    joints = ["panda_joint1", ..., "panda_joint7"]      # the actuated chain, base to tip
    locked = { panda_finger_joint1 = 0.0 }               # every other movable joint, at a value
    elastic = "all"                                      # or a list of joint names
    gravity = [0.0, 0.0, -9.81]                          # in the URDF's root frame [m/s^2]
    estimate = "payload"                                 # or "base", "inertial" (default)
    payload = "panda_link7"                              # the link an unknown payload sits on

Spong's model: H(q) qdd + C(q, qd) qd + g(q) = K (q_m - q) on the links (tau on a rigid
joint), B qdd_m + K (q_m - q) = u on the motors; the parameters ``k_<joint>`` [Nm/rad or
N/m] and ``J_m_<joint>`` [kg m^2] per elastic joint. (Spring damping is not modelled: it
would put the motor accelerations into the link jerks the exact algorithm needs.) The coordinates are the joint names, then ``<joint>_m`` per elastic joint.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from codegen.errors import ConfigError
from codegen.plant import urdf as urdfmod

MODEL_KEYS = {"urdf", "joints", "locked", "elastic", "gravity", "estimate", "payload", "trajectory", "packages"}
ESTIMATES = ("inertial", "base", "payload")


@dataclass
class SpatialPlant:
    """A URDF plant, checked: its arm, which joints are elastic, gravity and what is estimated."""
    name: str
    arm: urdfmod.Arm
    elastic: list[str]
    gravity: np.ndarray
    estimate: str
    payload: str | None
    defaults: dict = None       # parameter -> its value from the URDF (J_m_<joint> of a transmission)

    @property
    def joints(self):
        return self.arm.joints

    @property
    def coordinates(self):
        return self.joints + [f"{j}_m" for j in self.elastic]

    @property
    def parameters(self):
        return [f"{p}_{j}" for j in self.elastic for p in ("k", "J_m")]


def energy_table(sp: SpatialPlant, model: dict) -> dict:
    """The entries of an ordinary plant table that a URDF plant implies: coordinates,
    parameters, inputs, transmissions and the rotors' kinetic energy (the arm's rigid-body
    terms are not energies: codegen.spatial.model adds them as recursive CasADi terms)."""
    units = {}
    for b in sp.arm.bodies:
        units[b.joint] = "rad" if b.kind == "revolute" else "m"
        if b.joint in sp.elastic:
            units[f"{b.joint}_m"] = units[b.joint]
            units[f"k_{b.joint}"] = "Nm/rad" if b.kind == "revolute" else "N/m"
            units[f"J_m_{b.joint}"] = "kg m^2" if b.kind == "revolute" else "kg"
    payload = [f"payload_{p}" for p in urdfmod.PHI] if sp.estimate == "payload" else []
    if payload:        # the payload's mass, first moments and inertia about the link frame
        units.update({f"payload_{p}": u for p, u in zip(urdfmod.PHI, ["kg"] + ["kg m"] * 3 + ["kg m^2"] * 6)})
    kinetic = " + ".join(f"J_m_{j}*{j}_m_dot**2/2" for j in sp.elastic) or "0"
    import hashlib
    sha = sp.arm.sha256             # the fingerprint covers the URDF (a .xacro: its expansion)
    return {"urdf_sha256": sha, "coordinates": sp.coordinates, "parameters": sp.parameters + payload,
            "known": sp.parameters, "unknown": payload,
            "inputs": {f"u_{j}": (f"{j}_m" if j in sp.elastic else j) for j in sp.joints},
            "transmissions": [{"link": j, "motor": f"{j}_m", "stiffness": f"k_{j}"} for j in sp.elastic],
            "signed": payload,                  # may be zero or negative (payload_mc*)
            "kinetic": kinetic, "trajectory": model.get("trajectory", {}), "units": units}


def plant_table(model: dict) -> dict:
    """The loaded config's ``[model]`` as the energy path reads it (the URDF's own keys out)."""
    return {**{k: v for k, v in model.items() if k in SYNTHESIZED | {"trajectory"}}, "gravity": ["0", "0"]}


def is_spatial(model: dict) -> bool:
    """True if a ``[model]`` table names a URDF (the loader's ``kind = "urdf"``)."""
    return isinstance(model, dict) and "urdf" in model


SYNTHESIZED = {"coordinates", "parameters", "known", "unknown", "inputs", "transmissions", "kinetic", "units",
               "signed", "urdf_sha256"}


def check(model: dict, values: dict, name: str, path: Path, strict: bool = True) -> SpatialPlant:
    """Validate a URDF plant's ``[model]`` and its ``[parameters]`` (``values``); ConfigError
    naming the key. ``strict``: as written by the user (a loaded config's model also holds
    :func:`energy_table`'s keys)."""
    where = f"{path} [model]"
    from codegen.plant.values import check_keys, number, vector
    check_keys(model, MODEL_KEYS if strict else MODEL_KEYS | SYNTHESIZED, where)
    for key in ("urdf", "joints"):
        if key not in model:
            raise ConfigError(f"{where}: missing key '{key}'")
    if not isinstance(model["urdf"], str) or not model["urdf"]:
        raise ConfigError(f"{where}: urdf must be a file name, got {model['urdf']!r}")
    joints = model["joints"]
    if not isinstance(joints, list) or not joints or not all(isinstance(j, str) for j in joints):
        raise ConfigError(f"{where}: joints must be a non-empty list of joint names, got {joints!r}")
    if len(set(joints)) != len(joints):
        raise ConfigError(f"{where}: joints names a joint twice: {joints}")
    locked = model.get("locked", {})
    if not isinstance(locked, dict):
        raise ConfigError(f"{where}: locked must be a table joint = value, got {locked!r}")
    locked = {k: number(v, f"{where} locked {k}") for k, v in locked.items()}
    from codegen.plant.packages import check_packages
    packages = check_packages(model.get("packages"), f"{where} packages", Path(path).parent)
    file = urdfmod.resolve(model["urdf"], Path(path).parent, packages)
    st = file.stat() if file.exists() else None
    if st is None:
        raise ConfigError(f"{where}: urdf = {model['urdf']!r}: no such file {file}")
    from codegen.plant.xacro import read_urdf
    text = read_urdf(file, packages) if file.name.endswith(".xacro") else None    # its includes change too
    arm = _arm(str(file), st.st_mtime_ns if text is None else hash(text), tuple(joints), tuple(sorted(locked.items())),
               f"{where} urdf = {model['urdf']!r}", tuple(sorted((k, str(v)) for k, v in packages.items())))
    elastic = model.get("elastic", "all")
    if elastic == "all":
        elastic = list(joints)
    if not isinstance(elastic, list) or any(j not in joints for j in elastic):
        raise ConfigError(f"{where}: elastic must be \"all\" or a list of the joints, got {elastic!r}")
    elastic = [j for j in joints if j in elastic]
    g = vector(model.get("gravity", [0.0, 0.0, -9.81]), 3, f"{where} gravity")
    est = model.get("estimate", "inertial")
    if est not in ESTIMATES:
        raise ConfigError(f"{where}: estimate must be one of {list(ESTIMATES)}, got {est!r}")
    payload = model.get("payload")
    if est == "payload":
        if not isinstance(payload, str):
            raise ConfigError(f"{where}: estimate = \"payload\" needs payload = \"<link>\"")
        arm.body_of(payload)
    elif payload is not None:
        raise ConfigError(f"{where}: payload is given, but estimate is {est!r}, not \"payload\"")
    # a transmission's reflected rotor inertia (Drake's rotor_inertia x gear_ratio^2) is J_m's default
    defaults = {f"J_m_{j}": I * r ** 2 for j, (I, r) in arm.rotors.items() if j in elastic and I}
    sp = SpatialPlant(name, arm, elastic, np.asarray(g, float), est, payload, defaults)
    payload_names = [f"payload_{p}" for p in urdfmod.PHI] if est == "payload" else []
    check_keys(values, set(sp.parameters) | set(payload_names), f"{path} [parameters]")
    for j in elastic:
        for p in ("k", "J_m"):
            v = values.get(f"{p}_{j}", defaults.get(f"{p}_{j}"))
            if v is None:
                raise ConfigError(f"{path} [parameters]: missing {p}_{j} (elastic joint {j!r})"
                                  + ("; its URDF's transmission gives no rotor inertia" if p == "J_m" else ""))
            number(v, f"{path} [parameters] {p}_{j}", positive=True)
    return sp


@lru_cache(maxsize=16)
def _arm(file: str, mtime_ns: int, joints: tuple, locked: tuple, label: str, packages: tuple = ()) -> urdfmod.Arm:
    return urdfmod.load(Path(file), list(joints), dict(locked), label, {k: Path(v) for k, v in packages})


def of_config(cfg) -> SpatialPlant:
    """The checked URDF arm of a loaded :class:`~codegen.plant.config.PlantConfig`."""
    if not cfg.is_urdf:
        raise ConfigError(f"{cfg.where}: not a URDF plant (its [model] names no urdf)")
    return check(cfg.model, cfg.parameters, cfg.name, Path(cfg.path), strict=False)
