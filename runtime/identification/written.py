"""The plant file an identification writes (`Identified.write`): the identified plant file with
the identified numbers, friction and starting estimates, a file that runs as it is."""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from codegen.plant.config import ConfigError


def write_plant_file(r, path) -> Path:
    """``r`` (an `Identified`) as a plant file at ``path`` (see `Identified.write`)."""
    from codegen.files import write_text
    if not r.source:
        raise ConfigError(f"write: {r.plant} was not identified from a plant file")
    src, path = Path(r.source), Path(path)
    text = src.read_text()
    if r.full:             # every link's recovered parameters: a URDF of them beside the plant file
        urdf = write_urdf(r, path.with_suffix(".urdf"))
        text = re.sub(r'^(urdf\s*=\s*")([^"]+)(")', lambda m: m.group(1) + urdf.name + m.group(3), text,
                      count=1, flags=re.M)
    elif src.parent.resolve() != path.parent.resolve():     # a URDF beside the plant file: named absolutely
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


def write_urdf(r, dest: Path) -> Path:
    """The identified arm's URDF at ``dest``: ``r.urdf`` with each body's ``<inertial>`` the
    recovered link parameters (``r.full``: mass, centre of mass and the inertia about it, on the
    body's own link; the links merged into the body lose theirs, which the body's now holds);
    everything else of the file (joints, visuals, transmissions) as it was. XML parsed as data
    (ElementTree), never evaluated."""
    import xml.etree.ElementTree as ET
    from codegen.files import write_text
    from codegen.plant.urdf import inertia_matrix
    from codegen.plant.xacro import read_urdf
    packages = {}
    if r.source and str(r.urdf).endswith(".xacro"):      # its $(find ...): the plant file's packages
        from codegen.plant.config import load
        from codegen.plant.packages import check_packages
        cfg = load(str(r.source))
        packages = check_packages(cfg.model.get("packages"), f"{cfg.where} packages", Path(r.source).parent)
    try:
        tree = ET.ElementTree(ET.fromstring(read_urdf(r.urdf, packages)))     # a .xacro: its expansion
    except (OSError, ET.ParseError) as e:
        raise ConfigError(f"write: cannot read the identified arm's URDF {r.urdf} ({e})") from None
    links = {e.get("name"): e for e in tree.getroot().iter("link")}
    for joint, own in r.bodies.items():
        phi = np.array([r.full[f"{p}_{joint}"] for p in ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")])
        m = max(float(phi[0]), 0.0)
        c = phi[1:4] / m if m > 0 else np.zeros(3)
        I = inertia_matrix(phi) - m * (c @ c * np.eye(3) - np.outer(c, c))      # about the centre of mass
        for k, name in enumerate(own):
            old = links[name].find("inertial")
            if old is not None:
                links[name].remove(old)
            if k == 0:
                links[name].insert(0, _inertial(ET, m, c, I, joint))
    ET.indent(tree)
    return write_text(dest, ET.tostring(tree.getroot(), encoding="unicode") + "\n")


def _inertial(ET, m, c, I, joint):
    e = ET.Element("inertial")
    ET.SubElement(e, "origin", rpy="0 0 0", xyz=" ".join(repr(float(v)) for v in c))
    ET.SubElement(e, "mass", value=repr(float(m)))
    ET.SubElement(e, "inertia", **{k: repr(float(I[i, j])) for k, (i, j) in
                                   {"ixx": (0, 0), "ixy": (0, 1), "ixz": (0, 2), "iyy": (1, 1),
                                    "iyz": (1, 2), "izz": (2, 2)}.items()})
    e.append(ET.Comment(f" identified by actcrc: the body of {joint}, its links merged "))
    return e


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
