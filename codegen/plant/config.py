"""Plant config files (TOML): loading and validation of the numbers, no SymPy.

A config has the symbolic ``[model]`` table (it determines the generated code)
and the numbers users edit: ``[parameters]``, ``[trajectory]``,
``[gains.fixed]``, ``[gains.adaptive]``, ``[estimate]``, ``[simulation]``.
The loader validates a file once and gives a :class:`PlantConfig`, read by attribute.
"""
from __future__ import annotations

import copy
import math
import os
import pickle
import re
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

from codegen.plant.values import check_keys, is_real, number, suggest, vector  # noqa: F401 (re-exported: callers import them from here)
from codegen.plant.friction import parse as friction_table
from codegen.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]      # the source checkout (or site-packages)


def data_dir() -> Path:
    """The shipped configs (plants, experiments, sweeps, tuning): the ``configs/`` folder,
    installed as the package data ``actcrc_data`` (a source checkout has it in place)."""
    try:
        import actcrc_data
        return Path(actcrc_data.__file__).resolve().parent
    except ImportError:
        return ROOT / "configs"


CONFIG_DIR = data_dir() / "plants"


def generated_dir(out_dir=None) -> Path:
    """Where libraries live: ``out_dir``, else $ACTCRC_GENERATED_DIR, else ``generated/`` of
    the working directory (the one place build and runtime read it from)."""
    return Path(out_dir or os.environ.get("ACTCRC_GENERATED_DIR") or Path.cwd() / "generated")

_TOP = {"model", "parameters", "trajectory", "gains", "estimate", "simulation", "saturation", "limits",
        "engine", "adaptation", "sensors", "friction"}
# the adaptive laws (codegen.derive.adaptation) and the gains of each besides Lambda, kappa, Gamma:
# sigma, nu >= 0 per estimate, eps_e > 0, p_prior (per estimate, any sign; default the start estimate);
# R > 0 per link (the prediction error's weight), lambda_f > 0 [rad/s] (the filter's bandwidth, at
# most pi / h), lambda_0 >= 0 [1/s] (the forgetting rate), k_0 > |Gamma| (the bound of |P|_F)
LAW_GAINS = {"gradient": (), "sigma": ("sigma", "p_prior"), "e_modification": ("nu", "eps_e", "p_prior"),
             "desired_compensation": (), "composite": ("R", "lambda_f"),
             "least_squares": ("R", "lambda_f", "lambda_0", "k_0")}
# the laws whose prediction error needs the link accelerations (composite adaptation's filter)
PREDICTION_LAWS = ("composite", "least_squares")
ENGINES = ("model", "mujoco")            # the plant a run closes its loop on (runtime.simulation.engine)
ENGINE_KEYS = ("damping", "friction", "motor_damping", "motor_friction", "spring_damping", "armature",
               "limits", "contact", "floor", "integrator", "substeps", "plant", "mjcf")
_MODEL = {"coordinates", "parameters", "known", "unknown", "inputs", "gravity", "bodies",
          "transmissions", "lumped", "trajectory", "kinetic", "potential", "signed", "units"}
UNIT = re.compile(r"[A-Za-z0-9 ^*/.()_-]{1,24}\Z")      # a unit label: data, shown in figures
_BODY = {"name", "mass", "position", "inertia", "angle"}
_TRANSMISSION = {"link", "motor", "stiffness"}
_TRAJECTORY = {"parameters", "signed", "define", "desired"}
_GAINS = {"Lambda", "kappa", "Gamma"}
NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")
_SIM = {"h", "T", "q0", "plant_substeps"}


# what a robot may measure, per joint (issue 32): link position and velocity (every link), motor
# position and velocity, spring torque k (q_m - q) and its rate (every transmission)
SENSORS = ("q", "qd", "q_m", "qd_m", "tau", "taud")
POSITION_SENSORS = ("q", "q_m", "tau")      # the rows on positions; the others on velocities

KINDS = ("energy", "urdf")      # an energy plant ([model] with bodies and energies), a URDF arm


