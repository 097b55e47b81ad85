"""Sweeps and Monte Carlo studies of ``simulate()``, on a local or an existing Dask cluster.

A sweep file (TOML) names a plant, the algorithms and adaptive flags, ``T`` and ``h``,
fixed overrides (``[set]``), a full-factorial ``[grid]`` and seeded ``[random]`` draws of
any argument of :func:`runtime.simulate`, addressed by dotted names (``plant_params.k``,
``gains.Gamma``, ``saturation.u_s``, ``h``, ``p_hat0``). Runs are the product
algorithm x adaptive x grid x draws; every run is validated before any runs.

Results go to ``DIR/runs.parquet``, one row per run keyed by a hash of its arguments and
the library; a sweep that is interrupted resumes (finished runs are kept). ``summary.md``
and plots are written beside it.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from codegen.files import atomic_path, private_folder, write_text
from codegen.plant.config import ENGINES, ConfigError, check_keys, config_path, is_real
from runtime.results import legible

_TOP = {"plant", "algorithm", "adaptive", "T", "h", "mode", "set", "grid", "random", "waypoints", "method",
        "engine", "adaptation"}
_MAPPINGS = {"params", "plant_params", "gains", "saturation", "trajectory", "plant_variation",
             "projection", "engine_options"}
RUN_OPTIONS = ("T", "h", "mode", "p_hat0", "q0", "qd0", "bound", "input_bound", "rtol", "atol", "max_step",
               "sensors", "differences", "engine", "engine_options")      # simulate()'s, not prepare()'s
_SCALARS = {"T", "h", "bound", "input_bound", "rtol", "atol", "max_step", "lowpass", "freeze"}
_SENSORS = {"seed": 0, "delay": 0, "noise": 1, "quantum": 1}     # sensors.<key>[.<group>]
_VECTORS = {"p_hat0", "q0", "qd0"}
_DISTRIBUTIONS = {"uniform", "normal", "lognormal", "choice"}


@dataclass
class Sweep:
    """A validated sweep: the plant, its config's text, and the runs as simulate() arguments."""
    plant: str
    config_text: str
    seed: int | None
    variables: list[str]                 # dotted names that vary (grid, then random)
    grid: list[str] = field(default_factory=list)
    runs: list[dict] = field(default_factory=list)     # {"key", "algorithm", "adaptive", "vars", "kw"}
    path: Path | None = None
    companions: dict = field(default_factory=dict)     # files beside the plant file it names: name -> text


def _where(path, key):
    return f"{path} [{key}]" if key else str(path)


def check_variable(name: str, where: str):
    """Split and check a dotted name: (argument, element or None)."""
    if not isinstance(name, str):
        raise ConfigError(f"{where}: variable names must be strings, got {name!r}")
    head, _, tail = name.partition(".")
    if head in _MAPPINGS and tail and "." not in tail:
        return head, tail
    if not tail and (head in _SCALARS or head in _VECTORS or head in ("mode", "differences", "adaptation")):
        return head, None
    key, _, group = tail.partition(".")
    if head == "sensors" and key in _SENSORS and bool(group) == bool(_SENSORS[key]) and "." not in group:
        return head, tail
    raise ConfigError(f"{where}: unknown variable {name!r}; use one of {sorted(_SCALARS | _VECTORS)}, "
                      f"'mode', 'differences', '<{'|'.join(sorted(_MAPPINGS))}>.<name>', 'sensors.seed', "
                      "'sensors.delay' or 'sensors.<noise|quantum>.<q|qd|qdd|q3>'")


def _values(v, where):
    if not isinstance(v, list) or not v:
        raise ConfigError(f"{where}: expected a non-empty list of values, got {v!r}")
    return v


def _draw(rng, spec, n, where):
    if not isinstance(spec, dict) or len(spec) != 1 or next(iter(spec)) not in _DISTRIBUTIONS:
        raise ConfigError(f"{where}: expected one of {{ {', '.join(sorted(_DISTRIBUTIONS))} = [...] }}, "
                          f"got {spec!r}")
    (kind, args), = spec.items()
    if kind == "choice":
        opts = _values(args, f"{where} choice")
        return [opts[i] for i in rng.integers(0, len(opts), n)]
    if not isinstance(args, list) or len(args) != 2 or not all(is_real(a) for a in args):
        raise ConfigError(f"{where}: {kind} needs two numbers, got {args!r}")
    a, b = map(float, args)
    if kind == "uniform":
        if not a < b:
            raise ConfigError(f"{where}: uniform needs [low, high] with low < high, got {args!r}")
        return rng.uniform(a, b, n).tolist()
    if b <= 0:
        raise ConfigError(f"{where}: {kind} needs a positive spread, got {args!r}")
    return (rng.normal(a, b, n) if kind == "normal" else rng.lognormal(a, b, n)).tolist()


