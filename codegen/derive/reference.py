"""The desired path as data: the layout of the reference table a library built with
``reference="table"`` reads at run time instead of a compiled expression of t.

The table is one flat vector (a block ``table`` of theta; the exported C takes the same
array): ``[S, t_0, t_S, knots[0..CAP], coeffs]`` with S <= CAP segments, the knots padded past
t_S with t_S + 1, t_S + 2, ... (strictly increasing, for the interval search), and the
coefficients of segment s at ``3 + CAP + 1 + (s DEGREE_1 + m) J + j``: coefficient m of joint j
multiplies (t - knots[s])^m (the joints innermost, so one evaluation runs over them together).
Evaluated at t it gives the ``ref`` block: the desired link positions and derivatives 1 to 4,
derivative-major (``ref[k J + j]``); outside [t_0, t_S] the end pose at rest. Every evaluator
(numpy, CasADi, the exported C) takes the same steps: the Taylor shift of the segment's
polynomial to tau = t - knots[s] by repeated synthetic division (``taylor_shift``), whose k-th
coefficient is the k-th derivative over k!. :class:`runtime.Trajectory` writes the table
(``Trajectory.table``).
"""
from __future__ import annotations

CAP = 64            # segments a table holds (a waypoint path has one per waypoint gap)
DEGREE_1 = 10       # coefficients per segment and joint: degree 9, room for snap
ORDERS = 5          # the path and its derivatives 1 to 4


def table_size(joints: int, cap: int = CAP) -> int:
    """Length of the flat table of ``joints`` joints."""
    return 3 + cap + 1 + cap * joints * DEGREE_1


def table_names(joints: int, cap: int = CAP) -> list[str]:
    """Element names of the table block (theta's layout contract)."""
    return (["segments", "t_start", "t_end"] + [f"knot_{i}" for i in range(cap + 1)]
            + [f"c_{s}_{j}_{m}" for s in range(cap) for j in range(joints) for m in range(DEGREE_1)])


def ref_names(links) -> list[str]:
    """Element names of the ref block: ``<link>_des_<k>``, derivative-major."""
    return [f"{c}_des_{k}" for k in range(ORDERS) for c in links]


FACTORIALS = (1.0, 1.0, 2.0, 6.0, 24.0)


def taylor_shift(c: list, tau, orders: int = ORDERS) -> list:
    """The path's derivatives 0 to ``orders`` - 1 at tau from its coefficients ``c[0..D]``
    (anything with + and *: floats, numpy arrays over joints, CasADi expressions):
    d[m] += tau d[m + 1] for m = D - 1 down to k, then derivative k = k! d[k]."""
    d = list(c)
    out = []
    for k in range(orders):
        for m in range(len(d) - 2, k - 1, -1):
            d[m] = d[m] + tau * d[m + 1]
        out.append(d[k] * FACTORIALS[k])
    return out
