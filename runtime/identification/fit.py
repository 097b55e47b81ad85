"""Least-squares identification from logs, per side of an elastic joint:

- **links** (``q`` and ``tau``; a rigid plant: ``q`` and ``u``): the link rows
  W(q, qd, qd, qdd) p + Y_0 + F_l(qd) = tau, W the regressor of the plant's estimated parameters
  (`runtime.dynamics`: a URDF arm's payload, a planar plant's lumped parameters), F_l the links'
  friction f_c tanh(qd / v_s) + f_v qd;
- **springs** (``q``, ``q_m``, ``tau``): tau = k (q_m - q), joint by joint;
- **rotors** (``q_m``, ``u``, ``tau``): J_m qdd_m + f_c tanh(qd_m / v_s) + f_v qd_m = u - tau.

Each log is low-passed without phase (a 4th-order Butterworth by SciPy's filtfilt at ``cutoff``
Hz), differentiated by Savitzky-Golay filters of the same band (degree 4, window about
fs / cutoff), its first and last windows dropped and decimated. The fit is weighted least
squares: an ordinary fit first, then each joint's rows weighted by the inverse of its residual
standard deviation; the standard errors are those of the weighted fit, sqrt(diag(s^2 (A^T A)^-1)),
times sqrt(r / (2 cutoff)) where the rows come r a second: the residuals are low-passed at the
cut-off, so about 2 cutoff of them a second are independent, not r (without the factor the
errors of 1 kHz logs decimated tenfold at 10 Hz are 2.2 times too small).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from codegen.plant.config import ConfigError

from .logs import read_log


@dataclass
class Identified:
    """What `identify` found; ``to_toml`` writes a plant-file fragment.

    Attributes
    ----------
    values, se : dict
        Each identified parameter's value and standard error [SI] by name (NaN and inf: not
        identified from these logs); friction as ``<side>_<kind>__<joint>``.
    sides : dict
        Per side (links, springs, rotors) the rows fitted and, where one fit serves it, the
        regressor's condition number and the residual's rms [Nm].
    cutoff, velocity_scale : float
        The low-pass cut-off [Hz] (None: unfiltered) and the friction's v_s [rad/s].
    validation : dict or None
        The validation log's link-torque rms error per joint, absolute and relative.
    full : dict
        With ``consistent=True`` on an arm estimating its base parameters: every link's ten
        parameters (``m_<joint>`` [kg], ``mcx_<joint>`` [kg m], ``Ixx_<joint>`` [kg m^2] about
        the body's frame, ...), each link's pseudo-inertia positive semi-definite.
    """
    plant: str
    values: dict = field(default_factory=dict)
    se: dict = field(default_factory=dict)
    sides: dict = field(default_factory=dict)         # side -> {rows, condition, residual_rms}
    cutoff: float | None = 10.0
    velocity_scale: float = 0.01
    plant_keys: set = field(default_factory=set)
    validation: dict | None = None
    se_scale: float = 1.0         # the filter's correlation: sqrt(rows per second / (2 cutoff))
    source: str | None = None     # the plant file identified
    estimated: list = field(default_factory=list)    # the regressor's estimates (the law's p)
    by_name: bool = False         # a URDF arm estimating its base or inertial parameters: started by name
    full: dict = field(default_factory=dict)         # consistent=True, estimate = "base": every link's 10 parameters
    bodies: dict = field(default_factory=dict)       # joint -> the URDF links of its body (its own first)
    urdf: str | None = None                          # the URDF those link parameters belong to

    @property
    def stderr(self) -> dict:
        """The standard errors by name (``se``)."""
        return self.se

    @property
    def condition(self) -> float:
        """The link side's regressor's condition number (over its identified columns)."""
        return self.sides["links"]["condition"]

    @property
    def validation_rms(self) -> list | None:
        """The validation log's link-torque rms error per joint [Nm] (None without one)."""
        return None if self.validation is None else self.validation["rms"]

    def write(self, path) -> Path:
        """A plant file that runs as it is: the identified plant file's text with each
        identified ``[parameters]`` value replaced (its standard error and the logs named in
        comments), the rotors' and links' identified friction as its ``[friction]`` table
        (``compensate = "model"``; any table it had replaced) and the identified estimates
        that are not plant parameters (base or lumped) as its ``[estimate] start``."""
        from .written import write_plant_file
        return write_plant_file(self, path)

    def report(self, path, noise: float | None = None) -> tuple[Path, Path]:
        """A markdown report at ``path`` (``.md``) and its figure beside it (``.png``): each
        fit's rows, condition number and residual, every parameter with its standard error,
        the validation log's torque error per joint against the fit's residual (and the torque
        sensors' ``noise`` [Nm], where given). Returns both paths."""
        from .report import write_report
        return write_report(self, path, noise)

    def to_toml(self, path) -> Path:
        """The identified numbers as a plant file's ``[parameters]`` and ``[friction]`` tables,
        each standard error in a comment."""
        from codegen.files import atomic_path
        band = "noise-free logs, unfiltered" if self.cutoff is None else f"zero-phase low-pass at {self.cutoff:g} Hz"
        lines = [f"# identified by actcrc from logs of {self.plant}: {band}, "
                 "weighted least squares;", "# each value's standard error after it.", "", "[parameters]"]
        other = []
        for n, v in self.values.items():
            if n.startswith(("link_", "motor_")):
                continue
            if not math.isfinite(v):
                other.append(f"{n}: not identified from these logs (a combination of the others, or not excited)")
                continue
            (lines if n in self.plant_keys else other).append(f"{n} = {v!r}    # +- {self.se[n]:.3g}")
        fr = {}
        for n, v in self.values.items():
            if n.startswith(("link_", "motor_")) and math.isfinite(v):
                key, joint = n.rsplit("__", 1)
                fr.setdefault(key, []).append(f"{joint} = {max(v, 0.0)!r}")
        if fr:
            lines += ["", "[friction]"] + [f"{k} = {{ {', '.join(v)} }}" for k, v in fr.items()]
            lines.append(f"velocity_scale = {self.velocity_scale!r}")
        if other:
            lines += ["", "# estimates that are not plant-file parameters (the plant's base or lumped ones):"]
            lines += [f"# {o}" for o in other]
        with atomic_path(path) as part:
            Path(part).write_text("\n".join(lines) + "\n")
        return Path(path)


def identify(plant, logs, cutoff: float = 10.0, decimate: int = 10, velocity_scale: float | None = None,
             validate=None, config_dir=None, consistent: bool = False, period: float | None = None) -> Identified:
    """Identify a plant's parameters from logs (see the module).

    Parameters
    ----------
    plant : str
        A plant name or plant file: its links, model and what it estimates.
    logs : list of path
        CSV logs (`runtime.identification.logs`).
    cutoff : float or None
        The low-pass cut-off [Hz]; None: the logs are noise-free and used as they are (their
        velocities and accelerations given).
    decimate : int
        Keep every decimate-th filtered sample.
    velocity_scale : float, optional
        v_s of the friction's tanh [rad/s] (default the plant file's, else 0.01).
    validate : path, optional
        A log not fitted: its link torques predicted, the rms error per joint.
    consistent : bool
        Fit the link side again with every body's pseudo-inertia positive semi-definite and the
        friction non-negative (`runtime.identification.consistent`, CVXPY); the standard errors
        stay those of the unconstrained fit. An arm estimating its base parameters gets every
        link's ten parameters recovered (``full``; `Identified.write` writes their URDF).
    period : float, optional
        The exciting path's period T [s] (`runtime.excitation`'s ``T``): a validation log
        shorter than one period is refused (it would not sample what the fit did).

    Returns
    -------
    Identified
        Values, standard errors, per side the rows, condition number and residual.

    Raises
    ------
    ConfigError
        A bad log, a missing column, logs that do not excite the parameters.
    """
    from codegen.plant import config as cfgmod
    from ..compiled.dynamics import dynamics
    cfg = cfgmod.load(plant, config_dir)
    if isinstance(logs, (str, Path)):
        logs = [logs]
    if not logs:
        raise ConfigError("identify: give at least one log")
    _check_arguments(cutoff, decimate, period)
    vs = velocity_scale or _file_velocity_scale(cfg)
    d = dynamics(plant, config_dir=config_dir)
    joints = list(d.coordinates)
    elastic = bool(cfg.model.get("transmissions"))
    raw = [read_log(p, joints) for p in logs]
    vlog = None if validate is None else _validation_log(validate, joints, period)    # refused before any fit
    need = ["tau"] if elastic else ["u"]
    for p, x in zip(logs, raw):
        missing = [s for s in need if s not in x]
        if missing:
            raise ConfigError(f"log {p}: the link side needs {missing[0]}_<joint> (" + (
                "the joint torque sensors: link and motor sides together are not identified)" if elastic
                else "the joint torques)"))
    data = [_prepared(x, cutoff, decimate, p) for p, x in zip(logs, raw)]
    out = Identified(cfg.name, cutoff=None if cutoff is None else float(cutoff), velocity_scale=vs,
                     plant_keys=set(cfg.parameters), source=cfg.path,
                     estimated=[n for n in d.parameters if n != "known"],
                     by_name=cfg.is_urdf and cfg.model.get("estimate") in ("base", "inertial"))
    _links(out, d, data, "tau" if elastic else "u", vs, consistent)
    if elastic and all("q_m" in x for x in data):
        _springs(out, joints, data)
        if all("u" in x for x in data):
            _rotors(out, joints, data, vs)
    # the residuals are low-passed: about 2 cutoff independent samples a second, not the rows'
    # rate; the standard errors of white residuals are scaled by the square root of the ratio
    if cutoff is not None:
        rows_per_s = 1.0 / (float(np.mean(np.diff(raw[0]["t"]))) * decimate)
        out.se_scale = math.sqrt(max(1.0, rows_per_s / (2.0 * cutoff)))
        out.se = {n: e * out.se_scale for n, e in out.se.items()}
    if validate is not None:
        out.validation = _validate(out, d, _prepared(vlog, cutoff, decimate, validate), "tau" if elastic else "u", vs)
    return out


def _check_arguments(cutoff, decimate, period):
    """One line for a cut-off, decimation or period that cannot be."""
    if cutoff is not None and not (isinstance(cutoff, (int, float)) and 0 < cutoff < 1e4):
        raise ConfigError(f"cutoff: a frequency in Hz above 0 (or None: no filtering), got {cutoff!r}")
    if isinstance(decimate, bool) or not isinstance(decimate, int) or not 1 <= decimate <= 1000:
        raise ConfigError(f"decimate: a whole number from 1 to 1000, got {decimate!r}")
    if period is not None and (isinstance(period, bool) or not isinstance(period, (int, float))
                               or not math.isfinite(period) or period <= 0):
        raise ConfigError(f"period: the exciting path's period in seconds, above 0, got {period!r}")


def _validation_log(path, joints, period) -> dict:
    """The validation log, refused where it is shorter than one period of the exciting path."""
    vlog = read_log(path, joints)
    if period is not None and vlog["t"][-1] - vlog["t"][0] < period * (1 - 1e-9):
        raise ConfigError(f"validate: the log {path} lasts {vlog['t'][-1] - vlog['t'][0]:g} s, shorter "
                          f"than one period of the exciting path ({period:g} s): it would not sample "
                          "what the fit did")
    return vlog


def _file_velocity_scale(cfg) -> float:
    from codegen.plant.friction import velocity_scale
    return velocity_scale(cfg.friction)


DERIVATIVES = {"q": ("qd", "qdd"), "q_m": ("qd_m", "qdd_m")}    # a position's velocity, acceleration
_INTERNAL = {"qd_m": "q_md", "qdd_m": "q_mdd"}


def _prepared(log: dict, cutoff: float | None, decimate: int, where) -> dict:
    """Every signal low-passed (filtfilt), q and q_m with their first two derivatives (the log's
    own where it has them, low-passed alike, else Savitzky-Golay), the ends dropped, decimated.
    ``cutoff`` None: a noise-free log, used as it is (its derivatives required)."""
    from scipy.signal import butter, filtfilt, savgol_filter
    t = log["t"]
    dt = float(np.mean(np.diff(t)))
    fs = 1.0 / dt
    if cutoff is None:
        for s, ds in DERIVATIVES.items():
            gone = [d for d in ds if s in log and d not in log]
            if gone:
                raise ConfigError(f"log {where}: without filtering (cutoff None) the log must give "
                                  f"{gone[0]}_<joint> (its derivatives are not taken from noise-free data)")
        out = {_INTERNAL.get(s, s): v for s, v in log.items() if s != "t"}
        return {s: v[::decimate] for s, v in out.items()}
    if cutoff >= 0.5 * fs:
        raise ConfigError(f"log {where}: the cut-off {cutoff:g} Hz is not below half its sample rate {fs:g} Hz")
    win = max(7, 2 * int(round(0.5 * fs / cutoff)) + 1)
    if t.size < 4 * win:
        raise ConfigError(f"log {where}: {t.size} rows, too few for a filter window of {win}")
    b, a = butter(4, cutoff / (0.5 * fs))
    low = {s: filtfilt(b, a, v, axis=0) for s, v in log.items() if s != "t"}
    out = {s: v for s, v in low.items() if s in ("q", "q_m", "tau", "u")}
    for s, (d1, d2) in DERIVATIVES.items():
        if s not in low:
            continue
        v1 = low[d1] if d1 in low else savgol_filter(low[s], win, 4, deriv=1, delta=dt, axis=0)
        v2 = (low[d2] if d2 in low else savgol_filter(low[d1], win, 4, deriv=1, delta=dt, axis=0) if d1 in low
              else savgol_filter(low[s], win, 4, deriv=2, delta=dt, axis=0))
        out[_INTERNAL.get(d1, d1)], out[_INTERNAL.get(d2, d2)] = v1, v2
    keep = slice(win, t.size - win, decimate)
    return {s: v[keep] for s, v in out.items()}


IDENTIFIABLE = 1e-6      # a column whose pivot is below this times the largest is not identified


def _identifiable(A: np.ndarray) -> np.ndarray:
    """The columns the rows determine (`codegen.spatial.base_parameters.identifiable_columns`:
    Gautier's numerical base parameters); the others are combinations of them or not excited."""
    from codegen.spatial.base_parameters import identifiable_columns
    return identifiable_columns(A, IDENTIFIABLE)


def _wls(A: np.ndarray, y: np.ndarray, rows_of: np.ndarray):
    """(p, se, residual rms, condition, row weights): weighted least squares, each group of rows (``rows_of``:
    a group index per row) weighted by 1 / its residual standard deviation of the ordinary fit;
    over the identifiable columns (`_identifiable`), the others NaN (standard error infinite)."""
    if A.shape[0] <= A.shape[1]:
        raise ConfigError(f"the logs give {A.shape[0]} rows (after decimation) for {A.shape[1]} parameters: too few "
                          "for a fit with standard errors (longer logs, or a smaller decimate)")
    keep = _identifiable(A)
    if keep.size == 0:
        raise ConfigError("the logs do not excite any parameter: record along an exciting path "
                          "(actcrc excite PLANT)")
    full = A.shape[1]
    A = A[:, keep]
    s = np.linalg.svd(A, compute_uv=False)
    cond = s[0] / max(s[-1], 1e-300)
    p0 = np.linalg.lstsq(A, y, rcond=None)[0]
    r0 = y - A @ p0
    sd = np.array([max(np.std(r0[rows_of == g]), 1e-300) for g in range(rows_of.max() + 1)])
    w = 1.0 / sd[rows_of]
    Aw, yw = A * w[:, None], y * w
    p = np.linalg.lstsq(Aw, yw, rcond=None)[0]
    rw = yw - Aw @ p
    dof = max(A.shape[0] - A.shape[1], 1)
    cov = (rw @ rw / dof) * np.linalg.inv(Aw.T @ Aw)
    pf, sef = np.full(full, np.nan), np.full(full, np.inf)
    pf[keep], sef[keep] = p, np.sqrt(np.diag(cov))
    return pf, sef, float(np.sqrt(np.mean((y - A @ p) ** 2))), float(cond), w


def _link_rows(d, x: dict, torque: str, vs: float):
    """(A, y, joint index per row, column names) of one log's link rows."""
    q, qd, qdd = x["q"], x["qd"], x["qdd"]
    M, J = q.shape
    W = np.array(d._W.map(M)(q.T, qd.T, qd.T, qdd.T)).reshape(J, M, -1).transpose(1, 0, 2)   # (M, J, P)
    cols = [i for i, n in enumerate(d.parameters) if n != "known"]
    y = x[torque] - (W[:, :, d.parameters.index("known")] if "known" in d.parameters else 0.0)
    fr = np.zeros((M, J, 2 * J))
    for j in range(J):
        fr[:, j, 2 * j] = np.tanh(qd[:, j] / vs)
        fr[:, j, 2 * j + 1] = qd[:, j]
    A = np.concatenate([W[:, :, cols], fr], axis=2).reshape(M * J, -1)
    names = [d.parameters[i] for i in cols] + [f"{k}__{c}" for c in d.coordinates
                                                for k in ("link_coulomb", "link_viscous")]
    return A, y.reshape(-1), np.tile(np.arange(J), M), names


def _links(out: Identified, d, data, torque, vs, consistent=False):
    parts = [_link_rows(d, x, torque, vs) for x in data]
    A = np.vstack([p[0] for p in parts])
    y = np.concatenate([p[1] for p in parts])
    g = np.concatenate([p[2] for p in parts])
    p, se, rms, cond, w = _wls(A, y, g)
    out.sides["links"] = {"rows": int(A.shape[0]), "condition": cond, "residual_rms": rms,
                          "joint_residual": [float(1.0 / w[g == j][0]) for j in range(int(g.max()) + 1)]}
    if consistent:
        from .consistent import solve
        p, rep = solve(A, y, w, parts[0][3], p, d.inertial)
        if d.inertial is not None:            # every link's parameters, recovered from the base ones
            out.full = dict(zip(d.inertial["full"], rep.pop("phi").tolist()))
            out.bodies, out.urdf = d.inertial["bodies"], d.inertial["urdf"]
        out.sides["links"]["consistent"] = rep
    for n, v, e in zip(parts[0][3], p, se):
        out.values[n], out.se[n] = float(v), float(e)


def _springs(out: Identified, joints, data):
    for j, c in enumerate(joints):
        dq = np.concatenate([x["q_m"][:, j] - x["q"][:, j] for x in data])[:, None]
        tau = np.concatenate([x["tau"][:, j] for x in data])
        p, se, rms, cond, _ = _wls(dq, tau, np.zeros(tau.size, int))
        out.values[f"k_{c}"], out.se[f"k_{c}"] = float(p[0]), float(se[0])
    out.sides["springs"] = {"rows": int(sum(x["q"].shape[0] for x in data))}


def _rotors(out: Identified, joints, data, vs):
    rms = []
    for j, c in enumerate(joints):
        qd = np.concatenate([x["q_md"][:, j] for x in data])
        qdd = np.concatenate([x["q_mdd"][:, j] for x in data])
        y = np.concatenate([x["u"][:, j] - x["tau"][:, j] for x in data])
        A = np.column_stack([qdd, np.tanh(qd / vs), qd])
        p, se, r, cond, _ = _wls(A, y, np.zeros(y.size, int))
        for n, v, e in zip((f"J_m_{c}", f"motor_coulomb__{c}", f"motor_viscous__{c}"), p, se):
            out.values[n], out.se[n] = float(v), float(e)
        rms.append(r)
    out.sides["rotors"] = {"rows": int(sum(x["q"].shape[0] for x in data)), "residual_rms": float(max(rms))}


def _validate(out: Identified, d, x: dict, torque: str, vs: float) -> dict:
    """The validation log's link torques predicted by the identified link side: rms error per
    joint, absolute and relative to the torque's rms."""
    A, y, g, names = _link_rows(d, x, torque, vs)
    pred = A @ np.nan_to_num(np.array([out.values[n] for n in names]))     # (not identified: absorbed)
    J = len(d.coordinates)
    err = (y - pred).reshape(-1, J)
    ref = y.reshape(-1, J)
    return {"rms": np.sqrt(np.mean(err ** 2, axis=0)).tolist(),
            "relative": (np.sqrt(np.mean(err ** 2, axis=0)) / np.maximum(np.sqrt(np.mean(ref ** 2, axis=0)), 1e-300)).tolist()}
