"""Friction as plant data (issue 42): a plant file's ``[friction]`` table.

On every coordinate that has friction, the generalized force it takes from the motion is

    F_i(qd_i) = f_c,i tanh(qd_i / v_s,i) + f_v,i qd_i

(a smooth Coulomb term, so that every time derivative the exact algorithm takes exists, and a
viscous one), added to the plant's H qdd + C qd + g + K_k q. The table::

    [friction]
    motor_coulomb = 1.0                       # [Nm] every rotor, or { q_m = 1.0 } per motor
    motor_viscous = { q_m = 0.3 }             # [Nm s/rad]; a motor is named by its own
    link_coulomb = 0.0                        # coordinate or by the link it drives
    link_viscous = 0.0                        # [N or Nm (s/m or s/rad)] on the links
    velocity_scale = 0.01                     # v_s [rad/s or m/s]: one value or per coordinate
    compensate = "none"                       # what the controller does: none | model | adaptive
    estimate = ["motors", "links"]            # what "adaptive" estimates (default: the sides
                                              # this table names; the rest take the model's numbers)

    [friction.model]                          # the controller's numbers where they differ from
    motor_coulomb = 0.9                       # the truth (default: the truth's)

The values are the plant's truth (theta's ``friction`` block, never the deployed controller's);
``compensate = "model"`` gives the law the model's numbers (theta's ``friction_model`` block),
``"none"`` gives it zeros: switching needs no new library. Which coordinates have friction
(every motor where a motor_* key is given, every link where a link_* key is) is the only part
that enters the generated code, with ``"adaptive"``: the f_c, f_v of every coordinate with
friction are estimated online (the law's own states ``fr_hat``, from ``[estimate] start`` or
zero, gains ``[gains.friction] Gamma``: a library of their own), a rotor's from the motor's
error, a link's from the link's (W_r's friction columns); see docs/concepts/friction.md for the
law and its Lyapunov function). A URDF plant's
``<dynamics damping friction>`` are its links' defaults where the file has a [friction] table.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from codegen.errors import ConfigError

SIDES = {"motor_coulomb": ("motor", "coulomb"), "motor_viscous": ("motor", "viscous"),
         "link_coulomb": ("link", "coulomb"), "link_viscous": ("link", "viscous")}
FIELDS = ("coulomb", "viscous", "velocity_scale")
COMPENSATE = ("none", "model", "adaptive")
ESTIMATED = ("coulomb", "viscous")     # what the adaptive compensation estimates per rotor
GAMMA = 10.0                # [gains.friction] Gamma by default (f_c_hat' = Gamma tanh(qd_m / v_s) ed_m, Nm/rad)
VELOCITY_SCALE = 0.01       # [rad/s or m/s] v_s's default: tanh reaches 0.76 of f_c at 0.01 rad/s
_KEYS = set(SIDES) | {"velocity_scale"}


@dataclass(frozen=True)
class Friction:
    """A plant's friction: the coordinates that have it, the truth's and the model's
    (f_c, f_v, v_s) per coordinate, and what the controller does with it by default."""
    coordinates: tuple
    truth: dict = field(default_factory=dict)        # coordinate -> {coulomb, viscous, velocity_scale}
    model: dict = field(default_factory=dict)
    compensate: str = "none"
    gamma: tuple = ()                                # [gains.friction] Gamma, one per estimate
    estimate: tuple = ()                             # the coordinates "adaptive" estimates
    coulomb: tuple = ()                              # the coordinates with a Coulomb term (the others: viscous only)


def names(coordinates) -> list[str]:
    """theta's element names of a friction block: <coordinate>_<field>, coordinate by coordinate."""
    return [f"{c}_{f}" for c in coordinates for f in FIELDS]


def estimated(fr: Friction | None, model: dict) -> tuple:
    """The coordinates whose friction the adaptive compensation estimates (``[friction]
    estimate``: the sides, "motors" and "links"; by default those the table itself names, so that
    a URDF's <dynamics> defaults are compensated by their numbers, not estimated), each with its
    own error signal: a rotor's qd_mr - qd_m, a link's qd_lr - qd_l (the link rows of ed_r: W_r's
    friction columns, see docs/concepts/friction.md). The others take the model's numbers."""
    if fr is None:
        return ()
    return tuple(fr.estimate)


def velocity_scale(fr: Friction | None) -> float:
    """The v_s an identification or an exciting path's friction columns take: the plant's first
    coordinate's (its truth), else VELOCITY_SCALE."""
    if fr is None or not fr.truth:
        return VELOCITY_SCALE
    return float(next(iter(fr.truth.values()))["velocity_scale"])


