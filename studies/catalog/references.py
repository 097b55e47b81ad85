"""Issue 25's study: the elastic Panda through pick-and-place waypoints within Franka's
limits, with three references through the same waypoints and limits: this project's
snap-continuous spline, Ruckig's jerk-limited profile and a rest-to-rest quintic per segment
(as the ros2 joint_trajectory_controller interpolates points without velocities). Each is
given to the adaptive exact and approximated ACTCRC as a table (runtime.Trajectory), so the
compiled controllers are the same for all three. Beside them, TOPP-RA's time-optimal timing of
the snap-continuous path's geometry under the velocity and acceleration limits (its duration,
the bound no jerk-limited timing of that path reaches, and the jerk it would take)."""
from __future__ import annotations

import numpy as np

from codegen.plant.config import ConfigError

from runtime import limits, simulate
from runtime.paths.trajectory import Trajectory
from runtime.paths.waypoints import from_waypoints

from .base import Outcome, _fig_path, _save, title

QUINTIC_PEAKS = {1: 1.875, 2: 5.773502691896258, 3: 60.0}     # of 10 s^3 - 15 s^4 + 6 s^5 on [0, 1]


def quintic(W, lim, joints) -> Trajectory:
    """Rest-to-rest quintic segments (velocity and acceleration zero at every waypoint; the
    jerk jumps there), each as short as velocity, acceleration and jerk allow."""
    knots, coeffs = [0.0], []
    names = ("velocity", "acceleration", "jerk")
    for a, b in zip(W[:-1], W[1:]):
        d = b - a
        T = max(float(np.max((QUINTIC_PEAKS[k] * np.abs(d) / np.asarray(lim[names[k - 1]])) ** (1 / k)))
                for k in (1, 2, 3))
        c = np.zeros((10, W.shape[1]))
        c[0], c[3], c[4], c[5] = a, 10 * d / T ** 3, -15 * d / T ** 4, 6 * d / T ** 5
        coeffs.append(c)
        knots.append(knots[-1] + T)
    return Trajectory(knots, coeffs, joints)


def ruckig_path(W, lim, joints) -> Trajectory:
    """Ruckig's time-optimal jerk-limited profiles from waypoint to waypoint (at rest at each:
    the community version has no intermediate waypoints), phase-synchronized; the table holds
    each phase's cubic exactly (its jerk constant, its snap zero; the jerk's jumps are the
    profile's)."""
    try:
        from ruckig import InputParameter, Result, Ruckig, Synchronization
        from ruckig import Trajectory as RTrajectory
    except ImportError:
        raise ConfigError("the reference study needs the ruckig package (pip install ruckig)") from None
    J = W.shape[1]
    knots, coeffs, t0 = [0.0], [], 0.0
    for a, b in zip(W[:-1], W[1:]):
        inp = InputParameter(J)
        inp.current_position, inp.target_position = list(a), list(b)
        inp.current_velocity = inp.current_acceleration = [0.0] * J
        inp.target_velocity = inp.target_acceleration = [0.0] * J
        inp.max_velocity, inp.max_acceleration = list(lim["velocity"]), list(lim["acceleration"])
        inp.max_jerk = list(lim["jerk"])
        inp.synchronization = Synchronization.Phase
        tr = RTrajectory(J)
        if Ruckig(J).calculate(inp, tr) not in (Result.Working, Result.Finished):
            raise ConfigError("ruckig found no profile between two waypoints")
        prof = tr.profiles[0]
        breaks = sorted({0.0, tr.duration} | {float(np.cumsum(p.t)[i]) for p in prof for i in range(7)})
        breaks = [x for i, x in enumerate(breaks) if i == 0 or x - breaks[i - 1] > 1e-12]
        for ta, tb in zip(breaks[:-1], breaks[1:]):
            c = np.zeros((10, J))
            for j, p in enumerate(prof):
                start = np.concatenate([[0.0], np.cumsum(p.t)])
                k = min(int(np.searchsorted(start, 0.5 * (ta + tb), side="right")) - 1, 6)
                tau = ta - start[k]
                jk = p.j[k]
                c[:4, j] = [p.p[k] + p.v[k] * tau + p.a[k] * tau ** 2 / 2 + jk * tau ** 3 / 6,
                            p.v[k] + p.a[k] * tau + jk * tau ** 2 / 2, (p.a[k] + jk * tau) / 2, jk / 6]
            coeffs.append(c)
            knots.append(t0 + tb)
        t0 += tr.duration
    return Trajectory(knots, coeffs, joints)


