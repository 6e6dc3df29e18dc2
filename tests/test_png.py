"""The report's PNG writer (znw_app.png.write_png) gives matplotlib's own pixels (drawn with the writer's
``text.hinting``): an opaque figure loses only its (all-255) alpha channel, a figure with transparency keeps
it; the caller's rcParams are left as they were."""

from __future__ import annotations

import io

import numpy as np
import matplotlib
from matplotlib.figure import Figure
from PIL import Image

from znw_app.png import TEXT_HINTING, encode_png, write_png


def _savefig(fig: Figure, buf: io.BytesIO, dpi: float) -> None:
    with matplotlib.rc_context({"text.hinting": TEXT_HINTING}):
        fig.savefig(buf, dpi=dpi, format="png")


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
    _savefig(_figure(1.0), theirs, dpi=80)
    mode, a = _pixels(ours)
    ref_mode, b = _pixels(theirs)
    assert (mode, ref_mode) == ("RGB", "RGBA")
    assert a.shape == b.shape == (160, 240, 4)
    assert np.array_equal(a, b)


def test_transparent_figure_keeps_its_alpha() -> None:
    ours, theirs = io.BytesIO(), io.BytesIO()
    write_png(_figure(0.0), ours, dpi=50)
    _savefig(_figure(0.0), theirs, dpi=50)
    mode, a = _pixels(ours)
    assert mode == "RGBA"
    assert a[..., 3].min() < 255
    assert np.array_equal(a, _pixels(theirs)[1])


def test_the_callers_text_hinting_is_left_alone() -> None:
    before = matplotlib.rcParams["text.hinting"]
    write_png(_figure(1.0), io.BytesIO(), dpi=50)
    assert matplotlib.rcParams["text.hinting"] == before
    assert TEXT_HINTING != before  # (else the tests above compare nothing new)


def test_encoder_round_trips_any_pixels_and_refuses_bad_shapes() -> None:
    rng = np.random.default_rng(3)
    for shape in ((1, 1, 3), (7, 5, 4), (40, 33, 3)):
        px = rng.integers(0, 256, size=shape, dtype=np.uint8)
        with Image.open(io.BytesIO(encode_png(px))) as im:
            assert im.mode == ("RGB" if shape[2] == 3 else "RGBA")
            assert np.array_equal(np.asarray(im), px)
    for bad in (np.zeros((4, 4), np.uint8), np.zeros((4, 4, 2), np.uint8), np.zeros((4, 4, 3), np.float64)):
        try:
            encode_png(bad)
        except ValueError as exc:
            assert "pixels" in str(exc)
        else:
            raise AssertionError(f"accepted {bad.dtype} {bad.shape}")