def estimate_names(coords) -> list[str]:
    """The friction estimates' names: <coordinate>_coulomb, <coordinate>_viscous, coordinate by
    coordinate."""
    return [f"{c}_{f}" for c in coords for f in ESTIMATED]


def check_adaptive(fr: Friction | None, model: dict, adaptive: bool, where: str):
    """Why ``compensate = "adaptive"`` cannot run (a ConfigError), else nothing: it estimates the
    friction of every coordinate that has it (rotors and links)."""
    if fr is None:
        raise ConfigError(f"friction='adaptive': {where} has no [friction] table to estimate")
    if not fr.estimate:
        raise ConfigError(f"{where} [friction] compensate = 'adaptive': its estimate sides have no "
                          "friction to estimate")
    if not adaptive:
        raise ConfigError("friction='adaptive' estimates the friction online: it needs an adaptive run")


def compensated(cfg, compensate: str | None, adaptive: bool):
    """The plant config with a run's friction compensation (None: the file's) in place of the
    file's: the library of ``"adaptive"`` holds the estimates (its refusals first)."""
    if cfg.friction is None:
        return cfg
    comp = compensate or cfg.friction.compensate
    if comp == "adaptive":
        check_adaptive(cfg.friction, cfg.model, adaptive, cfg.where)
    from dataclasses import replace
    return replace(cfg, friction=replace(cfg.friction, compensate=comp))


def friction_gains(value, coords, where: str) -> list[float]:
    """``[gains.friction] Gamma``: one positive number for every estimate, or one per estimate
    (<coordinate>_coulomb, <coordinate>_viscous, coordinate by coordinate); default GAMMA."""
    n = 2 * len(coords)
    if value is None:
        return [GAMMA] * n
    vals = value if isinstance(value, (list, tuple)) else [value]
    if len(vals) == 1:
        vals = list(vals) * n
    if len(vals) != n:
        raise ConfigError(f"{where} Gamma: one number or {n} (one per estimate: "
                          f"{estimate_names(coords)}), got {len(vals)}")
    return [_number(v, f"{where} Gamma[{i}]", positive=True) for i, v in enumerate(vals)]


def values(fr: Friction, which: str, compensate: str | None = None) -> dict:
    """The ``friction`` (``which="truth"``) or ``friction_model`` block's values by name; the
    model's are zero (v_s kept) unless ``compensate`` (default the plant file's) is "model" (with
    "adaptive" the law reads only its v_s: the coefficients are its estimates)."""
    comp = fr.compensate if compensate is None else compensate
    src = fr.truth if which == "truth" else fr.model
    out = {}
    for c in fr.coordinates:
        for f in FIELDS:
            v = src[c][f]
            out[f"{c}_{f}"] = 0.0 if which == "model" and comp == "none" and f != "velocity_scale" else v
    return out


def theta_blocks(fr: Friction | None, compensate: str | None, where: str) -> dict:
    """theta's friction blocks of a run: the plant's truth and what the law is told (zeros for
    ``compensate = "none"``; "adaptive": the estimates' gains too); a run that asks to compensate the friction of a plant without
    any is refused."""
    if fr is None:
        if compensate not in (None, "none"):
            raise ConfigError(f"friction={compensate!r}: {where} has no [friction] table to compensate")
        return {}
    out = {"friction": values(fr, "truth"), "friction_model": values(fr, "model", compensate)}
    if (compensate or fr.compensate) == "adaptive":       # the estimates' gains
        out["Gamma_friction"] = list(fr.gamma)
    return out


def check_compensate(value, where: str) -> str:
    """``value`` if it is one of COMPENSATE, else a ConfigError naming ``where``."""
    if not isinstance(value, str) or value not in COMPENSATE:
        raise ConfigError(f"{where}: compensate must be one of {list(COMPENSATE)}, got {value!r}")
    return value


