"""Command line: ``python -m actcrc {generate,simulate,export,sweep,tune,figures,gains,show,clean}``.

Every error a user can cause prints one readable line and exits with code 2.
"""
from __future__ import annotations

import argparse
import math
import re
import sys
from pathlib import Path

from codegen.plant import config as cfgmod
from codegen.errors import ToolchainError
from codegen.derive.names import ALGORITHMS, MODES, UPDATES, algorithms_for

def cmd_generate(args):
    """Build the named plants; by default every energy plant of the config dir, and the URDF
    arms with --all (otherwise each is built on its first use: a minute, said on stderr)."""
    from codegen.emit.build import build
    plants, later = args.plants, []
    if not plants:
        names = sorted(f.stem for f in Path(args.config_dir or cfgmod.CONFIG_DIR).glob("*.toml"))
        cfgs = {n: cfgmod.load(n, args.config_dir) for n in names}
        plants = [n for n in names if args.all or not cfgs[n].is_urdf]
        later = [n for n in names if n not in plants]
    for p in plants:
        d = build(p, config_dir=args.config_dir, log=lambda s: print("  " + s))
        print(f"{p}: {d}")
    if later:
        print(f"not built now (URDF arms, built on their first use or by `actcrc generate --all`): "
              f"{', '.join(later)}")


def _limit(text: str):
    """INPUT=LIMIT of --saturation, parsed (never evaluated): a name and a positive number."""
    name, sep, value = text.partition("=")
    try:
        v = float(value)
    except ValueError:
        v = None
    if not sep or not name or v is None:
        raise argparse.ArgumentTypeError(f"{text!r} is not INPUT=LIMIT (say u_s=15)")
    return name.strip(), v


def cmd_simulate(args):
    """``actcrc simulate``: the headline job without a plant, else one plant's runs."""
    if args.plant is None:
        if (args.algorithm != "both" or args.fixed or args.mode is not None or args.csv
                or args.rtol is not None or args.no_plot or args.excitation or args.saturation or args.update
                or args.waypoints or args.reference or args.engine or args.video or args.adaptation
                or args.sensors or args.friction):
            raise ToolchainError("--algorithm, --fixed, --mode, --rtol, --csv, --no-plot, --excitation, --saturation, "
                                 "--update, --waypoints, --reference, --engine, --video, --adaptation, --sensors and --friction "
                                 "need a PLANT; "
                                 "without one simulate runs the headline job")
        from studies.headline import headline
        headline(T=args.T, h=args.h, out=Path(args.out), config_dir=args.config_dir)
        return
    from runtime.simulation.simulate import simulate
    from codegen.errors import SimulationError
    cfg = cfgmod.load(args.plant, args.config_dir)
    if args.video:
        from runtime.media.video import check_output
        check_output(args.video, made=args.out)             # before anything runs
    # every algorithm the plant has (a rigid plant has no approximated algorithm), or the one asked
    algorithms = algorithms_for(cfg.elastic) if args.algorithm == "both" \
        else [args.algorithm]
    tol = {"rtol": args.rtol} if args.rtol is not None else {}
    if args.update:
        tol["update"] = args.update
    ref = _reference_arg(args)
    if args.engine:
        tol["engine"] = args.engine
    if args.adaptation:
        if args.fixed:
            raise ToolchainError("--adaptation names the adaptive law; --fixed runs the non-adaptive controller")
        tol["adaptation"] = args.adaptation
    if args.friction:
        tol["friction"] = args.friction
    if args.sensors:
        if (args.mode or "sampled") != "deployed":
            raise ToolchainError("--sensors declares what a deployed controller measures: add --mode deployed")
        tol["sensors"] = {"measured": args.sensors}
    T = args.T
    if ref is not None:
        tol["reference"] = ref
        if T is None:              # the path and a second at rest, on the step's grid
            h = args.h if args.h is not None else float(cfg.simulation.get("h", 1e-3))
            T = math.ceil(round((ref.knots[-1] + 1.0) / h, 6)) * h
    runs, failed = [], []
    for a in algorithms:                        # one algorithm failing does not stop the other
        try:
            mode = args.mode or ("deployed" if (args.engine or cfg.engine.get("name")) == "mujoco" else "sampled")
            runs.append(simulate(args.plant, a, not args.fixed, T=T, h=args.h, mode=mode,
                                 config_dir=args.config_dir, saturation=dict(args.saturation) or None, **tol))
        except SimulationError as exc:
            failed.append(str(exc).splitlines()[0])
            print(f"error: {failed[-1]}", file=sys.stderr)
    name = cfg.name
    if runs:
        _write_runs(runs, name, args)
        if args.video:
            from runtime.media.video import animate
            print(f"wrote {animate(runs[0], args.video)} ({runs[0].algorithm})")
    if failed:
        raise ToolchainError(f"{len(failed)} of {len(algorithms)} run(s) failed (see above)"
                             + ("; the others were written" if runs else ""))


