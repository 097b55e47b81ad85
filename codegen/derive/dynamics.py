"""The plant's dynamics for the derivation, from either path: an energy plant through
Lagrange's equations (codegen.energy), a URDF arm through its recursive terms (codegen.spatial)."""
from __future__ import annotations

from codegen.plant.config import PlantConfig
from codegen.energy.lagrange import derive
from codegen.energy.model import parse_model
from codegen.energy.regressor import parameterize


def derive_plant(cfg: PlantConfig, parameterization: str | None = None, unknown=None):
    """(model, dynamics, parameterization) of a loaded config (a URDF plant's: codegen.spatial.model)."""
    if cfg.is_urdf:
        from codegen.spatial.model import derive_spatial
        return derive_spatial(cfg, unknown)
    model = parse_model(cfg.name, cfg.model, where=cfg.where)
    dyn = derive(model)
    par = parameterize(dyn, parameterization or cfg.parameterization, unknown)
    return model, dyn, par
