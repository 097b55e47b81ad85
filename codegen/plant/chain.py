"""Planar serial chains of n uniform links, all joints elastic, under gravity (benchmarks).

Returns the ``[model]`` table of a plant config, so chains go through exactly the
same derivation as the hand-written plants. Link i has absolute angle
q_e1 + ... + q_ei; motor rotors spin only (Spong's model); a tip payload m_p is
the unknown; desired joint angles are sinusoids.
"""
from __future__ import annotations

from codegen.files import write_text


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


def spatial_chain_urdf(n: int) -> str:
    """URDF of an n-joint spatial serial arm (benchmarks): links 0.3 m long along their x axis,
    joint axes alternating z, y, x so the motion is spatial, a ``payload`` link at the tip."""
    if n < 1:
        raise ValueError("a chain needs at least one joint")
    axes = ("0 0 1", "0 1 0", "1 0 0")
    links = ['  <link name="base"/>']
    joints = []
    for i in range(1, n + 1):
        links.append(f'  <link name="link{i}"><inertial><origin xyz="0.15 0 0" rpy="0 0 0"/>'
                     f'<mass value="1.0"/><inertia ixx="0.002" ixy="0" ixz="0" iyy="0.009" iyz="0" '
                     f'izz="0.009"/></inertial></link>')
        parent, offset = ("base", "0 0 0") if i == 1 else (f"link{i - 1}", "0.3 0 0")
        joints.append(f'  <joint name="j{i}" type="revolute"><parent link="{parent}"/>'
                      f'<child link="link{i}"/><origin xyz="{offset}" rpy="0 0 0"/>'
                      f'<axis xyz="{axes[(i - 1) % 3]}"/></joint>')
    links.append('  <link name="payload"/>')
    joints.append(f'  <joint name="tip" type="fixed"><parent link="link{n}"/><child link="payload"/>'
                  '<origin xyz="0.3 0 0" rpy="0 0 0"/></joint>')
    return '<?xml version="1.0"?>\n<robot name="chain">\n' + "\n".join(links + joints) + "\n</robot>\n"


def write_spatial_chain(n: int, folder) -> "Path":
    """Write ``chain<n>.urdf`` and its plant file ``schain<n>.toml`` (every joint elastic, the
    tip payload estimated) into ``folder``; returns the plant file's path."""
    from pathlib import Path
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write_text(folder / f"chain{n}.urdf", spatial_chain_urdf(n))
    js = [f"j{i}" for i in range(1, n + 1)]
    lines = ["[model]", f'urdf = "chain{n}.urdf"', f"joints = {js!r}".replace("'", '"'), 'elastic = "all"',
             "gravity = [0.0, 0.0, -9.81]", 'estimate = "payload"', 'payload = "payload"', "",
             "[parameters]", "payload_m = 0.5"]
    lines += [f"k_{j} = 2000.0\nJ_m_{j} = 0.2" for j in js]
    lines += ["", "[model.trajectory]", 'parameters = ["a", "omega"]',
              "desired = { " + ", ".join(f'{j} = "a*sin(omega*t)"' for j in js) + " }",
              "", "[trajectory]", "a = 0.3", "omega = 1.0", "",
              "[gains.fixed]", f"Lambda = {[10.0] * n}", f"kappa = {[10.0] * (2 * n)}", "",
              "[gains.adaptive]", f"Lambda = {[10.0] * n}", f"kappa = {[10.0] * (2 * n)}", "Gamma = 1.0"]
    path = folder / f"schain{n}.toml"
    return write_text(path, "\n".join(lines) + "\n")
