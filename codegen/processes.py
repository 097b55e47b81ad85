"""Process helpers shared by the generator and the runtime (no SymPy, no CasADi)."""
import os


def pid_alive(pid: int) -> bool:
    """True if a process with this id exists (a temporary folder's owner may still be writing)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


_LOCKS: dict = {}


def build_lock(dest, wait_note=None):
    """An exclusive lock on building the folder ``dest``, across processes (a file
    ``.lock-<name>`` beside it) and threads, reentrant within a thread; ``wait_note`` (a
    callable) is told once when someone else holds it. Use as ``with build_lock(dest): ...``."""
    import threading
    from pathlib import Path
    from filelock import FileLock, Timeout
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    path = str(dest.parent.resolve() / f".lock-{dest.name}")
    held = _LOCKS.get(path)
    if held is None:
        held = _LOCKS.setdefault(path, (threading.RLock(), FileLock(path, thread_local=False)))
    local, lock = held
    if not local.acquire(blocking=False):
        if wait_note is not None:
            wait_note()
        local.acquire()
    try:
        try:
            lock.acquire(timeout=0)
        except Timeout:
            if wait_note is not None:
                wait_note()
            lock.acquire()
    except BaseException:
        local.release()
        raise
    return _Held(local, lock)


class _Held:
    """The acquired locks of `build_lock`, released when its ``with`` block ends."""

    def __init__(self, local, lock):
        self.local, self.lock = local, lock

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.lock.release()
        self.local.release()
        return False