def toppra_retimed(tr, lim, samples: int = 101) -> dict:
    """TOPP-RA (Pham and Pham 2018) along the geometric path of ``tr``: the time-optimal timing
    under the velocity and acceleration limits (TOPP-RA takes no jerk limit), on the path
    re-sampled at ``samples`` points uniform in joint-space arc length (a cubic spline through
    them; the rest ends make the path's own time a degenerate parameter). Returns its duration
    [s] and its peak |velocity|, |acceleration| and |jerk| over the limits (the jerk from
    differences of its acceleration on a 20001-point grid)."""
    try:
        import toppra
        import toppra.algorithm as algo
        import toppra.constraint as constraint
    except ImportError:
        raise ConfigError("the reference study needs the toppra package (pip install toppra)") from None
    dense = tr.evaluate(np.linspace(tr.knots[0], tr.knots[-1], 4001))[:, 0]
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))])
    u = np.linspace(0.0, arc[-1], samples)
    path = toppra.SplineInterpolator(u, np.column_stack([np.interp(u, arc, dense[:, j]) for j in range(dense.shape[1])]))
    vl, al, jl = (np.asarray(lim[k], float) for k in ("velocity", "acceleration", "jerk"))
    pc = [constraint.JointVelocityConstraint(np.column_stack([-vl, vl])),
          constraint.JointAccelerationConstraint(np.column_stack([-al, al]))]
    jt = algo.TOPPRA(pc, path, gridpoints=np.linspace(*path.path_interval, 1001),
                     parametrizer="ParametrizeConstAccel").compute_trajectory(0, 0)
    if jt is None:
        raise ConfigError("TOPP-RA found no timing along the path")
    ts = np.linspace(0.0, jt.duration, 20001)
    qd, qdd = jt(ts, 1), jt(ts, 2)
    q3 = np.diff(qdd, axis=0) / np.diff(ts)[:, None]
    return {"duration_s": float(jt.duration), "velocity": float((np.abs(qd).max(0) / vl).max()),
            "acceleration": float((np.abs(qdd).max(0) / al).max()), "jerk": float((np.abs(q3).max(0) / jl).max())}


