"""Shared fixtures: derived plants (cached per session) and default configs."""
import functools
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from codegen import config  # noqa: E402

THESIS_PLANTS = ["flexible_tr", "rigid_tr", "mass", "two_mass"]
ALL_PLANTS = THESIS_PLANTS + ["rr_elastic"]


@functools.lru_cache(maxsize=None)
def derived(plant):
    from codegen.build import derive_plant
    cfg = config.load(plant)
    return (cfg,) + derive_plant(cfg)


@pytest.fixture(params=ALL_PLANTS)
def any_plant(request):
    return derived(request.param)