def _write_runs(runs, name, args):
    """Save, plot and print the table of the runs of ``simulate PLANT``."""
    from runtime.results.outputs import staged
    with staged(args.out) as tmp:
        files = []
        for r in runs:
            stem = f"{name}_{r.algorithm}_{'adaptive' if r.adaptive else 'fixed'}_{r.mode}"
            files += [p.name for p in r.save(tmp / f"{stem}.npz", csv=args.csv)]
            if not args.no_plot:
                r.plot(tmp / f"{stem}.png")
                files.append(f"{stem}.png")
    from runtime.compiled.metrics import final_error, path_and_rest_errors, peak_inputs
    rows = [("run", "max |e| on the path", "at rest", "last 10 %", "peak |u|", "p_hat(T)")]
    for r in runs:
        peak = ", ".join(f"{u}={v:.3g}" for u, v in zip(r.input_names, peak_inputs(r)))
        ph = ", ".join(f"{p}={v:.5g}" for p, v in zip(r.meta["p"], r.p_hat[-1])) if r.adaptive else "-"
        path, rest = (f"{v:.3e}" if v == v else "-" for v in path_and_rest_errors(r))
        rows.append((f"{name} {r.algorithm} {'adaptive' if r.adaptive else 'fixed'} ({r.mode})",
                     path, rest, f"{final_error(r):.3e}", peak, ph))
    w = [max(len(row[k]) for row in rows) for k in range(5)]      # columns as wide as their text
    for row in rows:
        print(f"{row[0]:<{w[0]}}" + "".join(f"  {row[k]:>{w[k]}}" for k in range(1, 5)) + f"  {row[5]}")
    print(f"T = {runs[0].T:g} s, h = {runs[0].h:g} s; wrote " + ", ".join(f"{args.out}/{f}" for f in files))
    for r in runs:
        if r.adaptive and args.excitation:
            ex = r.excitation()
            print(f"excitation of the estimates ({r.algorithm}): eigenvalues of sum W_r^T W_r h = "
                  f"[{', '.join(f'{v:.3g}' for v in ex['eigenvalues'])}], condition {ex['condition']:.3g}")
            for d in ex["unexcited"]:
                print(f"warning: the run does not excite the estimate direction {d}: that combination "
                      "of parameters is not identifiable from this motion (its estimate wanders)",
                      file=sys.stderr)


def cmd_animate(args):
    """``actcrc animate``: a run as a video (MuJoCo's renderer or matplotlib)."""
    from runtime.media.video import animate, check_output
    from runtime.results.reader import load_run
    check_output(args.out)
    run = load_run(args.run)
    path = animate(run, args.out, fps=args.fps, speed=args.speed, size=tuple(args.size))
    print(f"wrote {path} ({run.plant} {run.algorithm}, {run.T:g} s)")


def cmd_sweep(args):
    """``actcrc sweep``: a sweep file's runs on Dask, and its summary."""
    from studies.sweep import load_sweep, run_sweep, summarize
    s = load_sweep(args.file, max_runs=args.max_runs)
    print(f"{len(s.runs)} runs of {s.plant} ({', '.join(s.variables) or 'no variables'})", flush=True)
    rows = run_sweep(s, args.out, scheduler=args.scheduler, workers=args.workers)
    path = summarize(s, rows, args.out)
    ok = sum(r["status"] == "ok" for r in rows)
    print(f"{ok} of {len(rows)} runs ok; wrote {Path(args.out) / 'runs.parquet'} and {path}")


