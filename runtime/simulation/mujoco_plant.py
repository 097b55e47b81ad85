"""The plant as an independent physics engine: a MuJoCo model of a URDF plant, built by
MuJoCo's own URDF compiler from the same file (none of this project's dynamics in it), with
Spong's elastic joints added and, optionally, what the project's model leaves out; or the
MJCF file a planar plant names (``[engine] mjcf``: its joints named as the coordinates, its
springs the tendons ``spring_<link>``, its actuators ``act_<input>``, its numbers the plant
file's).

Elastic joints: the link joint is passive; its rotor is a separate hinge body on the world
with the reflected motor inertia ``J_m_<joint>`` (spin only, as the model has it); the spring
is a fixed tendon ``q_m - q`` of stiffness ``k_<joint>`` and rest length 0; the input is a
motor actuator on the rotor (on the link joint where the joint is rigid). Locked joints are
welded at their values, the payload is a body at its link, gravity is the plant file's.

Left out of the model, in ``[engine]`` or ``engine_options`` (each one number for all joints
or one per joint; the controller is never told): ``damping``, ``friction`` (viscous [Nm s/rad],
Coulomb [Nm] on the link joints), ``motor_damping``, ``motor_friction`` (on the rotors),
``spring_damping`` (on the tendons [Nm s/rad]), ``armature`` (added to the link joints'
inertia [kg m^2]), ``limits = true`` (the URDF's position limits, enforced), ``contact = true``
(the URDF's collision meshes collide with each other, a parent never with its child, and with
a floor at height ``floor`` [m], default 0). Engine options:
``integrator`` ("rk4" (default), "euler", "implicitfast"), ``substeps`` per controller
sample (default 10).
"""
from __future__ import annotations

import os
import re
import sys
from pathlib import Path

import numpy as np

from codegen.limits import MAX_MJCF_BODIES, MAX_MJCF_BYTES
from codegen.plant.config import ConfigError

from .engine_options import INTEGRATORS, EngineOptions


POINT_INERTIA = 1e-12      # [kg m^2] added to the payload's inertia (MuJoCo needs it positive)


def mesh_file(name: str, urdf: Path, packages: dict | None = None) -> Path:
    """A URDF mesh's file: ``package://<pkg>/<path>`` (``packages``, ROS_PACKAGE_PATH, or an
    ancestor folder of the URDF named ``<pkg>``: `codegen.plant.packages`), an absolute path,
    or a path relative to the URDF's folder."""
    from codegen.plant.packages import SCHEME, resolve_uri
    if name.startswith(SCHEME):
        return resolve_uri(name, packages or {}, Path(urdf), f"{urdf.name}: mesh")
    p = Path(name) if Path(name).is_absolute() else Path(urdf).parent / name
    if not p.is_file():
        raise ConfigError(f"{urdf.name}: mesh {name!r}: no file {str(p)!r}")
    return p


def _of(o: EngineOptions, key: str, i: int) -> float:
    """Option ``key`` of link ``i`` (0 where not given)."""
    v = o.values.get(key)
    return 0.0 if v is None else float(v[i])


def _first(x: float) -> list:
    """MuJoCo's damping and stiffness coefficients: [linear, 0, 0] (its polynomial terms off)."""
    return [float(x), 0.0, 0.0]


