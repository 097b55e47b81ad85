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