def cmd_tune(args):
    """``actcrc tune``: a tune file's study with Optuna."""
    from studies.tune import toml_snippet, tune
    res = tune(args.file, args.out, scheduler=args.scheduler, workers=args.workers, trials=args.trials)
    print(f"best J = {res['J']:.6g} (config's gains: {res['default_J']:.6g}) after {res['trials']} trials")
    if res["improved"]:
        print(f"# tuned gains: paste into the plant's [gains.{'adaptive' if res['adaptive'] else 'fixed'}]")
        print(toml_snippet(res["gains"]))
    else:
        print("no gains tried beat the config's: keep them (nothing to paste)")
    print(f"wrote {res['report']}")


def cmd_clean(args):
    """``actcrc clean``: remove superseded libraries under generated/ (the newest ``--keep`` kept)."""
    from runtime.compiled.library import clean
    removed = clean(keep=max(args.keep, 1))
    print(f"removed {len(removed)} superseded librar{'y' if len(removed) == 1 else 'ies'}")


def cmd_figures(args):
    """``actcrc figures``: run the catalog (or the named experiments) and write the report."""
    from studies.report import figures
    from codegen.plant.config import ROOT
    figures(Path(args.out), only=args.only or None,
            docs=ROOT / "docs" / "experiments" if args.docs else None)


def cmd_gains(args):
    """``actcrc gains``: starting kappa and Lambda from an LQR of the linearized plant."""
    from studies.gains import lqr_gains
    h = None
    if not args.continuous:
        from codegen.plant.config import load
        h = args.h if args.h is not None else float(load(args.plant, args.config_dir).simulation.get("h", 1e-3))
    g = lqr_gains(args.plant, q_weight=args.q, r_weight=args.r, config_dir=args.config_dir,
                  q0=args.q0, h=h)
    if not g["equilibrium"]:
        at = f"q0 = {args.q0}" if args.q0 is not None else "q = 0"
        print(f"note: {at} is not an equilibrium: no input holds the plant at rest there "
              f"(the undriven coordinates feel {g['residual']:.3g} N or Nm); the linearization is "
              "about a point the plant does not stay at", file=sys.stderr)
    print(f"# {args.plant}: {g['how']}")
    print("# paste into [gains.fixed] or [gains.adaptive] of the plant's TOML")
    print(f"Lambda = [{', '.join(f'{x:.6g}' for x in g['Lambda'])}]")
    print(f"kappa = [{', '.join(f'{x:.6g}' for x in g['kappa'])}]")


def cmd_export(args):
    """``actcrc export``: one controller variant as a C99 folder."""
    from runtime.standalone.export import export
    d = export(args.plant, args.algorithm, not args.fixed, estimate=args.estimate or None,
               out=args.out, config_dir=args.config_dir, remedies=not args.no_remedies,
               precision=args.precision, update=args.update, reference=_reference_arg(args),
               adaptation=args.adaptation, sensors={"measured": args.sensors} if args.sensors else None,
               friction=args.friction)
    print(f"wrote {d} (build: make -C {d}; run: {d}/example T h)")


def _path_from(plant, file, method, tolerance=1e-3, config_dir=None):
    """(trajectory, limits) from a waypoint (or, ``method="samples"``, a sample) CSV within
    the plant file's [limits]."""
    from runtime.paths.trajectory import Trajectory
    from runtime.paths.waypoints import from_waypoints, read_csv
    from runtime.paths.limits import plant_limits
    lim = plant_limits(plant, config_dir)
    if method != "samples":
        return from_waypoints(plant, file, method, config_dir), lim
    joints = lim["joints"]
    rows = read_csv(file, ["t"] + joints)
    tr = Trajectory.from_samples(rows[:, 0], rows[:, 1:], tolerance, joints=joints, limits=lim)
    print(f"# fitted {rows.shape[0]} samples: largest deviation {tr.deviation:.3g} (tolerance "
          f"{tolerance:g})")
    return tr, lim


def _reference_arg(args):
    """The run's reference from --waypoints CSV (--method) or --reference NPZ, or None."""
    if args.waypoints and args.reference:
        raise ToolchainError("give --waypoints or --reference, not both")
    if args.waypoints:
        if args.plant is None:
            raise ToolchainError("--waypoints needs a PLANT")
        return _path_from(args.plant, args.waypoints, args.method, config_dir=args.config_dir)[0]
    if args.reference:
        from runtime.paths.reference import resolve
        return resolve(args.reference)
    return None


