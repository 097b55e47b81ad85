"""Print a plant's derived matrices, plain or as LaTeX."""
from __future__ import annotations

import numpy as np
import sympy as sp

from codegen.plant import config as cfgmod
from codegen.derive.dynamics import derive_plant


def _latex_names(model):
    names = {}
    for c in model.coordinates:
        base = sp.latex(sp.Symbol(c))
        names[model.syms[f"{c}_dot"]] = rf"\dot{{{base}}}"
        names[sp.Symbol(f"{c}_r_dot", real=True)] = rf"\dot{{{base}}}_{{r}}"
        names[sp.Symbol(f"{c}_r_ddot", real=True)] = rf"\ddot{{{base}}}_{{r}}"
    return names


def show(plant: str, latex: bool = False, parameterization=None, config_dir=None) -> str:
    """Text (or LaTeX) of H, C, g, K_k, D and W_r (with its known part Y_0)."""
    cfg = cfgmod.load(plant, config_dir)
    if cfg.is_urdf:
        return show_spatial(cfg)
    model, dyn, par = derive_plant(cfg, parameterization)
    W, Y0 = par.regressor()
    items = [("H", dyn.H), ("C", dyn.C), ("g", dyn.g), ("K_k", dyn.K), ("D", dyn.D),
             (f"W_r (p = [{', '.join(par.names)}], {par.kind})", W), ("Y_0 (known part)", Y0)]
    parts = [f"plant {plant}: q = [{', '.join(model.coordinates)}], "
             f"u = [{', '.join(model.inputs)}]"]
    names = _latex_names(model)
    for title, M in items:
        if latex:
            parts.append(f"% {title}\n" + sp.latex(M, symbol_names=names))
        else:
            parts.append(f"{title} =\n{sp.pretty(M, use_unicode=False)}")
    return "\n\n".join(parts)


def show_spatial(cfg) -> str:
    """A URDF plant: its chain, what is elastic, what is estimated (and, for the base
    parameters, what was regrouped into what); its H, C, g are recursive, not printed."""
    from codegen.spatial.model import derive_spatial
    model, dyn, par = derive_spatial(cfg)
    sp_plant, T = par.spatial, par.terms
    lines = [f"plant {cfg.name}: URDF {sp_plant.arm.path}",
             f"  joints (base to tip): {', '.join(sp_plant.joints)}",
             f"  elastic: {', '.join(sp_plant.elastic) or 'none'}; gravity {sp_plant.gravity.tolist()} m/s^2",
             f"  q = [{', '.join(model.coordinates)}]", f"  u = [{', '.join(model.inputs)}]"]
    for b in sp_plant.arm.bodies:
        lines.append(f"  body of {b.joint} ({b.kind}, axis {np.round(b.axis, 6).tolist()}): "
                     f"m = {b.phi[0]:.6g} kg, links {', '.join(b.links)}")
    lines.append(f"H, C, g: recursive Newton-Euler (passivity form) in CasADi; estimates p = "
                 f"[{', '.join(par.names)}] ({par.kind})")
    if T.base is not None:
        lines.append(T.base.report())
    return "\n".join(lines)
