"""What a reader of a figure stumbles on, checked on the rendered figure (shared by the tests of figures).

* ``text_off_canvas(fig)``: every visible, non-empty text (titles, labels,
  tick labels, legend entries, numbers in cells) must lie inside the figure,
  as drawn: ``fig.canvas.draw()``, then each ``Text.get_window_extent()``
  within ``fig.bbox``.  A title wider than its figure is clipped at both ends
  in the PNG; this finds it.
* ``texts_overlapping(fig)``: no two visible texts may overlap (a panel's
  title under the rotated tick labels of the panel above, two titles of
  narrow neighbouring panels running into each other).
* ``legend_over_data(fig)``: no plotted line of an axes (its points and the
  segments between them) nor the outline of a band may pass under its legend (7 curves with bands
  leave no free corner: the legend goes outside).

Each returns a list of plain-word problems (empty: fine), so a failing
assertion says what and where.  Tick labels matplotlib keeps for ticks
outside the view (it does not draw them) are left out, through the private
``Axis._update_ticks()`` (what ``Axis.draw`` itself uses to pick them).  Rendering uses the figure's own dpi, as
``savefig`` does for the PNG.
"""

from __future__ import annotations

import numpy as np

#: Pixels of slack: anti-aliasing and rounding put a glyph's box a pixel out now and then.
SLACK = 1.0


def _renderer(fig):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    return canvas.get_renderer()


def _shown(artist) -> bool:
    """Visible, and so are its axes (an unused panel's axes are hidden, not removed)."""
    if not artist.get_visible():
        return False
    axes = getattr(artist, "axes", None)
    return axes is None or axes.get_visible()


def _undrawn_tick_labels(fig) -> set[int]:
    """ids of the tick labels matplotlib keeps but does not draw (ticks outside the view, hidden axes).

    (A tick label's ``.axes`` is None, so ``_shown`` cannot tell; the axes are asked here.)
    """
    undrawn = set()
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            # A hidden axes (an unused panel) draws none of them.
            drawn = ({id(label) for tick in axis._update_ticks() for label in (tick.label1, tick.label2)}
                     if ax.get_visible() else set())
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                undrawn |= {id(label) for label in (tick.label1, tick.label2) if id(label) not in drawn}
    return undrawn


def _texts(fig, renderer):
    from matplotlib.text import Text

    undrawn = _undrawn_tick_labels(fig)
    found = []
    for text in fig.findobj(Text):
        if _shown(text) and text.get_text().strip() and id(text) not in undrawn:
            found.append((text, text.get_window_extent(renderer)))
    return found


def text_off_canvas(fig) -> list[str]:
    renderer = _renderer(fig)
    box = fig.bbox
    problems = []
    for text, extent in _texts(fig, renderer):
        if (extent.x0 < box.x0 - SLACK or extent.x1 > box.x1 + SLACK
                or extent.y0 < box.y0 - SLACK or extent.y1 > box.y1 + SLACK):
            problems.append(f"text {text.get_text()!r} leaves the canvas: {extent.bounds} outside {box.bounds}")
    return problems


def texts_overlapping(fig) -> list[str]:
    renderer = _renderer(fig)
    texts = _texts(fig, renderer)
    problems = []
    for i, (first, a) in enumerate(texts):
        for second, b in texts[i + 1:]:
            width = min(a.x1, b.x1) - max(a.x0, b.x0)
            height = min(a.y1, b.y1) - max(a.y0, b.y0)
            if width > SLACK and height > SLACK:
                problems.append(f"texts {first.get_text()!r} and {second.get_text()!r} overlap")
    return problems


def legend_over_data(fig) -> list[str]:
    renderer = _renderer(fig)
    problems = []
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is None or not _shown(ax):
            continue
        box = legend.get_window_extent(renderer)
        # Lines, and the outlines of the bands around them (fill_between's polygons).
        drawn = [(line.get_label(), line.get_transform(), np.asarray(line.get_xydata(), dtype=float),
                  line.get_linestyle() not in ("None", "none", "", " ")) for line in ax.get_lines()]
        for band in ax.collections:
            for path in band.get_paths():
                drawn.append((f"band {band.get_label()!r}", band.get_transform(), np.asarray(path.vertices), True))
        for label, transform, data, joined in drawn:
            vertices = transform.transform(data)
            vertices = vertices[np.all(np.isfinite(vertices), axis=1)]
            if joined and len(vertices) > 1:
                # The segments between the points too (ten checkpoints are far apart), 20 samples each.
                t = np.linspace(0.0, 1.0, 20)[None, :, None]
                points = (vertices[:-1, None, :] * (1 - t) + vertices[1:, None, :] * t).reshape(-1, 2)
            else:
                points = vertices
            under = ((points[:, 0] > box.x0) & (points[:, 0] < box.x1)
                     & (points[:, 1] > box.y0) & (points[:, 1] < box.y1))
            if under.any():
                problems.append(f"the legend of {ax.get_title()!r} covers {int(under.sum())} point(s) of {label!r}")
    return problems


def problems(fig) -> list[str]:
    """All of the above."""
    return text_off_canvas(fig) + texts_overlapping(fig) + legend_over_data(fig)
