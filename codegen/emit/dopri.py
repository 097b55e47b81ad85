"""The Dormand-Prince 5(4) pair (Dormand and Prince 1980; Hairer, Norsett and Wanner, Solving
ODEs I, II.5) with its continuous extension of order 4, as exact rationals.

The C of the variable-step loops is rendered from these tables (templates/loops_head.c); a test checks them against
the order conditions and SciPy's RK45.
"""
from __future__ import annotations

from fractions import Fraction as F

C = [F(0), F(1, 5), F(3, 10), F(4, 5), F(8, 9), F(1), F(1)]
A = [[],
     [F(1, 5)],
     [F(3, 40), F(9, 40)],
     [F(44, 45), F(-56, 15), F(32, 9)],
     [F(19372, 6561), F(-25360, 2187), F(64448, 6561), F(-212, 729)],
     [F(9017, 3168), F(-355, 33), F(46732, 5247), F(49, 176), F(-5103, 18656)],
     [F(35, 384), F(0), F(500, 1113), F(125, 192), F(-2187, 6784), F(11, 84)]]
B = A[6] + [F(0)]                                          # 5th order, first same as last
B4 = [F(5179, 57600), F(0), F(7571, 16695), F(393, 640), F(-92097, 339200), F(187, 2100), F(1, 40)]
E = [b - b4 for b, b4 in zip(B, B4)]                       # error estimate: 5th - 4th order
# dense output: x(t + s dt) = x + dt sum_i k_i (P[i][0] s + P[i][1] s^2 + P[i][2] s^3 + P[i][3] s^4)
P = [[F(1), F(-8048581381, 2820520608), F(8663915743, 2820520608), F(-12715105075, 11282082432)],
     [F(0), F(0), F(0), F(0)],
     [F(0), F(131558114200, 32700410799), F(-68118460800, 10900136933), F(87487479700, 32700410799)],
     [F(0), F(-1754552775, 470086768), F(14199869525, 1410260304), F(-10690763975, 1880347072)],
     [F(0), F(127303824393, 49829197408), F(-318862633887, 49829197408), F(701980252875, 199316789632)],
     [F(0), F(-282668133, 205662961), F(2019193451, 616988883), F(-1453857185, 822651844)],
     [F(0), F(40617522, 29380423), F(-110615467, 29380423), F(69997945, 29380423)]]


def tables() -> dict:
    """The tables as numbers for the C template (17 significant digits: the nearest doubles);
    A padded to 7 x 6."""
    def num(xs):
        return [repr(float(x)) for x in xs]
    return {"C": num(C), "A": [num(list(r) + [F(0)] * (6 - len(r))) for r in A], "B": num(B),
            "E": num(E), "P": [num(r) for r in P]}
