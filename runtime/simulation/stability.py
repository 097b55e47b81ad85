"""Is a fixed step h stable for the closed loop? An estimate for a warning, never a refusal.

The compiled step of the run's mode maps (x_n, z_n) to (x_n+1, z_n+1): plant, estimates
and integrated references by one RK4 step with the controller's input held (its memory z
updated). Its Jacobian, by central differences after the first step, has spectral radius
rho(h); the growth rate of the linearized loop is sigma(h) = log(rho(h)) / h [1/s]. A step
that is too large shows as a growth rate well beyond the one the same loop has at h / 10
(where the discretization is accurate): sigma(h) > 2 sigma(h / 10) + 20 / s (an e-fold in
50 ms or less, the divergence within a fraction of a second that users meet). A loop that
grows at every step size (an unstable linearization at the start) is not the step's fault
and is not reported. The largest safe step is found by bisection on the same criterion.
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

MARGIN = 20.0        # [1/s] growth beyond the accurate step's that counts as the step's fault


def spectral_radius(lib, step: str, theta, x0, h: float, euler=None, t0: float = 0.0) -> float:
    """rho of d(x, z)_{n+1} / d(x, z)_n of the compiled step ``step`` at the state after its
    first step from x0 (memory zero) with step h [s]. ``euler = (dyn, own, ab2)``: the deployed
    loop, whose controller advances its own states (indices ``own`` of x) by an Euler step of
    the function ``dyn`` (t, x, u, theta) -> xdot, the plant by the step's RK4 with u held."""
    return _eig(lib, step, np.asarray(theta, float).tobytes(), np.asarray(x0, float).tobytes(),
                float(h), euler, float(t0))[0]


def growing_direction(lib, step: str, theta, x0, h: float, euler=None, t0: float = 0.0):
    """(rho, v): the spectral radius and the unit eigenvector (over x, then z) that has it."""
    return _eig(lib, step, np.asarray(theta, float).tobytes(), np.asarray(x0, float).tobytes(),
                float(h), euler, float(t0))


def _next(lib, step, X, Z, th, t, h, euler, first=False):
    """(x, z) one step on from every column of X, Z at time t (the step's map, or the
    deployed one: its own states by Euler or, ``euler[2]``, by Adams-Bashforth 2 from the
    last rates, carried as rows of z past the memory; ``first``: no last rates yet)."""
    m = X.shape[1]
    nzm = _function(lib, step).size1_in(2)
    out = lib.mapped(step, m)(t, X, Z[:nzm] if nzm else np.zeros((0, m)), th, h)
    Xn, Zn = np.array(out[0]), np.array(out[3]).reshape(nzm, m)
    if euler is not None:
        dyn, own, ab2 = euler
        own = list(own)
        rate = np.array(lib.mapped(dyn, m)(t, X, np.array(out[1]), th))
        name = step[0] if isinstance(step, tuple) else step
        rows = next((v["substeps"][name].get("rows") for v in lib.meta["variants"].values()
                     if name in v.get("substeps", {})), None)
        if rows:                        # the friction estimates' rates: the controller's (y)
            xo, yo, n = rows
            rate[xo:xo + n] = np.array(out[2])[yo:yo + n]
        rate = rate[own]
        Xn[own] = X[own] + h * (rate if first or not ab2 else 1.5 * rate - 0.5 * Z[nzm:])
        if ab2:
            Zn = np.vstack([Zn, rate])
    return Xn, Zn


def _function(lib, step):
    """The compiled step ``step``, or ``(step, m)``: it with the plant in m substeps."""
    return lib.substepped(*step) if isinstance(step, tuple) else lib.function(step)


@lru_cache(maxsize=512)
def _eig(lib, step, theta, x0, h, euler, t0):
    th, x0 = np.frombuffer(theta), np.frombuffer(x0)
    f = _function(lib, step)
    nx, nz = x0.size, f.size1_in(2)
    X1, Z1 = _next(lib, step, x0[:, None], np.zeros((nz, 1)), th, t0, h, euler, first=True)
    v = np.r_[X1.ravel(), Z1.ravel()]
    if not np.all(np.isfinite(v)):
        return math.inf, None
    n = v.size
    d = 1e-6 * np.maximum(1.0, np.abs(v))
    V = np.tile(v[:, None], (1, 2 * n))               # columns: v + d_j e_j, then v - d_j e_j
    V[np.arange(n), np.arange(n)] += d
    V[np.arange(n), n + np.arange(n)] -= d
    with np.errstate(invalid="ignore", over="ignore"):      # a non-finite column: inf below
        Xn, Zn = _next(lib, step, V[:nx], V[nx:], th, t0 + h, h, euler)
    F = np.vstack([Xn, Zn]) if Zn.shape[0] else Xn
    with np.errstate(invalid="ignore", over="ignore"):
        J = (F[:, :n] - F[:, n:]) / (2 * d)
    if not np.all(np.isfinite(J)):
        return math.inf, None
    w, W = np.linalg.eig(J)
    k = int(np.argmax(np.abs(w)))
    vec = np.abs(W[:, k])
    return float(np.abs(w[k])), vec / max(np.linalg.norm(vec), 1e-300)


