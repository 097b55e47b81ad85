"""The documentation site's generated pages (``make docs``): the reference of plant, sweep and
tune files from the validators' own key tables (a key the loader accepts without a line here is
an error), the run options from ``RunSpec`` and ``SimOptions``, the command line from its parser
and the C API from an export's header; and the tutorials run, block by block, in a scratch folder,
their figures copied into ``docs/tutorials/figures``.

``python -m actcrc.docsite pages`` writes the reference pages; ``... tutorials`` runs the
tutorials. Neither the pages nor the figures are committed (``.gitignore``)."""
from __future__ import annotations

import contextlib
import dataclasses
import inspect
import io
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

from actcrc import tutorial_pages
from codegen.files import write_text
from codegen.plant import config, friction, urdf_plant
from codegen.plant.config import ENGINE_KEYS, LAW_GAINS, RATE_LIMITS, WAYPOINT_METHODS
from runtime.results import legible

DOCS = config.ROOT / "docs"
REF = DOCS / "reference"
TUTORIALS = DOCS / "tutorials"

# (type, unit, default, meaning) of every key, by table; "names" tables take user names as keys
KEYS = {
    "top level": {
        "model": ("table", "", "required", "the plant's description (an energy plant or a URDF arm)"),
        "parameters": ("table of numbers", "SI", "required", "the physical parameters' values, by name"),
        "trajectory": ("table", "", "required unless waypoints", "the desired path's parameters, or `waypoints` and `method`"),
        "gains": ("table", "", "required", "`[gains.fixed]`, `[gains.adaptive]` and one table per adaptive law"),
        "estimate": ("table", "", "the model's values", "`start`: the estimates' initial values"),
        "simulation": ("table", "", "h = 1e-3, T = 10", "the default step, length and start of a run"),
        "saturation": ("table or \"urdf\"", "N or Nm", "none", "input name = limit of its magnitude"),
        "limits": ("table", "rad, rad/s, ...", "none", "the links' position, velocity, acceleration, jerk, snap limits"),
        "sensors": ("table", "", "the whole state", "`measured`: the sensor set the deployed controller reads"),
        "adaptation": ("table", "", "law = \"gradient\"", "`law`: the adaptive law of adaptive runs"),
        "engine": ("table", "", "name = \"model\"", "the plant a run closes its loop on, and what MuJoCo adds"),
        "friction": ("table", "", "none", "the plant's friction (smooth Coulomb and viscous) and what the law does with it"),
    },
    "[model] of an energy plant": {
        "coordinates": ("list of names", "", "required", "the generalized coordinates, links first"),
        "parameters": ("list of names", "", "required", "every physical parameter"),
        "known": ("list of names", "", "all but unknown", "the parameters the controller knows"),
        "unknown": ("list of names", "", "[]", "the parameters the adaptive law estimates"),
        "lumped": ("table of expressions", "", "none", "lumped estimate = its expression in the parameters (the thesis's p); without it the unknown parameters themselves"),
        "inputs": ("table", "", "required", "input name = the coordinate it drives"),
        "gravity": ("list of expressions", "m/s^2", "none", "the gravity vector in the plant's plane or space"),
        "bodies": ("array of tables", "", "[]", "rigid bodies: mass, position, inertia, angle (see below)"),
        "kinetic": ("expression", "J", "from bodies", "a kinetic energy written out"),
        "potential": ("expression", "J", "from bodies", "a potential energy written out"),
        "transmissions": ("array of tables", "", "[]", "elastic joints: link, motor, stiffness (see below)"),
        "trajectory": ("table", "", "required", "the desired path as expressions of t (see below)"),
        "signed": ("list of names", "", "[]", "parameters that may be zero or negative"),
        "units": ("table", "", "SI by kind", "parameter or coordinate name = its unit label (figures)"),
    },
    "[model] of a URDF arm": {
        "urdf": ("path", "", "required", "the URDF file (relative to the plant file, `example-robot-data:...` or `package://<package>/...`; or a `.xacro`, expanded by the project's own grammar: properties, args, macros, includes, conditionals, blocks and arithmetic; never evaluated as Python). A `<transmission>`'s rotor inertia (Drake's `drake:rotor_inertia`) times its gear ratio squared (`drake:gear_ratio`, else ROS's `<mechanicalReduction>`) is `J_m_<joint>`'s default"),
        "packages": ("table", "", "{}", "package = \"folder\" (relative to the plant file): where `package://` URIs of the URDF and its meshes point; then `ROS_PACKAGE_PATH`, then a folder of that name above the URDF"),
        "joints": ("list of names", "", "required", "the actuated joints, base to tip"),
        "locked": ("table", "rad or m", "{}", "joint = its fixed value (merged into its parent)"),
        "elastic": ("\"all\" or list", "", "[]", "the joints with an elastic transmission (Spong's model)"),
        "gravity": ("list of 3 numbers", "m/s^2", "[0, 0, -9.81]", "gravity in the root frame"),
        "estimate": ("\"payload\", \"base\" or \"inertial\"", "", "required", "what the adaptive law estimates"),
        "payload": ("link name", "", "required for payload", "the link an unknown payload sits on"),
        "trajectory": ("table", "", "required (unless [trajectory] gives waypoints)", "the desired path as expressions of t (see below)"),
    },
    "[[model.bodies]]": {
        "name": ("text", "", "required", "the body's name (errors and figures)"),
        "mass": ("expression", "kg", "0", "its mass"),
        "position": ("list of expressions", "m", "origin", "its centre of mass in the base frame"),
        "inertia": ("expression", "kg m^2", "0", "its rotational inertia about the centre of mass"),
        "angle": ("expression", "rad", "none", "its absolute angle (planar plants)"),
    },
    "[[model.transmissions]]": {
        "link": ("coordinate", "", "required", "the link side of the elastic joint"),
        "motor": ("coordinate", "", "required", "the motor side"),
        "stiffness": ("expression", "Nm/rad or N/m", "required", "the spring's stiffness k"),
    },
    "[model.trajectory]": {
        "parameters": ("list of names", "", "[]", "the path's parameters (values in `[trajectory]`)"),
        "signed": ("list of names", "", "[]", "path parameters that may be zero or negative"),
        "define": ("table of expressions", "", "{}", "helper names for the desired expressions"),
        "desired": ("table of expressions", "rad or m", "required", "link coordinate = its desired path, an expression of t"),
    },
    "[trajectory]": {
        "<parameter>": ("number", "", "required", "a path parameter's value"),
        "waypoints": ("rows or CSV path", "rad or m", "none", "the path as data: a snap-continuous spline through them"),
        "method": (" or ".join(f'"{m}"' for m in WAYPOINT_METHODS), "", "\"through\"", "through the waypoints, or at rest at each"),
    },
    "[gains.fixed], [gains.adaptive], [gains.<law>]": {
        "Lambda": ("list, one per link", "1/s", "required", "the reference's bandwidth Lambda"),
        "kappa": ("list, one per coordinate", "Nm s/rad", "required", "the damping gain kappa"),
        "Gamma": ("number or list per estimate", "", "required (adaptive)", "the adaptation gain Gamma"),
        "sigma": ("number or list per estimate", "", "required (sigma)", "sigma-modification's pull, >= 0"),
        "nu": ("number or list per estimate", "", "required (e_modification)", "e-modification's pull, >= 0"),
        "eps_e": ("number", "rad/s", "required (e_modification)", "the smoothing of |ed_r|, > 0"),
        "p_prior": ("number or list per estimate", "", "the start estimate", "the value sigma and e pull towards"),
        "R": ("number or list, one per link", "(rad/s) / Nm", "required (composite, least_squares)",
              "the prediction error's weight"),
        "lambda_f": ("number", "rad/s", "required (composite, least_squares)",
                     "the prediction filter's bandwidth, at most pi / h"),
        "lambda_0": ("number", "1/s", "required (least_squares)", "the forgetting rate, >= 0"),
        "k_0": ("number", "", "required (least_squares)", "the bound of |P|_F, above |diag(Gamma)|_F"),
    },
    "[simulation]": {
        "h": ("number", "s", "1e-3", "the step (the sample period of the discrete controller)"),
        "T": ("number", "s", "10", "the run's length"),
        "q0": ("table", "rad or m", "0", "coordinate = its initial position (at rest)"),
        "plant_substeps": ("integer", "", "the rule's", "the plant's RK4 substeps per sample (default: the smallest m with h / m |lambda|_max <= 0.2; at most 10,000)"),
    },
    "[estimate]": {"start": ("table", "", "the model's values", "estimate = its initial value")},
    "[sensors]": {"measured": ("list of " + ", ".join(config.SENSORS), "", "the whole state", "what the robot measures")},
    "[adaptation]": {"law": (" or ".join(f'"{law}"' for law in LAW_GAINS), "", "\"gradient\"", "the adaptive law")},
    "[friction]": {
        "motor_coulomb": ("number or table per motor", "Nm", "0", "f_c of F = f_c tanh(qd / v_s) + f_v qd on each rotor (a motor named by its coordinate or its link)"),
        "motor_viscous": ("number or table per motor", "Nm s/rad", "0", "f_v on each rotor"),
        "link_coulomb": ("number or table per link", "N or Nm", "0 (a URDF's `<dynamics friction>`)", "f_c on each link"),
        "link_viscous": ("number or table per link", "N s/m or Nm s/rad", "0 (a URDF's `<dynamics damping>`)", "f_v on each link"),
        "velocity_scale": ("number or table per coordinate", "rad/s or m/s", "0.01", "v_s, where the smooth Coulomb term reaches 0.76 f_c"),
        "compensate": ("\"none\", \"model\" or \"adaptive\"", "", "\"none\"", "what the law does: nothing, cancel the friction of its model, or estimate the rotors' f_c and f_v online (from zero; gains `[gains.friction] Gamma`, one number or one per estimate, default 10; the links' friction, if any, by the model's numbers)"),
        "model": ("table", "", "the truth's", "`[friction.model]`: the law's numbers where they differ from the truth (the same keys)"),
    },
    "[gains.friction]": {
        "Gamma": ("number or list, one per estimate", "Nm/rad; Nm s^2/rad^3", str(friction.GAMMA),
                  "compensate = \"adaptive\": the gain of each rotor's f_c and f_v estimate (<motor>_coulomb, <motor>_viscous, motor by motor)"),
    },
    "[engine]": {
        "name": ("\"model\" or \"mujoco\"", "", "\"model\"", "close the loop on the model or on MuJoCo"),
        "mjcf": ("path", "", "from the URDF", "an MJCF file instead of the generated model"),
        "damping": ("number or table per joint", "Nm s/rad", "0", "the link joints' viscous damping (MuJoCo only)"),
        "friction": ("number or table per joint", "Nm", "0", "the link joints' Coulomb friction"),
        "motor_damping": ("number or table per joint", "Nm s/rad", "0", "the motors' viscous damping"),
        "motor_friction": ("number or table per joint", "Nm", "0", "the motors' Coulomb friction"),
        "spring_damping": ("number or table per joint", "Nm s/rad", "0", "damping across each elastic transmission"),
        "armature": ("number or table per joint", "kg m^2", "0", "added to the link joints' inertia"),
        "limits": ("bool", "", "false", "the URDF's position limits, enforced"),
        "contact": ("bool", "", "false", "the URDF's collision meshes collide (a parent never with its child) and with a floor"),
        "floor": ("number", "m", "0", "the floor's height under the arm (with contact)"),
        "integrator": ("\"rk4\", \"euler\" or \"implicitfast\"", "", "\"rk4\"", "MuJoCo's integrator"),
        "substeps": ("integer", "", "the rule's", "MuJoCo steps per controller sample (default as the model plant's, h / m |lambda|_max <= 0.2; at most 10,000)"),
        "plant": ("plant name", "", "none", "another plant file's model as the engine: a rigid law on an elastic arm, or the same arm's hidden truth (its own URDF, numbers and friction; a run from rest starts where its springs hold the links; the approximated algorithm only, the exact one's measured accelerations would be its own model's)"),
    },
    "[limits]": {
        "position": ("table of [low, high]", "rad or m", "none", "link = its range"),
        "source": ("text", "", "none", "where the limits come from"),
        **{k: ("table or number", f"rad/s^{i + 1}".replace("^1", ""), "none",
               f"the links' {k} limit" + {"velocity": " (a path from waypoints needs it)",
                                          "acceleration": " (a path from waypoints needs it)",
                                          "jerk": " (none: a path from waypoints is limited by velocity and "
                                                  "acceleration alone, and says so with its peak jerk)"}.get(k, ""))
           for i, k in enumerate(RATE_LIMITS)},
    },
    "[parameters], [saturation]": {
        "<name>": ("number", "SI", "required", "a parameter's value, or an input's limit"),
    },
}

