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

import ctypes
import math
import os
import re
import sys
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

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
    substeps: int = 10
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
    sub = options.get("substeps", 10)
    if isinstance(sub, bool) or not isinstance(sub, int) or sub < 1:
        raise ConfigError(f"{where} substeps: a whole number of at least 1, got {sub!r}")
    plant = options.get("plant")
    if plant is not None and not isinstance(plant, str):
        raise ConfigError(f"{where} plant: a plant name or plant file, got {plant!r}")
    return EngineOptions(values, flags["limits"], flags["contact"], integ, sub, float(floor), plant)


POINT_INERTIA = 1e-12      # [kg m^2] added to the payload's inertia (MuJoCo needs it positive)


def mesh_file(name: str, urdf: Path) -> Path:
    """A URDF mesh's file: ``package://<pkg>/<path>`` (found in an ancestor folder of the URDF
    named ``<pkg>``, as ROS and example-robot-data lay packages out), an absolute path, or a
    path relative to the URDF's folder."""
    if name.startswith("package://"):
        pkg, _, rest = name[len("package://"):].partition("/")
        for d in Path(urdf).resolve().parents:
            if d.name == pkg and (d / rest).is_file():
                return d / rest
        raise ConfigError(f"{urdf.name}: mesh {name!r}: no folder {pkg!r} above the URDF holds {rest!r}")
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


def _mujoco():
    if sys.platform.startswith("linux"):
        os.environ.setdefault("MUJOCO_GL", "egl")     # offscreen rendering without a display
    try:
        import mujoco
    except ImportError:
        raise ConfigError("engine 'mujoco' needs the mujoco package (pip install mujoco)") from None
    return mujoco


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
        spec.option.timestep = h / options.substeps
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
        self.substeps = options.substeps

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
        if not path.is_file():
            raise ConfigError(f"{cfg.where} [engine] mjcf: no file {str(path)!r}")
        changed = sorted(k for k in cfg.parameters if abs(float(pp.get(k, cfg.parameters[k])) - float(cfg.parameters[k])) > 0)
        if changed:
            raise ConfigError(f"{cfg.where} [engine] mjcf: {path.name} holds the plant file's parameters; "
                              f"the run changes {changed} (a URDF plant takes them; an MJCF does not yet)")
        try:
            spec = mj.MjSpec.from_file(str(path))
        except ValueError as e:
            raise ConfigError(f"{path}: not a MuJoCo model ({str(e).splitlines()[0]})") from None
        names = {j.name for j in spec.joints}
        missing = [c for c in meta["coordinates"] if c not in names]
        if missing:
            raise ConfigError(f"{path}: no joint for the plant's coordinate(s) {missing} (joints: {sorted(names)})")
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
        from codegen.plant.urdf import resolve
        mj = self.mj
        urdf = resolve(cfg.model["urdf"], Path(cfg.path).parent if cfg.path else Path("."))
        text = re.sub(r"<visual\b.*?</visual>", "", urdf.read_text(), flags=re.S)
        if not geometry:
            text = re.sub(r"<collision\b.*?</collision>", "", text, flags=re.S)
        text = re.sub(r"<dynamics\b[^>]*/>", "", text)          # the URDF's own damping: not the model's
        spec = mj.MjSpec.from_string(text)
        spec.compiler.fusestatic = False
        spec.compiler.discardvisual = False           # the meshes drawn only (no contact) stay
        for m in spec.meshes:
            m.file = str(mesh_file(m.file, urdf))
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

    def terms(self, q, qd):
        """(M, bias, spring) in the plant's coordinates at (q, qd): the mass matrix, C qd + g
        (MuJoCo's bias forces) and the tendons' spring forces (its passive forces, as -K q)."""
        mj = self.mj
        self.set_state(q, qd)
        M = np.zeros((self.model.nv, self.model.nv))
        mj.mj_fullM(self.model, self.data, M)
        v = self.v_index
        return (M[np.ix_(v, v)], self.data.qfrc_bias[v].copy(), self.data.qfrc_passive[v].copy())


