"""ROS's ``package://<package>/<path>`` URIs (a URDF's meshes, or the URDF itself): where a
package's folder is, in this order:

1. the plant file's ``[model] packages = { <package> = "folder" }`` (relative to the plant file);
2. the folders of ``ROS_PACKAGE_PATH`` (``:``-separated): a folder named ``<package>``, or one
   inside them (to three levels) whose ``package.xml`` names it;
3. a folder named ``<package>`` above the URDF (as ROS workspaces and example-robot-data lay
   packages out).

No file is executed: a ``.xacro`` file is expanded by this project's own grammar
(`codegen.plant.xacro`), never by ROS's xacro (which evaluates Python expressions).
"""
from __future__ import annotations

import os
import re
from pathlib import Path

from codegen.errors import ConfigError

SCHEME = "package://"
_NAME = re.compile(r"<name>\s*([^<\s]+)\s*</name>")


def check_packages(table, where: str, folder: Path) -> dict:
    """``[model] packages``: package name -> its folder (a Path, checked to exist)."""
    if table is None:
        return {}
    if not isinstance(table, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in table.items()):
        raise ConfigError(f"{where}: packages must be a table package = \"folder\", got {table!r}")
    out = {}
    for name, d in table.items():
        p = Path(d) if Path(d).is_absolute() else Path(folder) / d
        if not p.is_dir():
            raise ConfigError(f"{where}: packages {name} = {d!r}: no folder {str(p)!r}")
        out[name] = p
    return out


def _ros_package_path(pkg: str) -> Path | None:
    for root in filter(None, os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep)):
        r = Path(root)
        if r.name == pkg and r.is_dir():
            return r
        if (r / pkg).is_dir():
            return r / pkg
        for depth in ("*/package.xml", "*/*/package.xml", "*/*/*/package.xml"):
            for xml in sorted(r.glob(depth)):
                try:
                    m = _NAME.search(xml.read_text(errors="replace")[:20000])
                except OSError:
                    continue
                if m and m.group(1) == pkg:
                    return xml.parent
    return None


def resolve_uri(uri: str, packages: dict, near: Path, what: str) -> Path:
    """The file of ``package://<pkg>/<path>`` (see the module); ``near``: the URDF (or the
    plant file) whose ancestors are searched last; ``what`` names it in errors."""
    pkg, _, rest = uri[len(SCHEME):].partition("/")
    if not pkg or not rest:
        raise ConfigError(f"{what}: {uri!r} is not package://<package>/<path>")
    candidates = [packages.get(pkg), _ros_package_path(pkg)]
    candidates += [d for d in Path(near).resolve().parents if d.name == pkg]
    for d in candidates:
        if d is not None and (Path(d) / rest).is_file():
            return Path(d) / rest
    raise ConfigError(f"{what}: {uri!r}: package {pkg!r} not found (give [model] packages = "
                      f"{{ {pkg} = \"folder\" }}, or set ROS_PACKAGE_PATH), or it has no {rest!r}")
