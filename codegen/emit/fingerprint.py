"""What determines a generated library, hashed: model table, generator sources, tools.

Imports neither SymPy nor CasADi, so the runtime can check a library cheaply.
"""
from __future__ import annotations

import hashlib
import os
import json
import subprocess
from functools import lru_cache
from importlib.metadata import version
from pathlib import Path

from codegen.plant.config import PlantConfig, check_name


GENERATOR_VERSION = "2"
REFERENCES = ("expression", "table")     # the desired path compiled in, or a table read at run time
PORTABLE_CFLAGS = ["-O2", "-fPIC", "-shared", "-fno-semantic-interposition"]
# the host's instruction set, without fused multiply-adds: the same arithmetic to the bit as the
# portable flags (and as the export), about 1.3 times faster on the Panda's controllers (make bench)
HOST_CFLAGS = ["-march=native", "-ffp-contract=off"]
HERE = Path(__file__).resolve().parents[1]       # all of codegen/


def _sources(root: Path = HERE) -> list[Path]:
    """Every source of the generator: all of ``codegen/`` (or a copy at ``root``) and its
    templates (no hand-kept list).

    The listing is re-read when a folder of the tree changes (a file added or removed)."""
    dirs = tuple(sorted((d, os.stat(d).st_mtime_ns) for d, sub, _ in os.walk(root)
                        if "__pycache__" not in d))
    return _listing(root, dirs)


@lru_cache(maxsize=8)
def _listing(root: Path, dirs) -> list[Path]:
    return sorted(p for p in root.rglob("*") if p.is_file() and "__pycache__" not in p.parts
                  and p.suffix in (".py", ".c", ".h", ".md", ".txt", ".in"))


@lru_cache(maxsize=None)
def host_target() -> str:
    """What gcc's -march=native means on this machine (its target options, hashed; "" when gcc
    does not take -march=native): a library or object built for one CPU is never used on another."""
    # gcc lays its help out for the terminal's width (COLUMNS) and language: read in the C locale
    # at a fixed width, and hashed by its words alone, it names the same target in every process
    env = {**os.environ, "LC_ALL": "C", "COLUMNS": "200"}
    try:
        proc = subprocess.run(["gcc", *HOST_CFLAGS, "-Q", "--help=target"], capture_output=True, text=True, env=env)
    except OSError:
        return ""
    words = " ".join(proc.stdout.split())
    return hashlib.sha256(words.encode()).hexdigest()[:16] if proc.returncode == 0 else ""


@lru_cache(maxsize=None)
def cflags() -> list[str]:
    """gcc's flags for a generated library: the portable ones, and the host's instruction set
    where gcc takes it (never contracted into fused multiply-adds)."""
    return PORTABLE_CFLAGS + (HOST_CFLAGS if host_target() else ["-ffp-contract=off"])


@lru_cache(maxsize=None)
def _versions():
    return version("casadi"), version("sympy")


@lru_cache(maxsize=None)
def _source_digest(root: Path, stamps) -> str:
    h = hashlib.sha256()
    for path, _, _ in stamps:
        h.update(Path(path).relative_to(root).as_posix().encode())
        h.update(Path(path).read_bytes())
    return h.hexdigest()


def fingerprint(model_table: dict, options: dict, root: Path | None = None) -> str:
    """Hex SHA-256 of everything that determines the generated code of a plant (``root``: the
    generator's tree, ``codegen/`` itself unless a test hashes a copy)."""
    root = HERE if root is None else Path(root).resolve()
    stamps = tuple((str(p), p.stat().st_mtime_ns, p.stat().st_size) for p in _sources(root))
    casadi_v, sympy_v = _versions()
    payload = {"model": model_table, "options": options, "generator": GENERATOR_VERSION,
               "casadi": casadi_v, "sympy": sympy_v, "cflags": cflags(), "host": host_target(),
               "sources": _source_digest(root, stamps)}
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def file_sha256(path) -> str:
    """SHA-256 of a file's bytes, hex."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def library_options(cfg: PlantConfig, estimate=None, only=None, measurement="plant", remedies=False,
                    reference="expression", law="gradient", observer=False) -> dict:
    """Parameterization of a library: the plant's default, or physical with ``estimate``."""
    if estimate:
        opts = {"parameterization": "physical", "unknown": sorted(estimate)}
    else:
        opts = {"parameterization": cfg.parameterization, "unknown": None}
    if only:
        opts["only"] = sorted(only)
    if measurement != "plant":
        opts["measurement"] = measurement
    if remedies:
        opts["remedies"] = True
    if reference == "table":
        opts["reference"] = "table"
    if law != "gradient":
        opts["law"] = law
    if observer:
        opts["observer"] = True
    if cfg.friction is not None:          # which coordinates have friction (its values are theta's)
        opts["friction"] = list(cfg.friction.coordinates)
        if set(cfg.friction.coulomb) != set(cfg.friction.coordinates):      # viscous only on the others
            opts["friction_coulomb"] = list(cfg.friction.coulomb)
        if cfg.friction.compensate == "adaptive":     # the law's estimates of the rotors' friction
            from codegen.plant.friction import estimated
            opts["friction_estimates"] = list(estimated(cfg.friction, cfg.model))
    return opts


