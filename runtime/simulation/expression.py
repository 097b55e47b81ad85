"""An expression path (a plant's ``[model.trajectory]``, compiled into its library) sampled
into a `runtime.Trajectory`, so that it can be given as data (a reference)."""
from __future__ import annotations

import numpy as np

from codegen.derive.reference import CAP
from codegen.plant.config import ConfigError

from .prepare import prepare
from ..paths.trajectory import Trajectory


def sample_expression(plant, T: float, segments: int, config_dir=None, trajectory=None) -> Trajectory:
    """A plant's expression path (its ``[model.trajectory]``, parameters from the file or
    ``trajectory``) on [0, T] s as a table: degree-9 Hermite segments matching the path and
    its derivatives 1 to 4 at ``segments`` + 1 equally spaced knots (the library's compiled
    derivatives)."""
    if not (isinstance(segments, int) and 1 <= segments <= CAP):
        raise ConfigError(f"segments must be a whole number from 1 to {CAP}, got {segments!r}")
    if not (np.isfinite(T) and T > 0):
        raise ConfigError(f"T must be a positive number of seconds, got {T!r}")
    s = prepare(plant, "exact", False, config_dir=config_dir, trajectory=trajectory)
    t = np.linspace(0.0, T, segments + 1)
    des = s.lib.mapped("desired", t.size)(t.reshape(1, -1), [s.params[p] for p in s.lib.meta["parameters"]],
                                          s.traj_input())
    D = np.stack([np.array(d).T for d in des], axis=1)            # (knots, 5, links)
    if not np.all(np.isfinite(D)):
        raise ConfigError(f"the desired path of '{s.lib.meta['plant']}' is not defined on [0, {T:g}] s")
    return Trajectory.hermite(t, D, s.lib.meta["links"], [s.lib.meta["units"].get(c, "rad")
                                                            for c in s.lib.meta["links"]])
