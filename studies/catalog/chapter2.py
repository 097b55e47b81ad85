"""Chapter 2 of the thesis: Slotine and Li's adaptive controller of the rigid TR-robot (2.1) and
the mass with an input that does not excite it persistently (2.2)."""
from __future__ import annotations


import numpy as np

from .base import Outcome, _figure, _verdict, labelled, rel_err, run_all, steady


def rigid_adaptive(exp, out, T=None):
    """Thesis 2.1: the rigid TR-robot, non-adaptive with the true and a 5x payload, and Slotine-Li adaptive."""
    runs = run_all(exp, T)
    true, wrong, ad = labelled(runs, "true m_e1", "5 m_e1 in the controller", "adaptive, m_e1_hat(0) = 0")
    v = {"steady_true": steady(true), "steady_5m": steady(wrong), "steady_adaptive": steady(ad),
         "p_err_adaptive": rel_err(ad.p_hat[-1], ad.p_true)}
    ok = v["steady_true"] < 1e-4 and v["steady_5m"] > 1e-3 and v["steady_adaptive"] < 1e-4 \
        and v["p_err_adaptive"] < 1e-2
    rows = [("max |e|, last 10 s, true m_e1", f"{v['steady_true']:.2e}"),
            ("max |e|, last 10 s, 5 m_e1", f"{v['steady_5m']:.2e}"),
            ("max |e|, last 10 s, adaptive", f"{v['steady_adaptive']:.2e}"),
            ("p_hat(T), adaptive", np.array2string(ad.p_hat[-1], precision=4)),
            ("true p", np.array2string(ad.p_true, precision=4))]
    st = (f"True m_e1 {v['steady_true']:.1e}, 5 m_e1 {v['steady_5m']:.1e} (far above 1e-4), "
          f"adaptive {v['steady_adaptive']:.1e} with estimates within {100 * v['p_err_adaptive']:.2f} %.")
    return Outcome(exp, v, rows, _verdict(ok), st, _figure(runs, exp, out))


def mass_gamma(exp, out, T=None):
    """Thesis 2.2: a mass on a frictionless surface, the choice of Gamma and a non-persistently-exciting input."""
    runs = run_all(exp, T)
    hi, pr, lo, npe = labelled(runs, "Gamma too high (1e4)", "Gamma proper (100)", "Gamma too low (3)",
                               "set point, not PE (Gamma 100)")
    m = hi.p_true[0]

    def peak_times(r):
        late = r.t > 0.3
        t = r.t[late]
        md = np.abs(np.gradient(r.p_hat[:, 0], r.t))[late]
        return (float(t[np.argmax(md)]), float(t[np.argmax(np.abs(r.u[late, 0]))]),
                float(t[np.argmax(np.abs(r.link_error[late, 0]))]))

    v = {
        "high_overshoot": float(np.abs(hi.p_hat[:, 0] - m).max() / m),
        "proper_overshoot": float(np.abs(pr.p_hat[:, 0] - m).max() / m),
        "high_peak_times": peak_times(hi),
        "proper_final": float(pr.p_hat[-1, 0]), "low_final": float(lo.p_hat[-1, 0]),
        "nonpe_final": float(npe.p_hat[-1, 0]), "nonpe_error": float(np.abs(npe.link_error[-1]).max()),
        "u_peak_high": float(np.abs(hi.u).max()), "u_peak_proper": float(np.abs(pr.u).max()),
    }
    pt = v["high_peak_times"]
    coincide = max(pt) - min(pt) < 0.2
    ok = (v["high_overshoot"] > 5 * v["proper_overshoot"] and coincide and
          abs(v["proper_final"] - m) < 0.01 * m and abs(v["low_final"] - m) > 0.5 * m and
          v["nonpe_error"] < 1e-6 and abs(v["nonpe_final"] - m) > 0.1 * m)
    rows = [("max |m_hat - m| / m: too high / proper", f"{v['high_overshoot']:.1f} / {v['proper_overshoot']:.2f}"),
            ("peak |u|: too high / proper [N]", f"{v['u_peak_high']:.0f} / {v['u_peak_proper']:.0f}"),
            ("too high: t of peak |m_hat'|, |u|, |e| (t > 0.3 s)", ", ".join(f"{x:.3f}" for x in pt)),
            ("m_hat(T): proper / too low", f"{v['proper_final']:.3f} / {v['low_final']:.3f} (m = {m:g})"),
            ("not PE: |e(T)|, m_hat(T)", f"{v['nonpe_error']:.1e}, {v['nonpe_final']:.2f}")]
    st = (f"Too high: the estimate swings {v['high_overshoot']:.0f} times m away from m, with the peaks of |m_hat'|, |u| and "
          f"|e| within {max(pt) - min(pt):.3f} s; proper ends at {v['proper_final']:.3f}; too low at "
          f"{v['low_final']:.2f}. Not PE: the error goes to {v['nonpe_error']:.0e} while m_hat stops at "
          f"{v['nonpe_final']:.2f} (the thesis's 8.3 depends on its unknown trajectory and gains).")
    return Outcome(exp, v, rows, _verdict(ok), st, _figure(runs, exp, out))