def apply_variable(kw: dict, name: str, value):
    """Set the dotted name (``plant_params.k``, ``h``) in a run's keyword arguments ``kw``."""
    *path, last = name.split(".")
    for key in path:
        kw = kw.setdefault(key, {})
    kw[last] = value


def read_toml(path, what: str) -> dict:
    """The table of a TOML file, or one clear error."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except OSError as exc:
        raise ConfigError(f"{what} {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None


MAX_RUNS = 10_000       # runs a sweep file may ask for (--max-runs raises it)


def load_sweep(path, max_runs: int = MAX_RUNS) -> Sweep:
    """Parse and validate a sweep file; every run is checked against the plant before any runs."""
    return make_sweep(read_toml(path, "sweep file"), Path(path), max_runs)


def make_sweep(data: dict, path="sweep", max_runs: int = MAX_RUNS) -> Sweep:
    """A :class:`Sweep` from the parsed table of a sweep file (at most ``max_runs`` runs)."""
    check_keys(data, _TOP, str(path))
    if "plant" not in data:
        raise ConfigError(f"{path}: missing key 'plant'")
    cfg_file = config_path(data["plant"])
    algorithms = data.get("algorithm", ["exact"])
    algorithms = [algorithms] if isinstance(algorithms, str) else _values(algorithms, _where(path, "algorithm"))
    adaptive = data.get("adaptive", [False])
    adaptive = [adaptive] if isinstance(adaptive, bool) else _values(adaptive, _where(path, "adaptive"))
    for a in adaptive:
        if not isinstance(a, bool):
            raise ConfigError(f"{path}: adaptive must be true or false, got {a!r}")
    base = {k: data[k] for k in ("T", "h", "mode", "adaptation") if k in data}
    base.update(engine_base(data, path))
    if "waypoints" in data:              # every run follows this path, read at run time (a table)
        base["reference"] = waypoint_reference(data, cfg_file, path)
    elif "method" in data:
        raise ConfigError(f"{path}: 'method' belongs to 'waypoints', which the file does not give")
    for name, v in data.get("set", {}).items():
        check_variable(name, _where(path, "set"))
        apply_variable(base, name, v)
    grid = data.get("grid", {})
    if not isinstance(grid, dict):
        raise ConfigError(f"{path} [grid]: must be a table")
    if "grid" in data and not grid:
        raise ConfigError(f"{path} [grid]: is empty; give each variable a list of values")
    for name, vals in grid.items():
        check_variable(name, _where(path, "grid"))
        _values(vals, f"{_where(path, 'grid')} {name!r}")
    rnd = dict(data.get("random", {}))
    seed = None
    draws = [{}]
    n = rnd.get("n", 1) if rnd else 1
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise ConfigError(f"{path} [random]: 'n' must be a positive integer, got {n!r}")
    count = len(algorithms) * len(adaptive) * math.prod(len(v) for v in grid.values()) * n
    if count > max_runs:
        raise ConfigError(f"{path}: the sweep asks for {count} runs, more than the limit of {max_runs} "
                          "(shrink the grid or [random] n, or raise the limit with --max-runs)")
    if rnd:
        n, seed = rnd.pop("n", None), rnd.pop("seed", None)
        if not isinstance(seed, int) or isinstance(seed, bool):
            raise ConfigError(f"{path} [random]: 'seed' must be an integer, got {seed!r}")
        if not rnd:
            raise ConfigError(f"{path} [random]: no variables to draw")
        rng = np.random.default_rng(seed)
        cols = {}
        for name, spec in rnd.items():
            check_variable(name, _where(path, "random"))
            cols[name] = _draw(rng, spec, n, f"{_where(path, 'random')} {name!r}")
        draws = [{name: cols[name][k] for name in cols} for k in range(n)]
    names = list(grid) + list(rnd)
    sweep = Sweep(Path(cfg_file).stem, Path(cfg_file).read_text(), seed, names, list(grid),
                  path=Path(cfg_file), companions=companions(cfg_file))
    combos = list(itertools.product(*grid.values())) if grid else [()]
    for alg, ad, combo, draw in itertools.product(algorithms, adaptive, combos, draws):
        vars_ = {**dict(zip(grid, combo)), **draw}
        kw = json.loads(json.dumps(base))
        for name, v in vars_.items():
            apply_variable(kw, name, v)
        sweep.runs.append({"algorithm": alg, "adaptive": ad, "vars": vars_, "kw": kw})
    _validate(sweep)
    return sweep


def engine_base(data, path) -> dict:
    """The sweep (or tune) file's ``engine``: "model" or "mujoco" (then the runs' mode is the
    deployed one unless the file says otherwise); its options are ``engine_options.<key>``."""
    if "engine" not in data:
        return {}
    if data["engine"] not in ENGINES:
        raise ConfigError(f"{path}: engine must be one of {list(ENGINES)}, got {data['engine']!r}")
    out = {"engine": data["engine"]}
    if data["engine"] == "mujoco" and "mode" not in data:
        out["mode"] = "deployed"
    return out


def waypoint_reference(data, cfg_file, path) -> dict:
    """The sweep (or tune) file's ``waypoints`` (rows, or a CSV beside the sweep file) and ``method``
    as the path's table in plain lists (:meth:`runtime.Trajectory.to_dict`; runs travel as JSON)."""
    from runtime.paths.waypoints import from_waypoints
    w = data["waypoints"]
    if isinstance(w, str):
        w = str(Path(path).parent / w) if not Path(w).is_absolute() else w
        if not Path(w).is_file():
            raise ConfigError(f"{path}: waypoints: no file {w!r}")
    elif not isinstance(w, list):
        raise ConfigError(f"{path}: waypoints must be rows of numbers or a CSV file, got {w!r}")
    return from_waypoints(cfg_file, w, data.get("method", "through")).to_dict()


