"""What determines a generated library, hashed: model table, generator sources, tools.

Imports neither SymPy nor CasADi, so the runtime can check a library cheaply.
"""
from __future__ import annotations

import hashlib
import json
from importlib.metadata import version
from pathlib import Path

GENERATOR_VERSION = "1"
CFLAGS = ["-O2", "-fPIC", "-shared", "-fno-semantic-interposition"]
_SOURCES = ["model.py", "lagrange.py", "regressor.py", "program.py", "controller.py",
            "emit.py", "build.py", "fingerprint.py"]


def fingerprint(model_table: dict, options: dict) -> str:
    """Hex SHA-256 of everything that determines the generated code of a plant."""
    h = hashlib.sha256()
    here = Path(__file__).resolve().parent
    payload = {"model": model_table, "options": options, "generator": GENERATOR_VERSION,
               "casadi": version("casadi"), "sympy": version("sympy"), "cflags": CFLAGS}
    h.update(json.dumps(payload, sort_keys=True).encode())
    for name in _SOURCES:
        h.update(name.encode())
        h.update((here / name).read_bytes())
    return h.hexdigest()


def file_sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def default_parameterization(model_table) -> str:
    return "lumped" if model_table.get("lumped") else "physical"


def library_options(cfg: dict, estimate=None) -> dict:
    """Parameterization of a library: the plant's default, or physical with ``estimate``."""
    if estimate:
        return {"parameterization": "physical", "unknown": sorted(estimate)}
    return {"parameterization": default_parameterization(cfg["model"]), "unknown": None}


def library_dir(cfg: dict, out_dir, estimate=None) -> tuple[Path, str]:
    """(directory, fingerprint) of the library a loaded config needs."""
    options = library_options(cfg, estimate)
    fp = fingerprint(cfg["model"], options)
    tag = "" if not estimate else "-est_" + "_".join(sorted(estimate))
    return Path(out_dir) / f"{cfg['name']}{tag}-{fp[:16]}", fp


def is_valid(dest: Path, fp: str) -> bool:
    """True if ``dest`` holds a complete library whose hash and file checksum match."""
    meta = Path(dest) / "meta.json"
    if not meta.is_file():
        return False
    try:
        m = json.loads(meta.read_text())
        lib = Path(dest) / m["library"]
        return m["fingerprint"] == fp and lib.is_file() and file_sha256(lib) == m["library_sha256"]
    except (ValueError, KeyError, OSError):
        return False
