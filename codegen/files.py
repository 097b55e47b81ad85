"""Writing a file whole or not at all, without following links (shared by the generator and the runtime).

Every writer of the project that names its output (runs, paths, videos, figures, reports, tables,
cached objects) writes through `atomic_path`: its temporary file is created exclusively
(``tempfile.mkstemp``: ``O_CREAT | O_EXCL``, an unpredictable name, mode 0600) in the target's own
folder, so a link planted at a predictable name is never followed and never overwritten; it is
renamed onto the target when complete (``os.replace`` replaces a link at the target itself, it
does not write through it), and removed if the writer fails or is interrupted.
"""
from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

from codegen.errors import ConfigError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextmanager
def atomic_path(path, mode: int = 0o666):
    """Yield a fresh temporary path beside ``path`` with the same suffix (writers that choose
    a format by the extension see it); on success it is renamed onto ``path`` with ``mode``
    less the umask; on any exception it is removed and the exception re-raised.

    Parameters
    ----------
    path : path
        The file to write; its folder must exist.
    mode : int
        Permissions of the finished file, before the umask (default 0666: 0644 with umask 022).

    Yields
    ------
    pathlib.Path
        The temporary file to write (it exists, empty).
    """
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix or ".part", dir=path.parent)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no folder {str(path.parent)!r} (create it first)") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot write in {str(path.parent)!r} ({exc.strerror})") from None
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        os.chmod(tmp, mode & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text(path, text: str) -> Path:
    """``path`` written with ``text`` (UTF-8) through `atomic_path`; returns the path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_bytes(path, data: bytes) -> Path:
    """``path`` written with ``data`` through `atomic_path`; returns the path."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def private_folder(path) -> Path:
    """``path`` as a folder only this user can write (created with mode 0700 and its parents
    as needed), refused when it is a link, another user's, or writable by others: a folder in a
    shared temporary directory whose name anyone can predict."""
    import stat
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        path.mkdir(mode=0o700)
    except FileExistsError:
        pass
    st = os.lstat(path)
    if (stat.S_ISLNK(st.st_mode) or not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid()
            or st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)):
        raise ConfigError(f"{path}: not a private folder of this user (a link, another user's, or "
                          "writable by others); remove it")
    return path
