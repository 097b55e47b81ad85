"""What determines a generated library, hashed: model table, generator sources, tools.

Imports neither SymPy nor CasADi, so the runtime can check a library cheaply.
"""
from __future__ import annotations

import hashlib
import json
from functools import lru_cache
from importlib.metadata import version
from pathlib import Path

GENERATOR_VERSION = "1"
CFLAGS = ["-O2", "-fPIC", "-shared", "-fno-semantic-interposition"]
_SOURCES = ["model.py", "lagrange.py", "regressor.py", "program.py", "controller.py",
            "emit.py", "build.py", "fingerprint.py", "limits.py"]


@lru_cache(maxsize=None)
def _versions():
    return version("casadi"), version("sympy")


@lru_cache(maxsize=None)
def _source_digest(stamps) -> str:
    h = hashlib.sha256()
    here = Path(__file__).resolve().parent
    for name in _SOURCES:
        h.update(name.encode())
        h.update((here / name).read_bytes())
    return h.hexdigest()


def fingerprint(model_table: dict, options: dict) -> str:
    """Hex SHA-256 of everything that determines the generated code of a plant."""
    here = Path(__file__).resolve().parent
    stamps = tuple((here / n).stat().st_mtime_ns for n in _SOURCES)   # re-read sources on change
    casadi_v, sympy_v = _versions()
    payload = {"model": model_table, "options": options, "generator": GENERATOR_VERSION,
               "casadi": casadi_v, "sympy": sympy_v, "cflags": CFLAGS,
               "sources": _source_digest(stamps)}
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def file_sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def default_parameterization(model_table) -> str:
    return "lumped" if model_table.get("lumped") else "physical"


def library_options(cfg: dict, estimate=None, only=None, measurement="plant") -> dict:
    """Parameterization of a library: the plant's default, or physical with ``estimate``."""
    if estimate:
        opts = {"parameterization": "physical", "unknown": sorted(estimate)}
    else:
        opts = {"parameterization": default_parameterization(cfg["model"]), "unknown": None}
    if only:
        opts["only"] = sorted(only)
    if measurement != "plant":
        opts["measurement"] = measurement
    return opts


def library_dir(cfg: dict, out_dir, estimate=None, only=None, measurement="plant") -> tuple[Path, str]:
    """(directory, fingerprint) of the library a loaded config needs."""
    options = library_options(cfg, estimate, only, measurement)
    fp = fingerprint(cfg["model"], options)
    tag = "" if not estimate else "-est_" + "_".join(sorted(estimate))
    tag += "" if measurement == "plant" else f"-{measurement}"
    return Path(out_dir) / f"{cfg['name']}{tag}-{fp[:16]}", fp


def is_valid(dest: Path, fp: str) -> bool:
    """True if ``dest`` holds a complete library whose hash and file checksum match."""
    meta = Path(dest) / "meta.json"
    try:
        st = meta.stat()
        m = json.loads(meta.read_text())
        lib = Path(dest) / m["library"]
        ls = lib.stat()
    except (ValueError, KeyError, OSError):
        return False
    return (m.get("fingerprint") == fp and
            _checksum_ok(str(lib), ls.st_mtime_ns, ls.st_size, st.st_mtime_ns, m["library_sha256"]))


@lru_cache(maxsize=256)
def _checksum_ok(lib, mtime_ns, size, meta_mtime_ns, expected) -> bool:
    """Checksum of a library file, cached while its size and times are unchanged."""
    return file_sha256(lib) == expected