def growth_rate(lib, step, theta, x0, h, euler=None, t0=0.0) -> float:
    """sigma(h) = log(rho(h)) / h [1/s] of the linearized sampled (or deployed) loop."""
    r = spectral_radius(lib, step, theta, x0, h, euler, t0)
    return math.inf if not math.isfinite(r) else math.log(max(r, 1e-300)) / h


FINEST = 1000          # the finest reference step h / FINEST of `step_too_large`


def step_too_large(lib, step, theta, x0, h, euler=None, t0=0.0) -> bool:
    """Whether h makes the linearized loop grow much faster than it does at a finer step: h / 10,
    or, where that grows at least half as fast as h (a gain so large that h / 10 is too coarse as
    well: the Panda's kappa a thousandfold), h / 100, then h / 1000."""
    s = growth_rate(lib, step, theta, x0, h, euler, t0)
    if s <= 1e-6:
        return False
    k, ref = 10, growth_rate(lib, step, theta, x0, h / 10, euler, t0)
    while ref > 0.5 * s and k < FINEST:          # h / 10 grows at least half as fast as h: too coarse too
        k *= 10
        ref = min(ref, growth_rate(lib, step, theta, x0, h / k, euler, t0))
    return s > 2 * max(ref, 0.0) + MARGIN


def largest_safe_step(lib, step, theta, x0, h, euler=None, t0=0.0) -> float:
    """The largest h' <= h [s] (to 5 %) that `step_too_large` does not flag."""
    lo, hi = 0.0, h
    while hi - lo > 0.05 * hi:
        mid = 0.5 * (lo + hi) if lo > 0 else hi / 4
        if step_too_large(lib, step, theta, x0, mid, euler, t0):
            hi = mid
        else:
            lo = mid
    return lo


def step_map(s, mode: str, update: str | None = None, substeps: int | None = None):
    """(step, euler) of a prepared run's fixed-step mode: the step function's name (with the
    plant in m = ``substeps`` > 1 substeps: (name, m)); the deployed loop is the sampled step
    with the controller's own states (x outside q, qd) advanced by Euler or, ``update`` "ab2",
    by Adams-Bashforth 2; euler = (dyn, own indices, ab2)."""
    from codegen.derive.names import MODES, step_name
    step = step_name(s.name, "sampled" if MODES[mode].deployed else mode)
    step = (step, int(substeps)) if substeps and substeps > 1 else step
    if not MODES[mode].deployed:
        return step, None
    x = s.signature.x
    own = tuple(i for b in x.blocks.values() if b.name not in ("q", "qd")
                for i in range(b.offset, b.offset + b.size))
    return step, (f"dyn_{s.name}", own, update == "ab2") if own else None


def diagnose(s, x0, h: float, mode: str, T: float | None = None, update: str | None = None,
             substeps: int | None = None):
    """None if h passes `step_too_large` in ``mode`` at the start (x0) and, with ``T``,
    at `path_states` along the desired path; else a sentence: where, what grows (the
    state directions of the growing eigenvector), the gains whose lowering restores the loop
    at every point (each with its largest safe value) and the largest safe step. ``update``:
    the deployed controller's update of its own states, ``substeps`` the plant's (see `step_map`)."""
    step, euler = step_map(s, mode, update, substeps)
    points = [(0.0, np.asarray(x0, float))] + (path_states(s, x0, T) if T else [])

    def flagged(theta, hh=h):
        return [(t, x) for t, x in points if step_too_large(s.lib, step, theta, x, hh, euler, t)]
    hits = flagged(s.theta)
    if not hits:
        return None
    t0, x = hits[0]
    _, v = growing_direction(s.lib, step, s.theta, x, h, euler, t0)
    grows = _what_grows(s, v, euler) if v is not None else "the whole state"
    fixes = _fixes(s, flagged)
    h_safe = _largest(lambda hh: not flagged(s.theta, hh), h, lowest=1e-3) or 0.0
    gain = (f"lowering {fixes[0][1]} restores it"
            + (f" (or {', '.join(f for _, f in fixes[1:3])})" if len(fixes) > 1 else "")
            if fixes else "no gain or group of gains lowered up to a thousandfold restores it")
    where = "at its start" if t0 == 0.0 else f"on the desired path at t = {t0:.3g} s"
    return (f"{s.spec.plant} {s.name} ({mode}): the step h = {h:g} s is likely too large for this closed "
            f"loop with these gains (linearized {where}, one step of h makes it grow where steps "
            f"of h/10 do not); what grows: {grows}; {gain}; with these gains the largest safe step "
            f"is about {h_safe:.2g} s")


GAIN_GROUPS = ("Gamma", "kappa", "Lambda")