# the validators' own key sets: the page is made from these, and every key must have a line above
VALIDATED = {
    "top level": config._TOP, "[model] of an energy plant": config._MODEL,
    "[model] of a URDF arm": urdf_plant.MODEL_KEYS, "[[model.bodies]]": config._BODY,
    "[[model.transmissions]]": config._TRANSMISSION, "[model.trajectory]": config._TRAJECTORY,
    "[gains.fixed], [gains.adaptive], [gains.<law>]": config._GAINS | {g for gs in LAW_GAINS.values() for g in gs},
    "[simulation]": config._SIM, "[estimate]": {"start"}, "[sensors]": {"measured"},
    "[adaptation]": {"law"}, "[engine]": {"name", *ENGINE_KEYS},
    "[friction]": set(friction.SIDES) | {"velocity_scale", "compensate", "model"},
    "[gains.friction]": {"Gamma"},
    "[limits]": {"position", "source", *RATE_LIMITS},
    "[trajectory]": {"<parameter>", "waypoints", "method"}, "[parameters], [saturation]": {"<name>"},
}


def undocumented() -> list[str]:
    """Keys a validator accepts that have no line in :data:`KEYS` (empty when complete)."""
    return sorted(f"{t}: {k}" for t, keys in VALIDATED.items() for k in keys if k not in KEYS.get(t, {}))