def _validate(sweep: Sweep):
    """Prepare every run in the client (builds the library once) and make the runtime's own
    pre-flight checks (runtime.preflight): bad values end here, before anything runs."""
    import runtime
    for r in sweep.runs:
        kw = dict(r["kw"])
        opts = {k: kw.pop(k) for k in RUN_OPTIONS if k in kw}
        try:
            s = runtime.prepare(str(sweep.path), r["algorithm"], r["adaptive"], **kw)
            runtime.preflight(s, runtime.SimOptions(**opts))
        except runtime.ToolchainError as exc:
            raise ConfigError(f"sweep run {r['algorithm']}/{'adaptive' if r['adaptive'] else 'fixed'} "
                              f"{r['vars']}: {exc}") from None
        except TypeError as exc:
            raise ConfigError(f"sweep run {r['vars']}: {exc}") from None
        r["key"] = hashlib.sha256(json.dumps(
            {"fp": s.lib.meta["fingerprint"], "alg": r["algorithm"], "ad": r["adaptive"], "kw": r["kw"]},
            sort_keys=True).encode()).hexdigest()[:20]


# -- running ------------------------------------------------------------------------------

COMPANION_KEYS = (("model", "urdf"), ("engine", "mjcf"), ("trajectory", "waypoints"))


def companions(cfg_file) -> dict:
    """The files a plant file names by a path relative to its folder (a URDF, an MJCF, a
    waypoint CSV, in the folder or below it): relative name -> text, for workers that get the
    plant file as text. Each is opened here, before any run (ConfigError naming it if it
    cannot be); a name that leaves the folder (``..``) is refused."""
    from codegen.plant import config as cfgmod
    cfgmod.load(str(cfg_file))                       # the plant file itself is valid
    data = tomllib.loads(Path(cfg_file).read_text())
    out = {}
    for table, key in COMPANION_KEYS:
        n = (data.get(table) or {}).get(key)
        if not isinstance(n, str) or Path(n).is_absolute() or ":" in n:
            continue                   # rows, absolute paths, packages (example-robot-data:...): as they are
        if ".." in Path(n).parts:
            raise ConfigError(f"{cfg_file} [{table}] {key}: {n!r} leaves the plant file's folder; a sweep "
                              "sends the files beside the plant file (or below it) to its workers: move the "
                              "file there or give its absolute path")
        f = Path(cfg_file).parent / n
        try:
            out[Path(n).as_posix()] = f.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{cfg_file} [{table}] {key}: cannot read {str(f)!r} "
                              f"({getattr(exc, 'strerror', None) or exc})") from None
    return out


