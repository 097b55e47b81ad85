"""Names shared by the generator and the runtime (no SymPy, no CasADi), and the one registry
that says what each algorithm is and can do: nothing else compares an algorithm's name.
"""
from __future__ import annotations

from dataclasses import dataclass

MEASUREMENTS = ("plant", "model")


@dataclass(frozen=True)
class Mode:
    """An integration mode of the closed loop: what its compiled loop does, declared once.

    ``held_input``: the controller runs at the samples and its input is held over the step;
    ``variable_step``: Dormand-Prince 5(4) at a tolerance (rtol, atol, max_step; the run keeps
    its accepted steps and counts); ``deployed``: the exported controller with its own Euler
    step, whose measurements sensors may degrade; ``step``: the prefix of the compiled step
    (and of its loop ``run_<step>_<variant>``) of the mode, or of the fixed step its step-size
    check linearizes."""
    name: str
    held_input: bool
    variable_step: bool
    deployed: bool
    step: str


# how the deployed controller advances its own states between samples: its params' ``update``
UPDATES = {"euler": 0, "ab2": 1}

MODES = {"sampled": Mode("sampled", held_input=True, variable_step=False, deployed=False, step="step"),
         "continuous": Mode("continuous", held_input=False, variable_step=False, deployed=False, step="stepc"),
         "deployed": Mode("deployed", held_input=True, variable_step=False, deployed=True, step="step"),
         "variable": Mode("variable", held_input=False, variable_step=True, deployed=False, step="stepv")}


def mode(name: str) -> Mode:
    """The registry's entry of a mode name (KeyError for an unknown one)."""
    return MODES[name]


@dataclass(frozen=True)
class Algorithm:
    """An acceleration source of the law (thesis 3.3 against 4.6).

    ``differences``: the link accelerations and the motor reference's acceleration come from
    two-point differences over the sample period (a memory z, optionally low-passed);
    ``measured``: they are measured (ideal, from the true plant, or from the controller's
    model), so the deployed controller reads qdd_l, q3_l. ``modes``: the integration modes the
    variant runs in; ``needs_elastic``: it exists only for a plant with elastic transmissions.
    The derivation's part of each algorithm is its acceleration source (codegen/derive/sources.py)."""
    name: str
    differences: bool
    measured: bool
    modes: tuple
    needs_elastic: bool

    @property
    def accelerations(self) -> bool:
        """Whether the law has link accelerations: measured, or two-point differences."""
        return self.measured or self.differences

    def takes_measurements(self, elastic: bool, measurement: str = "plant") -> bool:
        """Whether the deployed controller reads measured qdd_l, q3_l (beside q, qd)."""
        return self.measured and elastic and measurement == "plant"

    def capabilities(self, adaptive: bool, elastic: bool, measurement: str = "plant",
                     remedies=(), law: str = "gradient") -> dict:
        """What a variant of this algorithm declares in meta.json (read by every consumer);
        ``remedies``: the remedies it was generated with (projection, freeze, lowpass);
        ``law``: an adaptive variant's law (codegen.derive.adaptation.LAWS), ``laws`` every law it
        can take."""
        modes = [m for m in self.modes if not MODES[m].deployed or measurement == "plant"]
        return {"algorithm": self.name, "adaptive": bool(adaptive), "measurement": measurement,
                "takes_measurements": self.takes_measurements(elastic, measurement),
                "differences": self.differences, "modes": modes,
                "deployable": measurement == "plant", "remedies": list(remedies),
                "adaptation": law if adaptive else None,
                "laws": self.laws(elastic, measurement) if adaptive else []}

    def laws(self, elastic: bool, measurement: str = "plant") -> list:
        """The adaptive laws an adaptive variant of this algorithm can take (each a library)."""
        from codegen.plant.config import LAW_GAINS, law_refusal
        return [law for law in LAW_GAINS if law_refusal(law, self.name, self.accelerations, measurement, elastic) is None]


REGISTRY = {
    "exact": Algorithm("exact", differences=False, measured=True,
                       modes=("sampled", "continuous", "deployed", "variable"), needs_elastic=False),
    "approximated": Algorithm("approximated", differences=True, measured=False,
                              modes=("sampled", "deployed", "variable"), needs_elastic=True),
}
ALGORITHMS = tuple(REGISTRY)     # the shipped ones (a registered algorithm is in REGISTRY)


def algorithm(name: str) -> Algorithm:
    """The registry's entry of an algorithm name (KeyError for an unknown one)."""
    return REGISTRY[name]


def algorithms_for(elastic: bool) -> list[str]:
    """The algorithms a plant has: every one for an elastic plant, the measured ones for a rigid."""
    return [n for n, a in REGISTRY.items() if elastic or not a.needs_elastic]


def variant_name(algorithm: str, adaptive: bool, measurement: str = "plant") -> str:
    """Name of a controller variant: ``exact_adaptive``, ``approximated_fixed``, ``exact_fixed_model``."""
    base = f"{algorithm}_{'adaptive' if adaptive else 'fixed'}"
    return base + ("_model" if measurement == "model" else "")


# theta's blocks of the true plant (the simulation's, never the controller's)
PLANT_BLOCKS = ("plant", "vary_amp", "vary_omega", "vary_change", "vary_at", "vary_over", "friction")


def step_name(variant: str, mode_name: str) -> str:
    """Name of the compiled step of a variant in a mode (and of its loop ``run_<name>``;
    the variable-step mode has a loop only; the deployed mode's step check uses the sampled one)."""
    return f"{MODES[mode_name].step}_{variant}"
