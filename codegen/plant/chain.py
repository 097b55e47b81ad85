"""Planar serial chains of n uniform links, all joints elastic, under gravity (benchmarks).

Returns the ``[model]`` table of a plant config, so chains go through exactly the
same derivation as the hand-written plants. Link i has absolute angle
q_e1 + ... + q_ei; motor rotors spin only (Spong's model); a tip payload m_p is
the unknown; desired joint angles are sinusoids.
"""
from __future__ import annotations


def chain_model(n: int) -> dict:
    """``[model]`` table of an n-link planar elastic-joint chain (n >= 1)."""
    if n < 1:
        raise ValueError("a chain needs at least one link")
    qe = [f"q_e{i}" for i in range(1, n + 1)]
    qm = [f"q_m{i}" for i in range(1, n + 1)]
    params = ([f"m_{i}" for i in range(1, n + 1)] + [f"l_{i}" for i in range(1, n + 1)]
              + [f"J_{i}" for i in range(1, n + 1)] + [f"k_{i}" for i in range(1, n + 1)]
              + ["m_p", "g0"])
    bodies = []
    x, y = "0", "0"
    for i in range(1, n + 1):
        ang = " + ".join(qe[:i])
        cx, cy = f"{x} + l_{i}/2*cos({ang})", f"{y} + l_{i}/2*sin({ang})"
        bodies.append({"name": f"link {i}", "mass": f"m_{i}", "position": [cx, cy],
                       "inertia": f"m_{i}*l_{i}**2/12", "angle": ang})
        x, y = f"{x} + l_{i}*cos({ang})", f"{y} + l_{i}*sin({ang})"
    bodies.append({"name": "payload", "mass": "m_p", "position": [x, y]})
    bodies += [{"name": f"rotor {i}", "inertia": f"J_{i}", "angle": qm[i - 1]} for i in range(1, n + 1)]
    return {
        "coordinates": qe + qm, "parameters": params, "signed": ["g0"],
        "known": [p for p in params if p != "m_p"], "unknown": ["m_p"],
        "inputs": {f"u_{i}": qm[i - 1] for i in range(1, n + 1)}, "gravity": ["0", "-g0"],
        "bodies": bodies,
        "transmissions": [{"link": qe[i], "motor": qm[i], "stiffness": f"k_{i + 1}"} for i in range(n)],
        "trajectory": {"parameters": ["a", "omega"],
                       "desired": {c: f"a*sin(omega*t + {i}/2)" for i, c in enumerate(qe)}},
    }


def chain_values(n: int) -> dict:
    """Default parameter values of the n-link chain."""
    v = {}
    for i in range(1, n + 1):
        v.update({f"m_{i}": 1.0, f"l_{i}": 0.5, f"J_{i}": 0.2, f"k_{i}": 1000.0})
    v.update({"m_p": 0.5, "g0": 9.81})
    return v
