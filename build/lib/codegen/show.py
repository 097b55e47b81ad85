"""Print a plant's derived matrices, plain or as LaTeX."""
from __future__ import annotations

import sympy as sp

from . import config as cfgmod
from .build import derive_plant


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