_RUN = {"plant": ("plant name or TOML path", "", "required", "the plant file"),
        "algorithm": ("\"exact\", \"approximated\" or a list", "", "\"exact\"", "the ACTCRC's algorithm(s)"),
        "adaptive": ("bool or a list", "", "true", "the adaptive law or the fixed CTCRC"),
        "T": ("number", "s", "the plant file's", "each run's length"),
        "h": ("number", "s", "the plant file's", "each run's step"),
        "mode": ("\"sampled\", \"continuous\", \"deployed\" or \"variable\"", "", "\"sampled\"", "how the loop is integrated"),
        "set": ("table", "", "{}", "fixed overrides by dotted name (`plant_params.k`, `gains.Gamma`, `saturation.u_s`)"),
        "waypoints": ("rows or CSV path", "rad or m", "none", "the desired path as data for every run (a plant file with waypoints needs no [model.trajectory]: its compiled expression path then holds the first waypoint)"),
        "method": (" or ".join(f'"{m}"' for m in WAYPOINT_METHODS), "", "\"through\"", "how the path meets the waypoints"),
        "engine": ("\"model\" or \"mujoco\"", "", "the plant file's", "the plant the loop closes on"),
        "adaptation": (" or ".join(f'"{law}"' for law in LAW_GAINS), "", "the plant file's", "the adaptive law")}