def _weld(mj, joint, value: float) -> None:
    """Fix ``joint`` at ``value`` [rad or m] in its body's placement (the joint is then
    deleted): a hinge turns the body about the joint's axis through its position, a slide
    moves it along the axis."""
    body = joint.parent
    axis = np.asarray(joint.axis, float)
    axis = axis / np.linalg.norm(axis)
    R = np.zeros(9)
    mj.mju_quat2Mat(R, np.asarray(body.quat, float))
    R = R.reshape(3, 3)
    if joint.type == mj.mjtJoint.mjJNT_SLIDE:
        body.pos = list(np.asarray(body.pos, float) + R @ axis * value)
        return
    if joint.type != mj.mjtJoint.mjJNT_HINGE:
        raise ConfigError(f"engine 'mujoco': locked joint {joint.name} is neither a hinge nor a slide")
    dq = np.zeros(4)
    mj.mju_axisAngle2Quat(dq, axis, value)
    quat = np.zeros(4)
    mj.mju_mulQuat(quat, np.asarray(body.quat, float), dq)
    p = np.asarray(joint.pos, float)                 # the joint's point stays where it is
    body.pos = list(np.asarray(body.pos, float) + R @ (p - _rotate(mj, dq, p)))
    body.quat = list(quat)


def _rotate(mj, quat, v):
    out = np.zeros(3)
    mj.mju_rotVecQuat(out, np.asarray(v, float), np.asarray(quat, float))
    return out


MESSAGES: list = []         # MuJoCo's warnings since the process started (the last 100)


def _warned(text: str) -> None:
    """MuJoCo's warning handler: kept here (never printed, never a MUJOCO_LOG.TXT)."""
    MESSAGES.append(str(text).strip())
    del MESSAGES[:-100]


def _mujoco():
    if sys.platform.startswith("linux"):
        os.environ.setdefault("MUJOCO_GL", "egl")     # offscreen rendering without a display
    try:
        import mujoco
    except ImportError:
        raise ConfigError("engine 'mujoco' needs the mujoco package (pip install mujoco)") from None
    if mujoco.get_mju_user_warning() is not _warned:
        mujoco.set_mju_user_warning(_warned)
    return mujoco


def mjcf_bodies(path: Path, depth: int = 0) -> int:
    """The bodies an MJCF file makes, each ``<replicate count>`` multiplied out and every
    ``<include>`` counted, read as XML (no MuJoCo): refused beyond MAX_MJCF_BODIES, a file
    over MAX_MJCF_BYTES or includes nested more than 8 deep, before MuJoCo expands anything."""
    import xml.etree.ElementTree as ET
    path = Path(path)
    if depth > 8:
        raise ConfigError(f"{path}: <include> nested more than 8 deep")
    try:
        if path.stat().st_size > MAX_MJCF_BYTES:
            raise ConfigError(f"{path}: larger than {MAX_MJCF_BYTES >> 20} MB")
        root = ET.parse(path).getroot()
    except OSError as e:
        raise ConfigError(f"{path}: cannot read ({e.strerror})") from None
    except ET.ParseError as e:
        raise ConfigError(f"{path}: not well-formed XML ({e})") from None
    return _bodies(root, path, depth)


def _bodies(el, path: Path, depth: int) -> int:
    n = 0
    for ch in el:
        sub = _bodies(ch, path, depth)
        if ch.tag == "body":
            sub += 1
        elif ch.tag == "replicate":
            try:
                count = int(ch.get("count", "1"))
            except ValueError:
                raise ConfigError(f"{path}: <replicate count={ch.get('count')!r}> is not a whole number") from None
            sub *= max(count, 0)
        elif ch.tag == "include":
            sub += mjcf_bodies(path.parent / str(ch.get("file", "")), depth + 1)
        n += sub
        if n > MAX_MJCF_BODIES:
            raise ConfigError(f"{path}: more than {MAX_MJCF_BODIES} bodies (its <replicate> copies counted)")
    return n


