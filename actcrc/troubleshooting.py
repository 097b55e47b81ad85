"""The site's troubleshooting page, generated from the project's own refusals and warnings: each
case is provoked here, when the docs are built, so the page quotes what the code says today."""
from __future__ import annotations

import warnings


def _caught(f) -> str:
    """The first line of what ``f`` warns (a StepSizeWarning) or, if nothing, raises (a
    ConfigError, a SimulationError): the message a user sees first."""
    raised = None
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        try:
            f()
        except Exception as e:                 # the message is the point: every kind is quoted
            raised = str(e).splitlines()[0]
    from runtime import StepSizeWarning
    for x in w:
        if isinstance(x.message, StepSizeWarning):
            return str(x.message).splitlines()[0]
    if raised is not None:
        return raised
    raise RuntimeError(f"{f}: neither raised nor warned (the troubleshooting page quotes what it says)")


def _step_warning():
    import runtime
    runtime.simulate("flexible_tr", "exact", True, T=0.2, h=2e-2)


def _unobservable():
    import runtime
    runtime.simulate("flexible_tr", "exact", True, T=0.1, mode="deployed", sensors={"measured": ["q_m"]})


def _diverges():
    import runtime
    from codegen.plant.config import load
    g = load("rr_elastic").gains["adaptive"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        runtime.simulate("rr_elastic", "exact", True, T=0.5, gains={**g, "Gamma": [v * 1000 for v in g["Gamma"]]})


def _no_friction_table():
    import runtime
    runtime.simulate("flexible_tr", "exact", True, T=0.01, friction="model")


def _xacro():
    import tempfile
    from pathlib import Path

    from codegen.plant.xacro import expand
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "my_arm.urdf.xacro"
        f.write_text('<robot name="my_arm" xmlns:xacro="http://www.ros.org/wiki/xacro">'
                     '<xacro:property name="p" value="${xacro.load_yaml(\'arm.yaml\')}"/>'
                     '<link name="${p}"/></robot>')
        expand(f)


def _bad_key():
    import runtime
    runtime.simulate("flexible_tr", "exact", True, T=0.01, gains={"kapa": [1.0]})


def cases(tools: dict, skipped) -> list[tuple[str, str, str]]:
    """(title, the message as the code says it, what to do), provoked now or, where the machine
    cannot provoke it, formatted by the function that says it; ``tools``, ``skipped``: the docs
    build's tutorial -> (tool, Debian packages) and its skip line (`actcrc.docsite`)."""
    from runtime.media.video import no_gl
    tool, pkgs = tools["cortex-m"]
    return [
        ("A step-size warning", _caught(_step_warning),
         "The run goes ahead, but its loop, linearized, grows at this h: lower the gain it names to "
         "the value it names (or the group, where one gain is not enough), or take the step it names. "
         "In the deployed mode it may offer `update='ab2'` instead."),
        ("A run that stops", _caught(_diverges),
         "A state or an input left its bound: the run's result up to there is on the exception "
         "(`err.result`); the step warning before it names the gain to lower."),
        ("A sensor set that cannot observe the state", _caught(_unobservable),
         "The observer would estimate a state those sensors cannot see: add a sensor group "
         "(`q`, `q_m`, `tau`, ...) that sees the coordinates it names."),
        ("No cross compiler", skipped("cortex-m", tool, pkgs),
         f"`make docs` skips the Cortex-M tutorial and keeps its figure; to run it (and `actcrc export "
         f"... --target cortex-m4`) install `{pkgs}` (Debian and Ubuntu; `.ci/run` does)."),
        ("No offscreen OpenGL", no_gl("<MuJoCo's error>"),
         "Videos (`actcrc animate`) render with MuJoCo offscreen: install EGL, or OSMesa "
         "and set `MUJOCO_GL=osmesa`; simulation itself needs neither."),
        ("Friction asked of a plant without any", _caught(_no_friction_table),
         "Add a `[friction]` table to the plant file (see Plant files), or run without `friction=`."),
        ("A misspelt key", _caught(_bad_key),
         "Every key of a run and a plant file is checked before anything is built; the message names "
         "the key and, where one is close, the one meant."),
        ("A .xacro construct outside the grammar", _caught(_xacro),
         "A .xacro is expanded by this project's own grammar (properties, args, macros, includes, "
         "conditionals, blocks, arithmetic; `codegen.plant.xacro`), never evaluated as Python as ROS's "
         "xacro does: YAML files, property dictionaries and the environment are not read. Expand such a "
         "file once with ROS's xacro (`xacro my_arm.urdf.xacro > my_arm.urdf`) and name the .urdf."),
    ]


def page(tools: dict, skipped) -> str:
    """The Markdown of the page (``tools``, ``skipped`` as for `cases`)."""
    L = ["# Troubleshooting", "",
         "What the toolchain says when something is wrong, and what to do. Each message below was "
         "produced by the code itself when this site was built (`actcrc.troubleshooting`), so it is "
         "what you will see. Every refusal is one line naming the file, key or value at fault, "
         "before anything is built or run.", "",
         "A first run of a plant builds its compiled library into `./generated` (a minute or so for "
         "a 7-axis arm; `building <plant> (no library yet) ...` on stderr); later runs load it, and "
         "a changed plant file or generator rebuilds it (`... (model, options or generator "
         "changed)`). Serve the site with `python -m http.server -d site` for its search box.", ""]
    from codegen.plant.config import ROOT
    for title, msg, todo in cases(tools, skipped):
        msg = msg.replace(str(ROOT) + "/", "")          # the checkout's own files, by their path in it
        L += [f"## {title}", "", "```text", msg, "```", "", todo, ""]
    return "\n".join(L)