def config_dir_for(name: str, text: str, files: dict | None = None) -> str:
    """A worker-local folder holding the sweep's plant file and the ``files`` beside it
    (name -> text; workers may be on other machines)."""
    import tempfile
    files = {f"{name}.toml": text, **(files or {})}
    digest = hashlib.sha256(json.dumps(files, sort_keys=True).encode()).hexdigest()[:16]
    base = private_folder(Path(tempfile.gettempdir()) / f"actcrc-sweep-configs-{os.getuid()}")
    d = base / digest
    for fname, content in files.items():
        f = d / fname
        if not f.is_file() or f.is_symlink() or f.read_text() != content:
            f.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
            write_text(f, content)
    return str(d)


def run_batch(plant: str, config_text: str, runs: list[dict], files: dict | None = None) -> list[dict]:
    """Simulate a batch of runs (in a worker); returns one result row per run. ``files``: the
    plant file's companions (:func:`companions`)."""
    import runtime
    cdir = config_dir_for(plant, config_text, files)
    rows = []
    for r in runs:
        kw = dict(r["kw"])
        t0 = time.perf_counter()
        row = {"key": r["key"], "algorithm": r["algorithm"], "adaptive": r["adaptive"], **r["vars"]}
        try:
            run = runtime.simulate(plant, r["algorithm"], r["adaptive"], config_dir=cdir, **kw)
            row["status"] = "ok"
        except runtime.SimulationError as err:
            run = err.result
            row["status"] = str(err).split(": ", 1)[-1]
        except runtime.ToolchainError as err:
            run = None
            row["status"] = f"error: {err}"
        row.update(_measures(run))
        row["wall_s"] = time.perf_counter() - t0
        rows.append(row)
    return rows


def _measures(run) -> dict:
    """The row's measures of a run (runtime.metrics; the columns of runs.parquet)."""
    from runtime import metrics
    if run is None or len(run.t) == 0:
        return {"final_error": math.nan}
    out = {"final_error": metrics.final_error(run)}
    peak, act = metrics.peak_inputs(run), metrics.activity(run)
    for j, u in enumerate(run.input_names):
        out[f"peak_{u}"] = float(peak[j])
        out[f"activity_{u}"] = float(act[j])
    for j, p in enumerate(run.meta["p"]):
        out[f"p_hat.{p}"] = float(run.p_hat[-1, j]) if run.adaptive else math.nan
    return out


def dask_client(scheduler=None, workers=None):
    """(client, cluster): a client of the scheduler at ``scheduler``, or of a local cluster of ``workers`` processes (cluster None for an existing scheduler)."""
    from dask.distributed import Client, LocalCluster
    if scheduler:
        return Client(scheduler, timeout="20s"), None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None)
    return Client(cluster), cluster


def save_figure(fig, path: Path, dpi: int):
    """``fig`` written to ``path`` through `codegen.files.atomic_path` (and closed, written or not)."""
    import matplotlib.pyplot as plt
    try:
        legible.save(fig, path, dpi=dpi)
    finally:
        plt.close(fig)


def _read_table(path: Path):
    import pyarrow.parquet as pq
    return pq.read_table(path).to_pylist() if path.exists() else []


