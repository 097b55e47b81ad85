"""Shared fixtures: derived plants (cached per session) and default configs."""
import functools
import os
import re
import shutil
import sys
import tempfile
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

# The suite never writes into the user's generated/: every library it builds goes to a
# temporary folder (ACTCRC_TEST_GENERATED_DIR names a folder to reuse between local runs).
# pytest-xdist's workers inherit it from the controller, so that they share one folder: a library
# two workers need is built once (the build lock, codegen.processes.build_lock), the other waits.
_OWNED = not os.environ.get("ACTCRC_TEST_GENERATED_DIR")       # made here: removed at the end
TEST_GENERATED = Path(os.environ.get("ACTCRC_TEST_GENERATED_DIR")
                      or tempfile.mkdtemp(prefix="actcrc-test-generated-"))
os.environ["ACTCRC_TEST_GENERATED_DIR"] = str(TEST_GENERATED)
os.environ["ACTCRC_GENERATED_DIR"] = str(TEST_GENERATED)
_USER_GENERATED = Path(__file__).resolve().parent.parent / "generated"


def _listing(d: Path):
    return sorted(p.name for p in d.iterdir()) if d.is_dir() else []


_USER_BEFORE = _listing(_USER_GENERATED)
_LIBRARY = re.compile(r"[A-Za-z][A-Za-z0-9_]*(-[A-Za-z0-9_]+)*-[0-9a-f]{16}")


def _seed_from_user_generated():
    """A new suite folder starts with copies of the libraries ``make generate`` built into
    generated/ (read, never written): a library is found by its content's fingerprint (the model,
    the generator's sources, the flags) and loaded after its checksum, so a copy serves only
    where nothing changed, and the suite builds the rest. A fresh clone (CI) has none: all cold."""
    if not _OWNED or "PYTEST_XDIST_WORKER" in os.environ or not _USER_GENERATED.is_dir():
        return
    for d in sorted(_USER_GENERATED.iterdir()):
        if d.is_dir() and not d.is_symlink() and _LIBRARY.fullmatch(d.name) and (d / "meta.json").is_file():
            shutil.copytree(d, TEST_GENERATED / d.name, symlinks=True)


_seed_from_user_generated()


def pytest_sessionfinish(session, exitstatus):
    """Fail the run if any test wrote into the user's generated/ folder; the controller (not an
    xdist worker) removes the suite's own temporary folder."""
    after = _listing(_USER_GENERATED)
    if after != _USER_BEFORE:
        print(f"\nerror: the test suite changed {_USER_GENERATED}: {sorted(set(after) ^ set(_USER_BEFORE))}",
              file=sys.stderr)
        session.exitstatus = 1
    if _OWNED and "PYTEST_XDIST_WORKER" not in os.environ:
        shutil.rmtree(TEST_GENERATED, ignore_errors=True)

from codegen.plant import config  # noqa: E402

THESIS_PLANTS = ["flexible_tr", "rigid_tr", "mass", "two_mass"]
ALL_PLANTS = THESIS_PLANTS + ["rr_elastic"]
# for tests that build each plant's library: rr_elastic's cold build is the long one (make test-fast skips it)
BUILT_PLANTS = THESIS_PLANTS + [pytest.param("rr_elastic", marks=pytest.mark.slow)]


@functools.lru_cache(maxsize=None)
def derived(plant):
    from codegen.derive.dynamics import derive_plant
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


def pytest_collection_modifyitems(session, config, items):
    """The slow tests (cold builds of arms, the catalog, exports, the benchmark) first, the quick
    ones after: pytest-xdist's workers then end on short tests, not one of them on a long one
    while the other idles. The order within each group is the collection's."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