def cmd_trajectory(args):
    """Make a path from a waypoint (or sample) CSV within a plant's limits; check, plot, save."""
    import numpy as np
    from runtime.paths.limits import RATE_LIMITS
    tr, lim = _path_from(args.plant, args.file, args.method, args.tolerance, args.config_dir)
    joints = lim["joints"]
    ratio = tr.check(lim, args.file)
    print(f"# {args.plant}: {args.method} path, {tr.knots.size - 1} segments of degree {tr.degree}, "
          f"duration {tr.duration:.6g} s")
    for k, name in enumerate(RATE_LIMITS):
        if not np.all(np.isnan(ratio[k])):
            j = int(np.nanargmax(ratio[k]))
            print(f"{name:>12}: largest {100 * ratio[k, j]:.1f} % of its limit ({joints[j]})")
    if args.out:
        print(f"wrote {tr.save(args.out)}")
    if args.plot:
        from runtime.results.plot import trajectory_figure
        print(f"wrote {trajectory_figure(tr, lim, args.plot, f'{args.plant} {args.method}')}")


def cmd_excite(args):
    """``actcrc excite``: an exciting Fourier path of a plant within its limits (identification)."""
    from runtime.paths.excitation import excitation
    ex = excitation(args.plant, duration=args.duration, harmonics=args.harmonics, samples=args.samples,
                    seed=args.seed, config_dir=args.config_dir, columns=args.columns)
    print(f"# {ex.plant}: a Fourier path of {ex.a.shape[1]} harmonics per joint, period {ex.T:g} s, "
          f"at rest at t = 0 and T, exciting {len(ex.parameters)} parameters")
    for fit, c in ex.conditions.items():
        if fit != "cost":
            print(f"condition number of the {fit}' fit{' (worst joint)' if fit == 'rotors' else ''}: {c:.4g} "
                  f"(a random path of the same form within the limits: {ex.random_conditions[fit]:.4g})")
    for name in ("velocity", "acceleration", "jerk"):
        j = max(range(len(ex.joints)), key=lambda i: ex.peaks[name][i])
        print(f"{name:>12}: largest {100 * ex.peaks[name][j]:.1f} % of its limit ({ex.joints[j]})")
    if args.out:
        ex.to_csv(args.out)
        print(f"wrote {args.out}")


def _cutoff(text: str):
    """--cutoff: a frequency [Hz], or none."""
    if text.strip().lower() == "none":
        return None
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a frequency in Hz or none, got {text!r}") from None


def cmd_identify(args):
    """``actcrc identify``: a plant's parameters from logs (weighted least squares, standard errors)."""
    from runtime.identification.fit import identify
    r = identify(args.plant, args.logs, cutoff=args.cutoff, decimate=args.decimate, validate=args.validate,
                 config_dir=args.config_dir, consistent=args.consistent, period=args.period)
    band = "unfiltered" if r.cutoff is None else f"low-pass {r.cutoff:g} Hz"
    print(f"# {r.plant}: from {len(args.logs)} log(s), {band}, weighted least squares"
          + (", the link side physically consistent (pseudo-inertia LMI)" if args.consistent else ""))
    for side, s in r.sides.items():
        extra = "".join(f", {k.replace('_', ' ')} {v:.3g}" for k, v in s.items() if k not in ("rows", "consistent", "joint_residual"))
        print(f"# {side}: {s['rows']} rows{extra}")
        for body, e in (s.get("consistent") or {}).items():
            if isinstance(e, dict):
                before = (f" {e['min_eig_unconstrained']:.3g} unconstrained,"
                          if "min_eig_unconstrained" in e else "")
                print(f"#   {body}: smallest eigenvalue of its pseudo-inertia{before} {e['min_eig']:.3g} consistent")
    w = max(len(n) for n in r.values)
    for n, v in r.values.items():
        print(f"{n:<{w}}  {v:14.6g}  +- {r.se[n]:.3g}")
    if r.validation is not None:
        print("validation (link torque rms error, relative): " +
              ", ".join(f"{e:.3g}" for e in r.validation["relative"]))
    if args.out:
        print(f"wrote {r.write(args.out)}" + (f" and {Path(args.out).with_suffix('.urdf')}" if r.full else ""))
    if args.fragment:
        print(f"wrote {r.to_toml(args.fragment)}")
    if args.report:
        print("wrote " + " and ".join(map(str, r.report(args.report, noise=args.noise))))