def _fixes(s, flagged) -> list:
    """(ratio new / old, text) of the lowered gains that restore the loop, the smallest change
    first: each gain alone to its largest safe value within tenfold; else each alone by a
    factor up to a thousand; else each group (every Gamma, kappa or Lambda entry at once) by
    the smallest of 10, 100, 1000 that restores it."""
    th = s.signature.theta
    blocks = [(name, th.blocks.get(name)) for name in GAIN_GROUPS]
    entries = [(name, i, entry, b.offset + i) for name, b in blocks if b is not None
               for i, entry in enumerate(b.names)]
    for lowest in (0.1, 1e-3):
        fixes = []
        for name, _, entry, k in entries:
            g = float(s.theta[k])
            safe = _largest(lambda val: not flagged(_with(s.theta, k, val)), g, lowest=lowest)
            if safe is not None:
                by = "" if g / safe < 10 else f", {g / safe:.3g} times lower"
                fixes.append((safe / g, f"{name}[{entry}] from {g:.4g} to {safe:.3g} (its largest safe value{by})"))
        if fixes:
            return sorted(fixes, reverse=True)
    for factor in (10.0, 100.0, 1000.0):
        fixes = []
        for name, b in blocks:
            if b is None or not b.size:
                continue
            t = np.array(s.theta, float)
            t[b.slice] /= factor
            if not flagged(t):
                fixes.append((1 / factor, f"every {name} entry {factor:g} times lower ({name}[{b.names[0]}] "
                                          f"from {s.theta[b.offset]:.4g} to {t[b.offset]:.3g}, ...)"))
        if fixes:
            return fixes
    return []


def _with(theta, k, v):
    t = np.array(theta, float)
    t[k] = v
    return t


def _largest(ok, g: float, lowest: float = 0.1):
    """The largest v in [lowest g, g] (to 5 %, by bisection in log space) with ok(v), given
    that ok(g) fails; None if ok(lowest g) fails too."""
    if g <= 0 or not ok(lowest * g):
        return None
    lo, hi = lowest * g, g
    while hi / lo > 1.05:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def _what_grows(s, v, euler=None) -> str:
    """The growing eigenvector's large components (>= 30 % of its largest), named by block
    (past x and the memory z: the last rates of an Adams-Bashforth update)."""
    x, nx, nz = s.signature.x, s.signature.x.size, s.signature.z.size
    big = np.flatnonzero(v >= 0.3 * v.max())
    parts = {}
    for i in big:
        if i >= nx + nz and euler is not None:
            parts.setdefault("the last rates", []).append(x.names[euler[1][i - nx - nz]])
            continue
        if i >= nx:
            parts.setdefault("the algorithm's memory", []).append(f"z[{i - nx}]")
            continue
        b = next(b for b in x.blocks.values() if b.offset <= i < b.offset + b.size)
        label = {"q": "positions", "qd": "velocities", "p_hat": "the estimates",
                 "q_lr": "the integrated references"}.get(b.name, b.name)
        parts.setdefault(label, []).append(b.names[i - b.offset])
    meta = s.lib.meta
    springs = [m for _, m in meta["transmissions"]]
    out = []
    for label, names in parts.items():
        if label in ("positions", "velocities"):
            motors = [n for n in names if n.removesuffix("_dot") in springs]
            label = f"a spring mode ({label})" if motors else f"the link {label}"
        out.append(f"{label} ({', '.join(names[:4])}{', ...' if len(names) > 4 else ''})")
    return "; ".join(out)


def path_states(s, x0, T: float, k: int = 4) -> list:
    """States on the desired path at t = T/k, 2T/k, ..., T (frozen-time linearization points):
    links at q_ld, qd_ld; motors where the law puts them (q_mr, qd_mr, by two evaluations);
    estimates and the rest as in x0; q_lr at q_ld. Returns [(t, x)]."""
    sig, meta = s.signature, s.lib.meta
    ctrl = s.lib.function(f"ctrl_{s.name}")
    des = s.lib.function("desired")
    coords, links = meta["coordinates"], meta["links"]
    q, qd = sig.x["q"], sig.x["qd"]
    li = [coords.index(c) for c in links]
    motors = [coords.index(m) for _, m in meta["transmissions"]]
    out = []
    for j in range(1, k + 1):
        t = T * j / k
        d = des(t, [s.params[p] for p in meta["parameters"]], s.traj_input())
        qld, qdld = np.array(d[0]).ravel(), np.array(d[1]).ravel()
        x = np.array(x0, float)
        x[[q.offset + i for i in li]] = qld
        x[[qd.offset + i for i in li]] = qdld
        x[[q.offset + i for i in motors]] = qld[[links.index(l) for l, _ in meta["transmissions"]]]
        if "q_lr" in sig.x:
            x[sig.x["q_lr"].offset:sig.x["q_lr"].offset + sig.x["q_lr"].size] = qld
        for _ in range(2 if motors else 0):
            y = np.array(ctrl(t, x, np.zeros(sig.z.size), s.theta, 1e-3)[1]).ravel()
            x[[q.offset + i for i in motors]] = sig.y.get(y, "q_mr")
            x[[qd.offset + i for i in motors]] = sig.y.get(y, "qd_mr")
        if np.all(np.isfinite(x)):
            out.append((t, x))
    return out
