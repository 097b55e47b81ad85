"""A serial arm from a URDF file: the actuated bodies, their fixed transforms and inertial
parameters (fixed and locked joints merged). Parsed by urdf_parser_py (urdfdom-py); the file
is data, never executed. No CasADi, no SymPy here: numpy only.

Conventions (those of Featherstone and Pinocchio): body i's frame is the child frame of
actuated joint i; its 10 inertial parameters, in the order of Pinocchio's dynamic parameters,

    phi_i = [m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]

with c the centre of mass and I the inertia about the body frame's origin, in body axes.
"""
from __future__ import annotations

import math

import contextlib
import io
from dataclasses import dataclass, field, replace
from importlib import metadata
from pathlib import Path

import numpy as np

from codegen.errors import ConfigError

PHI = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")
MOVABLE = ("revolute", "continuous", "prismatic")


@dataclass
class Body:
    """One actuated joint and the rigid body it moves (every link fixed to it merged)."""
    joint: str
    kind: str                       # "revolute" or "prismatic" ("continuous" is revolute)
    axis: np.ndarray                # unit axis in the body frame, (3,)
    R_tree: np.ndarray              # joint frame's orientation in the parent body frame at q = 0, (3, 3)
    p_tree: np.ndarray              # joint frame's origin in the parent body frame [m], (3,)
    phi: np.ndarray                 # inertial parameters (PHI order), (10,)
    links: list = field(default_factory=list)     # the URDF links merged into this body
    pose: dict = field(default_factory=dict)      # link -> (R, p) in the body frame


@dataclass
class Arm:
    """A fixed-base serial arm: its bodies, base to tip, and the URDF it came from."""
    path: str
    bodies: list[Body]
    root: str
    limits: dict = field(default_factory=dict)      # joint -> the URDF's <limit> (or None)
    all_links: list = field(default_factory=list)   # every link of the URDF
    joint_child: dict = field(default_factory=dict) # every joint -> its child link
    joint_types: dict = field(default_factory=dict) # every joint -> its URDF type
    dynamics: dict = field(default_factory=dict)    # chain joint -> its <dynamics> (damping, friction)
    rotors: dict = field(default_factory=dict)      # chain joint -> (rotor inertia or None, gear ratio)
    label: str = ""                                 # what errors name the URDF by
    sha256: str = ""                                # of the URDF text read (a .xacro: its expansion)

    @property
    def joints(self) -> list[str]:
        return [b.joint for b in self.bodies]

    def body_of(self, link: str) -> int:
        """Index of the body a link belongs to (ConfigError if it is part of the fixed base)."""
        for i, b in enumerate(self.bodies):
            if link in b.links:
                return i
        from codegen.plant.values import suggest
        label = self.label or self.path
        if link not in self.all_links:
            child = self.joint_child.get(link)
            hint = f": {link!r} is a joint (did you mean its link '{child}'?)" if child else \
                suggest(link, self.all_links)
            raise ConfigError(f"{label}: no link {link!r}{hint}")
        raise ConfigError(f"{label}: link {link!r} is not moved by the actuated joints "
                          f"(it is part of the base)")


def rpy_matrix(rpy) -> np.ndarray:
    """URDF's fixed-axis roll, pitch, yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp_, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp_ * sr - sy * cr, cy * sp_ * cr + sy * sr],
                     [sy * cp, sy * sp_ * sr + cy * cr, sy * sp_ * cr - cy * sr],
                     [-sp_, cp * sr, cp * cr]])


def axis_rotation(axis, angle) -> np.ndarray:
    """Rotation by ``angle`` [rad] about a unit ``axis`` (Rodrigues)."""
    k = np.asarray(axis, float)
    K = skew(k)
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def skew(v) -> np.ndarray:
    """The 3x3 cross-product matrix of a 3-vector."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def phi_of(mass, com, I_com) -> np.ndarray:
    """10 inertial parameters from mass [kg], centre of mass [m] and inertia about it [kg m^2]."""
    c = np.asarray(com, float)
    I = np.asarray(I_com, float) + mass * (c @ c * np.eye(3) - np.outer(c, c))
    return np.array([mass, *(mass * c), I[0, 0], I[0, 1], I[1, 1], I[0, 2], I[1, 2], I[2, 2]])