def _check_mjcf(mj, spec, meta: dict, path: Path) -> None:
    """An MJCF file against the plant: a joint of the coordinate's kind (hinge for rad, slide
    for m) for every coordinate, an actuator ``act_<input>`` for every input."""
    joints = {j.name: j for j in spec.joints}
    missing = [c for c in meta["coordinates"] if c not in joints]
    if missing:
        raise ConfigError(f"{path}: no joint for the plant's coordinate(s) {missing} (joints: {sorted(joints)})")
    kinds = {"rad": mj.mjtJoint.mjJNT_HINGE, "m": mj.mjtJoint.mjJNT_SLIDE}
    for c in meta["coordinates"]:
        unit = meta.get("units", {}).get(c, "rad")
        want = kinds.get(unit, mj.mjtJoint.mjJNT_HINGE)
        if joints[c].type != want:
            raise ConfigError(f"{path}: joint {c!r} is a {str(joints[c].type).split('_')[-1].lower()} joint; the "
                              f"coordinate ({unit}) needs a {'slide' if unit == 'm' else 'hinge'} joint")
    acts = {a.name for a in spec.actuators}
    missing = [f"act_{u}" for u in meta["inputs"] if f"act_{u}" not in acts]
    if missing:
        raise ConfigError(f"{path}: no actuator {missing} for the plant's inputs (actuators: {sorted(acts)})")


