"""Stage 2, the energy path: a plant's ``[model]`` table in (coordinates, bodies, energies,
transmissions, parsed by the expression grammar of ``expr``), its SymPy dynamics out (H, C,
g, the stiffness and input matrices by Lagrange's equations) and the regressor W_r of a
parameterization that enters linearly."""