_ENGINE_FN = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                              ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p)


def resolve_engine(cfg, engine=None, engine_options=None) -> tuple[str, dict]:
    """(engine name, options) of a run: the run's, else the plant file's ``[engine]``; the
    run's options over the file's."""
    table = dict(cfg.engine)
    name = engine or table.pop("name", "model")
    table.pop("name", None)
    table.pop("mjcf", None)                 # the plant's model file, not an option
    return name, {**(table if name == "mujoco" else {}), **(engine_options or {})}


def engine_plant(s, o: EngineOptions, h: float, x0) -> MujocoPlant:
    """The MuJoCo plant of prepared run ``s`` at its initial state ``x0``: its own model, or
    (option ``plant``) another plant file's whose links are this plant's coordinates and whose
    inputs are this plant's (a rigid law on the elastic arm): that plant's true parameters, its
    motors where the springs hold the links at rest; the loop reads its links only."""
    meta = s.lib.meta
    nq = len(meta["coordinates"])
    if o.plant is None:
        plant = MujocoPlant(s.cfg, meta, s.plant_params, o, h)
        plant.set_state(x0[:nq], x0[nq:2 * nq])
        return plant
    from .prepare import prepare
    from .reference import held_by_springs
    e = prepare(o.plant, "exact", False)
    em = e.lib.meta
    if em["links"] != meta["coordinates"] or em["inputs"] != meta["inputs"]:
        raise ConfigError(f"engine option plant = {o.plant!r}: its links {em['links']} and inputs {em['inputs']} "
                          f"must be this plant's coordinates {meta['coordinates']} and inputs {meta['inputs']}")
    plant = MujocoPlant(e.cfg, em, e.plant_params, o, h)
    q = held_by_springs(e.lib, e.plant_params, x0[:nq])
    qd = np.zeros(len(q))
    links = [em["coordinates"].index(c) for c in em["links"]]
    qd[links] = x0[nq:2 * nq]
    for link, motor in em["transmissions"]:
        qd[em["coordinates"].index(motor)] = x0[nq + meta["coordinates"].index(link)]
    plant.set_state(q, qd)
    plant.q_index, plant.v_index = plant.q_index[links], plant.v_index[links]
    return plant


@contextmanager
def attached(s, options: dict, h: float, x0):
    """The MuJoCo plant of prepared run ``s`` in place of the model's RK4 in its deployed loop
    for the run (the hook cleared after it); yields the plant."""
    meta = s.lib.meta
    plant = engine_plant(s, parse_options(options, meta["links"]), h, x0)
    nq, nu = len(meta["coordinates"]), len(meta["inputs"])

    views = {}

    def view(addr, n):
        """The C loop's array at ``addr`` as numpy (made once per address)."""
        v = views.get(addr)
        if v is None:
            v = views[addr] = np.frombuffer((ctypes.c_double * n).from_address(addr))
        return v

    def step(ctx, t, hh, q, qd, u):
        try:
            plant.step(np.frombuffer((ctypes.c_double * nu).from_address(u)))
            qq, vv = view(q, nq), view(qd, nq)
            qq[:] = plant.data.qpos[plant.q_index]
            vv[:] = plant.data.qvel[plant.v_index]
            return 0 if np.isfinite(qq).all() and np.isfinite(vv).all() else 1
        except Exception:               # an exception cannot cross the C loop: stop it instead
            return 1
    fn = _ENGINE_FN(step)
    hook = getattr(s.lib._cdll, f"set_engine_deployed_{s.name}")
    hook.restype, hook.argtypes = None, [_ENGINE_FN, ctypes.c_void_p]
    hook(fn, None)
    try:
        yield plant
    finally:
        hook(_ENGINE_FN(0), None)