def inertia_matrix(phi) -> np.ndarray:
    """The 3x3 inertia about the frame origin from phi (PHI order)."""
    _, _, _, _, xx, xy, yy, xz, yz, zz = phi
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def transform_matrix(R, p) -> np.ndarray:
    """The 10x10 linear map taking phi of a body expressed in a frame F to phi expressed in a
    frame whose axes see F's as ``R`` and which sees F's origin at ``p``."""
    cols = []
    for k in range(10):
        e = np.zeros(10)
        e[k] = 1.0
        cols.append(_moved(e, R, p))
    return np.array(cols).T


def _moved(phi, R, p):
    m, h = phi[0], np.asarray(phi[1:4])
    I_o = inertia_matrix(phi)
    # I about the new origin: R I_o R^T + m (|p|^2 - p p^T) + cross terms of h
    Rh = R @ h
    I_new = R @ I_o @ R.T - skew(p) @ skew(Rh) - skew(Rh) @ skew(p) - m * skew(p) @ skew(p)
    h_new = Rh + m * np.asarray(p)
    return np.array([m, *h_new, I_new[0, 0], I_new[0, 1], I_new[1, 1], I_new[0, 2], I_new[1, 2], I_new[2, 2]])


def resolve(urdf: str, where: Path, packages: dict | None = None) -> Path:
    """The URDF file: ``package://<package>/<path>`` (`codegen.plant.packages`),
    ``<distribution>:<path inside it>`` (a file an installed Python package ships, e.g.
    ``example-robot-data:robots/panda_description/urdf/panda.urdf``), an absolute path, or a
    path relative to the plant file's folder ``where``. A ``.xacro`` file is expanded where it
    is read (`load`, `codegen.plant.xacro.read_urdf`)."""
    from codegen.plant.packages import SCHEME, resolve_uri
    if urdf.startswith(SCHEME):
        return resolve_uri(urdf, packages or {}, Path(where) / "plant", f"urdf = {urdf!r}")
    if ":" in urdf and not Path(urdf).is_absolute() and not urdf[1:3] == ":\\":
        dist, rel = urdf.split(":", 1)
        try:
            d = metadata.distribution(dist)
        except metadata.PackageNotFoundError:
            raise ConfigError(f"urdf = {urdf!r}: the Python package {dist!r} is not installed "
                              f"(pip install {dist})") from None
        hits = [f for f in d.files or [] if str(f).replace("\\", "/").endswith("/" + rel.lstrip("/"))]
        if not hits:
            raise ConfigError(f"urdf = {urdf!r}: {dist} has no file {rel!r}")
        return Path(d.locate_file(hits[0]))
    p = Path(urdf)
    return p if p.is_absolute() else Path(where) / p


