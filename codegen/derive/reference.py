"""The desired path as data: the layout of the reference table a library built with
``reference="table"`` reads at run time instead of a compiled expression of t.

The table is one flat vector (a block ``table`` of theta; the exported C takes the same
array): ``[S, t_0, t_S, knots[0..CAP], coeffs]`` with S <= CAP segments, the knots padded past
t_S with t_S + 1, t_S + 2, ... (strictly increasing, for the interval search), and the
coefficients of segment s, joint j at ``3 + CAP + 1 + (s J + j) DEGREE_1 + m``: coefficient m
multiplies (t - knots[s])^m. Evaluated at t it gives the ``ref`` block: the desired link
positions and derivatives 1 to 4, derivative-major (``ref[k J + j]``); outside [t_0, t_S] the
end pose at rest. :class:`runtime.Trajectory` writes it (``Trajectory.table``).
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