def _write_table(path: Path, rows: list[dict], seed):
    import pyarrow as pa
    import pyarrow.parquet as pq
    cols = sorted({k for r in rows for k in r}, key=lambda c: (c not in ("key", "algorithm", "adaptive"), c))
    table = pa.Table.from_pylist([{c: r.get(c) for c in cols} for r in rows])
    table = table.append_column("seed", pa.array([seed] * len(rows), pa.int64())) \
        if "seed" not in cols else table
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def run_sweep(sweep: Sweep, out, scheduler=None, workers=None, batch=None, progress=True,
              client=None) -> list[dict]:
    """Run the missing runs of ``sweep`` on Dask; write ``out/runs.parquet``; returns all rows.

    ``client``: an existing ``dask.distributed.Client`` (else one is made: ``scheduler`` or a
    local cluster of ``workers`` processes)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "runs.parquet"
    done = {r["key"]: r for r in _read_table(path)}
    todo = [r for r in sweep.runs if r["key"] not in done]
    rows = [done[r["key"]] for r in sweep.runs if r["key"] in done]
    if todo:
        own = client is None
        client, cluster = dask_client(scheduler, workers) if own else (client, None)
        try:
            nw = max(len(client.scheduler_info()["workers"]), 1)
            size = batch or max(1, min(50, math.ceil(len(todo) / (4 * nw))))
            batches = [todo[i:i + size] for i in range(0, len(todo), size)]
            from dask.distributed import as_completed
            futures = [client.submit(run_batch, sweep.plant, sweep.config_text, b, sweep.companions, pure=False)
                       for b in batches]
            bar = _progress(len(todo), progress)
            last_flush = time.monotonic()
            try:
                for fut in as_completed(futures):
                    new = fut.result()
                    rows += new
                    bar(len(new))
                    if time.monotonic() - last_flush > 0.5:
                        _write_table(path, _strip(rows), sweep.seed)
                        last_flush = time.monotonic()
            finally:
                _write_table(path, _strip(rows), sweep.seed)
                bar(0, close=True)
        finally:
            if own:
                client.close()
            if cluster is not None:
                cluster.close()
    order = {r["key"]: i for i, r in enumerate(sweep.runs)}
    rows.sort(key=lambda r: order.get(r["key"], len(order)))
    _write_table(path, _strip(rows), sweep.seed)
    return _read_table(path)


def _strip(rows):
    return [{k: v for k, v in r.items() if k != "seed"} for r in rows]


def _progress(total, enabled):
    from tqdm import tqdm
    tty = sys.stderr.isatty()
    bar = tqdm(total=total, unit="run", disable=not (enabled and tty))
    state = {"n": 0, "next": 0.0}

    def step(k, close=False):
        state["n"] += k
        bar.update(k)
        if enabled and not tty and (close or time.monotonic() > state["next"]):
            print(f"{state['n']}/{total} runs", file=sys.stderr, flush=True)
            state["next"] = time.monotonic() + 5.0
        if close:
            bar.close()
    return step


# -- reporting ------------------------------------------------------------------------------

COLUMNS = {
    "key": "hash of the run's arguments and its library (resuming skips keys already present)",
    "algorithm": "exact or approximated", "adaptive": "true: the adaptive controller",
    "status": "ok, or why the run stopped (a bound, a non-finite value, a step-size collapse)",
    "final_error": "max abs(q_ld - q_l) over the links in the last 10 % of T [m or rad, per link]",
    "peak_<u>": "max abs(u) of input u over the run [N or Nm]",
    "activity_<u>": "RMS of the increments u_n+1 - u_n of input u in the last 10 % of T (input "
                    "chatter) [N or Nm]",
    "p_hat.<p>": "estimate of p at T (adaptive runs; NaN otherwise)",
    "wall_s": "wall time of the run [s]", "seed": "the [random] seed (null without draws)",
    "<variable>": "the value of each swept variable (grid and random)",
}


def _label(v) -> str:
    return f"{v:g}" if is_real(v) else json.dumps(v)


def _levels(rows, var):
    """The distinct values of a variable in order of first appearance, and a short label each:
    the number itself for a scalar, '#k' for a vector (listed in the summary)."""
    vals = []
    for r in rows:
        if r.get(var) not in vals:
            vals.append(r.get(var))
    scalar = all(is_real(v) for v in vals)
    if scalar:
        vals = sorted(vals)
    return vals, {json.dumps(v): (_label(v) if scalar else f"#{k + 1}") for k, v in enumerate(vals)}, scalar


def _unit(var: str, units: dict) -> str:
    """The unit of a swept variable, where the plant file or the argument tells it."""
    head, _, tail = var.partition(".")
    u = {"T": "s", "h": "s", "max_step": "s", "lowpass": "Hz"}.get(var) or (
        units.get(tail, "") if head in ("plant_params", "params", "saturation") else "")
    return f" [{u}]" if u else ""


def _error_label(units, links) -> str:
    us = sorted({units.get(c, "") for c in links} - {""})
    return f"final error [{', '.join(us)}]" if us else "final error"


def summarize(sweep: Sweep, rows: list[dict], out) -> Path:
    """``summary.md`` and plots: final_error against each swept variable (coloured by the other
    grid variable), a heat map of two grid variables, the spread over the random draws per grid
    point; every column of runs.parquet described."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import runtime
    out = Path(out)
    meta = runtime.prepare(str(sweep.path), sweep.runs[0]["algorithm"], sweep.runs[0]["adaptive"]).lib.meta \
        if sweep.runs else {"units": {}, "links": []}
    units, ylab = meta.get("units", {}), _error_label(meta.get("units", {}), meta.get("links", []))
    groups = sorted({(r["algorithm"], r["adaptive"]) for r in rows})
    levels = {v: _levels(rows, v) for v in sweep.variables}
    figs = [_plot_against(plt, sweep, rows, groups, levels, v, units, ylab, out) for v in sweep.variables]
    if len(sweep.grid) == 2:
        figs += _heatmaps(plt, sweep, rows, groups, levels, units, out, meta.get("links", []))
    if sweep.seed is not None:
        figs.append(_draws_histogram(plt, sweep, rows, groups, levels, ylab, out))
    path = out / "summary.md"
    return write_text(path, _summary_text(sweep, rows, groups, levels, figs))