def path_references(exp, out, T=None):
    """The three references for the adaptive exact and approximated ACTCRC: peak motor torque,
    peak torque rate, tracking error, spring deflection and duration, and the torques."""
    W = np.asarray(exp.options["waypoints"], float)
    lim = limits(exp.plant)
    joints = lim["joints"]
    refs = {"snap-continuous (this project)": from_waypoints(exp.plant, W, "through"),
            "Ruckig (jerk-limited)": ruckig_path(W, lim, joints),
            "quintic per segment (ros2-like)": quintic(W, lim, joints)}
    hold = float(exp.options.get("hold", 1.0))
    ours = refs["snap-continuous (this project)"].duration
    cases = dict(refs)                   # and the other two slowed to the same duration
    for name in list(refs)[1:]:
        cases[f"{name.split(' (')[0]}, slowed to {ours:.2f} s"] = refs[name].scaled(ours / refs[name].duration)
    runs, v, rows = {}, {}, []
    for name, tr in cases.items():
        tr.check(lim, name)
        for alg in exp.options.get("algorithms", ("exact", "approximated")):
            TT = T or round(tr.duration + hold, 3)
            runs[(name, alg)] = r = simulate(exp.plant, alg, True, T=TT, h=1e-3, reference=tr)
            key = f"{name.split()[0].lower().rstrip(',')}{'_slowed' if 'slowed' in name else ''}_{alg}"
            v[key] = _measures(r, tr)
            rows.append((f"{name}, {alg}: duration [s] / peak |u| [Nm] / peak |du/dt| [Nm/s] / "
                         "max |e| [rad] / RMS e [rad] / peak spring deflection [rad]",
                         " / ".join(f"{v[key][k]:{f}}" for k, f in (("duration_s", ".3f"), ("peak_u", ".1f"),
                                    ("peak_du", ".3g"), ("max_e", ".2e"), ("rms_e", ".2e"), ("peak_deflection", ".2e")))))
    v["toppra"] = tp = toppra_retimed(refs["snap-continuous (this project)"], lim)
    rows.append(("TOPP-RA, time-optimal along the snap-continuous path's geometry (velocity and acceleration "
                 "limits only): duration [s] / peak velocity, acceleration, jerk over Franka's limits",
                 f"{tp['duration_s']:.3f} / {tp['velocity']:.3f}, {tp['acceleration']:.3f}, {tp['jerk']:.1f}"))
    ours, rk, rks = v["snap-continuous_exact"], v["ruckig_exact"], v["ruckig_slowed_exact"]
    st = (f"Through the same waypoints within Franka's limits, the snap-continuous path takes "
          f"{ours['duration_s']:.2f} s, Ruckig's {rk['duration_s']:.2f} s and the quintics "
          f"{v['quintic_exact']['duration_s']:.2f} s. With the exact ACTCRC the peak torque rate is "
          f"{ours['peak_du']:.3g} Nm/s on the snap-continuous path against {rk['peak_du']:.3g} Nm/s on "
          f"Ruckig's and {v['quintic_exact']['peak_du']:.3g} Nm/s on the quintics' (Franka's limit: "
          f"1000 Nm/s); slowed to the same duration, Ruckig's still needs {rks['peak_du']:.3g} Nm/s and the "
          f"quintics' {v['quintic_slowed_exact']['peak_du']:.3g} Nm/s: a jump in jerk is a step in the motor "
          "reference's acceleration. TOPP-RA, time-optimal along the same geometric path under the velocity "
          f"and acceleration limits alone, takes {tp['duration_s']:.2f} s, its jerk {tp['jerk']:.0f} times "
          "Franka's limit (TOPP-RA takes none): the snap-continuous path's extra time is what the jerk and "
          "snap limits cost.")
    return Outcome(exp, v, rows, "measured", st, _draw(exp, runs, refs, _fig_path(out, exp)))


def _measures(r, tr) -> dict:
    """Duration, peak |u|, peak |du/dt| (held input's increments over h), the link error's
    largest and RMS value, and the largest spring deflection |q_m - q_l| of a run."""
    links = [r.state_names.index(c) for c in r.meta["links"]]
    e = np.abs(r.q_d - r.x[:, links])
    defl = max(float(np.abs(r.x[:, r.state_names.index(m)] - r.x[:, r.state_names.index(l)]).max())
               for l, m in r.meta["transmissions"])
    return {"duration_s": tr.duration, "peak_u": float(np.abs(r.u).max()),
            "peak_du": float(np.abs(np.diff(r.u, axis=0)).max() / r.h), "max_e": float(e.max()),
            "rms_e": float(np.sqrt(np.mean(e ** 2))), "peak_deflection": defl}


def _draw(exp, runs, refs, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(2, len(refs), figsize=(8, 6.5), sharey="row", squeeze=False)
    for col, name in enumerate(refs):
        r = runs[(name, "exact")]
        for i, u in enumerate(r.input_names):
            ax[0, col].plot(r.t, r.u[:, i], lw=0.8, label=u.replace("u_panda_", ""))
        rate = np.abs(np.diff(r.u, axis=0)).max(axis=1) / r.h
        ax[1, col].semilogy(r.t[1:], np.maximum(rate, 1e-3), lw=0.6, color="k")
        ax[1, col].axhline(1000.0, color="r", ls=":", lw=0.8, label="Franka's limit 1000 Nm/s")
        ax[0, col].set_title(f"{name},\n{refs[name].duration:.2f} s", fontsize=9)
        ax[1, col].set_xlabel("t [s]")
        for a in ax[:, col]:
            a.grid(True, alpha=0.3)
    ax[0, 0].set_ylabel("motor torque u [Nm] (exact ACTCRC)")
    ax[1, 0].set_ylabel("max over joints |du/dt| [Nm/s]")
    ax[0, -1].legend(fontsize=9, loc="upper right", ncol=1)
    ax[1, -1].legend(fontsize=9, loc="upper right")
    title(fig, exp)
    fig.tight_layout()
    return _save(fig, path)
