"""A run's desired path given as data (``simulate(..., reference=traj)``): the trajectory
resolved, checked against the plant and packed into the table its library reads
(`codegen.derive.reference`), and the start pose it implies.

With a reference the run uses the plant's library built with ``reference="table"`` (once;
a new path then builds nothing), and starts at the path's first pose at rest, the motors
where the springs hold the links against gravity, unless ``q0`` is given. A run longer than
the path holds its last pose at rest.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from codegen.derive.reference import CAP
from codegen.plant.config import ConfigError

from .trajectory import Trajectory
from .limits import check_limits


def resolve(reference) -> Trajectory:
    """A `Trajectory`, the path of one saved as ``.npz``, or its plain lists
    (`Trajectory.to_dict`)."""
    if isinstance(reference, Trajectory):
        return reference
    if isinstance(reference, dict):
        bad = set(reference) - {"knots", "coeffs", "joints", "units"}
        if bad or not {"knots", "coeffs"} <= set(reference):
            raise ConfigError(f"reference: a mapping needs 'knots' and 'coeffs' (and optionally 'joints', "
                              f"'units'), got keys {sorted(reference)}")
        return Trajectory(**reference)
    if isinstance(reference, (str, Path)):
        p = Path(reference)
        if not p.is_file():
            raise ConfigError(f"reference: no trajectory file {str(p)!r}")
        return Trajectory.load(p)
    raise ConfigError(f"reference must be a runtime.Trajectory, its to_dict() or the path of a .npz trajectory file, "
                      f"got {type(reference).__name__}")


def check_joints(traj: Trajectory, plant: str, links, cap: int = CAP) -> np.ndarray:
    """The flat table of ``traj`` (at most ``cap`` segments) for a plant with these links:
    one joint per link, named as the links or by default (q1, q2, ...). Checked before any
    library is loaded or built."""
    links = list(links)
    if len(traj.joints) != len(links):
        raise ConfigError(f"reference: the trajectory has {len(traj.joints)} joints {traj.joints}, the "
                          f"plant '{plant}' {len(links)} links {links}")
    default = [f"q{j + 1}" for j in range(len(links))]
    if traj.joints != links and traj.joints != default:
        raise ConfigError(f"reference: the trajectory's joints {traj.joints} are not the plant's links {links}")
    return traj.table(cap)


def table_for(traj: Trajectory, meta: dict) -> np.ndarray:
    """The flat table of ``traj`` for a table library (``meta``)."""
    return check_joints(traj, meta["plant"], meta["links"], meta["reference"]["segments"])


def check_reference(traj: Trajectory, cfg, links, T: float):
    """Refuse a path that leaves the plant file's [limits] (position range, velocity to snap)."""
    lim = {}
    if cfg.limits:
        lim["position"] = [cfg.limits.get(c, (-np.inf, np.inf)) for c in links]
    for kind, per_link in cfg.rate_limits.items():
        if kind != "source":
            lim[kind] = [per_link.get(c, np.inf) for c in links]
    if lim:
        named = Trajectory(traj.knots, traj.coeffs, links, traj.units)
        check_limits(named, lim, f"reference (against {cfg.where}'s [limits])")
    if not np.isfinite(T) or T <= 0:
        raise ConfigError(f"the run's length T must be positive, got {T}")


def rest_pose(lib, params: dict, traj: Trajectory) -> list[float]:
    """The pose of all coordinates at the path's start at rest: links at q_d(t_0), each motor
    where its spring holds its link against gravity (K q + g = 0 in the link rows; two
    Newton steps, g at the pose), the other coordinates at zero."""
    return held_by_springs(lib, params, traj.evaluate(traj.knots[0])[0])


def held_by_springs(lib, params: dict, q_l) -> list[float]:
    """All coordinates of ``lib``'s plant with the links at ``q_l`` [rad or m], at rest: each
    motor where its spring holds its link against gravity (K q + g = 0 in the link rows; two
    Newton steps, g at the pose), the other coordinates at zero."""
    meta = lib.meta
    coords = meta["coordinates"]
    q = np.zeros(len(coords))
    for c, v in zip(meta["links"], q_l):
        q[coords.index(c)] = v
    pairs = [(coords.index(a), coords.index(b)) for a, b in meta["transmissions"]]
    for li, mi in pairs:
        q[mi] = q[li]
    if not pairs:
        return q.tolist()
    model = lib.function("model")
    th = [params[p] for p in meta["parameters"]]
    rows, cols = [li for li, _ in pairs], [mi for _, mi in pairs]
    for _ in range(2):
        _, _, g, K = (np.array(a) for a in model(q, np.zeros(len(coords)), th))
        r = (K @ q + g.ravel())[rows]
        A = K[np.ix_(rows, cols)]
        q[cols] -= np.linalg.solve(A, r)
    return q.tolist()

