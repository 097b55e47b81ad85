"""Names shared by the generator and the runtime (no SymPy, no CasADi)."""

ALGORITHMS = ("exact", "approximated")
MEASUREMENTS = ("plant", "model")


def variant_name(algorithm: str, adaptive: bool, measurement: str = "plant") -> str:
    """Name of a controller variant: ``exact_adaptive``, ``approximated_fixed``, ``exact_fixed_model``."""
    base = f"{algorithm}_{'adaptive' if adaptive else 'fixed'}"
    return base + ("_model" if measurement == "model" else "")


def step_name(variant: str, mode: str) -> str:
    """Name of the compiled step of a variant in a mode (and of its loop ``run_<name>``;
    the variable-step mode has a loop only)."""
    return f"{ {'continuous': 'stepc', 'variable': 'stepv'}.get(mode, 'step')}_{variant}"
