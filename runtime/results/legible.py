"""Figures legible where people read them: every figure the project writes goes through `save`,
which refuses one whose text would be under 8 pt at the documentation site's page width or
that puts more than three panels in a row.

The site's content column is about 700 CSS px (MkDocs Material at a desktop width), 7.3 in at
96 px/in; a wider figure is shown scaled down to it, its text with it. So a figure W inches
wide shows text of s pt at s * min(1, 7.3 / W) pt, whatever its dpi."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from codegen.files import atomic_path

PAGE_IN = 7.3          # the site's content column [in] (700 CSS px at 96 px/in)
MIN_PT = 8.0           # the smallest text a reader should have to read [pt], at page width
MAX_PER_ROW = 3        # panels side by side


def shown_pt(fig, size_pt: float) -> float:
    """Text of ``size_pt`` [pt] in ``fig``, as shown at the site's page width [pt]."""
    return size_pt * min(1.0, PAGE_IN / fig.get_figwidth())


def problems(fig) -> list[str]:
    """What makes ``fig`` hard to read at page width: text under `MIN_PT` once shown there
    (one line per kind of text and size, with an example), a row of more than `MAX_PER_ROW`
    panels."""
    from matplotlib.text import Text
    fig.canvas.draw()                                      # tick labels exist once drawn
    legends = {id(t) for lg in fig.findobj(lambda a: hasattr(a, "get_texts") and hasattr(a, "legend_handles"))
               for t in lg.get_texts()}
    ticks, drawn = _tick_labels(fig)
    out, seen = [], set()
    for t in fig.findobj(Text):
        text = t.get_text().strip()
        if not text or not t.get_visible() or (t.axes is not None and not t.axes.get_visible()) \
                or (id(t) in ticks and id(t) not in drawn):
            continue
        kind = "legend text" if id(t) in legends else "tick labels" if id(t) in ticks else "text"
        shown = shown_pt(fig, t.get_fontsize())
        if shown < MIN_PT - 1e-9 and (kind, t.get_fontsize()) not in seen:
            seen.add((kind, t.get_fontsize()))
            out.append(f"{kind} at {t.get_fontsize():g} pt (such as {text[:30]!r}) shows at {shown:.1f} pt")
    out += _placement(fig, legends, ticks, drawn)
    rows: dict[float, int] = {}
    for ax in fig.axes:
        if ax.get_visible() and ax.get_label() != "<colorbar>":
            p = ax.get_position()
            y = round((p.y0 + p.y1) / 2, 2)
            rows[y] = rows.get(y, 0) + 1
    for y, n in rows.items():
        if n > MAX_PER_ROW:
            out.append(f"{n} panels in a row (at most {MAX_PER_ROW})")
    return out


def _tick_labels(fig) -> tuple[set, set]:
    """(every tick label's id, the ids of those drawn: their tick inside the axis's view)."""
    from matplotlib.axes import Axes
    every, drawn = set(), set()
    for ax in fig.findobj(Axes):                   # insets too
        for axis in (ax.xaxis, ax.yaxis):
            tr = axis.get_transform()                  # compared on the axis's own scale (log, symlog)
            lo, hi = sorted(float(v) for v in tr.transform(np.asarray(axis.get_view_interval(), float)))
            eps = 1e-9 * max(abs(hi - lo), 1e-300)
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                loc = tick.get_loc()
                at = None if loc is None else float(tr.transform(np.array([loc], float))[0])
                inside = at is not None and np.isfinite(at) and lo - eps <= at <= hi + eps
                for lab in (tick.label1, tick.label2):
                    every.add(id(lab))
                    if inside and lab.get_visible():
                        drawn.add(id(lab))
    return every, drawn


def _placement(fig, legends: set, ticks: set, drawn: set) -> list[str]:
    """Text cut off at the figure's edge, and texts drawn over each other (titles, labels, tick
    labels, notes; a legend as one box): each pair once, by their first words."""
    from matplotlib.text import Text
    r = fig.canvas.get_renderer()
    W, H = fig.bbox.width, fig.bbox.height
    boxes, out = [], []
    for t in fig.findobj(Text):
        text = t.get_text().strip()
        if not text or not t.get_visible() or id(t) in legends or (t.axes is not None and not t.axes.get_visible()) \
                or (id(t) in ticks and id(t) not in drawn):
            continue
        b = t.get_window_extent(r)
        if b.width == 0 or b.height == 0:
            continue
        if b.x0 < -1 or b.y0 < -1 or b.x1 > W + 1 or b.y1 > H + 1:
            out.append(f"{text[:30]!r} runs off the figure")
        boxes.append((text, b.expanded(1.0, 1.0).shrunk(0.98, 0.9), id(t) in ticks))
    for lg in fig.findobj(lambda a: hasattr(a, "get_texts") and hasattr(a, "legend_handles")):
        if lg.get_visible() and lg.get_texts():
            b = lg.get_window_extent(r)
            if b.x0 < -1 or b.y0 < -1 or b.x1 > W + 1 or b.y1 > H + 1:
                out.append(f"the legend of {lg.get_texts()[0].get_text()[:30]!r} runs off the figure")
            boxes.append(("legend: " + lg.get_texts()[0].get_text()[:20], b, False))
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            (ta, ba, ka), (tb, bb, kb) = boxes[i], boxes[j]
            if ka and kb and not ba.overlaps(bb):
                continue
            if ba.overlaps(bb) and not (ta.startswith("legend: ") and tb.startswith("legend: ")):
                out.append(f"{ta[:30]!r} and {tb[:30]!r} overlap")
    return out


def save(fig, path, dpi: int = 96) -> Path:
    """``fig`` written to ``path`` (atomically) if it is legible at page width; else a
    ValueError naming each problem (`problems`)."""
    bad = problems(fig)
    if bad:
        raise ValueError(f"figure {Path(path).name}: {fig.get_figwidth():.1f} in wide, shown at "
                         f"{PAGE_IN} in: " + "; ".join(bad[:8]) + (f" (and {len(bad) - 8} more)" if len(bad) > 8 else ""))
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi)
    return Path(path)
