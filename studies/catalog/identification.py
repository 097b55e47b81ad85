"""Issue 43's study: from an arm's logs to its plant file, on a hidden truth.

The true robot is the elastic Panda with its URDF's link masses scaled by up to +-20 % (their
inertias with them) and their centres of mass moved by up to +-2 cm, a 1 kg payload in the hand,
stiffness and rotor inertias off by up to 30 %, Gaz et al.'s rotor friction, on MuJoCo (dry
friction). The controller's model is the unperturbed URDF with the nominal numbers, estimating
the arm's base parameters. A fixed CTCRC drives the true robot along the exciting path designed
on that model; its logs (encoders, joint torque sensors, motor torques, with sensor noise) are
identified; then the adaptive ACTCRC built from the plant file the identification writes, and
beside it the one built from the unperturbed URDF, track a pick-and-place path on the true
robot. Every controller here is the approximated algorithm: the exact one's measured
accelerations and jerks would, in simulation, be its own model's and not the hidden truth's."""
from __future__ import annotations

import re
import tempfile
from pathlib import Path

import numpy as np

from codegen.files import write_text
from codegen.plant import config

from runtime import dynamics, identify, simulate
from runtime.identification.logs import write_log
from runtime.paths.excitation import excitation

from .base import Outcome, _fig_path, _save, title
from .friction import GAZ_PHI1, GAZ_PHI2, _path

NOISE = {"q": 1e-5, "q_m": 1e-5, "tau": 0.05, "u": 0.05}   # encoders [rad], torque sensors, motor torques [Nm]
PAYLOAD = (1.0, (0.0, 0.0, 0.1), 1.0 / 600)   # a 1 kg, 10 cm cube 0.1 m out along the hand's z: m, c, I about c
_INERTIAL = re.compile(r'(<link name="(\w+)">\s*<inertial>\s*<origin rpy="0 0 0" xyz="([^"]+)"/>\s*<mass value="([^"]+)"/>'
                       r'\s*<inertia ixx="([^"]+)" ixy="([^"]+)" ixz="([^"]+)" iyy="([^"]+)" iyz="([^"]+)" izz="([^"]+)"/>)')


def _merge(m1, c1, I1, m2, c2, I2):
    """Two rigid bodies as one: mass, centre of mass, inertia about it (parallel axes)."""
    m = m1 + m2
    c = (m1 * c1 + m2 * c2) / m
    I = np.zeros((3, 3))
    for mi, ci, Ii in ((m1, c1, I1), (m2, c2, I2)):
        d = ci - c
        I += Ii + mi * (d @ d * np.eye(3) - np.outer(d, d))
    return m, c, I


def perturbed_urdf(src: Path, dest: Path, rng, links, mass: float, com: float) -> dict:
    """``src`` with each of ``links``' mass scaled by U(1 - mass, 1 + mass) (its inertia with it)
    and its centre of mass moved by U(-com, com) [m] per axis, the payload merged into the hand;
    without visuals and collisions (a run needs neither). Returns link -> (mass, com) true."""
    text = re.sub(r"<(visual|collision)\b.*?</\1>", "", src.read_text(), flags=re.S)
    truth = {}

    def one(m_):
        name = m_.group(2)
        if name not in links:
            return m_.group(1)
        c = np.array([float(v) for v in m_.group(3).split()])
        mm = float(m_.group(4))
        ixx, ixy, ixz, iyy, iyz, izz = (float(v) for v in m_.groups()[4:])
        I = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        s = rng.uniform(1 - mass, 1 + mass)
        mm, c, I = mm * s, c + rng.uniform(-com, com, 3), I * s
        if name == "panda_hand":
            pm, pc, pI = PAYLOAD
            mm, c, I = _merge(mm, c, I, pm, np.array(pc), pI * np.eye(3))
        mm, c, I = float(mm), [float(x) for x in c], [[float(x) for x in row] for row in I]
        truth[name] = (mm, c)
        return (f'<link name="{name}">\n    <inertial>\n      <origin rpy="0 0 0" xyz="{c[0]!r} {c[1]!r} {c[2]!r}"/>\n'
                f'      <mass value="{mm!r}"/>\n      <inertia ixx="{I[0][0]!r}" ixy="{I[0][1]!r}" ixz="{I[0][2]!r}" '
                f'iyy="{I[1][1]!r}" iyz="{I[1][2]!r}" izz="{I[2][2]!r}"/>')
    text = _INERTIAL.sub(one, text)
    missing = sorted(set(links) - set(truth))
    if missing:
        raise ValueError(f"perturbed_urdf: no inertial of the expected form for {missing}")
    write_text(dest, text)
    return truth