@dataclass(frozen=True)
class PlantConfig:
    """A validated plant file: made once by :func:`load` (or :meth:`from_tables`), read by attribute.

    ``kind`` is ``"energy"`` or ``"urdf"``; a URDF plant's ``model`` holds, besides its own keys
    (``urdf``, ``joints``, ...), the entries its URDF implies (coordinates, parameters, inputs,
    transmissions, rotor energy), so both kinds reach the derivation as one table. The tables
    are plain mappings owned by this object (each :func:`load` returns its own copy): read them,
    do not modify them.
    """
    name: str                       # names the generated library ([A-Za-z][A-Za-z0-9_]*)
    path: str | None                # the plant file; None for a table made in code
    kind: str                       # one of KINDS
    model: dict                     # the [model] table (determines the generated code)
    parameters: dict = field(default_factory=dict)        # [parameters]: name -> value (SI units)
    trajectory: dict = field(default_factory=dict)        # [trajectory]: name -> value
    gains: dict = field(default_factory=dict)             # [gains.fixed|adaptive]: Lambda, kappa, Gamma
    estimate_start: dict = field(default_factory=dict)    # [estimate.start]: name -> p_hat(0)
    simulation: dict = field(default_factory=dict)        # [simulation]: h [s], T [s] where given
    saturation: dict = field(default_factory=dict)        # [saturation]: input -> |u| limit [N or Nm]
    limits: dict = field(default_factory=dict)            # link -> (lower, upper) position [rad or m]
    rate_limits: dict = field(default_factory=dict)       # velocity, ... snap -> {link: largest |q^(k)|}
    q0: dict = field(default_factory=dict)                # [simulation] q0: coordinate -> start [rad or m]
    waypoints: Any = None      # [trajectory] waypoints: rows (one value per link), a CSV path, or None
    waypoint_method: str = "through"                      # [trajectory] method: "through" or "rest"
    engine: dict = field(default_factory=dict)            # [engine]: name and options (runtime.simulation.engine)
    adaptation: str = "gradient"                          # [adaptation] law: the adaptive runs' law
    measured: tuple | None = None      # [sensors] measured: what the robot measures (None: the full state)
    friction: Any = None               # [friction]: codegen.plant.friction.Friction, or None

    @property
    def where(self) -> str:
        """What error messages name: the plant file, else the plant's name."""
        return self.path or self.name

    @property
    def is_urdf(self) -> bool:
        return self.kind == "urdf"

    @property
    def links(self) -> list:
        """The link coordinates (those no transmission drives as a motor), in order."""
        return _links(self.model)

    @property
    def elastic(self) -> bool:
        """True if the plant has an elastic transmission (a flexible robot)."""
        return bool(self.model.get("transmissions"))

    @property
    def signed(self) -> list:
        """Parameters that may be zero or negative."""
        return list(self.model.get("signed", []))

    @property
    def trajectory_signed(self) -> list:
        """Trajectory parameters that may be zero or negative."""
        return list(self.model.get("trajectory", {}).get("signed", []))

    @property
    def parameterization(self) -> str:
        """The library's parameterization unless told otherwise: lumped where declared."""
        return default_parameterization(self.model)

    def gains_of(self, kind: str) -> dict:
        """The file's gains for ``"fixed"`` or ``"adaptive"`` (possibly partial), a copy."""
        return dict(self.gains.get(kind, {}))

    @classmethod
    def from_tables(cls, tables: dict, name: str, path=None) -> "PlantConfig":
        """Validate the tables of a plant file given as a mapping (as TOML would give them)."""
        return _validate(copy.deepcopy(dict(tables)), name, path)


def check_name(value, what: str) -> str:
    """A name that becomes part of a path or a C identifier: [A-Za-z][A-Za-z0-9_]*."""
    if not isinstance(value, str) or not NAME.match(value):
        raise ConfigError(f"{what}: {value!r} is not a name (letters, digits and _, starting "
                          "with a letter)")
    return value


def config_path(plant: str, config_dir=None) -> Path:
    """Path of a plant's config: a file path, or a name looked up in the config dir."""
    if not isinstance(plant, (str, os.PathLike)):
        raise ConfigError(f"plant must be a name or a path to a TOML file, got {plant!r}")
    p = Path(plant)
    if p.suffix == ".toml":
        check_name(p.stem, f"plant file {p}: its name, which names the generated library,")
        if not p.is_file():
            raise ConfigError(f"config file {p} does not exist")
        return p
    check_name(str(plant), "plant")
    d = Path(config_dir or os.environ.get("ACTCRC_CONFIG_DIR") or CONFIG_DIR)
    path = d / f"{plant}.toml"
    if not path.is_file():
        names = sorted(f.stem for f in d.glob("*.toml"))
        raise ConfigError(f"no plant '{plant}' in {d}{suggest(plant, names)}; plants: {names}")
    return path


