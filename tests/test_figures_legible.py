"""Figures legible where the site shows them (text at least 8 pt at its page width, at most
three panels a row), and every figure the project writes is checked so on its way out."""
import re
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from runtime.results import legible  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def test_text_is_measured_as_the_page_shows_it(tmp_path):
    fig, ax = plt.subplots(figsize=(14.6, 4))            # twice the page: shown at half size
    ax.plot([0, 1], [0, 1], label="a legend entry")
    ax.legend(fontsize=12)
    assert legible.shown_pt(fig, 12) == pytest.approx(6.0)
    bad = legible.problems(fig)
    assert any("legend text at 12 pt (such as 'a legend entry') shows at 6.0 pt" in b for b in bad)
    assert any(b.startswith("tick labels at 10 pt") for b in bad) and len(bad) == 2
    with pytest.raises(ValueError, match="a legend entry"):
        legible.save(fig, tmp_path / "wide.png")
    assert not (tmp_path / "wide.png").exists() and not list(tmp_path.iterdir())   # nothing half-written
    plt.close(fig)


def test_a_page_wide_figure_with_8_pt_text_and_three_panels_a_row_passes(tmp_path):
    plt.rcParams.update({"font.size": 9})
    try:
        fig, ax = plt.subplots(2, 3, figsize=(7.3, 5))
        for a in ax.ravel():
            a.plot([0, 1], [1, 2], label="x")
            a.legend(fontsize=8)
        assert legible.problems(fig) == []
        assert legible.save(fig, tmp_path / "ok.png").stat().st_size > 1000
        plt.close(fig)
        fig, ax = plt.subplots(1, 4, figsize=(7.3, 3))
        assert legible.problems(fig) == ["4 panels in a row (at most 3)"]
        plt.close(fig)
    finally:
        plt.rcdefaults()


def test_every_figure_the_project_writes_goes_through_the_check():
    """No ``savefig`` in the project's code but `legible.save`'s (the tutorials' own figures are
    checked by the docs build, which runs them)."""
    found = []
    for folder in ("codegen", "runtime", "studies", "bench", "actcrc"):
        for f in (ROOT / folder).rglob("*.py"):
            for i, line in enumerate(f.read_text().splitlines(), 1):
                if re.search(r"\.savefig\(", line) and f.name != "legible.py":
                    found.append(f"{f.relative_to(ROOT)}:{i}")
    assert found == []


def test_a_figure_legend_wider_than_the_figure_is_refused():
    """A legend under the panels with labels too long for its columns runs off both edges (the
    friction study's did, before): named, so save refuses it."""
    fig, ax = plt.subplots(figsize=(7.3, 3), layout="constrained")
    for k in range(6):
        ax.plot([0, 1], [k, k + 1], label=f"adaptive, composite law, kappa_m x30, Gamma_f 1000, case {k}")
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=3, fontsize=9)
    assert any("runs off the figure" in p and p.startswith("the legend of") for p in legible.problems(fig))
    plt.close(fig)