def _group_label(g):
    return f"{g[0]}, {'adaptive' if g[1] else 'fixed'}"


def _plot_against(plt, sweep, rows, groups, levels, v, units, ylab, out) -> str:
    from matplotlib.ticker import FixedLocator
    vals, labels, scalar = levels[v]
    other = next((g for g in sweep.grid if g != v), None)
    fig, ax = plt.subplots(figsize=(7.3, 4.2))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    marks = "osD^v<>"
    ov, olab, _ = levels[other] if other else ([None], {json.dumps(None): ""}, True)
    for gi, g in enumerate(groups):
        for oi, o in enumerate(ov):
            pts = [(r[v] if scalar else vals.index(r[v]), r["final_error"]) for r in rows
                   if (r["algorithm"], r["adaptive"]) == g and r["status"] == "ok"
                   and (other is None or r.get(other) == o)]
            if pts:
                x, y = zip(*pts)
                lab = _group_label(g) + (f", {other} = {olab[json.dumps(o)]}" if other else "")
                ax.scatter(x, y, s=16, marker=marks[gi % len(marks)], color=colors[oi % len(colors)],
                           label=lab)
    if not scalar:
        ax.xaxis.set_major_locator(FixedLocator(range(len(vals))))
        ax.set_xticklabels([labels[json.dumps(x)] for x in vals])
    ax.set(xlabel=v + _unit(v, units) + ("" if scalar else " (values listed in summary.md)"),
           ylabel=f"{ylab}\n(max |q_ld - q_l|, last 10 % of T)", yscale="log",
           title=f"{Path(sweep.plant).stem}: final error against {v}")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=9)
    fig.tight_layout()
    name = f"final_error_vs_{v.replace('.', '_')}.png"
    save_figure(fig, out / name, 90)
    plt.close(fig)
    return name


def _heatmaps(plt, sweep, rows, groups, levels, units, out, meta_links=()) -> list[str]:
    """log10 of the final error over the two grid variables (the median over random draws)."""
    a, b = sweep.grid
    (xa, la, _), (xb, lb, _) = levels[a], levels[b]
    names = []
    for g in groups:
        sub = [r for r in rows if (r["algorithm"], r["adaptive"]) == g]
        Z = np.full((len(xb), len(xa)), np.nan)
        for i, vb in enumerate(xb):
            for j, va in enumerate(xa):
                e = [r["final_error"] for r in sub if r.get(a) == va and r.get(b) == vb and r["status"] == "ok"]
                if e:
                    Z[i, j] = np.log10(np.median(e))
        fig, ax = plt.subplots(figsize=(6, 4.5))
        im = ax.imshow(Z, origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(xa)), [la[json.dumps(x)] for x in xa])
        ax.set_yticks(range(len(xb)), [lb[json.dumps(x)] for x in xb])
        med = "\n(median over the random draws)" if sweep.seed is not None else ""
        ax.set(xlabel=a + _unit(a, units), ylabel=b + _unit(b, units),
               title=f"{Path(sweep.plant).stem}, {_group_label(g)}:\nlog10 final error{med}")
        fig.colorbar(im, ax=ax, label=f"log10 {_error_label(units, meta_links)}")
        fig.tight_layout()
        name = f"heatmap_{g[0]}_{'adaptive' if g[1] else 'fixed'}.png"
        save_figure(fig, out / name, 90)
        plt.close(fig)
        names.append(name)
    return names