def load(plant: str, config_dir=None) -> PlantConfig:
    """Load and validate a plant config (a name under the config dir or a TOML path)."""
    path = config_path(plant, config_dir)
    st = path.stat()
    return pickle.loads(_load_pickled(str(path.resolve()), st.st_mtime_ns, st.st_size))


@lru_cache(maxsize=64)
def _load_pickled(path: str, mtime_ns: int, size: int) -> bytes:
    """The validated config, pickled: each caller gets its own copy, fast (no deepcopy)."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            tables = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    return pickle.dumps(_validate(tables, path.stem, path))


def _validate(tables: dict, name: str, path) -> PlantConfig:
    """Check every table of a plant file; ``path`` (or ``name``) is what errors name."""
    where = str(path) if path else name
    check_keys(tables, _TOP, where)
    model = tables.get("model")
    if not isinstance(model, dict):
        raise ConfigError(f"{where}: missing [model] table")
    from codegen.plant import urdf_plant
    kind = "urdf" if urdf_plant.is_spatial(model) else "energy"
    if kind == "urdf":    # a URDF arm: its own keys, then the table they imply
        if path is None:
            raise ConfigError(f"{name}: a URDF plant is read from a file (its urdf path is relative to it)")
        sp = urdf_plant.check(model, tables.get("parameters", {}), name, Path(path))
        model.update(urdf_plant.energy_table(sp, model))
        tables["parameters"] = {**{n: 0.0 for n in model["parameters"]}, **sp.defaults,
                                **tables.get("parameters", {})}
    else:
        check_keys(model, _MODEL, f"{where} [model]")
    for key in ("coordinates", "parameters", "inputs"):
        if key not in model:
            raise ConfigError(f"{where} [model]: missing key '{key}'")
    _check_model_tables(model, f"{where} [model]")
    params = model["parameters"]
    validate_parameters(tables.get("parameters", {}), params, f"{where} [parameters]",
                        signed=model.get("signed", []))
    tpars = model.get("trajectory", {}).get("parameters", [])
    tr = dict(tables.get("trajectory", {}))
    waypoints, method = _waypoint_keys(tr, model, where, path)
    _hold_first_waypoint(model, waypoints)
    if tr and not tpars:
        raise ConfigError(f"{where} [trajectory]: values are given, but [model.trajectory] declares "
                          "no trajectory parameters (is the desired trajectory missing?)")
    check_keys(tr, set(tpars), f"{where} [trajectory]")
    for p in tpars:
        if p not in tr:
            raise ConfigError(f"{where} [trajectory]: missing value for '{p}'")
        number(tr[p], f"{where} [trajectory] {p}",
               positive=p not in model.get("trajectory", {}).get("signed", []))
    gains, fr_gains = _gain_tables(tables.get("gains", {}), model, kind, where)
    adaptation = _adaptation_table(tables.get("adaptation", {}), where)
    sim = dict(tables.get("simulation", {}))
    check_keys(sim, _SIM, f"{where} [simulation]")
    q0 = _start_pose(sim.pop("q0", {}), model, f"{where} [simulation] q0")
    if "plant_substeps" in sim:
        from codegen.limits import check_substeps
        check_substeps(sim["plant_substeps"], f"{where} [simulation] plant_substeps")
    for k, v in sim.items():
        number(v, f"{where} [simulation] {k}", positive=True)
    est = tables.get("estimate", {})
    check_keys(est, {"start"}, f"{where} [estimate]")
    friction = _friction(tables.get("friction"), fr_gains, model, where, sp.arm.dynamics if kind == "urdf" else None)
    from codegen.plant.friction import estimate_names, estimated
    fr_estimates = set(estimate_names(estimated(friction, model)))
    for k, v in est.get("start", {}).items():
        if k in fr_estimates:              # a friction estimate (compensate = "adaptive") by its name
            number(v, f"{where} [estimate.start] {k}", nonnegative=True)
        elif k in params:
            number(v, f"{where} [estimate.start] {k}", nonnegative=True)
        elif kind == "urdf" and model.get("estimate") in ("base", "inertial") and NAME.match(str(k)):
            number(v, f"{where} [estimate.start] {k}")     # an estimate by its name (checked once derived)
        else:
            raise ConfigError(f"{where} [estimate.start]: '{k}' is not a parameter{suggest(k, params)}")
    saturation = _saturation(tables.get("saturation", {}), model, where, sp if kind == "urdf" else None)
    limits = _limits(tables.get("limits", {}), model, where, sp if kind == "urdf" else None)
    rate_limits = _rate_limits(tables.get("limits", {}), model, where, sp if kind == "urdf" else None)
    return PlantConfig(name=name, path=str(path) if path else None, kind=kind, model=model,
                       parameters=dict(tables.get("parameters", {})), trajectory=dict(tr),
                       gains={k: dict(v) for k, v in gains.items()}, estimate_start=dict(est.get("start", {})),
                       simulation=dict(sim), saturation=saturation, limits=limits, rate_limits=rate_limits, q0=q0,
                       waypoints=waypoints, waypoint_method=method,
                       engine=_engine_table(tables.get("engine", {}), where), adaptation=adaptation,
                       measured=_sensors_table(tables.get("sensors", {}), model, where),
                       friction=friction)


def _friction(table, gains, model: dict, where: str, urdf_dynamics=None):
    """``[friction]`` with the estimates' gains of ``[gains.friction]`` (default GAMMA each) and
    a URDF's ``<dynamics>`` as its link-side defaults."""
    from dataclasses import replace
    from codegen.plant.friction import estimated, friction_gains
    fr = friction_table(table, model, where, urdf_dynamics)
    if gains is not None and fr is None:
        raise ConfigError(f"{where} [gains.friction]: the plant has no [friction] table")
    if fr is None:
        return None
    return replace(fr, gamma=tuple(friction_gains((gains or {}).get("Gamma"), estimated(fr, model),
                                                  f"{where} [gains.friction]")))