def load(path: Path, joints: list[str], locked: dict | None = None, label: str | None = None,
         packages: dict | None = None) -> Arm:
    """Parse the URDF at ``path`` into the serial :class:`Arm` of ``joints`` (base to tip);
    every other movable joint must be ``locked`` at a value [rad or m]. ``label`` is what
    errors name the file by (the plant file's key, say); every number the URDF carries is
    checked for what a physical robot can have (:func:`check_physical`). A ``.xacro`` file is
    expanded first (`codegen.plant.xacro`; ``packages`` for its ``$(find ...)``)."""
    import hashlib
    from codegen.plant.xacro import read_urdf
    text = read_urdf(path, packages)
    from urdf_parser_py.urdf import URDF
    try:
        with contextlib.redirect_stderr(io.StringIO()):      # it prints about unknown tags
            robot = URDF.from_xml_string(text)
    except Exception as e:          # the parser's errors are of many kinds; one line names the file
        raise ConfigError(f"{label or path}: not a readable URDF ({type(e).__name__}: {e})") from None
    label = f"{label or path} (robot {robot.name!r})"
    check_physical(robot, label)
    return replace(_build(robot, label, list(joints), dict(locked or {})), path=str(path), label=label,
                   sha256=hashlib.sha256(text.encode() if str(path).endswith(".xacro")
                                         else Path(path).read_bytes()).hexdigest(),
                   limits={j.name: j.limit for j in robot.joints if j.name in joints},
                   all_links=[ln.name for ln in robot.links],
                   joint_child={j.name: j.child for j in robot.joints},
                   joint_types={j.name: j.type for j in robot.joints},
                   dynamics={j.name: (float(j.dynamics.damping or 0.0), float(j.dynamics.friction or 0.0))
                             for j in robot.joints if j.name in joints and j.dynamics is not None},
                   rotors=transmissions(text, joints, label))


def _local(tag: str) -> str:
    """An XML tag without its namespace: ``{http://drake.mit.edu}rotor_inertia`` and an
    undeclared ``drake:rotor_inertia`` alike -> ``rotor_inertia``."""
    return tag.rsplit("}", 1)[-1].rsplit(":", 1)[-1]


def transmissions(text: str, joints, label: str) -> dict:
    """joint -> (rotor inertia [kg m^2] or None, gear ratio) of the URDF's ``<transmission>``
    elements on ``joints``: Drake's ``drake:rotor_inertia`` and ``drake:gear_ratio`` (on the
    actuator), ROS's ``<mechanicalReduction>`` (on the actuator or the transmission) as the
    ratio where Drake's is absent (default 1). The reflected rotor inertia is inertia x ratio^2."""
    import xml.etree.ElementTree as ET
    try:
        root = ET.fromstring(text.replace("drake:", "drake_"))     # undeclared prefixes parse too
    except ET.ParseError:
        return {}
    out = {}
    for tr in root.iter():
        if _local(tr.tag) != "transmission":
            continue
        js = [e.get("name") for e in tr if _local(e.tag) == "joint"]
        inertia, ratio, reduction = None, None, None
        for e in tr.iter():
            name = _local(e.tag).replace("drake_", "")
            val = e.get("value") if e.get("value") is not None else (e.text or "").strip()
            if name in ("rotor_inertia", "gear_ratio", "mechanicalReduction"):
                try:
                    v = float(val)
                except (TypeError, ValueError):
                    raise ConfigError(f"{label}: transmission {tr.get('name')!r}: {name} = {val!r} "
                                      "is not a number") from None
                low_ok = v >= 0 if name == "rotor_inertia" else v > 0
                if not (math.isfinite(v) and low_ok):
                    raise ConfigError(f"{label}: transmission {tr.get('name')!r}: {name} = {v:g} must be "
                                      f"finite and {'> 0' if name != 'rotor_inertia' else '>= 0'}")
                if name == "rotor_inertia":
                    inertia = v
                elif name == "gear_ratio":
                    ratio = v
                else:
                    reduction = v
        for j in js:
            if j in joints:
                out[j] = (inertia, ratio if ratio is not None else (reduction if reduction is not None else 1.0))
    return out


TOL = 1e-9      # relative slack of the inertia checks (URDF numbers are rounded when written)