def _base_file(src_text: str, urdf: str, params: dict, extra: str = "") -> str:
    """The Panda's plant file estimating its base parameters (no payload of its own), on
    ``urdf`` with these stiffness and rotor numbers; ``extra`` appended (a [friction] table)."""
    s = re.sub(r'^urdf = ".*"$', f'urdf = "{urdf}"', src_text, flags=re.M)
    s = s.replace('estimate = "payload"', 'estimate = "base"')
    s = re.sub(r'^payload = .*\n', "", s, flags=re.M)
    s = re.sub(r'^payload_\w+ = .*\n', "", s, flags=re.M)
    s = re.sub(r"^start = \{ payload_m = 0.0 \}\n", "", s, flags=re.M)
    s = re.sub(r"^Gamma = \[[^\]]*\]", "Gamma = 0.02", s, flags=re.M)       # one gain for every base parameter
    s = re.sub(r"^sigma = \[[^\]]*\]", "sigma = 0.001", s, flags=re.M)
    s = re.sub(r"^nu = \[[^\]]*\]", "nu = 1.0", s, flags=re.M)
    for k, v in params.items():
        s = re.sub(rf"^{k} = .*$", f"{k} = {v!r}", s, flags=re.M)
    return s + extra


def _friction_table(coulomb: dict, viscous: dict, v_s, compensate: str) -> str:
    tab = lambda d: "{ " + ", ".join(f"{m} = {v!r}" for m, v in d.items()) + " }"   # noqa: E731
    vs = tab(v_s) if isinstance(v_s, dict) else repr(float(v_s))
    return (f"\n[friction]\nmotor_coulomb = {tab(coulomb)}\nmotor_viscous = {tab(viscous)}\n"
            f"velocity_scale = {vs}\ncompensate = \"{compensate}\"\n")


def hidden_truth(folder: Path, seed: int, o: dict):
    """(truth file, nominal file, truth's stiffness and rotor numbers, truth's base parameters,
    rotor friction) of the study, written into ``folder``."""
    from codegen.plant.urdf import resolve
    src = Path(config.load("panda_elastic").where)
    cfg = config.load("panda_elastic")
    rng = np.random.default_rng(seed)
    urdf = resolve(cfg.model["urdf"], src.parent, None)
    links = [f"panda_link{i}" for i in range(1, 8)] + ["panda_hand"]
    perturbed_urdf(urdf, folder / "panda_truth.urdf", rng, links, float(o["mass"]), float(o["com"]))
    joints = cfg.model["joints"]
    numbers = {}
    for j in joints:
        for k in ("k", "J_m"):
            numbers[f"{k}_{j}"] = float(cfg.parameters[f"{k}_{j}"]) * float(rng.uniform(1 - o["springs"], 1 + o["springs"]))
    motors = [t["motor"] for t in cfg.model["transmissions"]]
    fc = {m: p1 / 2 for m, p1 in zip(motors, GAZ_PHI1)}
    fv = {m: float(o["viscous"]) for m in motors}
    vs = {m: 2 / p2 for m, p2 in zip(motors, GAZ_PHI2)}
    text = src.read_text()
    truth_text = re.sub(r'^urdf = ".*"$', 'urdf = "panda_truth.urdf"', text, flags=re.M)
    truth_text = re.sub(r'^payload_\w+ = .*\n', "", truth_text, flags=re.M)         # merged into the hand
    for k, v in numbers.items():
        truth_text = re.sub(rf"^{k} = .*$", f"{k} = {v!r}", truth_text, flags=re.M)
    truth = write_text(folder / "panda_truth.toml", truth_text + _friction_table(fc, fv, vs, "none"))
    nominal = write_text(folder / "panda_nominal.toml", _base_file(text, cfg.model["urdf"], {}))
    truth_base = write_text(folder / "panda_truth_base.toml", _base_file(text, "panda_truth.urdf", numbers))
    d = dynamics(str(truth_base))
    base = dict(zip(d.parameters, d.values))
    return truth, nominal, numbers, base, (fc, fv)