def _sensors_table(table, model: dict, where: str):
    """``[sensors] measured``: the sensor groups the robot has (names.SENSORS), or None."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where} [sensors]: must be a table, got {table!r}")
    check_keys(table, {"measured"}, f"{where} [sensors]")
    if "measured" not in table:
        return None
    return measured_set(table["measured"], bool(model.get("transmissions")), f"{where} [sensors] measured")


def measured_set(value, elastic: bool, what: str) -> tuple:
    """A checked sensor set: a non-empty list of distinct names of ``SENSORS`` (the motor-side
    ones for an elastic plant only), in ``SENSORS`` order."""
    if not isinstance(value, (list, tuple)) or not value or not all(isinstance(v, str) for v in value):
        raise ConfigError(f"{what}: a non-empty list of sensor names {list(SENSORS)}, got {value!r}")
    for v in value:
        if v not in SENSORS:
            raise ConfigError(f"{what}: {v!r} is not a sensor; sensors: {list(SENSORS)}{suggest(v, SENSORS)}")
        if not elastic and v not in ("q", "qd"):
            raise ConfigError(f"{what}: {v!r} is a transmission's, and the plant is rigid (it measures q, qd)")
    if len(set(value)) != len(value):
        raise ConfigError(f"{what}: names a sensor twice: {list(value)}")
    return tuple(s for s in SENSORS if s in value)


def _adaptation_table(table, where: str) -> str:
    """``[adaptation] law``: the adaptive runs' law (default "gradient")."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where} [adaptation]: must be a table, got {table!r}")
    check_keys(table, {"law"}, f"{where} [adaptation]")
    law = table.get("law", "gradient")
    if law not in LAW_GAINS:
        raise ConfigError(f"{where} [adaptation] law: one of {list(LAW_GAINS)}, got {law!r}")
    return law


