"""Chapter 4, 4.7 to 4.10: the exact against the approximated algorithm over step sizes, and
the same under the thesis's variable-step integrator at a sweep of tolerances."""
from __future__ import annotations


import numpy as np

from codegen.errors import SimulationError

from runtime import Run, simulate

from .base import Outcome, _fig_path, _save, _verdict, figure_legend, steady, title


def exact_vs_approximated(exp, out, T=None):
    """Residual error of each algorithm per link against h; orders; ratios."""
    T = T or exp.T
    hs = list(exp.steps)
    links = None
    v = {"h": hs}
    rows = []
    algs = (("exact", "exact", "sampled", None), ("approximated", "approximated", "sampled", None),
            ("continuous", "exact", "continuous", None), ("deployed exact", "exact", "deployed", None),
            ("deployed approximated", "approximated", "deployed", None),
            ("deployed exact ab2", "exact", "deployed", "ab2"),
            ("deployed approximated ab2", "approximated", "deployed", "ab2"))
    for adaptive in (False, True):
        key = "adaptive" if adaptive else "fixed"
        res = {name: [] for name, *_ in algs}
        # max |q_l deployed - q_l sampled| over the run: the Euler, then the Adams-Bashforth update
        gap = {"exact": [], "approximated": [], "exact ab2": [], "approximated ab2": []}
        for h in hs:
            runs_h = {}
            for name, alg, mode, update in algs:
                r = runs_h[name] = simulate(exp.plant, alg, adaptive, T=T, h=h, mode=mode, update=update)
                links = r.meta["links"]
                res[name].append(steady(r, per_link=True))
            for alg in gap:
                a, b = runs_h[alg.removesuffix(" ab2")], runs_h[f"deployed {alg}"]
                gap[alg].append(np.abs(a.link_error - b.link_error).max(axis=0))
        lh = np.log(hs)
        d = {}
        for name in res:
            E = np.array(res[name])                       # (len(hs), n_links)
            d[name] = E.tolist()
            d[f"order_{name}"] = [float(np.polyfit(lh, np.log(E[:, j]), 1)[0]) for j in range(E.shape[1])]
        ap, ex, co = (np.array(res[n]) for n in ("approximated", "exact", "continuous"))
        d["ratio"] = (ap / ex).tolist()
        d["ratio_to_continuous"] = (ap / co).tolist()
        for alg, G in gap.items():
            G = np.array(G)
            d[f"deployed_gap_{alg}"] = G.tolist()
            d[f"order_deployed_gap_{alg}"] = [            # None: round-off, no order to fit
                float(np.polyfit(lh, np.log(G[:, j]), 1)[0]) if G[:, j].min() > 1e-12 else None
                for j in range(G.shape[1])]
            dep = np.array(res[f"deployed {alg}"])
            rule = ("Adams-Bashforth 2" if alg.endswith("ab2") else "Euler") + " update"
            alg_name = alg.removesuffix(" ab2")
            for i, h in enumerate(hs):
                rows.append((f"{key}, {alg_name}, {rule}, h = {h * 1e3:g} ms: max |q_l deployed - q_l sampled| "
                             "over the run, per link; steady error deployed",
                             " / ".join(f"{x:.2e}" for x in G[i]) + "; " +
                             " / ".join(f"{x:.2e}" for x in dep[i])))
            rows.append((f"{key}, {alg_name}, {rule}: order in h of the deployed - sampled difference",
                         " / ".join("round-off" if x is None else f"{x:.2f}"
                                    for x in d[f"order_deployed_gap_{alg}"])))
        v[key] = d
        for i, h in enumerate(hs):
            for j, c in enumerate(links):
                rows.append((f"{key}, {c}, h = {h * 1e3:g} ms: exact / approximated / exact continuous",
                             f"{ex[i, j]:.2e} / {ap[i, j]:.2e} / {co[i, j]:.2e}"))
        for j, c in enumerate(links):
            rows.append((f"{key}, {c}: order in h, exact / approximated / continuous",
                         " / ".join(f"{d['order_' + n][j]:.2f}" for n in ("exact", "approximated", "continuous"))))
            rows.append((f"{key}, {c}: approximated / exact at each h",
                         ", ".join(f"{x:.2f}" for x in (ap / ex)[:, j])))
    v["links"] = links
    f = v["fixed"]
    st = _orders_statement(v, hs, links)
    agrees = bool(np.all(np.array(f["ratio"]) > 3))
    return Outcome(exp, v, rows, _verdict(agrees, True), st, _draw_orders(exp, v, hs, links, _fig_path(out, exp)))