def parse(table, model: dict, where: str, urdf_dynamics: dict | None = None) -> Friction | None:
    """The checked ``[friction]`` table of a plant file (None where it has none). A URDF's
    ``<dynamics damping friction>`` (``urdf_dynamics``: joint -> (damping, friction), ROS's
    viscous [Nm s/rad] and Coulomb [Nm]) are the link side's defaults where the plant file has a
    [friction] table (a plant without one has no friction); the table's keys override them."""
    if table is None or table == {}:
        return None
    where = f"{where} [friction]"
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: must be a table, got {table!r}")
    bad = set(table) - _KEYS - {"compensate", "model", "estimate"}
    if bad:
        raise ConfigError(f"{where}: unknown key(s) {sorted(bad)}; keys: "
                          f"{sorted(_KEYS) + ['compensate', 'estimate', 'model']}")
    coords = list(model.get("coordinates", []))
    drives = {tr.get("link"): tr.get("motor") for tr in model.get("transmissions", []) if isinstance(tr, dict)}
    motors = [c for c in coords if c in drives.values()]
    side = {"motor": motors, "link": [c for c in coords if c not in motors]}
    urdf = {j: v for j, v in (urdf_dynamics or {}).items() if j in side["link"] and any(v)}
    given = [s for k, (s, _) in SIDES.items() if k in table] + (["link"] if urdf else [])
    if not given:
        raise ConfigError(f"{where}: names no friction; give any of {sorted(SIDES)}")
    if "motor" in given and not motors:
        raise ConfigError(f"{where}: motor friction, and the plant has no motors (no transmissions)")
    link_keys = any(k in table for k in ("link_coulomb", "link_viscous"))
    with_friction = tuple(c for c in coords if any(c in side[s] for s in given if s == "motor" or link_keys)
                          or c in urdf)
    side = {s: [c for c in cs if c in with_friction] for s, cs in side.items()}
    defaults = {c: {"coulomb": urdf.get(c, (0.0, 0.0))[1], "viscous": urdf.get(c, (0.0, 0.0))[0],
                    "velocity_scale": VELOCITY_SCALE} for c in with_friction}
    truth = _numbers(table, with_friction, side, drives, where, defaults)
    mtable = table.get("model", {})
    if not isinstance(mtable, dict):
        raise ConfigError(f"{where}.model: must be a table, got {mtable!r}")
    bad = set(mtable) - _KEYS
    if bad:
        raise ConfigError(f"{where}.model: unknown key(s) {sorted(bad)}; keys: {sorted(_KEYS)}")
    model_values = _numbers(mtable, with_friction, side, drives, f"{where}.model", truth)
    named = [s for s in ("motor", "link") if any(k.startswith(s + "_") for k in table)]
    sides = table.get("estimate", [f"{s}s" for s in named])
    if isinstance(sides, str):
        sides = [sides]
    if not isinstance(sides, list) or not all(x in ("motors", "links") for x in sides):
        raise ConfigError(f"{where}: estimate is a list of the sides \"motors\" and \"links\" (what "
                          f"compensate = 'adaptive' estimates), got {table['estimate']!r}")
    est = tuple(c for c in with_friction if any(c in side[x[:-1]] for x in sides))
    # a Coulomb term where the truth or the model has one, or an estimate: a URDF's damping alone
    # (its <dynamics friction> zero) is viscous friction, and its code has no tanh
    coulomb = tuple(c for c in with_friction if truth[c]["coulomb"] > 0 or model_values[c]["coulomb"] > 0 or c in est)
    return Friction(with_friction, truth, model_values, check_compensate(table.get("compensate", "none"), where),
                    estimate=est, coulomb=coulomb)


def _numbers(table: dict, coords: tuple, side: dict, drives: dict, where: str, default) -> dict:
    """coordinate -> {coulomb, viscous, velocity_scale} of one table (``default``: the values
    of a key it does not give)."""
    out = {c: dict(default[c]) if default else {"coulomb": 0.0, "viscous": 0.0, "velocity_scale": VELOCITY_SCALE}
           for c in coords}
    for key, (s, f) in SIDES.items():
        if key in table:
            for c, v in _per(table[key], side[s], drives, f"{where} {key}", positive=False).items():
                out[c][f] = v
    if "velocity_scale" in table:
        for c, v in _per(table["velocity_scale"], list(coords), drives, f"{where} velocity_scale",
                         positive=True).items():
            out[c]["velocity_scale"] = v
    return out


def _per(value, coords: list, drives: dict, where: str, positive: bool) -> dict:
    """One number for every coordinate of ``coords`` or ``{coordinate = number}`` (a motor also
    by the link it drives): coordinate -> checked value."""
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            c = drives.get(k, k) if k not in coords else k
            if c not in coords:
                raise ConfigError(f"{where}: {k!r} is not one of its coordinates {coords}")
            out[c] = _number(v, f"{where} {k}", positive)
        return out
    v = _number(value, where, positive)
    return {c: v for c in coords}


def _number(v, where: str, positive: bool) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (
            v <= 0 if positive else v < 0):
        raise ConfigError(f"{where}: must be a finite number {'> 0' if positive else '>= 0'}, got {v!r}")
    return float(v)
