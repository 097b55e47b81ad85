"""Shared fixtures: derived plants (cached per session) and default configs."""
import functools
import shutil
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


ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def cfg_dir(tmp_path):
    """A private copy of configs/plants to edit."""
    d = tmp_path / "configs"
    shutil.copytree(ROOT / "configs" / "plants", d)
    return d


def edit(cfg_dir, plant, old, new):
    """Replace the first ``old`` in a plant file of ``cfg_dir`` (which must contain it)."""
    p = cfg_dir / f"{plant}.toml"
    text = p.read_text()
    assert old in text, old
    p.write_text(text.replace(old, new, 1))
