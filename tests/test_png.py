"""The report's PNG writer (znw_app.png.write_png) gives matplotlib's own pixels: an opaque figure loses only
its (all-255) alpha channel, a figure with transparency keeps it."""

from __future__ import annotations

import io

import numpy as np
from matplotlib.figure import Figure
from PIL import Image

from znw_app.png import write_png


def _figure(alpha: float) -> Figure:
    fig = Figure(figsize=(3, 2))
    fig.patch.set_alpha(alpha)
    ax = fig.subplots()
    ax.plot([0, 1, 2], [0, 1, 0.5], label="q")
    ax.set_title("title", y=1.0)
    ax.legend()
    return fig


def _pixels(buf: io.BytesIO) -> tuple[str, np.ndarray]:
    buf.seek(0)
    with Image.open(buf) as im:
        return im.mode, np.asarray(im.convert("RGBA"))


def test_opaque_figure_is_matplotlibs_pixels_without_alpha() -> None:
    ours, theirs = io.BytesIO(), io.BytesIO()
    write_png(_figure(1.0), ours, dpi=80)
    _figure(1.0).savefig(theirs, dpi=80, format="png")
    mode, a = _pixels(ours)
    ref_mode, b = _pixels(theirs)
    assert (mode, ref_mode) == ("RGB", "RGBA")
    assert a.shape == b.shape == (160, 240, 4)
    assert np.array_equal(a, b)


def test_transparent_figure_keeps_its_alpha() -> None:
    ours, theirs = io.BytesIO(), io.BytesIO()
    write_png(_figure(0.0), ours, dpi=50)
    _figure(0.0).savefig(theirs, dpi=50, format="png")
    mode, a = _pixels(ours)
    assert mode == "RGBA"
    assert a[..., 3].min() < 255
    assert np.array_equal(a, _pixels(theirs)[1])