STUDY_KEYS = {
    "sweep file": {**_RUN,
                   "grid": ("table of lists", "", "{}", "dotted name = its values: the full factorial"),
                   "random": ("table", "", "{}", "`n`, `seed` and dotted name = `{uniform|normal|lognormal|choice = ...}`")},
    "tune file": {**_RUN,
                  "trials": ("integer", "", "32", "Optuna trials"),
                  "seed": ("integer", "", "0", "the sampler's seed"),
                  "batch": ("integer", "", "the workers", "trials evaluated at once on the cluster"),
                  "scenario": ("array of tables", "", "one, the base run", "the runs the cost averages (robust design)"),
                  "bounds": ("table of [low, high]", "", "required", "Lambda, kappa, Gamma: the log-uniform search box"),
                  "cost": ("table", "", "see below", "the cost's weights")},
    "[cost] of a tune file": {
        "error_weight": ("number", "1/(rad^2 s)", "1", "weight of the integral of the squared tracking error"),
        "input_weight": ("number", "1/(N or Nm)", "0", "weight of the inputs' peak magnitudes"),
        "penalty": ("number", "", "100", "the cost of a run that stops")},
}


def _validated_studies():
    from studies import sweep, tune
    return {"sweep file": sweep._TOP, "tune file": tune._TOP, "[cost] of a tune file": tune._COST}


def undocumented_study_keys() -> list[str]:
    """Keys the sweep and tune loaders accept without a line in :data:`STUDY_KEYS`."""
    return sorted(f"{t}: {k}" for t, keys in _validated_studies().items() for k in keys
                  if k not in STUDY_KEYS[t])