def _engine_table(table, where: str) -> dict:
    """``[engine]``: ``name`` (one of ENGINES) and the engine's options (checked by name here,
    by value where the engine is built: runtime.simulation.engine)."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where} [engine]: must be a table, got {table!r}")
    check_keys(table, {"name", *ENGINE_KEYS}, f"{where} [engine]")
    name = table.get("name", "model")
    if name not in ENGINES:
        raise ConfigError(f"{where} [engine] name: one of {list(ENGINES)}, got {name!r}")
    return dict(table)


WAYPOINT_METHODS = ("through", "rest")


def _hold_first_waypoint(model: dict, waypoints):
    """Waypoints alone (no [model.trajectory] desired path): the compiled expression path holds
    the first waypoint; runs follow the waypoints, as data (runtime.simulation.prepare)."""
    if waypoints is not None and not model.get("trajectory", {}).get("desired"):
        model["trajectory"] = {**model.get("trajectory", {}),
                               "desired": {c: repr(v) for c, v in _first_waypoint(waypoints, model).items()}}


def _first_waypoint(waypoints, model: dict) -> dict:
    """link -> its first waypoint [rad or m] (rows, or a CSV whose header names the links; a
    CSV this cannot read gives zeros, and the path's own reader names its fault at run time)."""
    links = _links(model)
    if isinstance(waypoints, list):
        return dict(zip(links, waypoints[0]))
    import csv
    try:
        with open(waypoints, newline="") as fh:
            rows = csv.reader(fh)
            head = [h.strip() for h in next(rows)]
            first = [float(v) for v in next(rows)]
        return {c: first[head.index(c)] for c in links}
    except (OSError, StopIteration, ValueError, IndexError):
        return {c: 0.0 for c in links}


def _waypoint_keys(tr: dict, model: dict, where: str, path):
    """Pop ``waypoints`` and ``method`` from the [trajectory] table: (rows or a CSV path
    (relative to the plant file), method); the desired path as data, read at run time."""
    w, method = tr.pop("waypoints", None), tr.pop("method", "through")
    if method not in WAYPOINT_METHODS:
        raise ConfigError(f"{where} [trajectory] method: one of {list(WAYPOINT_METHODS)}, got {method!r}")
    if w is None:
        return None, method
    if isinstance(w, str):
        p = Path(w)
        if not p.is_absolute() and path:
            p = Path(path).parent / p
        if not p.is_file():
            raise ConfigError(f"{where} [trajectory] waypoints: no file {str(p)!r}")
        return str(p), method
    links = _links(model)
    if not isinstance(w, list) or len(w) < 2 or not all(isinstance(r, list) and len(r) == len(links) for r in w):
        raise ConfigError(f"{where} [trajectory] waypoints: a CSV file or a list of at least 2 rows of "
                          f"{len(links)} numbers (one per link {links})")
    return [[number(v, f"{where} [trajectory] waypoints") for v in r] for r in w], method


def _saturation(table, model: dict, where: str, sp=None) -> dict:
    """``[saturation]``: input name -> the largest |u| [N or Nm], or (a URDF plant)
    ``saturation = "urdf"``: every input at its joint's URDF effort limit."""
    if table == "urdf":
        if sp is None:
            raise ConfigError(f'{where}: saturation = "urdf" takes the effort limits of a URDF; '
                              "this plant has none (give [saturation] input = limit)")
        out = {}
        for j in sp.joints:
            lim = sp.arm.limits.get(j)
            if lim is None or lim.effort is None or not float(lim.effort) > 0:
                raise ConfigError(f'{where}: saturation = "urdf", but joint {j!r} of the URDF has no '
                                  "positive effort limit (give [saturation] u_<joint> = limit)")
            out[f"u_{j}"] = float(lim.effort)
        return out
    if not isinstance(table, dict):
        raise ConfigError(f'{where}: saturation must be a table input = limit (or "urdf" for a URDF '
                          f"plant), got {table!r}")
    inputs = list(model.get("inputs", {}))
    check_keys(table, set(inputs), f"{where} [saturation]")
    return {u: number(v, f"{where} [saturation] {u}", positive=True) for u, v in table.items()}


def _links(model: dict) -> list:
    """The coordinates no transmission drives as a motor, in order: the links."""
    motors = {tr.get("motor") for tr in model.get("transmissions", []) if isinstance(tr, dict)}
    return [c for c in model.get("coordinates", []) if c not in motors]


def _start_pose(table, model: dict, where: str) -> dict:
    """``[simulation] q0 = { coordinate = value }``: where a run starts at rest (a motor follows
    its link unless given)."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: expected a table coordinate = value, got {table!r}")
    check_keys(table, set(model.get("coordinates", [])), where)
    return {c: number(v, f"{where} {c}") for c, v in table.items()}


def _limits(table, model: dict, where: str, sp=None) -> dict:
    """Position ranges of the links, link -> (lower, upper): a URDF plant's joint limits
    (revolute and prismatic joints; continuous ones have none), each replaced by the plant
    file's ``[limits] position = { link = [lower, upper] }`` where given."""
    out = {}
    if sp is not None:
        for b in sp.arm.bodies:
            lim = sp.arm.limits.get(b.joint)
            if lim is not None and lim.lower is not None and lim.upper is not None and \
                    sp.arm.joint_types.get(b.joint) != "continuous" and lim.lower < lim.upper:
                out[b.joint] = (float(lim.lower), float(lim.upper))
    if not isinstance(table, dict):
        raise ConfigError(f"{where} [limits]: expected a table, got {table!r}")
    check_keys(table, {"position", *RATE_LIMITS, "source"}, f"{where} [limits]")
    pos = table.get("position", {})
    if not isinstance(pos, dict):
        raise ConfigError(f"{where} [limits] position: expected a table link = [lower, upper], got {pos!r}")
    links = _links(model)
    check_keys(pos, set(links), f"{where} [limits] position")
    for c, v in pos.items():
        lo, hi = vector(v, 2, f"{where} [limits] position {c}")
        if not lo < hi:
            raise ConfigError(f"{where} [limits] position {c}: lower {lo:g} must be below upper {hi:g}")
        out[c] = (lo, hi)
    return out


RATE_LIMITS = ("velocity", "acceleration", "jerk", "snap")


def _rate_limits(table, model: dict, where: str, sp=None) -> dict:
    """``[limits] velocity = { link = value }`` (and acceleration, jerk, snap): the largest
    |q^(k)| of each link's desired path [rad/s^k or m/s^k], positive; a URDF plant's joint
    velocity limits where the file gives none. ``source``: where the numbers come from (text)."""
    out = {k: {} for k in RATE_LIMITS}
    if sp is not None:
        for b in sp.arm.bodies:
            lim = sp.arm.limits.get(b.joint)
            if lim is not None and lim.velocity is not None and float(lim.velocity) > 0:
                out["velocity"][b.joint] = float(lim.velocity)
    links = _links(model)
    for k in RATE_LIMITS:
        v = table.get(k, {}) if isinstance(table, dict) else {}
        if not isinstance(v, dict):
            raise ConfigError(f"{where} [limits] {k}: expected a table link = value, got {v!r}")
        check_keys(v, set(links), f"{where} [limits] {k}")
        for c, x in v.items():
            out[k][c] = number(x, f"{where} [limits] {k} {c}", positive=True)
    if isinstance(table, dict) and "source" in table and not isinstance(table["source"], str):
        raise ConfigError(f"{where} [limits] source: expected text, got {table['source']!r}")
    return {k: v for k, v in out.items() if v}


def _check_model_tables(model: dict, where: str):
    """Every table of ``[model]`` has the type it must have and refuses unknown keys."""
    for key in ("coordinates", "parameters", "known", "unknown", "signed", "gravity"):
        if key in model and not isinstance(model[key], list):
            raise ConfigError(f"{where}: '{key}' must be a list, got {model[key]!r}")
    for key in ("inputs", "lumped", "trajectory", "units"):
        if key in model and not isinstance(model[key], dict):
            raise ConfigError(f"{where}: '{key}' must be a table, got {model[key]!r}")
    for key, allowed, what in (("bodies", _BODY, "body"), ("transmissions", _TRANSMISSION,
                                                            "transmission")):
        items = model.get(key, [])
        if not isinstance(items, list) or not all(isinstance(b, dict) for b in items):
            raise ConfigError(f"{where}: '{key}' must be an array of tables ([[model.{key}]])")
        for i, b in enumerate(items):
            check_keys(b, allowed, f"{where} {what} {b.get('name', i)!s}")
    traj = model.get("trajectory", {})
    check_keys(traj, _TRAJECTORY, f"{where} [model.trajectory]")
    for key in ("define", "desired"):
        if key in traj and not isinstance(traj[key], dict):
            raise ConfigError(f"{where} [model.trajectory]: '{key}' must be a table, got {traj[key]!r}")
    _check_references(model, where)
    driven = set(model.get("inputs", {}).values())
    elastic = {tr.get("link") for tr in model.get("transmissions", [])}
    undriven = [c for c in model.get("coordinates", []) if c not in driven and c not in elastic]
    if undriven:
        raise ConfigError(f"{where}: coordinate(s) {undriven} neither driven nor elastically driven: "
                          "no input drives them and no transmission ends on them")


def _check_references(model: dict, where: str):
    """The model's structure before anything derived from it (gain sizes, estimates): every
    name a table refers to is declared, named with its key and value."""
    coords, params = model.get("coordinates", []), model.get("parameters", [])
    for key, names in (("coordinates", coords), ("parameters", params)):
        if not all(isinstance(n, str) for n in names):
            raise ConfigError(f"{where}: '{key}' must be a list of names, got {names!r}")
    for u, c in model.get("inputs", {}).items():
        if c not in coords:
            raise ConfigError(f"{where} inputs: input '{u}' = {c!r} is not a coordinate"
                              f"{suggest(str(c), coords)}; coordinates: {coords}")
    for i, tr in enumerate(model.get("transmissions", [])):
        for key in ("link", "motor"):
            if key in tr and tr[key] not in coords:
                raise ConfigError(f"{where} transmission {i + 1}: {key} = {tr[key]!r} is not a "
                                  f"coordinate{suggest(str(tr[key]), coords)}; coordinates: {coords}")
    for key in ("known", "unknown", "signed"):
        for p in model.get(key, []):
            if p not in params:
                raise ConfigError(f"{where}: '{key}' names {p!r}, which is not a parameter"
                                  f"{suggest(str(p), params)}; parameters: {params}")
    named = set(coords) | set(params) | set(model.get("lumped", {})) | set(model.get("inputs", {}))
    for n, u in model.get("units", {}).items():
        if n not in named:
            raise ConfigError(f"{where} units: {n!r} is not a coordinate, parameter, lumped parameter "
                              f"or input{suggest(n, sorted(named))}")
        if not isinstance(u, str) or not UNIT.match(u):
            raise ConfigError(f"{where} units: {n} = {u!r} is not a unit label (up to 24 letters, "
                              "digits, spaces and ^*/.()_-)")
    for c in model.get("trajectory", {}).get("desired", {}):
        if c not in coords:
            raise ConfigError(f"{where} [model.trajectory] desired: {c!r} is not a coordinate"
                              f"{suggest(c, coords)}; coordinates: {coords}")


def default_parameterization(model_table) -> str:
    """The parameterization a plant's library uses unless told: lumped where declared."""
    return "lumped" if model_table.get("lumped") else "physical"


PER_ESTIMATE = ("Gamma", "sigma", "nu", "p_prior")     # one value per estimate (or one for all)


def _gain_tables(gains: dict, model: dict, kind: str, where: str) -> tuple[dict, dict | None]:
    """(the [gains.*] tables but friction's, [gains.friction]) checked: each table's keys and
    sizes; a URDF arm estimating its base or inertial parameters has its per-estimate lists
    checked once they are derived (their number is not known before)."""
    check_keys(gains, {"fixed", "adaptive", "friction", *(law for law in LAW_GAINS if law != "gradient")},
               f"{where} [gains]")
    gains = dict(gains)
    fr_gains = gains.pop("friction", None)
    if fr_gains is not None and (not isinstance(fr_gains, dict) or set(fr_gains) - {"Gamma"}):
        raise ConfigError(f"{where} [gains.friction]: a table with Gamma only (the friction estimates' "
                          f"gains), got {fr_gains!r}")
    sizes = gain_sizes(model)
    derived = kind == "urdf" and model.get("estimate") in ("base", "inertial")
    for gkind, g in gains.items():
        if derived and isinstance(g, dict):
            g = {k: v for k, v in g.items() if not (k in PER_ESTIMATE and isinstance(v, (list, tuple)))}
        validate_gains(g, sizes, f"{where} [gains.{gkind}]", partial=True,
                       adaptive=gkind != "fixed", law=gkind if gkind in LAW_GAINS else "gradient")
    return gains, fr_gains


def gain_sizes(model: dict, n_estimates: int | None = None) -> dict:
    """Lengths of Lambda (links), kappa (coordinates) and Gamma (estimates) of a ``[model]`` table.

    ``n_estimates`` defaults to the plant's default parameterization (lumped, else unknown).
    """
    if n_estimates is None:
        n_estimates = len(model.get("lumped") or model.get("unknown", []))
    return {"Lambda": len(_links(model)), "kappa": len(model.get("coordinates", [])), "Gamma": n_estimates,
            "sigma": n_estimates, "nu": n_estimates, "p_prior": n_estimates, "eps_e": 1,
            "R": len(_links(model)), "lambda_f": 1, "lambda_0": 1, "k_0": 1}


def validate_gains(g, sizes: dict, where: str, adaptive: bool, partial=False, law="gradient") -> dict:
    """Check a gains table: Lambda per link, kappa per coordinate, Gamma per estimate, all > 0,
    and the adaptive ``law``'s own (:data:`LAW_GAINS`: sigma, nu >= 0 per estimate, eps_e > 0,
    p_prior per estimate; p_prior may be left out, it defaults to the start estimate).

    The one place gains are checked, for config files and API overrides alike.
    """
    if not isinstance(g, dict):
        raise ConfigError(f"{where}: gains must be a mapping with Lambda, kappa"
                          f"{', Gamma' if adaptive else ''}, got {g!r}")
    own = set(LAW_GAINS.get(law, ())) if adaptive else set()
    allowed = (_GAINS if adaptive else _GAINS - {"Gamma"}) | own
    check_keys(g, allowed, where)
    out = {}
    for k in sorted(allowed):
        if k not in g:
            if partial or k == "p_prior":
                continue
            raise ConfigError(f"{where}: missing '{k}' ({sizes[k]} values)")
        if k in ("sigma", "nu", "lambda_0"):
            out[k] = [number(v, f"{where} {k}[{i}]", nonnegative=True)
                      for i, v in enumerate(vector(g[k], sizes[k], f"{where} {k}"))]
        else:
            out[k] = vector(g[k], sizes[k], f"{where} {k}", positive=k != "p_prior")
    if "k_0" in out and "Gamma" in out:
        check_forgetting_bound(out["k_0"][0], out["Gamma"], where)
    return out


def check_forgetting_bound(k_0: float, Gamma, where: str) -> None:
    """Bounded-gain forgetting starts at P(0) = diag(Gamma): its bound k_0 must exceed |P(0)|_F."""
    norm = math.sqrt(sum(float(g) ** 2 for g in Gamma))
    if not k_0 > norm:
        raise ConfigError(f"{where}: k_0 = {k_0:g} is not above the initial gain's norm |diag(Gamma)|_F = "
                          f"{norm:g} (least squares starts at P(0) = diag(Gamma) and keeps |P|_F below k_0)")


def law_refusal(law: str, algorithm: str, measured: bool, measurement: str, elastic: bool,
                stiffness_estimated=False) -> str | None:
    """Why an adaptive variant cannot use ``law`` (one line), or None if it can. ``measured``: the
    algorithm has the link accelerations, measured or formed by two-point differences (its
    registry entry's ``accelerations``, codegen.derive.names: the approximated algorithm's
    qdd_l, the same its chain uses)."""
    if law not in PREDICTION_LAWS:
        return None
    if not elastic:
        why = "its prediction error is on the spring torque K (q_m - q), and the plant is rigid"
    elif not measured:
        why = (f"its prediction error needs the link accelerations, which the {algorithm} algorithm "
               "neither measures nor forms (use the exact algorithm)")
    elif measurement != "plant":
        why = ("with the model's own link accelerations its prediction error W p_hat - tau is "
               "zero by construction (use measurement='plant')")
    elif stiffness_estimated:
        why = "a stiffness estimate enters the spring torque it predicts"
    else:
        return None
    return f"adaptation {law!r}: {why}"


def check_law(law: str, algorithm: str, measured: bool, measurement: str, elastic: bool,
              stiffness_estimated=False) -> None:
    """Refuse, in one line, an adaptive law the variant cannot use (ConfigError; :func:`law_refusal`)."""
    why = law_refusal(law, algorithm, measured, measurement, elastic, stiffness_estimated)
    if why:
        raise ConfigError(why)


def check_bandwidth(lambda_f: float, h: float, where: str) -> None:
    """The prediction filter's bandwidth lambda_f [rad/s] below half the sample rate (pi / h)."""
    if not lambda_f <= math.pi / h:
        raise ConfigError(f"{where}: lambda_f = {lambda_f:g} rad/s is beyond half the sample rate "
                          f"(pi / h = {math.pi / h:g} rad/s at h = {h:g} s)")


def validate_parameters(values, names, where, partial=False, signed=()):
    """Check a parameter mapping: known names, finite numbers, positive unless ``signed``."""
    if not isinstance(values, dict):
        raise ConfigError(f"{where}: expected a mapping of parameter values, got {type(values).__name__}")
    check_keys(values, set(names), where)
    out = {}
    for p in names:
        if p not in values:
            if partial:
                continue
            raise ConfigError(f"{where}: missing value for parameter '{p}'")
        out[p] = number(values[p], f"{where} {p}", positive=p not in signed)
    return out