def _orders_statement(v, hs, links) -> str:
    """The measured sentence of 4.7-4.10 (orders in h, ratios, the deployed gap)."""
    f = v["fixed"]
    i1 = hs.index(1e-3) if 1e-3 in hs else 0
    rat = np.array(f["ratio"])[i1]
    return (f"Under the held input both sampled algorithms leave a residual error of order "
          f"{np.mean(f['order_exact']):.1f} in h (exact) and {np.mean(f['order_approximated']):.1f} "
          f"(approximated). At 1 ms the ratio approximated / exact is "
          + ", ".join(f"{r:.2f} for {c}" for r, c in zip(rat, links)) +
          ": not the thesis's 5; the zero-order hold dominates the exact algorithm's error as much as "
          "the differences do the approximated one's. The exact law evaluated in every stage (as "
          "under the thesis's variable-step integrator) leaves only integration error, of order "
          f"{np.mean(f['order_continuous']):.1f} in h (non-adaptive); against it the sampled "
          f"approximated error is {np.array(f['ratio_to_continuous'])[i1].min():.1e} times larger or more. "
          "In the adaptive runs the continuous error no longer falls with h: the estimates are still "
          "converging at T. The deployed controller (its own states advanced by Euler at the "
          "samples, as exported to C) moves the links exactly as the sampled mode does in the "
          f"non-adaptive runs (at most {np.max(f['deployed_gap_exact']):.0e} apart: the integrated "
          "link references q_lr cancel from u, since q_mr - q_er does not contain q_er), and by "
          f"an amount of order {np.mean(v['adaptive']['order_deployed_gap_exact']):.2f} in h in the "
          "adaptive ones, where the Euler step of p_hat is what differs; with the second-order "
          "(Adams-Bashforth 2) update of its own states the adaptive gap is of order "
          f"{_mean_order(v['adaptive']['order_deployed_gap_exact ab2'])} in h and at 1 ms "
          f"{np.max(v['adaptive']['deployed_gap_exact ab2'][i1]):.1e} against Euler's "
          f"{np.max(v['adaptive']['deployed_gap_exact'][i1]):.1e}.")


def _mean_order(orders) -> str:
    o = [x for x in orders if x is not None]
    return f"{np.mean(o):.2f}" if o else "none (round-off)"


def _draw_orders(exp, v, hs, links, path):
    """The figure of 4.7-4.10: steady error against h, per algorithm, mode and link."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, grid = plt.subplots(2, 2, figsize=(8, 7.5), layout="constrained", height_ratios=(1.3, 1))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    ax = grid[0]
    for a, key, room in zip(ax, ("fixed", "adaptive"), grid[1]):
        for i, (name, mk) in enumerate((("exact", "o-"), ("approximated", "s--"), ("continuous", "^:"),
                                        ("deployed exact", "x-."), ("deployed approximated", "+-."))):
            E = np.array(v[key][name])
            for j, c in enumerate(links):
                a.loglog(hs, E[:, j], mk, color=colors[2 * i + j],
                         label=f"{name}, {c} (order {v[key]['order_' + name][j]:.2f})")
        a.set(xlabel="h [s]", ylabel="max |e|, last 10 s [m] or [rad]",
              title=f"{exp.id}: {'non-adaptive' if key == 'fixed' else 'adaptive'}")
        a.set_xticks(hs, [f"{h:.2g}" for h in hs])          # the steps run, not log-axis minor labels
        a.minorticks_off()
        a.grid(True, which="both", alpha=0.3)
        room.axis("off")                          # the legend's own room under its panel
        room.legend(*a.get_legend_handles_labels(), fontsize=9, ncol=1, loc="upper center")
    return _save(fig, path)


def _variable_run(exp, alg, adaptive, rtol, T, differences=None):
    """(run or None, time it stopped at or None, why it stopped or None) of one variable-step run."""
    try:
        return simulate(exp.plant, alg, adaptive, T=T, mode="variable", rtol=rtol,
                        differences=differences), None, None
    except SimulationError as e:
        why = "step size collapsed" if "step size fell" in str(e) else "diverged"
        return None, float(e.result.t[-1]) if len(e.result.t) else 0.0, why


def _late_steps(r: Run, last=10.0):
    """The accepted step sizes of the run's last ``last`` seconds."""
    ends = np.cumsum(r.steps)
    return r.steps[ends >= ends[-1] - last]