def cmd_show(args):
    """``actcrc show``: a plant's derived model, parameterization and base parameters."""
    from codegen.derive.show import show
    print(show(args.plant, latex=args.latex, parameterization=args.parameterization,
               config_dir=args.config_dir))


def _engine_args(parser):
    """Where sweeps and tuning trials run: an existing Dask scheduler, or local workers."""
    parser.add_argument("--scheduler", help="address of an existing Dask scheduler (tcp://host:port)")
    parser.add_argument("--workers", type=int, help="local worker processes (default: the core count)")


class _Parser(argparse.ArgumentParser):
    """Usage errors, too, end in one line and exit code 2 (``--help`` shows the usage)."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        # "--h -1e-3" is a negative number, not an option (argparse only knows -1 and -.5)
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")

    def error(self, message):
        print(f"error: {self.prog}: {message} (see {self.prog} --help)", file=sys.stderr)
        sys.exit(2)


def _parser():
    """The command line's parser: every subcommand with its options."""
    ap = _Parser(prog="actcrc", description="ACTCRC toolchain: derive, generate, "
                                 "compile and simulate controllers of robots with elastic joints.")
    ap.add_argument("--config-dir", help="folder of plant configs (default: configs/plants)")
    sub = ap.add_subparsers(dest="cmd", required=True)
    g = sub.add_parser("generate", help="derive, generate C and compile the plants' libraries")
    g.add_argument("plants", nargs="*", help="plant names (default: every energy plant of the configs)")
    g.add_argument("--all", action="store_true", help="with no names: the URDF arms too")
    g.set_defaults(func=cmd_generate)
    s = sub.add_parser("simulate", help="simulate a plant (without PLANT: the headline job, adaptive "
                       "ACTCRC of the flexible TR-robot from m_e1_hat = 0, exact and approximated)")
    s.add_argument("plant", nargs="?", help="a plant name under configs/plants or a path to a TOML file")
    s.add_argument("--algorithm", choices=list(ALGORITHMS) + ["both"], default="both",
                   help="default: both (a rigid plant has the exact one only)")
    kind = s.add_mutually_exclusive_group()
    kind.add_argument("--adaptive", action="store_true", help="the adaptive controller (default)")
    kind.add_argument("--fixed", action="store_true", help="the non-adaptive controller")
    s.add_argument("--mode", choices=list(MODES), default=None, help="default: sampled")
    s.add_argument("--rtol", type=float, default=None,
                   help="relative tolerance of --mode variable (default 1e-6; atol = 1e-3 rtol)")
    s.add_argument("--T", type=float, default=None, help="simulated time [s] (default: the TOML's [simulation])")
    s.add_argument("--h", type=float, default=None, help="step [s] (default: the TOML's [simulation])")
    s.add_argument("--out", default="results", help="output folder (default results/)")
    s.add_argument("--csv", action="store_true", help="also write each run as CSV")
    s.add_argument("--no-plot", action="store_true", help="write no figure (faster)")
    s.add_argument("--excitation", action="store_true",
                   help="after an adaptive run, print the excitation of its estimates (eigenvalues of "
                        "sum W_r^T W_r h, run.excitation()) and warn of directions it cannot learn; "
                        "costs one regressor evaluation per sample")
    s.add_argument("--saturation", action="append", type=_limit, metavar="INPUT=LIMIT", default=[],
                   help="clip an input to |u| <= LIMIT [N or Nm] (repeat per input; overrides the "
                        "plant file's [saturation])")
    s.add_argument("--update", choices=list(UPDATES), default=None,
                   help="how the deployed controller (--mode deployed) advances its estimates between "
                        "samples: euler (default) or ab2 (Adams-Bashforth 2: larger Gamma at the same h)")
    _reference_args(s, "run")
    _adaptation_arg(s)
    _friction_arg(s)
    _sensors_arg(s, "deployed runs: the controller reads an observer's state")
    s.add_argument("--engine", choices=["model", "mujoco"], default=None,
                   help="the plant the loop closes on: the controller's own model (default), or MuJoCo's "
                        "(from the same URDF; the deployed controller; the plant file's [engine] options)")
    s.add_argument("--video", metavar="FILE", help="also render the (first) run to FILE (.mp4 or .gif; "
                   "see actcrc animate)")
    s.add_argument("--config-dir", dest="config_dir", default=argparse.SUPPRESS,
                   help="folder of plant configs (also accepted before the subcommand)")
    s.set_defaults(func=cmd_simulate)
    _more_commands(sub)
    return ap


