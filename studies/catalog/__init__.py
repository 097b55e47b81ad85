"""The thesis's experiments (configs/experiments.toml): run, measure, plot; one module per
chapter (``chapter2``, ``chapter3``, ``chapter4``, ``algorithms`` for 4.7-4.10) and ``extras``.

Each analysis returns an :class:`~studies.catalog.base.Outcome`: measured key numbers (``values``,
for tests), rows for the report, whether the measurement agrees with the thesis's claim, a
sentence saying so, and its figure.
"""
from __future__ import annotations

import tomllib
from pathlib import Path


from codegen.plant.config import ConfigError, check_keys

from .algorithms import exact_vs_approximated, tolerance_sweep
from .base import CATALOG, Experiment, Outcome, _EXP_KEYS, _RUN_KEYS
from .chapter2 import mass_gamma, rigid_adaptive
from .chapter3 import actcrc, ctcrc, free_response, rigid_on_flexible, two_mass_ctcrc
from .chapter4 import kappa_influence, lambda_influence, lqr_gains, saturation, soft_spring, stiffness_estimate, varying_mass
from .extras import arm_payload, grasp, model_based, sensor_study
from .engines import mujoco_friction
from .friction import friction_study
from .identification import identification_study
from .observers import observer_study
from .laws import law_study
from .references import path_references


ANALYSES = {f.__name__: f for f in (model_based, 
    rigid_adaptive, mass_gamma, free_response, rigid_on_flexible, two_mass_ctcrc, ctcrc, actcrc,
    lambda_influence, kappa_influence, soft_spring, varying_mass, saturation, stiffness_estimate,
    exact_vs_approximated, tolerance_sweep, sensor_study, lqr_gains, arm_payload, grasp, path_references,
    mujoco_friction, observer_study, law_study, friction_study, identification_study)}


def run_experiment(exp: Experiment, out=Path("results") / "figures", T=None) -> Outcome:
    """Run and analyze one experiment; ``T`` shortens it (tests)."""
    return ANALYSES[exp.analysis](exp, Path(out), T)


def load_catalog(path=CATALOG) -> list[Experiment]:
    """All experiments of the catalog, validated."""
    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    out = []
    for i, e in enumerate(data.get("experiment", [])):
        where = f"{path} experiment {e.get('id', i)}"
        check_keys(e, _EXP_KEYS, where)
        for r in e.get("runs", []):
            check_keys(r, _RUN_KEYS, f"{where} run {r.get('label', '?')}")
        if e["analysis"] not in ANALYSES:
            raise ConfigError(f"{where}: unknown analysis '{e['analysis']}'")
        out.append(Experiment(e["id"], e["title"], e["claim"], e["plant"], e["analysis"],
                              float(e["T"]), e.get("runs", []), e.get("steps", []),
                              e.get("options", {})))
    return out


def get(experiment_id: str, path=CATALOG) -> Experiment:
    """The catalog's experiment of this id (ConfigError with the ids if unknown)."""
    for e in load_catalog(path):
        if e.id == experiment_id:
            return e
    raise ConfigError(f"no experiment '{experiment_id}' in {path}")