class MujocoPlant:
    """The MuJoCo model of a URDF plant with its true parameters ``plant_params`` (the
    elastic joints, the payload), or a planar plant's own MJCF (``[engine] mjcf``), with
    ``options`` (`EngineOptions`), stepped at
    ``h / substeps``. ``q_index``, ``v_index``: for each of the plant's coordinates its
    position and velocity address in MuJoCo; ``u_index``: the actuator of each input."""

    def __init__(self, cfg, meta: dict, plant_params: dict, options: EngineOptions, h: float,
                 geometry: bool = False):
        mj = self.mj = _mujoco()
        self.meta, self.options = meta, options
        if cfg.is_urdf:
            spec = self._spec(cfg, meta, plant_params, options, geometry or options.contact)
            self.joint_of = {m: f"rotor_{l}" for l, m in meta["transmissions"]}
        elif cfg.engine.get("mjcf"):
            spec = self._mjcf(cfg, meta, plant_params, options)
            self.joint_of = {}
        else:
            raise ConfigError(f"{cfg.where}: engine 'mujoco' needs a URDF plant or an MJCF file of the "
                              "plant's own ([engine] mjcf = \"file.xml\")")
        self.substeps = options.substeps or 1     # (None: a posed model, never stepped by a run)
        spec.option.timestep = h / self.substeps
        spec.option.integrator = getattr(mj.mjtIntegrator, INTEGRATORS[options.integrator])
        if cfg.is_urdf:
            spec.option.gravity = [float(x) for x in cfg.model.get("gravity", [0.0, 0.0, -9.81])]
        self.model = spec.compile()
        self.data = mj.MjData(self.model)
        coords = meta["coordinates"]
        jid = {c: self.model.joint(self._joint_name(c)).id for c in coords}
        self.q_index = np.array([self.model.jnt_qposadr[jid[c]] for c in coords])
        self.v_index = np.array([self.model.jnt_dofadr[jid[c]] for c in coords])
        self.u_index = np.array([self.model.actuator(f"act_{u}").id for u in meta["inputs"]])

    # -- the model ---------------------------------------------------------------------------
    def _joint_name(self, c: str) -> str:
        return self.joint_of.get(c, c)

    def _mjcf(self, cfg, meta, pp, o: EngineOptions):
        """The plant file's own MJCF: its joints named as the coordinates, the springs as
        tendons ``spring_<link>``, the actuators ``act_<input>``; its numbers are the file's."""
        mj = self.mj
        path = Path(cfg.engine["mjcf"])
        if not path.is_absolute():
            path = (Path(cfg.path).parent if cfg.path else Path(".")) / path
        if path.suffix.lower() != ".xml":
            raise ConfigError(f"{cfg.where} [engine] mjcf: {str(path)!r} must be an .xml file")
        if not path.is_file():
            raise ConfigError(f"{cfg.where} [engine] mjcf: no file {str(path)!r}")
        mjcf_bodies(path)
        changed = sorted(k for k in cfg.parameters if abs(float(pp.get(k, cfg.parameters[k])) - float(cfg.parameters[k])) > 0)
        if changed:
            raise ConfigError(f"{cfg.where} [engine] mjcf: {path.name} holds the plant file's parameters; "
                              f"the run changes {changed} (a URDF plant takes them; an MJCF does not yet)")
        try:
            spec = mj.MjSpec.from_file(str(path))
        except ValueError as e:
            raise ConfigError(f"{path}: not a MuJoCo model ({str(e).splitlines()[0]})") from None
        _check_mjcf(mj, spec, meta, path)
        links, motors = meta["links"], {m: l for l, m in meta["transmissions"]}
        for j in spec.joints:
            if j.name in links:
                i = links.index(j.name)
                j.damping, j.frictionloss, j.armature = _first(_of(o, "damping", i)), _of(o, "friction", i), _of(o, "armature", i)
            elif j.name in motors:
                i = links.index(motors[j.name])
                j.damping, j.frictionloss = _first(_of(o, "motor_damping", i)), _of(o, "motor_friction", i)
        for t in spec.tendons:
            if t.name.startswith("spring_") and t.name[7:] in links:
                t.damping = _first(_of(o, "spring_damping", links.index(t.name[7:])))
        return spec

    def _spec(self, cfg, meta, pp, o: EngineOptions, geometry: bool):
        """The URDF through MuJoCo's compiler; ``geometry``: with its collision meshes (they
        collide only with ``contact``; else they are drawn only)."""
        from codegen.plant.packages import check_packages
        from codegen.plant.urdf import resolve
        mj = self.mj
        folder = Path(cfg.path).parent if cfg.path else Path(".")
        packages = check_packages(cfg.model.get("packages"), f"{cfg.where} [model] packages", folder)
        urdf = resolve(cfg.model["urdf"], folder, packages)
        from codegen.plant.xacro import read_urdf
        text = re.sub(r"<visual\b.*?</visual>", "", read_urdf(urdf, packages), flags=re.S)
        if not geometry:
            text = re.sub(r"<collision\b.*?</collision>", "", text, flags=re.S)
        text = re.sub(r"<dynamics\b[^>]*/>", "", text)          # the URDF's own damping: not the model's
        spec = mj.MjSpec.from_string(text)
        spec.compiler.fusestatic = False
        spec.compiler.discardvisual = False           # the meshes drawn only (no contact) stay
        for m in spec.meshes:
            m.file = str(mesh_file(m.file, urdf, packages))
        for g in spec.geoms:
            g.contype = g.conaffinity = 1 if o.contact else 0
            g.rgba, g.group = [0.85, 0.85, 0.88, 1.0], 0
        if geometry:
            spec.worldbody.add_light(pos=[1.0, -1.0, 3.0], dir=[-0.3, 0.3, -1.0], diffuse=[0.5, 0.5, 0.5],
                                     castshadow=False)
            spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
            f = spec.worldbody.add_geom(name="floor", type=mj.mjtGeom.mjGEOM_PLANE, size=[2.0, 2.0, 0.05],
                                        pos=[0.0, 0.0, float(o.floor)], rgba=[0.75, 0.78, 0.8, 1.0])
            f.contype = f.conaffinity = 1 if o.contact else 0
        links = meta["links"]
        locked = dict(cfg.model.get("locked", {}))
        for j in list(spec.joints):
            if j.name in locked:
                _weld(mj, j, float(locked[j.name]))
                spec.delete(j)
            elif j.name in links:
                i = links.index(j.name)
                j.limited = mj.mjtLimited.mjLIMITED_TRUE if o.limits else mj.mjtLimited.mjLIMITED_FALSE
                j.damping = _first(_of(o, "damping", i))
                j.frictionloss = _of(o, "friction", i)
                j.armature = _of(o, "armature", i)
        for e in list(spec.equalities):                  # a locked joint's mimic constraint
            if e.name1 in locked or e.name2 in locked:
                spec.delete(e)
        self._payload(spec, cfg, pp)
        elastic = {l: m for l, m in meta["transmissions"]}
        for i, (link, u) in enumerate(zip(links, meta["inputs"])):
            target = link
            if link in elastic:
                target = f"rotor_{link}"
                rotor = spec.worldbody.add_body(name=f"rotor_body_{link}", mass=1.0,
                                                inertia=[pp[f"J_m_{link}"]] * 3)
                rotor.add_joint(name=target, type=mj.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1],
                                damping=_first(_of(o, "motor_damping", i)), frictionloss=_of(o, "motor_friction", i))
                t = spec.add_tendon(name=f"spring_{link}", stiffness=_first(pp[f"k_{link}"]), springlength=[0.0, 0.0],
                                    damping=_first(_of(o, "spring_damping", i)))
                t.wrap_joint(target, 1.0)
                t.wrap_joint(link, -1.0)
            spec.add_actuator(name=f"act_{u}", target=target, trntype=mj.mjtTrn.mjTRN_JOINT,
                              gear=[1, 0, 0, 0, 0, 0])
        return spec

    def _payload(self, spec, cfg, pp):
        """The payload's inertial parameters (about its link's frame) as a body on that link."""
        link = cfg.model.get("payload")
        m = float(pp.get("payload_m", 0.0))
        if not link or m <= 0.0:
            return
        c = np.array([pp.get(f"payload_mc{a}", 0.0) for a in "xyz"]) / m
        Io = np.array([[pp.get("payload_Ixx", 0), pp.get("payload_Ixy", 0), pp.get("payload_Ixz", 0)],
                       [pp.get("payload_Ixy", 0), pp.get("payload_Iyy", 0), pp.get("payload_Iyz", 0)],
                       [pp.get("payload_Ixz", 0), pp.get("payload_Iyz", 0), pp.get("payload_Izz", 0)]], float)
        Ic = Io - m * (c @ c * np.eye(3) - np.outer(c, c))        # about the centre of mass
        Ic += POINT_INERTIA * np.eye(3)      # a point mass is no MuJoCo body without it
        body = spec.body(link)
        body.add_body(name="actcrc_payload", pos=[0.0, 0.0, 0.0], ipos=list(c), mass=m, explicitinertial=True,
                      fullinertia=[Ic[0, 0], Ic[1, 1], Ic[2, 2], Ic[0, 1], Ic[0, 2], Ic[1, 2]])

    # -- state ----------------------------------------------------------------------------
    def set_state(self, q, qd):
        """Set the MuJoCo model to the plant coordinates q [rad or m] and velocities qd."""
        self.data.qpos[self.q_index] = q
        self.data.qvel[self.v_index] = qd
        self.mj.mj_forward(self.model, self.data)

    def state(self):
        """The plant's (q, qd) read from the MuJoCo model, in the plant's coordinate order."""
        return self.data.qpos[self.q_index].copy(), self.data.qvel[self.v_index].copy()

    def step(self, u) -> None:
        """Advance one controller sample with the input ``u`` held."""
        self.data.ctrl[self.u_index] = u
        self.mj.mj_step(self.model, self.data, nstep=self.substeps)

    @property
    def diverged(self) -> bool:
        """True once MuJoCo met a non-finite or huge acceleration (it then resets the state:
        what follows is not the plant's motion)."""
        return self.data.warning[self.mj.mjtWarning.mjWARN_BADQACC].number > 0

    def terms(self, q, qd):
        """(M, bias, spring) in the plant's coordinates at (q, qd): the mass matrix, C qd + g
        (MuJoCo's bias forces) and the tendons' spring forces (its passive forces, as -K q)."""
        mj = self.mj
        self.set_state(q, qd)
        M = np.zeros((self.model.nv, self.model.nv))
        mj.mj_fullM(self.model, self.data, M)
        v = self.v_index
        return (M[np.ix_(v, v)], self.data.qfrc_bias[v].copy(), self.data.qfrc_passive[v].copy())