def _sensors_arg(p, what):
    """--sensors NAME,... of simulate and export (issue 32)."""
    from codegen.plant.config import SENSORS
    p.add_argument("--sensors", type=lambda s: [v.strip() for v in s.split(",") if v.strip()], default=None,
                   metavar="NAME,...", help=f"{what}: what the robot measures, of {', '.join(SENSORS)} "
                                            "(default: the plant file's [sensors], else the whole state)")


def _friction_arg(p):
    """--friction of simulate and export."""
    from codegen.plant.friction import COMPENSATE
    p.add_argument("--friction", choices=list(COMPENSATE), default=None,
                   help="what the law does with the plant file's [friction]: none, or cancel the friction "
                        "of its model ([friction.model], else the truth's); default: the file's compensate")


def _adaptation_arg(p):
    """--adaptation LAW of simulate and export."""
    from codegen.plant.config import LAW_GAINS
    p.add_argument("--adaptation", choices=list(LAW_GAINS), default=None,
                   help="the adaptive law (default: the plant file's [adaptation] law, else gradient); "
                        "its gains from [gains.<law>] over [gains.adaptive]")


def _reference_args(p, what):
    """--waypoints, --method, --reference of simulate and export."""
    p.add_argument("--waypoints", metavar="CSV",
                   help=f"{what} with the desired path through these waypoints (a header naming the "
                        "plant's links, one row each) within the plant file's [limits], read at run "
                        "time from a table (the plant's table library: a new path builds nothing)"
                        + ("; the run lasts the path and 1 s at rest unless --T is given" if what == "run" else ""))
    p.add_argument("--method", choices=["through", "rest"], default="through",
                   help="--waypoints: through them without stopping (default) or rest to rest at each")
    p.add_argument("--reference", metavar="NPZ", help="a saved trajectory (actcrc trajectory --out) instead")


def _animate_command(sub):
    """actcrc animate RUN --out FILE."""
    an = sub.add_parser("animate", help="render a saved run to MP4 or GIF (a URDF arm by MuJoCo offscreen, "
                        "a planar plant by matplotlib)")
    an.add_argument("run", help="a saved run (.npz, as simulate writes)")
    an.add_argument("--out", required=True, help="the video file (.mp4 or .gif)")
    an.add_argument("--fps", type=float, default=25.0, help="frames per second of video (default 25)")
    an.add_argument("--speed", type=float, default=1.0, help="run seconds per video second (default 1)")
    an.add_argument("--size", type=int, nargs=2, default=[640, 480], metavar=("W", "H"),
                    help="frame size [px] (default 640 480)")
    an.set_defaults(func=cmd_animate)