def check_physical(robot, label: str):
    """Refuse, in one line naming the link or joint and the value, every number of a URDF that
    no physical body or joint has: a negative or non-finite mass, an inertia tensor that is not
    positive semi-definite or breaks the triangle inequality, a non-finite origin, a zero or
    non-finite axis, joint limits with lower > upper or a negative effort or velocity, a
    negative or non-finite <dynamics> damping or friction."""
    def finite(v, what):
        a = np.asarray(v, float)
        if not np.all(np.isfinite(a)):
            raise ConfigError(f"{label}: {what} = {np.atleast_1d(a).tolist()} is not finite")
        return a
    for ln in robot.links:
        inl = ln.inertial
        if inl is None:
            continue
        where = f"link {ln.name!r}"
        if inl.origin is not None:
            finite(inl.origin.xyz or [0, 0, 0], f"{where} inertial origin xyz")
            finite(inl.origin.rpy or [0, 0, 0], f"{where} inertial origin rpy")
        m = float(finite(inl.mass if inl.mass is not None else 0.0, f"{where} mass"))
        if m < 0:
            raise ConfigError(f"{label}: {where} has mass {m:g} kg; a mass cannot be negative")
        i = inl.inertia
        if i is None:
            continue
        I = finite([[i.ixx, i.ixy, i.ixz], [i.ixy, i.iyy, i.iyz], [i.ixz, i.iyz, i.izz]], f"{where} inertia")
        ev = np.linalg.eigvalsh(I)
        scale = max(float(np.abs(ev).max()), 1e-300)
        if ev[0] < -TOL * scale:
            raise ConfigError(f"{label}: {where} inertia has a negative principal moment "
                              f"{ev[0]:.6g} kg m^2 (principal moments {np.round(ev, 9).tolist()})")
        if ev[0] + ev[1] < ev[2] * (1 - 1e-6) - TOL * scale:
            raise ConfigError(f"{label}: {where} inertia breaks the triangle inequality: principal "
                              f"moments {np.round(ev, 9).tolist()} kg m^2 (the two smallest must add up "
                              "to at least the largest)")
        if m == 0 and np.abs(I).max() > 0:
            raise ConfigError(f"{label}: {where} has no mass but an inertia {I.tolist()} kg m^2")
    for j in robot.joints:
        where = f"joint {j.name!r}"
        if j.origin is not None:
            finite(j.origin.xyz or [0, 0, 0], f"{where} origin xyz")
            finite(j.origin.rpy or [0, 0, 0], f"{where} origin rpy")
        if j.type in MOVABLE and j.axis is not None:
            a = finite(j.axis, f"{where} axis")
            if np.linalg.norm(a) < 1e-12:
                raise ConfigError(f"{label}: {where} axis {a.tolist()} has no direction (zero length)")
        dyn = getattr(j, "dynamics", None)
        for key, unit in (("damping", "Nm s/rad or N s/m"), ("friction", "Nm or N")):
            v = getattr(dyn, key, None) if dyn is not None else None
            if v is not None and (not np.isfinite(float(v)) or float(v) < 0):
                raise ConfigError(f"{label}: {where} dynamics {key} = {float(v):g} {unit}: must be finite and >= 0")
        lim = j.limit
        if lim is None or j.type not in MOVABLE:
            continue
        for key in ("lower", "upper", "effort", "velocity"):
            v = getattr(lim, key, None)
            if v is not None:
                finite(v, f"{where} limit {key}")
        if lim.lower is not None and lim.upper is not None and j.type != "continuous" \
                and float(lim.lower) > float(lim.upper):
            raise ConfigError(f"{label}: {where} limit lower = {lim.lower:g} is above upper = {lim.upper:g}")
        for key, unit in (("effort", "N or Nm"), ("velocity", "m/s or rad/s")):
            v = getattr(lim, key, None)
            if v is not None and float(v) < 0:
                raise ConfigError(f"{label}: {where} limit {key} = {float(v):g} {unit} is negative")