def library_dir(cfg: PlantConfig, out_dir, estimate=None, only=None, measurement="plant",
                remedies=False, reference="expression", law="gradient", observer=False) -> tuple[Path, str]:
    """(directory, fingerprint) of the library a loaded config needs.

    Every name that enters the path is checked first, so nothing outside ``out_dir`` is touched."""
    check_name(cfg.name, "plant")
    for n in estimate or []:
        check_name(n, "estimate")
    if measurement not in ("plant", "model"):
        from codegen.errors import ConfigError
        raise ConfigError(f"measurement must be 'plant' or 'model', got {measurement!r}")
    if reference not in REFERENCES:
        from codegen.errors import ConfigError
        raise ConfigError(f"reference must be one of {list(REFERENCES)}, got {reference!r}")
    from codegen.plant.config import LAW_GAINS          # (not codegen.derive: a run imports no SymPy)
    if law not in LAW_GAINS:
        from codegen.errors import ConfigError
        raise ConfigError(f"adaptation must be one of {list(LAW_GAINS)}, got {law!r}")
    options = library_options(cfg, estimate, only, measurement, remedies, reference, law, observer)
    fp = fingerprint(cfg.model, options)
    tag = "" if not estimate else "-est_" + "_".join(sorted(estimate))
    tag += "" if measurement == "plant" else f"-{measurement}"
    tag += "-remedies" if remedies else ""
    tag += "-table" if reference == "table" else ""
    tag += "" if law == "gradient" else f"-{law}"
    tag += "-observer" if observer else ""
    return Path(out_dir) / f"{cfg.name}{tag}-{fp[:16]}", fp


def _meta_digest(meta: dict) -> str:
    body = {k: v for k, v in meta.items() if k != "meta_sha256"}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def write_meta(path: Path, meta: dict):
    """Write ``meta.json`` with its own checksum (which covers the library's checksum)."""
    Path(path).write_text(json.dumps({**meta, "meta_sha256": _meta_digest(meta)}, indent=1,
                                     sort_keys=True))


def read_meta(dest: Path) -> dict | None:
    """``meta.json`` of a library directory if it is intact (its checksum matches), else None."""
    meta = Path(dest) / "meta.json"
    try:
        st = meta.stat()
        return _read_meta(str(meta), st.st_mtime_ns, st.st_size)
    except OSError:
        return None


@lru_cache(maxsize=256)
def _read_meta(path, mtime_ns, size):
    try:
        m = json.loads(Path(path).read_text())
    except (ValueError, OSError):
        return None
    if not isinstance(m, dict) or m.get("meta_sha256") != _meta_digest(m):
        return None
    return m


def is_valid(dest: Path, fp: str) -> bool:
    """True if ``dest`` holds a complete library: its hash, meta.json and file checksums match."""
    m = read_meta(dest)
    if m is None or m.get("fingerprint") != fp:
        return False
    lib = Path(dest) / m["library"]
    try:
        ls = lib.stat()
    except OSError:
        return False
    return _checksum_ok(str(lib), ls.st_mtime_ns, ls.st_size, m["library_sha256"])


@lru_cache(maxsize=256)
def _checksum_ok(lib, mtime_ns, size, expected) -> bool:
    """Checksum of a library file, cached while its size and times are unchanged."""
    return file_sha256(lib) == expected


def same_content(out: Path, fp: str) -> Path | None:
    """A valid library of fingerprint ``fp`` under any name: libraries are keyed by the model's
    content (the fingerprint); the plant file's name only names them."""
    try:
        hits = sorted(d for d in Path(out).glob(f"*-{fp[:16]}") if d.is_dir())
    except OSError:
        return None
    return next((d for d in hits if is_valid(d, fp)), None)