def _identification_commands(sub):
    """excite, identify."""
    xc = sub.add_parser("excite", help="an exciting periodic Fourier path within a plant's [limits] whose "
                                       "regressor is best conditioned (for identification)")
    xc.add_argument("plant")
    xc.add_argument("--duration", type=float, default=10.0, help="the period [s] (default 10)")
    xc.add_argument("--harmonics", type=int, default=5, help="harmonics per joint (default 5, at least 5)")
    xc.add_argument("--samples", type=int, default=200, help="samples of a period in the regressor (default 200)")
    xc.add_argument("--seed", type=int, default=0, help="the random start (default 0)")
    xc.add_argument("--columns", choices=("all", "inertial"), default="all",
                    help="design for every fit identify makes (default: the links' estimates and friction, "
                         "the rotors) or for the links' inertial estimates alone")
    xc.add_argument("--out", help="write the path sampled at 1 ms (.csv: t, q_, qd_, qdd_ per joint)")
    xc.add_argument("--config-dir", dest="config_dir", default=argparse.SUPPRESS)
    xc.set_defaults(func=cmd_excite)
    idf = sub.add_parser("identify", help="identify a plant's parameters from logs (CSV: t, q_, q_m_, tau_, "
                                          "u_ per joint), with standard errors")
    idf.add_argument("plant")
    idf.add_argument("logs", nargs="+", help="CSV logs, or run files (.npz)")
    idf.add_argument("--out", help="write the identified plant file (.toml), a file that runs as it is "
                                   "(with --consistent on an arm estimating its base parameters, its URDF beside it)")
    idf.add_argument("--fragment", help="write the identified numbers alone as a plant-file fragment (.toml)")
    idf.add_argument("--validate", help="a log not fitted: its link torques predicted")
    idf.add_argument("--report", help="write a report (.md, its figure beside it as .png): condition numbers, "
                                      "parameters with standard errors, the validation log's torque errors")
    idf.add_argument("--noise", type=float, help="the torque sensors' noise [Nm], drawn in the report's figure")
    idf.add_argument("--period", type=float, help="the exciting path's period [s]: a validation log must "
                                                  "last at least one")
    idf.add_argument("--cutoff", type=_cutoff, default=10.0,
                     help="zero-phase low-pass cut-off [Hz] (default 10); none: noise-free logs, unfiltered "
                          "(they give qd_ and qdd_ columns)")
    idf.add_argument("--decimate", type=int, default=10, help="keep every n-th filtered sample (default 10)")
    idf.add_argument("--consistent", action="store_true", help="every body's pseudo-inertia positive semi-definite and the link friction non-negative (Wensing et al. 2017; CVXPY)")
    idf.add_argument("--config-dir", dest="config_dir", default=argparse.SUPPRESS)
    idf.set_defaults(func=cmd_identify)


def _more_commands(sub):
    """figures, gains, export, show, animate, sweep, tune, clean."""
    f = sub.add_parser("figures", help="run the thesis's experiments, write results/report.md")
    f.add_argument("only", nargs="*", help="experiment ids (default: all)")
    f.add_argument("--out", default="results")
    f.add_argument("--docs", action="store_true", help="also copy report and figures to docs/experiments")
    f.set_defaults(func=cmd_figures)
    gn = sub.add_parser("gains", help="starting kappa and Lambda from an LQR of the linearization")
    gn.add_argument("plant")
    gn.add_argument("--q", type=float, default=1e4, help="weight on link positions")
    gn.add_argument("--r", type=float, default=1e-2, help="weight on inputs")
    gn.add_argument("--q0", type=float, nargs="+", help="operating point: one value per link (the motors where the springs hold them) or per coordinate (default: q = 0)")
    gn.add_argument("--h", type=float, help="the sampling step [s] the gains are designed and verified for (default: the plant file's [simulation] h)")
    gn.add_argument("--continuous", action="store_true", help="the thesis's continuous LQR (section 4.1), not verified at any h")
    gn.set_defaults(func=cmd_gains)
    ex = sub.add_parser("export", help="write a standalone C99 folder of one controller")
    ex.add_argument("plant", help="plant name (configs/plants) or path to a TOML file")
    ex.add_argument("--algorithm", choices=list(ALGORITHMS), default="exact",
                    help="default: exact")
    ekind = ex.add_mutually_exclusive_group()
    ekind.add_argument("--adaptive", action="store_true", help="the adaptive controller (default)")
    ekind.add_argument("--fixed", action="store_true", help="the non-adaptive controller")
    ex.add_argument("--estimate", nargs="+", help="physical parameters to estimate instead of the default")
    ex.add_argument("--out", help="folder to write (default exports/<plant>_<variant>)")
    ex.add_argument("--precision", default="double", metavar="{double,single}",
                    help="the controller's floating-point type (default double; single: float throughout)")
    ex.add_argument("--no-remedies", action="store_true",
                    help="the plain law: no projection box, freezing or low-pass fields")
    ex.add_argument("--update", choices=list(UPDATES), default="euler",
                    help="the default update of the controller's own states (params.update): euler, "
                         "or ab2 (Adams-Bashforth 2; default euler)")
    _reference_args(ex, "export")
    _adaptation_arg(ex)
    _friction_arg(ex)
    _sensors_arg(ex, "the controller reads an observer (observer.c) of these sensors")
    ex.set_defaults(func=cmd_export)
    sh = sub.add_parser("show", help="print H, C, g, K_k, D and W_r of an energy plant; a URDF plant: its chain, "
                                     "elastic joints and estimates (its terms are recursive, not printed)")
    sh.add_argument("plant")
    sh.add_argument("--latex", action="store_true", help="LaTeX instead of plain text")
    sh.add_argument("--parameterization", choices=["lumped", "physical"], default=None)
    sh.set_defaults(func=cmd_show)
    tj = sub.add_parser("trajectory", help="make a snap-continuous path from waypoints within a plant's "
                                           "[limits]: check it, plot it, save it as a table")
    tj.add_argument("plant")
    tj.add_argument("file", help="CSV: a header naming the plant's links, one waypoint per row "
                                 "(--method samples: a first column t [s])")
    tj.add_argument("--method", choices=["through", "rest", "samples"], default="through",
                    help="through the waypoints without stopping (default), rest to rest at each, "
                         "or a fit of time-stamped samples")
    tj.add_argument("--tolerance", type=float, default=1e-3, help="--method samples: largest deviation")
    tj.add_argument("--out", help="write the table (.npz)")
    tj.add_argument("--plot", help="write a figure (.png)")
    tj.add_argument("--config-dir", dest="config_dir", default=argparse.SUPPRESS)
    tj.set_defaults(func=cmd_trajectory)
    _identification_commands(sub)
    _animate_command(sub)
    sw = sub.add_parser("sweep", help="run a sweep / Monte Carlo file on a local or a Dask cluster")
    sw.add_argument("file", help="sweep file (TOML)")
    sw.add_argument("--out", default="results/sweep", help="output folder (default results/sweep)")
    sw.add_argument("--max-runs", type=int, default=10_000,
                    help="refuse a sweep of more runs than this (default 10000)")
    _engine_args(sw)
    sw.set_defaults(func=cmd_sweep)
    tu = sub.add_parser("tune", help="tune Lambda, kappa, Gamma with Optuna (CMA-ES) on the sweep engine")
    tu.add_argument("file", help="tune file (TOML)")
    tu.add_argument("--out", default="results/tune", help="output folder; the study resumes from its study.db")
    tu.add_argument("--trials", type=int, help="trials in all, resumed ones included (default: the file's)")
    _engine_args(tu)
    tu.set_defaults(func=cmd_tune)
    cl = sub.add_parser("clean", help="remove superseded libraries under generated/")
    cl.add_argument("--keep", type=int, default=1, help="libraries kept per plant and options (default 1)")
    cl.set_defaults(func=cmd_clean)