def _build(robot, path, joints, locked) -> Arm:
    by_name = {j.name: j for j in robot.joints}
    for n in joints + list(locked):
        if n not in by_name:
            from codegen.plant.values import suggest
            raise ConfigError(f"{path}: no joint {n!r}{suggest(n, list(by_name))}")
    for n in joints:
        if by_name[n].type not in MOVABLE:
            raise ConfigError(f"{path}: joint {n!r} is {by_name[n].type}; an actuated joint must be "
                              f"revolute, continuous or prismatic")
    for n in set(joints) & set(locked):
        raise ConfigError(f"{path}: joint {n!r} is both actuated and locked")
    children = {}
    for j in robot.joints:
        if j.type in ("floating", "planar"):
            raise ConfigError(f"{path}: joint {j.name!r} is {j.type}; only revolute, continuous, "
                              "prismatic and fixed joints are supported (a fixed-base arm)")
        if j.type in MOVABLE and j.name not in joints and j.name not in locked:
            raise ConfigError(f"{path}: joint {j.name!r} is movable but neither in joints nor locked")
        children.setdefault(j.parent, []).append(j)
    parents = {j.child for j in robot.joints}
    roots = [ln.name for ln in robot.links if ln.name not in parents]
    if len(roots) != 1:
        raise ConfigError(f"{path}: expected one root link, found {roots}")
    links = {ln.name: ln for ln in robot.links}
    bodies: list[Body] = []
    body_of = {}
    base_pose = {roots[0]: (np.eye(3), np.zeros(3))}

    def visit(link, b, R, p):
        pose = bodies[b].pose if b >= 0 else base_pose
        pose[link] = (R, p)
        if b >= 0:
            bodies[b].links.append(link)
            bodies[b].phi = bodies[b].phi + _link_phi(links[link], R, p)
        body_of[link] = b
        for j in children.get(link, []):
            R0, p0 = _origin(j)
            Rj, pj = R @ R0, R @ p0 + p
            if j.name in joints:
                k = joints.index(j.name)
                if k != b + 1:
                    raise ConfigError(f"{path}: the joints are not a serial chain in the order given: "
                                      f"{j.name!r} follows {bodies[b].joint if b >= 0 else 'the base'!r}, "
                                      f"not {joints[k - 1] if k else 'the base'!r}")
                axis = np.asarray(j.axis if j.axis is not None else [1.0, 0.0, 0.0], float)
                axis = axis / np.linalg.norm(axis)
                bodies.append(Body(j.name, "prismatic" if j.type == "prismatic" else "revolute",
                                   axis, Rj, pj, np.zeros(10)))
                visit(j.child, len(bodies) - 1, np.eye(3), np.zeros(3))
            else:
                v = float(locked.get(j.name, 0.0)) if j.type in MOVABLE else 0.0
                axis = np.asarray(j.axis if j.axis is not None else [1.0, 0.0, 0.0], float)
                if j.type == "prismatic":
                    pj = pj + Rj @ (axis / np.linalg.norm(axis) * v)
                elif j.type in MOVABLE:
                    Rj = Rj @ axis_rotation(axis / np.linalg.norm(axis), v)
                visit(j.child, b, Rj, pj)

    visit(roots[0], -1, np.eye(3), np.zeros(3))
    if len(bodies) != len(joints):
        missing = [n for n in joints if n not in [b.joint for b in bodies]]
        raise ConfigError(f"{path}: joints {missing} are not on the chain from the root")
    return Arm(path, bodies, roots[0])


def _origin(j):
    o = j.origin
    xyz = np.asarray(o.xyz if o is not None and o.xyz is not None else [0, 0, 0], float)
    rpy = o.rpy if o is not None and o.rpy is not None else [0, 0, 0]
    return rpy_matrix(rpy), xyz


def _link_phi(link, R, p) -> np.ndarray:
    """phi of one URDF link in the frame of the body it is merged into (pose R, p)."""
    inl = link.inertial
    if inl is None or inl.mass is None:
        return np.zeros(10)
    i = inl.inertia
    I = np.array([[i.ixx, i.ixy, i.ixz], [i.ixy, i.iyy, i.iyz], [i.ixz, i.iyz, i.izz]]) if i else np.zeros((3, 3))
    Ro, po = _origin(inl)
    phi_link = phi_of(float(inl.mass), po, Ro @ I @ Ro.T)      # in the link frame
    return _moved(phi_link, R, p)