def _shipped(folder: str) -> list[tuple[str, dict]]:
    return [(p.name, tomllib.loads(p.read_text())) for p in sorted((config.data_dir() / folder).glob("*.toml"))]


def _tables_of(label: str, data: dict) -> list[dict]:
    """The tables of one TOML document that a heading of :data:`KEYS` stands for."""
    model = data.get("model", {})
    if label == "top level":
        return [data]
    if label.startswith("[model] of"):
        urdf = "urdf" in model
        return [model] if urdf == label.endswith("URDF arm") else []
    if label.startswith("[[model."):
        return list(model.get(label[8:-2], []))
    if label == "[model.trajectory]":
        return [model.get("trajectory", {})]
    if label.startswith("[gains"):
        return [g for g in data.get("gains", {}).values() if isinstance(g, dict)]
    if label == "[parameters], [saturation]":
        return [data.get("parameters", {}), data.get("saturation", {}) if isinstance(data.get("saturation"), dict) else {}]
    return [data.get(label.strip("[]"), {})] if isinstance(data.get(label.strip("[]")), dict) else []


def _show(value) -> str:
    text = re.sub(r"\s+", " ", repr(value).replace("'", '"').replace("True", "true").replace("False", "false"))
    return "`" + (text if len(text) <= 48 else text[:45] + "...") + "`"


def _example(label: str, key: str, docs) -> str:
    """The value a shipped file gives ``key`` (the file named), or a dash."""
    for name, data in docs:
        for table in _tables_of(label, data):
            if key.startswith("<") and table:
                k, v = next(iter(table.items()))
                return f"{k} = {_show(v)} ({name})"
            if key in table:
                return f"{_show(table[key])} ({name})"
    return "-"


def _table_page(title: str, intro: str, keys: dict, docs) -> str:
    L = [f"# {title}", "", intro, ""]
    for label, rows in keys.items():
        L += [f"## {label}".replace("<", "&lt;").replace(">", "&gt;"), "",
              "| key | type | unit | default | meaning | example (a shipped file) |",
              "|---|---|---|---|---|---|"]
        for key, (typ, unit, default, meaning) in rows.items():
            L.append(f"| `{key}` | {typ} | {unit or '-'} | {default} | {meaning} | "
                     f"{_example(label, key, docs)} |".replace("<", "&lt;").replace(">", "&gt;")
                     .replace("&lt;br&gt;", "<br>"))
        L.append("")
    return "\n".join(L)


def plant_files_page() -> str:
    """The reference page of plant files (SystemExit if a validated key has no line)."""
    if undocumented():
        raise SystemExit(f"keys without documentation: {undocumented()}")
    return _table_page("Plant files", "Every key a plant file (`configs/plants/*.toml`) may hold, generated "
                       "from the loader's own key tables (`codegen/plant/config.py`, `codegen/plant/urdf_plant.py`); "
                       "the examples are read from the shipped plant files. Expressions are parsed by the "
                       "project's own grammar (`codegen/energy/expr.py`), never evaluated.", KEYS, _shipped("plants"))


def study_files_page() -> str:
    """The reference page of sweep and tune files (SystemExit if a validated key has no line)."""
    if undocumented_study_keys():
        raise SystemExit(f"keys without documentation: {undocumented_study_keys()}")
    docs = _shipped("sweeps") + _shipped("tuning")
    return _table_page("Sweep and tune files", "Every key of a sweep file (`actcrc sweep`, `studies/sweep.py`) "
                       "and a tune file (`actcrc tune`, `studies/tune.py`), from their loaders' key tables; "
                       "examples from `configs/sweeps` and `configs/tuning`.", STUDY_KEYS, docs)


def run_options_page() -> str:
    """``simulate``'s keyword arguments: the fields of RunSpec (what to run) and SimOptions (how)."""
    import runtime
    L = ["# Run options", "", "`runtime.simulate(plant, algorithm, adaptive, **options)` takes the fields of "
         "`RunSpec` (what to run) and `SimOptions` (how to run) as keywords; their docstrings below say "
         "what each means.", ""]
    for cls in (runtime.RunSpec, runtime.SimOptions):
        L += [f"## {cls.__name__}", "", "| option | default |", "|---|---|"]
        for f in dataclasses.fields(cls):
            if f.default is not dataclasses.MISSING:
                default = f"`{f.default!r}`"
            elif f.default_factory is not dataclasses.MISSING:
                default = f"`{f.default_factory()!r}`"
            else:
                default = "required"
            L.append(f"| `{f.name}` | {default} |")
        L += ["", f"::: runtime.{cls.__name__}", "    options:", "      show_root_heading: false",
              "      members: false", ""]
    return "\n".join(L)


