"""The report's kept figure layouts (znw_app.report.figures._layout): a figure cleared and drawn again
gives the pixels of a new figure drawn with the same calls."""

from __future__ import annotations

import io
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from PIL import Image

from znw_app.png import write_png
from znw_app.report import figures
from znw_app.report.study import StudyOptions, study_case
from znw_pin.cases import get_case


def _pixels(fig: Figure) -> np.ndarray:
    buf = io.BytesIO()
    write_png(fig, buf, dpi=50)
    buf.seek(0)
    with Image.open(buf) as im:
        return np.asarray(im)


def _nothing(ax: Axes) -> None:
    ax.set_title("empty", y=1.0)


def _lines(ax: Axes) -> None:
    ax.plot([0.1, 0.3], [2.0, -3.0], label="q")
    ax.step([0, 1, 2], [1, 2, 1], where="post", ls="--", label="tau")
    ax.axhline(-1.0, ls=":")
    ax.set_title("lines", y=1.0)
    ax.legend(loc="best")


def _bounds_only(ax: Axes) -> None:
    ax.axhline(-1.0)
    ax.axhline(3.0)


@pytest.mark.parametrize("draw", [_nothing, _lines, _bounds_only], ids=lambda f: f.__name__)
def test_a_cleared_axes_draws_as_a_new_one(draw: Callable[[Axes], None]) -> None:
    figures.release_figures()
    fig, axes = figures._layout(("test",), (3, 2), 1, 1, left=0.15, right=0.95, bottom=0.15, top=0.85)
    ax = axes[0, 0]
    # a previous "case": other data, an explicit limit, a legend, a text and a patch
    ax.plot([5, 9], [100, -3], label="old")
    ax.set_xlim(0, 3)
    ax.text(1, 1, "old")
    ax.bar([1], [2])
    ax.legend()
    _pixels(fig)
    again, axes2 = figures._layout(("test",), (3, 2), 1, 1, left=0.15, right=0.95, bottom=0.15, top=0.85)
    assert again is fig and axes2[0, 0] is ax  # kept, not rebuilt
    draw(ax)
    fresh = Figure(figsize=(3, 2))
    fresh.subplots_adjust(left=0.15, right=0.95, bottom=0.15, top=0.85)
    draw(fresh.subplots())
    assert np.array_equal(_pixels(fig), _pixels(fresh))
    assert figures._layout(("test",), (3, 2.5), 1, 1, left=0.15, right=0.95, bottom=0.15, top=0.85)[0] is not fig
    figures.release_figures()
    assert figures._layout(("test",), (3, 2), 1, 1, left=0.15, right=0.95, bottom=0.15, top=0.85)[0] is not fig
    figures.release_figures()


def test_thesis_figures_of_a_case_drawn_after_another_are_its_new_figures(tmp_path: Path) -> None:
    first, second = (study_case(get_case(c), StudyOptions.fast()) for c in ("one_link_vertical_case1",
                                                                             "one_link_horizontal_sim1"))

    def draw(tag: str) -> dict[str, np.ndarray]:
        out = {}
        for name, fn in (("motion", figures.plot_case), ("switching", figures.plot_switching)):
            path = fn(second, tmp_path / f"{tag}_{name}.png")
            with Image.open(path) as im:
                out[name] = np.asarray(im)
        return out

    figures.release_figures()
    new = draw("new")
    figures.plot_case(first, tmp_path / "first_motion.png")
    figures.plot_switching(first, tmp_path / "first_switching.png")
    kept = draw("kept")
    for name in new:
        assert np.array_equal(new[name], kept[name]), name
    figures.release_figures()
