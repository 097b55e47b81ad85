"""The reference table's evaluator as a CasADi function (codegen.derive.reference): the
interval by a binary search (``low``), the coefficients by a data-dependent index, the path
and its derivatives by the table's Taylor shift. Kept a separate function (never inlined) that the controller
programs call: an SX graph cannot index by a value."""
from __future__ import annotations

import casadi as ca

from codegen.derive.reference import CAP, DEGREE_1, ORDERS, table_names, table_size, taylor_shift


def evaluator(joints: int, cap: int = CAP) -> ca.Function:
    """``reference_table(t, table) -> ref`` (ORDERS * joints, derivative-major)."""
    n = table_size(joints, cap)
    t, tab = ca.MX.sym("t"), ca.MX.sym("table", n)
    segs, t0, t1 = tab[0], tab[1], tab[2]
    tc = ca.fmin(ca.fmax(t, t0), t1)
    i = ca.fmin(ca.fmax(ca.low(tab[3:3 + cap + 1], tc, {"lookup_mode": "binary"}), 0), segs - 1)
    tau = tc - tab.get_nz(False, 3 + i)
    inside = ca.logic_and(t >= t0, t <= t1)
    c = tab.get_nz(False, 3 + cap + 1 + i * DEGREE_1 * joints + ca.DM(list(range(DEGREE_1 * joints))))
    ref = _shift(joints)(tau, c, inside)
    return ca.Function("reference_table", [t, tab], [ref], ["t", "table"], ["ref"],
                       {"never_inline": True})


def _shift(joints: int) -> ca.Function:
    """The Taylor shift of one segment's coefficients (DEGREE_1 * joints, joints innermost) to
    tau, derivatives 1 to 4 zeroed unless ``inside``: one SX function (straight-line C)."""
    tau, c, inside = ca.SX.sym("tau"), ca.SX.sym("c", DEGREE_1 * joints), ca.SX.sym("inside")
    der = taylor_shift([c[m * joints:(m + 1) * joints] for m in range(DEGREE_1)], tau)
    ref = ca.vertcat(der[0], *[ca.if_else(inside, d, 0) for d in der[1:]])
    return ca.Function("reference_shift", [tau, c, inside], [ref])


def tabled(f: ca.Function, ref_at: int, joints: int, ref_eval: ca.Function) -> ca.Function:
    """``f`` with its theta's ``ref`` block (at ``ref_at``, ORDERS * joints long) replaced by
    the table block: the ref evaluated from the table at ``f``'s input t (zeros where ``f``
    takes no t). Same name, inputs and outputs."""
    names = f.name_in()
    k = names.index("theta")
    nref = ORDERS * joints
    nth = f.size1_in(k) - nref + ref_eval.size1_in(1)
    ins = [ca.SX.sym(nm, f.sparsity_in(i)) for i, nm in enumerate(names)]
    ins[k] = ca.SX.sym("theta", nth)
    th = ins[k]
    table = th[ref_at:ref_at + ref_eval.size1_in(1)]
    ref = ref_eval(ins[names.index("t")], table) if "t" in names else ca.SX.zeros(nref)
    inner = ca.vertcat(th[:ref_at], ref, th[ref_at + ref_eval.size1_in(1):])
    args = list(ins)
    args[k] = inner
    return ca.Function(f.name(), ins, f.call(args), names, f.name_out(), {"cse": True})


def external(signature: dict, joints: int) -> dict:
    """A program's signature as the library's loops see it: theta's ``ref`` block replaced
    by the ``table`` block (unchanged without one)."""
    out = dict(signature)
    out["theta"] = [("table", table_names(joints)) if b == "ref" else (b, names)
                    for b, names in signature["theta"]]
    return out


def ref_offset(signature: dict) -> int | None:
    """Offset of theta's ``ref`` block, or None."""
    off = 0
    for b, names in signature["theta"]:
        if b == "ref":
            return off
        off += len(names)
    return None
