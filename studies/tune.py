"""Gain tuning with Optuna (CMA-ES in log space), trials evaluated on the sweep's Dask engine.

A tune file names the plant and variant, the run (``T``, ``h``, fixed overrides in
``[set]``), one or several ``[[scenario]]`` tables (a robust design: the cost is their
mean), the search box of every gain (``[bounds]``: Lambda, kappa, Gamma, each ``[low,
high]``, searched log-uniformly per element) and the cost's weights (``[cost]``)::

    J = mean over scenarios of ( int_0^T sum_links e(t)^2 dt + input_weight * sum_inputs max|u| )

A run that stops (diverges) costs ``penalty``. The study lives in an SQLite file, so an
interrupted tuning resumes where it stopped.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from codegen.files import write_text
from codegen.plant.config import ConfigError, check_keys, config_path, is_real, number

from .sweep import (RUN_OPTIONS, apply_variable, check_variable, companions, config_dir_for, dask_client,
                    engine_base, read_toml, waypoint_reference)

_TOP = {"plant", "algorithm", "adaptive", "T", "h", "trials", "seed", "set", "scenario", "bounds", "cost",
        "batch", "waypoints", "method", "engine", "mode", "adaptation"}
_COST = {"error_weight", "input_weight", "penalty"}


def load_tune(path) -> dict:
    """A validated tune file as a dict (plant file text, base kwargs, scenarios, bounds, cost)."""
    path = Path(path)
    data = read_toml(path, "tune file")
    check_keys(data, _TOP, str(path))
    if "plant" not in data:
        raise ConfigError(f"{path}: missing key 'plant'")
    cfg_file = config_path(data["plant"])
    import runtime
    algorithm, adaptive = data.get("algorithm", "exact"), data.get("adaptive", True)
    base = {k: data[k] for k in ("T", "h", "mode", "adaptation") if k in data}
    base.update(engine_base(data, path))
    if "waypoints" in data:              # every trial's runs follow this path (a table)
        base["reference"] = waypoint_reference(data, cfg_file, path)
    elif "method" in data:
        raise ConfigError(f"{path}: 'method' belongs to 'waypoints', which the file does not give")
    for name, v in data.get("set", {}).items():
        check_variable(name, f"{path} [set]")
        apply_variable(base, name, v)
    scenarios = data.get("scenario", [{}])
    if not isinstance(scenarios, list) or not scenarios:
        raise ConfigError(f"{path}: [[scenario]] must be one or more tables")
    runs = []
    for i, sc in enumerate(scenarios):
        kw = json.loads(json.dumps(base))
        for name, v in sc.items():
            check_variable(name, f"{path} scenario {i}")
            apply_variable(kw, name, v)
        runs.append(kw)
    s = runtime.prepare(str(cfg_file), algorithm, adaptive,
                        **{k: v for k, v in runs[0].items() if k not in RUN_OPTIONS})
    sizes = {k: len(v) for k, v in s.gains.items()}
    bounds = data.get("bounds", {})
    check_keys(bounds, set(sizes), f"{path} [bounds]")
    if not bounds:
        raise ConfigError(f"{path} [bounds]: name the gains to tune, e.g. Lambda = [0.5, 20.0]")
    for g, b in bounds.items():
        if not (isinstance(b, list) and len(b) == 2 and all(is_real(x) for x in b) and 0 < b[0] < b[1]):
            raise ConfigError(f"{path} [bounds] {g}: expected [low, high] with 0 < low < high, got {b!r}")
    cost = {"error_weight": 1.0, "input_weight": 0.0, "penalty": 1e6, **data.get("cost", {})}
    check_keys(cost, _COST, f"{path} [cost]")
    for k, v in cost.items():
        number(v, f"{path} [cost] {k}", nonnegative=True)
    trials = data.get("trials", 50)
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise ConfigError(f"{path}: 'trials' must be a positive integer, got {trials!r}")
    return {"plant": Path(cfg_file).stem, "config_text": Path(cfg_file).read_text(), "path": str(cfg_file),
            "files": companions(cfg_file),
            "algorithm": algorithm, "adaptive": adaptive, "runs": runs, "bounds": bounds,
            "sizes": sizes, "defaults": s.gains, "cost": cost, "trials": trials,
            "seed": data.get("seed", 0), "batch": data.get("batch")}


def evaluate(plant: str, config_text: str, algorithm: str, adaptive: bool, runs: list, gains: dict,
             cost: dict, files: dict | None = None) -> dict:
    """Cost of one gain set over the scenarios (in a worker): J and the per-scenario measures;
    ``files``: the plant file's companions (studies.sweep.companions)."""
    import runtime
    from runtime import metrics
    cdir = config_dir_for(plant, config_text, files)
    parts = []
    for kw in runs:
        kw = {**kw, "gains": {**kw.get("gains", {}), **gains}}
        try:
            r = runtime.simulate(plant, algorithm, adaptive, config_dir=cdir, **kw)
        except runtime.SimulationError as err:
            parts.append({"status": str(err).split(": ", 1)[-1],
                          "J": cost["penalty"]})
            continue
        e2 = metrics.integral_squared_error(r)
        peak = float(metrics.peak_inputs(r).sum())
        parts.append({"status": "ok", "ise": e2, "peak_u": peak, "final_error": metrics.final_error(r),
                      "J": cost["error_weight"] * e2 + cost["input_weight"] * peak})
    return {"J": float(np.mean([p["J"] for p in parts])), "scenarios": parts}