def cli_page() -> str:
    """Every command and option of ``actcrc``, from its parser's help."""
    from actcrc.cli import _parser
    from unittest import mock
    # argparse wraps to the terminal: the same everywhere, and the caller's COLUMNS back afterwards
    # (child processes inherit it)
    with mock.patch.dict(os.environ, {"COLUMNS": "100"}):
        ap = _parser()
        L = ["# Command line", "", "`actcrc` (or `python -m actcrc`); generated from its argument parser.", "",
             "```text", ap.format_help().strip(), "```", ""]
        sub = next(a for a in ap._actions if a.__class__.__name__ == "_SubParsersAction")
        for name, p in sub.choices.items():
            L += [f"## actcrc {name}", "", "```text", p.format_help().strip(), "```", ""]
    return "\n".join(L)


def c_api_page() -> str:
    """The exported controller's header (flexible TR-robot, exact adaptive ACTCRC)."""
    from runtime.standalone.export import export
    with tempfile.TemporaryDirectory() as d:
        out = Path(export("flexible_tr", "exact", True, out=Path(d) / "export"))
        head = (out / "controller.h").read_text()
    return "\n".join(["# C API of the export", "", "`actcrc export flexible_tr` writes a C99 folder (no heap, fixed "
                      "sizes) with this header; every plant's has the same functions with its own sizes and "
                      "parameter fields. `--precision single` gives the same in float, `--sensors` adds the "
                      "observer's.", "", "```c", head.strip(), "```", ""])


def python_page() -> str:
    """The Python API from its docstrings, in the public order of ``runtime.__all__``."""
    import runtime
    L = ["# Python API", "", "`import runtime`: everything public, in the order of `runtime.__all__`, from the "
         "docstrings (units in brackets, shapes in parentheses).", ""]
    for name in runtime.__all__:
        obj = getattr(runtime, name)      # where it is defined (runtime.simulate is also a module)
        path = obj.__name__ if inspect.ismodule(obj) else f"{obj.__module__}.{obj.__qualname__}"
        L += [f"## runtime.{name}", "", f"::: {path}", "    options:", "      show_root_heading: false",
              "      show_root_toc_entry: false", ""]
    return "\n".join(L)