def _draws_histogram(plt, sweep, rows, groups, levels, ylab, out) -> str:
    """The spread of the final error over the random draws: one row per grid point, a dot per
    draw, one colour per algorithm."""
    from matplotlib.ticker import NullFormatter
    cells = sorted({json.dumps([r.get(g) for g in sweep.grid]) for r in rows})
    fig, ax = plt.subplots(figsize=(7.3, 1.2 + 0.45 * len(cells) * max(len(groups), 1)))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    ticks, names = [], []
    for ci, c in enumerate(cells):
        vals = json.loads(c)
        for gi, g in enumerate(groups):
            e = [r["final_error"] for r in rows if (r["algorithm"], r["adaptive"]) == g and r["status"] == "ok"
                 and [r.get(k) for k in sweep.grid] == vals]
            y = ci * (len(groups) + 0.5) + gi
            ax.scatter(e, [y] * len(e), s=18, color=colors[gi % len(colors)],
                       label=_group_label(g) if ci == 0 else None)
        ticks.append(ci * (len(groups) + 0.5) + (len(groups) - 1) / 2)
        names.append(", ".join(f"{k} = {levels[k][1][json.dumps(x)]}" for k, x in zip(sweep.grid, vals))
                     or "all draws")
    n = max(sum(1 for r in rows if [r.get(k) for k in sweep.grid] == json.loads(c)) for c in cells) \
        // max(len(groups), 1)
    ax.set_yticks(ticks, names, fontsize=9)
    ax.set_xscale("log")
    ax.xaxis.set_minor_formatter(NullFormatter())       # a narrow log range labels its minor ticks over each other
    ax.set(xlabel=ylab)
    fig.suptitle(f"{Path(sweep.plant).stem}: final error over {n} random draws per grid point\n"
                 f"(seed {sweep.seed}; one row per grid point and algorithm)", fontsize=10)
    ax.grid(True, axis="x", which="both", alpha=0.3)
    ax.legend(fontsize=9)
    fig.tight_layout()
    save_figure(fig, out / "final_error_distribution.png", 90)
    plt.close(fig)
    return "final_error_distribution.png"


def _summary_text(sweep, rows, groups, levels, figs) -> str:
    ok = [r for r in rows if r["status"] == "ok"]
    lines = [f"# Sweep of `{sweep.plant}`", "",
             f"{len(rows)} runs ({len(ok)} ok, {len(rows) - len(ok)} stopped); grid variables: "
             f"{', '.join(f'`{v}`' for v in sweep.grid) or 'none'}; random variables: "
             f"{', '.join(f'`{v}`' for v in sweep.variables if v not in sweep.grid) or 'none'}"
             + (f" (seed {sweep.seed})" if sweep.seed is not None else "") + ".", "",
             "| algorithm | adaptive | runs | ok | median final error | worst final error |", "|---|---|---|---|---|---|"]
    for g in groups:
        sub = [r for r in rows if (r["algorithm"], r["adaptive"]) == g]
        e = [r["final_error"] for r in sub if r["status"] == "ok"]
        lines.append(f"| {g[0]} | {g[1]} | {len(sub)} | {len(e)} | "
                     f"{np.median(e) if e else math.nan:.3e} | {max(e) if e else math.nan:.3e} |")
    vec = [v for v in sweep.grid if not levels[v][2]]
    for v in vec:
        lines += ["", f"Values of `{v}` in the figures:", ""] + [
            f"- {levels[v][1][json.dumps(x)]}: `{json.dumps(x)}`" for x in levels[v][0]]
    bad = [r for r in rows if r["status"] != "ok"]
    if bad:
        lines += ["", "Stopped runs:", ""] + [f"- {r['algorithm']} {r['adaptive']} "
                                              f"{ {v: r.get(v) for v in sweep.variables} }: {r['status']}"
                                              for r in bad[:20]]
    lines += ["", "## runs.parquet", "",
              "One row per run (read it with `pandas.read_parquet` or `pyarrow.parquet.read_table`):", "",
              "| column | meaning |", "|---|---|"] + [f"| `{k}` | {v} |" for k, v in COLUMNS.items()]
    lines += [""] + [f"![{f}]({f})" for f in figs]
    return "\n".join(lines) + "\n"


def sweep(file, out="results/sweep", scheduler=None, workers=None, progress=True):
    """Load, run (resuming) and summarize a sweep file; returns the rows of runs.parquet."""
    s = load_sweep(file)
    rows = run_sweep(s, out, scheduler=scheduler, workers=workers, progress=progress)
    summarize(s, rows, out)
    return rows