def _suggest(trial, spec):
    gains = {}
    for g, (lo, hi) in spec["bounds"].items():
        gains[g] = [trial.suggest_float(f"{g}[{i}]", lo, hi, log=True) for i in range(spec["sizes"][g])]
    return gains


def tune(file, out="results/tune", scheduler=None, workers=None, storage=None, progress=True,
         trials=None) -> dict:
    """Run (or resume) the study of a tune file; write ``out/tune.md``; returns the best gains.
    ``trials``: how many trials in all (default: the file's ``trials``)."""
    import optuna
    spec = load_tune(file)
    if trials is not None:
        if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
            raise ConfigError(f"trials must be a positive whole number, got {trials!r}")
        spec["trials"] = trials
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    storage = storage or f"sqlite:///{(out / 'study.db').resolve()}"
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    name = f"{spec['plant']}-{spec['algorithm']}-{'adaptive' if spec['adaptive'] else 'fixed'}"
    study = optuna.create_study(study_name=name, storage=storage, load_if_exists=True, direction="minimize",
                                sampler=optuna.samplers.CmaEsSampler(seed=spec["seed"], warn_independent_sampling=False))
    done = len([t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE])
    if not study.trials:               # the search starts from the config's gains (within the bounds)
        study.enqueue_trial({f"{g}[{i}]": min(max(v, lo), hi) for g, (lo, hi) in spec["bounds"].items()
                             for i, v in enumerate(spec["defaults"][g])})
    client, cluster = dask_client(scheduler, workers)
    try:
        k = spec["batch"] or max(len(client.scheduler_info()["workers"]), 1)
        args = (spec["plant"], spec["config_text"], spec["algorithm"], spec["adaptive"], spec["runs"])
        base = client.submit(evaluate, *args, spec["defaults"], spec["cost"], spec["files"], pure=False)
        while done < spec["trials"]:
            trials = [study.ask() for _ in range(min(k, spec["trials"] - done))]
            gains = [_suggest(t, spec) for t in trials]
            futs = [client.submit(evaluate, *args, g, spec["cost"], spec["files"], pure=False) for g in gains]
            for t, f in zip(trials, futs):
                res = f.result()
                t.set_user_attr("scenarios", res["scenarios"])
                study.tell(t, res["J"])
            done += len(trials)
            if progress:
                print(f"{done}/{spec['trials']} trials, best J = {study.best_value:.6g}", flush=True)
        default = base.result()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    best = study.best_trial
    tuned = {g: [best.params[f"{g}[{i}]"] for i in range(spec["sizes"][g])] for g in spec["bounds"]}
    report = _report(spec, study, tuned, default, best, out)
    return {"gains": {**spec["defaults"], **tuned}, "J": best.value, "default_J": default["J"],
            "improved": best.value < default["J"], "report": report, "trials": len(study.trials),
            "adaptive": spec["adaptive"]}


def toml_snippet(gains: dict) -> str:
    """The gains as TOML lines for a plant file's ``[gains.adaptive]``."""
    return "\n".join(f"{g} = [{', '.join(f'{x:.6g}' for x in v)}]" for g, v in gains.items())


def _report(spec, study, tuned, default, best, out: Path) -> Path:
    rows = ["| scenario | gains | status | integral of e^2 [m^2 s or rad^2 s] | sum of peak inputs [N, Nm] | final error [m or rad] | J |",
            "|---|---|---|---|---|---|---|"]
    for label, res in (("config", default), ("tuned", {"J": best.value,
                                                               "scenarios": best.user_attrs["scenarios"]})):
        for i, p in enumerate(res["scenarios"]):
            rows.append(f"| {i} {json.dumps(spec['runs'][i].get('plant_params', {}))} | {label} | {p['status']} | "
                        f"{p.get('ise', math.nan):.4g} | {p.get('peak_u', math.nan):.4g} | "
                        f"{p.get('final_error', math.nan):.3e} | {p['J']:.4g} |")
    text = "\n".join([
        f"# Gain tuning: {spec['plant']}, {spec['algorithm']} {'adaptive' if spec['adaptive'] else 'non-adaptive'}",
        "", f"Optuna CMA-ES in log space, {len(study.trials)} trials, cost weights {spec['cost']}; "
        f"fixed settings {json.dumps({k: v for k, v in spec['runs'][0].items() if k != 'plant_params'})}.", "",
        f"Best J = {best.value:.6g} against {default['J']:.6g} with the config's gains "
        "(the search starts from them).", "",
        "Config's gains:", "", "```toml", toml_snippet(spec["defaults"]), "```", "",
        *(["Tuned gains (paste into the plant's [gains] table):", "", "```toml",
           toml_snippet({**spec["defaults"], **tuned}), "```"] if best.value < default["J"] else
          ["The config's gains are the best found: nothing to paste."]), "", *rows, ""])
    return write_text(out / "tune.md", text)