# the variable-step runs of 4.7-4.10-variable: label -> (algorithm, differences)
VARIABLE_ALGS = {"exact": ("exact", None), "approximated": ("approximated", "held"),
                 "approximated_stage": ("approximated", "stage")}


_VLABEL = {"exact": "exact", "approximated": "approximated, held differences",
           "approximated_stage": "approximated, per-stage differences"}


def _tolerance_runs(exp, T, tols):
    """v[kind][label]: steady errors, stops and steps of every variable-step run."""
    v = {"rtol": tols, "links": None}
    for adaptive in (False, True):
        d = {}
        for label, (alg, dif) in VARIABLE_ALGS.items():
            dd = {k: [] for k in ("steady", "stopped_at", "stop_reason", "median_step", "min_step",
                                  "accepted")}
            for rtol in tols:
                r, stopped, why = _variable_run(exp, alg, adaptive, rtol, T, dif)
                dd["stopped_at"].append(stopped)
                dd["stop_reason"].append(why)
                if r is None:
                    for k in ("steady", "median_step", "min_step", "accepted"):
                        dd[k].append(None)
                    continue
                v["links"] = r.meta["links"]
                late = _late_steps(r)
                dd["steady"].append(steady(r, per_link=True).tolist())
                dd["median_step"].append(float(np.median(late)))
                dd["min_step"].append(float(late.min()))
                dd["accepted"].append(r.stats["accepted"])
            d[label] = dd
        ex = d["exact"]["steady"]
        for label in ("approximated", "approximated_stage"):
            d["ratio" + label[len("approximated"):]] = [
                None if a is None or e is None else (np.array(a) / np.array(e)).tolist()
                for a, e in zip(d[label]["steady"], ex)]
        v["adaptive" if adaptive else "fixed"] = d
    return v


def _tolerance_rows(v, tols):
    rows = []
    for key in ("fixed", "adaptive"):
        d = v[key]
        for i, rtol in enumerate(tols):
            for label in VARIABLE_ALGS:
                dd = d[label]
                cell = (f"stopped at t = {dd['stopped_at'][i]:.3g} s ({dd['stop_reason'][i]})"
                        if dd["steady"][i] is None else
                        " / ".join(f"{x:.2e}" for x in dd["steady"][i])
                        + f" (median step {dd['median_step'][i] * 1e3:.3g} ms)")
                rows.append((f"{key}, rtol = {rtol:g}: max |e| last 10 s per link, {_VLABEL[label]}", cell))
            for rk, label in (("ratio", "held"), ("ratio_stage", "per-stage")):
                if d[rk][i] is not None:
                    rows.append((f"{key}, rtol = {rtol:g}: approximated ({label}) / exact per link",
                                 " / ".join(f"{x:.2f}" for x in d[rk][i])))
    return rows