def pages(folder: Path = REF):
    """Write the generated reference pages into ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, make in (("plant-files", plant_files_page), ("study-files", study_files_page),
                       ("run-options", run_options_page), ("cli", cli_page), ("c-api", c_api_page),
                       ("python", python_page)):
        (folder / f"{name}.md").write_text(make())
    from actcrc.troubleshooting import page as troubleshooting
    (folder / "troubleshooting.md").write_text(troubleshooting(TUTORIAL_TOOLS, skipped))


TUTORIAL_PAGES = ("planar-plant", "urdf-arm", "waypoints", "cortex-m", "sweep", "tuning")
# a tutorial's tool beyond the README's prerequisites, and the Debian packages that bring it
TUTORIAL_TOOLS = {"cortex-m": ("arm-none-eabi-gcc", "gcc-arm-none-eabi libnewlib-arm-none-eabi")}


def python_blocks(page: Path) -> list[str]:
    """The ```python blocks of a page, in order."""
    return [body for kind, body in tutorial_pages.steps(Path(page).read_text()) if kind == "python"]


class _Tee(io.TextIOBase):
    """What a tutorial block prints: shown as it comes and kept for its page."""

    def __init__(self, keep: io.StringIO, show):
        self.keep, self.show = keep, show

    def write(self, s):
        self.keep.write(s)
        return self.show.write(s)

    def flush(self):
        self.show.flush()


def run_tutorial(name: str, work: Path, figures: Path = TUTORIALS / "figures",
                 pages_dir: Path = TUTORIALS) -> list[Path]:
    """Run tutorial ``name``'s blocks in order (its file blocks written into ``work``, its Python
    blocks run in one namespace, ``work`` the working folder: the project's own pages, its
    code, not a user's data); keep what each Python block prints in
    ``pages_dir/output/<name>.json`` (the site shows it under the block); copy the PNG figures
    the run writes into ``figures``; returns their paths."""
    page = pages_dir / f"{name}.md"
    work.mkdir(parents=True, exist_ok=True)
    figures.mkdir(parents=True, exist_ok=True)
    here = os.getcwd()
    os.chdir(work)
    outputs = []
    import matplotlib.pyplot as plt
    before = set(plt.get_fignums())             # the tutorial's own figures are checked, no others
    try:
        ns = {"__name__": f"tutorial_{name.replace('-', '_')}"}
        for i, (kind, code) in enumerate(tutorial_pages.steps(page.read_text()), 1):
            if kind != "python":
                write_text(Path(kind[5:]), code)
                continue
            keep = io.StringIO()
            try:
                with contextlib.redirect_stdout(_Tee(keep, sys.stdout)), \
                        contextlib.redirect_stderr(_Tee(keep, sys.stderr)):
                    exec(compile(code, f"{page.name}, block {i}", "exec"), ns)
            except subprocess.CalledProcessError as e:      # the child's own words, not a bare status
                out = (e.stderr or e.stdout or "")
                out = out.decode(errors="replace") if isinstance(out, bytes) else out
                raise SystemExit(f"tutorial {name}, block {i}: {' '.join(map(str, e.cmd))} failed "
                                 f"(exit {e.returncode}):\n{out[-3000:]}") from None
            outputs.append(keep.getvalue().replace(str(work.resolve()), ".").replace(str(work), "."))
    finally:
        os.chdir(here)
        figs = [plt.figure(n) for n in plt.get_fignums() if n not in before]
        found = [(f.get_label() or str(i), legible.problems(f)) for i, f in enumerate(figs, 1)]
        bad = [f"figure {label}: " + "; ".join(why) for label, why in found if why]
        for f in figs:
            plt.close(f)
    if bad:                  # the tutorial's own figures, as the site shows them
        raise SystemExit(f"tutorial {name}: a figure is not legible at the site's page width: " + " | ".join(bad))
    (pages_dir / "output").mkdir(exist_ok=True)
    write_text(pages_dir / "output" / f"{name}.json", json.dumps(outputs, indent=1) + "\n")
    out = []
    for png in sorted(work.glob("*.png")):
        out.append(figures / png.name)
        shutil.copy(png, out[-1])
    return out


def write_scripts(names=None, pages_dir: Path = TUTORIALS) -> list[Path]:
    """Each tutorial as one downloadable script, ``pages_dir/scripts/<name>.py``."""
    out = []
    (pages_dir / "scripts").mkdir(parents=True, exist_ok=True)
    for name in names or TUTORIAL_PAGES:
        out.append(pages_dir / "scripts" / f"{name}.py")
        write_text(out[-1], tutorial_pages.script((pages_dir / f"{name}.md").read_text(), name))
    return out


def headline_figure(folder: Path = DOCS / "figures") -> Path:
    """The headline case's figure (``make simulate``'s ``results/headline.png``) for the site."""
    from studies.headline import headline
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as d:
        headline(out=Path(d))
        shutil.copy(Path(d) / "headline.png", folder / "headline.png")
    return folder / "headline.png"


def skipped(name: str, tool: str, packages: str) -> str:
    """The line `make docs` prints for a tutorial whose tool is missing."""
    return (f"tutorial {name} skipped: {tool} not found (Debian: apt-get install {packages}); "
            "its page keeps the figures of the last full build, or says they are not built")


def tutorials(names=TUTORIAL_PAGES, docs: Path = DOCS):
    """Run every tutorial of ``docs``, each in a scratch folder of its own, its figures into
    ``docs/tutorials/figures``, and draw the headline figure into ``docs/figures``."""
    headline_figure(docs / "figures")
    write_scripts(names, docs / "tutorials")
    with tempfile.TemporaryDirectory() as d:
        for name in names:
            tool, packages = TUTORIAL_TOOLS.get(name, (None, None))
            if tool and shutil.which(tool) is None:
                print(skipped(name, tool, packages), flush=True)
                continue
            print(f"tutorial {name} ...", flush=True)
            run_tutorial(name, Path(d) / name, docs / "tutorials" / "figures", docs / "tutorials")


def _git(root: Path, *args) -> str:
    r = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True)
    return r.stdout.strip() if r.returncode == 0 else ""


def repo_links(root: Path = config.ROOT) -> dict:
    """The site's ``repo_url`` and ``edit_uri``: the clone's remote ``origin`` where it is a web
    address (https, or git@host:path as https; GitHub's and GitLab's edit paths, else the
    file view), else no ``repo_url`` (MkDocs takes web addresses only) and an ``edit_uri`` of
    the clone's own docs folder as a file:// address: the page's edit button opens its markdown
    in the clone (the project has no public address to point at)."""
    url = _git(root, "remote", "get-url", "origin")
    m = re.fullmatch(r"git@([\w.-]+):(.+)", url)
    if m:
        url = f"https://{m.group(1)}/{m.group(2)}"
    if url.startswith("https://"):
        url = url.removesuffix("/").removesuffix(".git")
        branch = _git(root, "symbolic-ref", "--short", "HEAD") or "main"
        host = url.split("/")[2]
        edit = "edit" if "github" in host else "-/edit" if "gitlab" in host else "blob"
        return {"repo_url": url, "repo_name": "/".join(url.split("/")[3:5]), "edit_uri": f"{edit}/{branch}/docs/"}
    return {"edit_uri": (Path(root).resolve() / "docs").as_uri() + "/"}     # MkDocs takes no file:// repo_url


def build_site(docs: Path = DOCS, site: Path = config.ROOT / "site") -> None:
    """``mkdocs build --strict`` of ``docs`` into ``site`` (mkdocs.yml's settings otherwise)."""
    import yaml
    cfg = yaml.safe_load((config.ROOT / "mkdocs.yml").read_text())
    cfg.update(docs_dir=str(docs), site_dir=str(site),
               hooks=[str(config.ROOT / h) for h in cfg.get("hooks", [])], **repo_links())
    mkdocstrings = next(p for p in cfg["plugins"] if isinstance(p, dict) and "mkdocstrings" in p)
    mkdocstrings["mkdocstrings"]["handlers"]["python"]["paths"] = [str(config.ROOT)]
    with tempfile.TemporaryDirectory() as d:
        yml = Path(d) / "mkdocs.yml"
        yml.write_text(yaml.safe_dump(cfg, sort_keys=False))
        r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-f", str(yml)],
                           capture_output=True, text=True)
    if r.returncode:
        raise SystemExit(f"mkdocs build --strict failed:\n{r.stdout}{r.stderr}")
    copy_mathjax(Path(site) / "javascripts" / "mathjax")


def mathjax_source() -> Path:
    """MathJax 3's es5 folder of an installed package (Pinocchio's cmeel prefix ships the whole
    distribution, Apache-2.0; ``pin`` is in the dev dependencies)."""
    import sysconfig
    for base in {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}:
        hits = sorted(Path(base).glob("cmeel.prefix/share/cmake/*/doxygen/MathJax/es5/tex-mml-chtml.js"))
        if hits:
            return hits[0].parent
    raise SystemExit("make docs: MathJax 3 (served by the site itself) was not found; it comes with "
                     "the dev dependencies' Pinocchio (pip install -e '.[dev]')")


def copy_mathjax(dest: Path) -> None:
    """The one MathJax component the site loads (tex-mml-chtml.js), its CHTML fonts and its
    license into ``dest``: the site shows equations offline and from file://."""
    src = mathjax_source()
    if dest.exists():
        shutil.rmtree(dest)
    (dest / "output" / "chtml" / "fonts").mkdir(parents=True)
    shutil.copy(src / "tex-mml-chtml.js", dest / "tex-mml-chtml.js")
    shutil.copytree(src / "output" / "chtml" / "fonts" / "woff-v2", dest / "output" / "chtml" / "fonts" / "woff-v2")
    shutil.copy(src.parent / "LICENSE", dest / "LICENSE")


def main(argv=None):
    """``pages``, ``tutorials``, ``site`` or ``all`` (the three)."""
    what = (argv if argv is not None else sys.argv[1:]) or ["all"]
    if what[0] in ("pages", "all"):
        pages()
    if what[0] in ("tutorials", "all"):
        tutorials(what[1:] or TUTORIAL_PAGES)
    if what[0] in ("site", "all"):
        build_site()


if __name__ == "__main__":
    main()