def main(argv=None):
    """The command line's entry point; returns the exit status (errors as one line, status 2)."""
    ap = _parser()
    args = ap.parse_args(argv)
    import warnings
    warnings.showwarning = _warning_line
    try:
        try:
            args.func(args)
        except BaseException as exc:
            if not isinstance(exc, KeyboardInterrupt) and _interrupted(exc):
                raise KeyboardInterrupt from None
            raise
    except ToolchainError as exc:
        return _fail(str(exc))
    except OSError as exc:             # a read-only or full disk, a path that is a file, ...
        where = f"{exc.filename}: " if exc.filename else ""
        return _fail(f"{where}{exc.strerror or exc}")
    except MemoryError:
        return _fail("out of memory (is T / h very large, or the plant very big?)")
    except RecursionError:
        return _fail("an expression or a model is nested too deeply")
    except OverflowError as exc:
        return _fail(f"a number is too large ({exc})")
    except KeyboardInterrupt:
        print("interrupted; no partial results were written", file=sys.stderr)
        return 130
    return 0


def _interrupted(exc: BaseException) -> bool:
    """Whether ``exc`` arose while handling an interrupt (an error a library's cleanup raised
    when Ctrl-C hit it half-way, e.g. zipfile closing a half-written archive)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__context__ or exc.__cause__
    return False


def _warning_line(message, category, filename, lineno, file=None, line=None):
    """A warning of ours is one line on stderr, not a source location."""
    print(f"warning: {message}", file=sys.stderr)


def _fail(message: str) -> int:
    """One line on stderr, exit code 2: how every error a user can cause ends."""
    lines = message.strip().splitlines() or ["failed"]
    print(f"error: {lines[0]}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