def _tolerance_statement(v, tols):
    f = v["fixed"]
    kinds = (("fixed", "non-adaptive"), ("adaptive", "adaptive"))
    st = ("Under the Dormand-Prince 5(4) integrator the exact algorithm's steady error follows the "
          "tolerance: " + ", ".join(f"{max(e):.1e} at {t:g}" for e, t in zip(f["exact"]["steady"], tols)
                                    if e is not None) + " (non-adaptive, worst link). ")
    ad_floor = min(max(e) for e in v["adaptive"]["exact"]["steady"] if e is not None)
    st += (f"In the adaptive runs it stops falling at {ad_floor:.1e}: the estimates are still "
           "converging at T. The approximated algorithm runs in two semantics: its differences "
           "formed at accepted steps and held through the next (a sampled memory block, the "
           "default) or formed anew in every stage, dividing by the stage's time since the last "
           "accepted step. ")
    for rk, name in (("ratio", "held"), ("ratio_stage", "per-stage")):
        ran = [(k, i) for k, _ in kinds for i in range(len(tols)) if v[k][rk][i] is not None]
        five = [(k, tols[i]) for k, i in ran if any(3 <= x <= 8 for x in v[k][rk][i])]
        st += (f"{name.capitalize()}: the ratios approximated / exact where both ran: " + ("; ".join(
            f"{'non-adaptive' if k == 'fixed' else 'adaptive'} {tols[i]:g}: "
            + "/".join(f"{x:.2g}" for x in v[k][rk][i]) for k, i in ran) or "none") + ". ")
        st += (("A ratio between 3 and 8 (the thesis's about 5) appears at "
                + ", ".join(f"rtol {t:g} ({'non-adaptive' if k == 'fixed' else 'adaptive'})" for k, t in five)
                + ". ") if five else "No ratio near 5 appears. ")
        label = "approximated" if rk == "ratio" else "approximated_stage"
        stops = [(kind, tols[i], v[k][label]["stop_reason"][i]) for k, kind in kinds
                 for i in range(len(tols)) if v[k][label]["steady"][i] is None]
        if stops:
            st += "It stopped at " + ", ".join(f"rtol {t:g} {kind} ({why})" for kind, t, why in stops) + ". "
    st += ("Per stage, the stages see a jump of order dt_prev / (c_i dt) that does not shrink with "
           "dt, so the error estimate cannot meet a tight tolerance and the step collapses. Held, "
           "the right-hand side is smooth inside a step and any tolerance can be met, but the "
           "differences act as a sampled loop over the accepted step: where the integrator takes "
           "steps beyond that loop's stability (loose tolerances), the run diverges; max_step "
           "bounds them.")
    return st


def tolerance_sweep(exp, out, T=None):
    """Steady errors of both algorithms (the approximated in both semantics of its differences)
    against the variable-step integrator's tolerance."""
    T = T or exp.T
    tols = list(exp.steps)
    v = _tolerance_runs(exp, T, tols)
    links = v["links"]
    rows = _tolerance_rows(v, tols)
    st = _tolerance_statement(v, tols)
    five = [(k, rk) for k in ("fixed", "adaptive") for rk in ("ratio", "ratio_stage")
            for r in v[k][rk] if r is not None and any(3 <= x <= 8 for x in r)]
    exact_tracks_tol = all(max(e) < 10 * t for e, t in zip(v["fixed"]["exact"]["steady"], tols)
                           if e is not None)

    def draw(path):
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(2, 2, figsize=(8, 9.5), layout="constrained")
        colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        marks = {"exact": "o-", "approximated": "s--", "approximated_stage": "^-."}
        for c, key in enumerate(("fixed", "adaptive")):
            a, b = ax[0, c], ax[1, c]
            for i, label in enumerate(VARIABLE_ALGS):
                dd, mk = v[key][label], marks[label]
                okk = [k for k in range(len(tols)) if dd["steady"][k] is not None]
                for j, lk in enumerate(links):
                    a.loglog([tols[k] for k in okk], [dd["steady"][k][j] for k in okk], mk,
                             color=colors[(2 * i + j) % len(colors)], label=f"{_VLABEL[label]}, {lk}")
                b.loglog([tols[k] for k in okk], [dd["median_step"][k] for k in okk], mk,
                         color=colors[2 * i], label=f"{_VLABEL[label]}, median")
                b.loglog([tols[k] for k in okk], [dd["min_step"][k] for k in okk], mk, alpha=0.4,
                         color=colors[2 * i], label=f"{_VLABEL[label]}, smallest")
                for k in range(len(tols)):
                    if dd["steady"][k] is None:
                        a.axvline(tols[k], color=colors[2 * i], ls=":", lw=1)
            a.loglog(tols, tols, "k:", lw=0.8, label="rtol")
            a.plot([], [], ":", color="0.5", label="a run stopped (colour of its algorithm)")
            kind = "non-adaptive" if key == "fixed" else "adaptive"
            a.set(xlabel="relative tolerance rtol", ylabel="max |e|, last 10 s [m] or [rad]",
                  title=f"{kind}: steady error")
            b.set(xlabel="relative tolerance rtol", ylabel="accepted step, last 10 s [s]",
                  title=f"{kind}: the steps the controller sees")
            for x in (a, b):
                x.invert_xaxis()
                x.grid(True, which="both", alpha=0.3)
        figure_legend(fig, ax.ravel(), 2)
        title(fig, exp)
        return _save(fig, path)
    agrees = exact_tracks_tol and bool(five)
    return Outcome(exp, v, rows, _verdict(agrees, exact_tracks_tol or bool(five)), st,
                   draw(_fig_path(out, exp)))
