"""Checked values of a plant file: numbers, vectors, keys (no SymPy, no CasADi)."""
from __future__ import annotations

import difflib
import math
import numbers

from codegen.errors import ConfigError


def suggest(key, allowed) -> str:
    """" (did you mean 'x'?)" for the closest of ``allowed``, or ''."""
    close = difflib.get_close_matches(key, sorted(allowed), n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def check_keys(table, allowed, where):
    """ConfigError naming ``where`` if ``table`` has keys outside ``allowed`` (with the closest match)."""
    for key in table:
        if key not in allowed:
            raise ConfigError(f"{where}: unknown key '{key}'{suggest(key, allowed)}; "
                              f"allowed: {sorted(allowed)}")


def is_real(value) -> bool:
    """A real number (Python or numpy integer or float), not a bool, a complex or a string
    (numpy's bool_ is not a numbers.Real)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def number(value, where, positive=False, nonnegative=False):
    """A finite float from a config value, with the project's error otherwise."""
    if not is_real(value):
        raise ConfigError(f"{where}: expected a number, got {value!r}")
    try:
        v = float(value)
    except (OverflowError, ValueError):
        raise ConfigError(f"{where}: {value!r} is too large") from None
    if not math.isfinite(v):
        raise ConfigError(f"{where}: must be finite, got {v}")
    if positive and v <= 0:
        raise ConfigError(f"{where}: must be positive, got {v}")
    if nonnegative and v < 0:
        raise ConfigError(f"{where}: must not be negative, got {v}")
    return v


def vector(value, n, where, positive=False):
    """A list of ``n`` finite floats (a single number stands for all ``n``)."""
    if is_real(value):
        value = [value] * n
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        value = value.tolist()           # numpy arrays
    if isinstance(value, tuple):
        value = list(value)
    if not isinstance(value, list):
        raise ConfigError(f"{where}: expected a list of {n} numbers, got {value!r}")
    if len(value) != n:
        raise ConfigError(f"{where}: expected {n} values, got {len(value)}")
    return [number(v, f"{where}[{i}]", positive=positive) for i, v in enumerate(value)]