def _track(f, truth, tr, T, settle):
    """The plant file's adaptive ACTCRC (approximated: it measures no accelerations, which on a
    hidden truth would be its model's; its estimates from its own start) on the truth."""
    r = simulate(str(f), "approximated", True, T=T, mode="deployed", reference=tr, engine="mujoco",
                 engine_options={"plant": str(truth)})
    e = np.abs(r.link_error).max(axis=1)
    return r, float(e[(r.t >= settle) & (r.t <= tr.duration)].max())


def identification_study(exp, out, T=None):
    """Design, drive, log, identify, rebuild, track (the module's text)."""
    o = exp.options
    v, rows = {}, []
    with tempfile.TemporaryDirectory() as work:
        folder = Path(work)
        truth, nominal, numbers, base_true, (fc, fv) = hidden_truth(folder, int(o.get("seed", 3)), o)
        cfg = config.load(str(nominal))
        joints = cfg.model["joints"]
        motors = [t["motor"] for t in cfg.model["transmissions"]]
        ex = excitation(str(nominal), duration=float(o["duration"]), harmonics=int(o["harmonics"]), seed=0)
        v["condition"], v["random_condition"] = ex.condition, ex.random_condition
        v["rotor_condition"], v["random_rotor_condition"] = ex.conditions["rotors"], ex.random_conditions["rotors"]
        eng = {"engine": "mujoco", "engine_options": {"plant": str(truth)}, "plant_params": numbers}
        drive = simulate(str(nominal), "approximated", False, T=ex.T, mode="deployed", reference=ex.trajectory(), **eng)
        pick = _path("panda_elastic", o["waypoints"], "panda_elastic")
        hold = float(o.get("hold", 2.0))
        TT = T or round(pick.duration + hold, 3)
        val = simulate(str(nominal), "approximated", False, T=TT, mode="deployed", reference=pick, **eng)
        log = write_log(drive, folder / "excitation.csv", noise=NOISE, seed=1)
        vlog = write_log(val, folder / "validation.csv", noise=NOISE, seed=2)
        r = identify(str(nominal), [log], validate=vlog, velocity_scale=0.01, consistent=True)
        rep = r.sides["links"]["consistent"]
        v["min_pseudo_inertia_eig"] = min(rep[j]["min_eig"] for j in joints)
        v["validation_relative"] = r.validation["relative"]
        v["validation_rms"] = r.validation["rms"]
        v["validation_allowed"] = [max(0.05 * a / max(rel, 1e-300), 1.5 * NOISE["tau"])
                                   for a, rel in zip(r.validation["rms"], r.validation["relative"])]
        v["k_err"] = [r.values[f"k_{j}"] / numbers[f"k_{j}"] - 1 for j in joints]
        v["J_m_err"] = [r.values[f"J_m_{j}"] / numbers[f"J_m_{j}"] - 1 for j in joints]
        v["k_nominal_err"] = [float(cfg.parameters[f"k_{j}"]) / numbers[f"k_{j}"] - 1 for j in joints]
        v["J_m_nominal_err"] = [float(cfg.parameters[f"J_m_{j}"]) / numbers[f"J_m_{j}"] - 1 for j in joints]
        names = [n for n in base_true if n != "known"]
        est = np.array([r.values[n] for n in names])
        se = np.array([r.se[n] for n in names])
        truth_b = np.array([base_true[n] for n in names])
        well = np.isfinite(est) & (se < 0.05 * np.abs(est))
        v["base_names"] = names
        v["base_z"] = ((est - truth_b) / se).tolist()
        v["base_well"] = well.tolist()
        v["fc_hat"] = [r.values[f"motor_coulomb__{j}"] for j in joints]
        v["fc_true"] = [fc[m] for m in motors]
        ident = r.write(folder / "panda_identified.toml")       # the plant file a user runs
        settle = float(o.get("settle", 2.0))
        runs = {}
        for label, f in (("unperturbed URDF, nominal numbers", nominal), ("identified", ident)):
            runs[label], v[f"track|{label}"] = _track(f, truth, pick, TT, settle)
    rows += [("condition number of the links' fit (base parameters and link friction): designed / random path",
              f"{v['condition']:.3g} / {v['random_condition']:.3g}"),
             ("condition number of the rotors' fit (inertia and friction), worst joint: designed / random path",
              f"{v['rotor_condition']:.3g} / {v['random_rotor_condition']:.3g}"),
             ("every link's ten parameters recovered from the base ones: smallest pseudo-inertia eigenvalue",
              f"{v['min_pseudo_inertia_eig']:.3g} (positive: physically consistent)"),
             ("validation torque error per joint [Nm] (allowed: 5 % of its RMS or 1.5x the 0.05 Nm noise)",
              ", ".join(f"{x:.3f} ({y:.3f})" for x, y in zip(v["validation_rms"], v["validation_allowed"]))),
             ("stiffness error per joint [%]", ", ".join(f"{100 * x:+.2f}" for x in v["k_err"])),
             ("rotor inertia error per joint [%]", ", ".join(f"{100 * x:+.2f}" for x in v["J_m_err"])),
             ("base parameters with standard error under 5 %: within 3 standard errors of the truth",
              f"{sum(1 for z, w in zip(v['base_z'], v['base_well']) if w and abs(z) <= 3)} of {sum(v['base_well'])}"),
             ("max |e| along the path after 2 s [rad]: unperturbed URDF / identified",
              f"{v['track|unperturbed URDF, nominal numbers']:.2e} / {v['track|identified']:.2e}")]
    st = (f"Designed path condition number {v['condition']:.3g} against {v['random_condition']:.3g} for a random one; "
          f"tracking {v['track|unperturbed URDF, nominal numbers'] / v['track|identified']:.1f} times better from the "
          "identified numbers than from the unperturbed URDF's.")
    return Outcome(exp, v, rows, "measured", st, _draw(exp, v, runs, _fig_path(out, exp)))


