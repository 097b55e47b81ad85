"""The plant file an identification writes (`Identified.write`): the identified plant file with
the identified numbers, friction and starting estimates, a file that runs as it is."""
from __future__ import annotations

import math
import re
from pathlib import Path

from codegen.plant.config import ConfigError


def write_plant_file(r, path) -> Path:
    """``r`` (an `Identified`) as a plant file at ``path`` (see `Identified.write`)."""
    from codegen.files import write_text
    if not r.source:
        raise ConfigError(f"write: {r.plant} was not identified from a plant file")
    src, path = Path(r.source), Path(path)
    text = src.read_text()
    if src.parent.resolve() != path.parent.resolve():     # a URDF beside the plant file: named absolutely
        text = re.sub(r'^(urdf\s*=\s*")([^":]+)(")', lambda m: m.group(1) + str((src.parent / m.group(2)).resolve())
                      + m.group(3), text, count=1, flags=re.M)
    head = [f"# identified by actcrc (runtime.identify) from logs of {r.plant}: "
            + ("unfiltered noise-free logs" if r.cutoff is None else f"zero-phase low-pass at {r.cutoff:g} Hz")
            + ", weighted least squares; each identified value's standard error after it"]
    for n, v in r.values.items():
        if n in r.plant_keys and math.isfinite(v):
            pat = re.compile(rf"^{re.escape(n)}\s*=.*$", re.M)
            line = f"{n} = {v!r}    # identified, +- {r.se[n]:.3g}"
            text, hits = pat.subn(line, text, count=1)
            if not hits:
                text = re.sub(r"^\[parameters\][^\n]*\n", lambda m: m.group(0) + line + "\n", text, count=1, flags=re.M)
    text = _without_tables(text, ("friction", "estimate"))     # the identified ones replace them
    fr = _friction_lines(r)
    starts, other = {}, []
    for n in r.estimated:
        v = r.values.get(n, math.nan)
        if not math.isfinite(v):
            other.append(f"# {n}: not identified from these logs")
        elif (n in r.plant_keys and v >= 0) or (n not in r.plant_keys and r.by_name):
            starts[n] = v
        else:
            other.append(f"# {n} = {v!r} (identified; not a start this plant file can name)")
    extra = ["", "[friction]"] + fr + ['compensate = "model"'] if fr else []
    if starts:
        extra += ["", "[estimate]   # the identified estimates the adaptive law starts from",
                  "start = { " + ", ".join(f"{n} = {v!r}" for n, v in starts.items()) + " }"]
    extra += other
    return write_text(path, "\n".join(head) + "\n" + text.rstrip("\n") + "\n" + "\n".join(extra) + "\n")


def _friction_lines(r) -> list:
    """The identified friction as a [friction] table's lines (negative values as 0)."""
    fr = {}
    for n, v in r.values.items():
        if n.startswith(("link_", "motor_")) and math.isfinite(v):
            key, joint = n.rsplit("__", 1)
            fr.setdefault(key, []).append(f"{joint} = {max(v, 0.0)!r}")
    if not fr:
        return []
    return [f"{k} = {{ {', '.join(v)} }}" for k, v in fr.items()] + [f"velocity_scale = {r.velocity_scale!r}"]


def _without_tables(text: str, names) -> str:
    """TOML text without the tables ``names`` (and their sub-tables): each from its header line
    to the next header of another table."""
    out, skip = [], False
    for line in text.splitlines(keepends=True):
        head = re.match(r"\s*\[\[?\s*([\w.]+)", line)
        if head:
            skip = head.group(1).split(".")[0] in names
        if not skip:
            out.append(line)
    return "".join(out)
