"""Numerical limits shared by the generator and the runtime (no SymPy, no CasADi)."""

# det(H_ll) / prod(diag H_ll) at or below this: the model's link inertia matrix is singular
SINGULAR_REL_DET = 1e-9
