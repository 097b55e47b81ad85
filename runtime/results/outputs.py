"""Writing result files: staged in a temporary folder, moved into place together.

An interrupted job (Ctrl-C, an error) leaves no partial files and no mixed set of
old and new results; its temporary folder is removed, or, if the process was
killed, by the next job writing to the same folder.
"""
from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

from codegen.errors import ConfigError
from codegen.processes import pid_alive


def prepare_folder(out) -> Path:
    """``out`` as a folder that exists (created), with clear errors for a file or no permission."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: is a file, not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out {out}: cannot create the folder ({exc.strerror})") from None
    for d in out.glob(".staging-*"):
        pid = d.name.split("-")[1]
        if not pid.isdigit() or not pid_alive(int(pid)):
            shutil.rmtree(d, ignore_errors=True)
    return out


@contextmanager
def staged(out):
    """Yield a temporary folder inside ``out``; on success move every file in it into ``out``
    (files 0644), on any exception or interrupt remove it and re-raise."""
    out = prepare_folder(out)
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".staging-{os.getpid()}-", dir=out))
    except OSError as exc:
        raise ConfigError(f"--out {out}: cannot write there ({exc.strerror})") from None
    try:
        yield tmp
        for f in sorted(tmp.rglob("*")):
            if f.is_file():
                dest = out / f.relative_to(tmp)
                dest.parent.mkdir(parents=True, exist_ok=True)
                os.chmod(f, 0o644)
                os.replace(f, dest)
    except OSError as exc:
        raise ConfigError(f"writing results to {out} failed: {exc.strerror or exc}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