def _draw(exp, v, runs, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(2, 2, figsize=(8, 7.5), layout="constrained")
    j = np.arange(1, len(v["k_err"]) + 1)
    a = ax[0, 0]
    a.plot(j, 100 * np.array(v["k_nominal_err"]), "s:", color="C3", label="k, nominal")
    a.plot(j, 100 * np.array(v["J_m_nominal_err"]), "^:", color="C1", label="J_m, nominal")
    a.plot(j, 100 * np.array(v["k_err"]), "s-", color="C0", label="k, identified")
    a.plot(j, 100 * np.array(v["J_m_err"]), "^-", color="C2", label="J_m, identified")
    a.set(xlabel="joint", ylabel="error against the truth [%]", title="springs and rotors")
    a.legend(fontsize=9)
    a = ax[0, 1]
    z = np.array(v["base_z"])
    well = np.array(v["base_well"])
    idx = np.arange(len(z))
    a.plot(idx[well], z[well], "o", color="C0", label="standard error under 5 %")
    a.plot(idx[~well], np.clip(z[~well], -10, 10), "x", color="0.6", label="the others (clipped to 10)")
    a.axhspan(-3, 3, color="C0", alpha=0.1)
    a.set(xlabel="base parameter", ylabel="(estimate - truth) / standard error",
          title="base inertial parameters")
    a.legend(fontsize=9)
    a = ax[1, 0]
    a.bar(j, v["validation_rms"], color="C0", label="RMS error of the prediction")
    a.plot(j, v["validation_allowed"], "k_", ms=18, mew=1.5, label="5 % of the torque's RMS\nor 1.5x the noise")
    a.set_yscale("log")
    a.set(xlabel="joint", ylabel="joint torque error [Nm]", title="validation log: predicted torques")
    a.legend(fontsize=9)
    a = ax[1, 1]
    for k, (label, r) in enumerate(runs.items()):
        a.semilogy(r.t, np.abs(r.link_error).max(axis=1) + 1e-12, color=f"C{3 if k == 0 else 0}", label=label)
    a.set(xlabel="t [s]", ylabel="max |q_ld - q_l| [rad]", title="adaptive ACTCRC (approximated)\non the true robot")
    a.set_ylim(bottom=1e-5)
    a.legend(fontsize=9)
    for a in ax.ravel():
        a.grid(True, alpha=0.3)
    title(fig, exp)
    return _save(fig, path)
