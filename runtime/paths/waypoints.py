"""A path from waypoints, given as rows or as a CSV file naming the links, within a plant's limits.

A waypoint CSV holds at most as many rows as a reference table has knots (CAP + 1)."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from codegen.derive.reference import CAP
from codegen.limits import MAX_CSV_ROWS
from codegen.plant.config import ConfigError

from .limits import plant_limits
from .trajectory import Trajectory


def read_csv(path, columns, max_rows: int = MAX_CSV_ROWS) -> np.ndarray:
    """The rows (at most ``max_rows``) of a CSV of finite numbers whose header names ``columns``,
    in that order (UTF-8, with or without the byte-order mark a spreadsheet writes)."""
    try:
        with open(path, encoding="utf-8-sig") as fh:
            header = [c.strip() for c in fh.readline().strip().split(",")]
            if header != list(columns):
                raise ConfigError(f"{path}: the header must name the columns {list(columns)}, got {header}")
            rows = np.loadtxt(fh, delimiter=",", ndmin=2, max_rows=max_rows + 1)
    except OSError as e:
        raise ConfigError(f"{path}: cannot read: {e.strerror}") from None
    except (ValueError, UnicodeDecodeError) as e:
        raise ConfigError(f"{path}: not a CSV of numbers after its header ({e})") from None
    if rows.shape[0] > max_rows:
        raise ConfigError(f"{path}: more than {max_rows} rows")
    if rows.size and rows.shape[1] != len(columns):
        raise ConfigError(f"{path}: {rows.shape[1]} numbers a row for the {len(columns)} columns {list(columns)}")
    if not np.all(np.isfinite(rows)):
        i = int(np.argwhere(~np.isfinite(rows))[0][0])
        raise ConfigError(f"{path}: row {i + 2} holds a number that is not finite")
    return rows


_SAID: set = set()          # plant files whose missing jerk limit this process has said


def from_waypoints(plant, rows, method: str = "through", config_dir=None) -> Trajectory:
    """The path through ``rows`` (points, links), or a CSV of them naming the links, within
    the plant file's [limits] (velocity and acceleration needed; without jerk, said once): ``method`` "through"
    (`Trajectory.through`) or "rest" (`Trajectory.rest_to_rest`)."""
    lim = plant_limits(plant, config_dir)
    if isinstance(rows, (str, Path)):
        rows = read_csv(rows, lim["joints"], max_rows=CAP + 1)
    where = getattr(plant, "where", plant)
    missing = [k for k in ("velocity", "acceleration") if k not in lim]
    if missing:
        raise ConfigError(f"{where}: its [limits] give no {', '.join(missing)} for every link; a path "
                          "from waypoints needs them (add them to the plant file)")
    if method not in ("through", "rest"):
        raise ConfigError(f"waypoint method must be 'through' or 'rest', got {method!r}")
    make = Trajectory.through if method == "through" else Trajectory.rest_to_rest
    tr = make(rows, lim, joints=lim["joints"])
    if "jerk" not in lim and str(where) not in _SAID:     # the documented rule, once per plant file
        _SAID.add(str(where))
        peak = tr.peaks()[3]
        print(f"note: {where} [limits] gives no jerk limit: the path is limited by its velocity and "
              f"acceleration alone (its jerk and snap are the degree-9 segments' own); its peak jerk "
              f"per link: {', '.join(f'{j} {v:.3g}' for j, v in zip(lim['joints'], peak))} [per s^3]",
              file=sys.stderr)
    return tr
