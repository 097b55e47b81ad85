"""A path from waypoints, given as rows or as a CSV file naming the links, within a plant's limits."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from codegen.plant.config import ConfigError

from .limits import plant_limits
from .trajectory import Trajectory


def read_csv(path, columns) -> np.ndarray:
    """The rows of a CSV of numbers whose header names ``columns``, in that order."""
    try:
        with open(path) as fh:
            header = [c.strip() for c in fh.readline().strip().split(",")]
            rows = np.loadtxt(fh, delimiter=",", ndmin=2)
    except OSError as e:
        raise ConfigError(f"{path}: cannot read: {e.strerror}") from None
    except ValueError as e:
        raise ConfigError(f"{path}: not a CSV of numbers after its header ({e})") from None
    if header != list(columns):
        raise ConfigError(f"{path}: the header must name the columns {list(columns)}, got {header}")
    return rows


def from_waypoints(plant, rows, method: str = "through", config_dir=None) -> Trajectory:
    """The path through ``rows`` (points, links), or a CSV of them naming the links, within
    the plant file's [limits] (velocity, acceleration, jerk needed): ``method`` "through"
    (`Trajectory.through`) or "rest" (`Trajectory.rest_to_rest`)."""
    lim = plant_limits(plant, config_dir)
    if isinstance(rows, (str, Path)):
        rows = read_csv(rows, lim["joints"])
    missing = [k for k in ("velocity", "acceleration", "jerk") if k not in lim]
    if missing:
        where = getattr(plant, "where", plant)
        raise ConfigError(f"{where}: its [limits] give no {', '.join(missing)} for every link; a path "
                          "from waypoints needs them (add them to the plant file)")
    if method not in ("through", "rest"):
        raise ConfigError(f"waypoint method must be 'through' or 'rest', got {method!r}")
    make = Trajectory.through if method == "through" else Trajectory.rest_to_rest
    return make(rows, lim, joints=lim["joints"])
