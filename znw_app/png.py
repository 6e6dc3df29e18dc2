"""PNG files of matplotlib figures, drawn straight on the Agg canvas (no backend selected, no pyplot state).

:func:`write_png` renders a :class:`matplotlib.figure.Figure` and writes its pixels as a PNG
(:func:`encode_png`). The report's figures are opaque, so the alpha channel of Agg's RGBA buffer
carries nothing; it is dropped when every pixel is opaque (and kept otherwise). The encoder writes
every scanline with PNG filter type 0 (none) and compresses them with zlib at level 3: Pillow's
encoder (which picks filters) took 0.91 s of CPU for the 28 figures of the thesis report at that level
(2.83 MB; matplotlib's own RGBA at level 6: 2.96 MB), this one 0.19 s (2.80 MB), the same pixels.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path
from typing import IO, Any

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["write_png", "figure_image", "figure_pixels", "encode_png", "COMPRESS_LEVEL", "TEXT_HINTING"]

#: zlib compression level of the PNG files (0-9).
COMPRESS_LEVEL = 3

#: matplotlib's ``text.hinting`` while a figure is drawn (set for the draw only; the caller's rcParams are
#: left as they are). matplotlib 3.11 renders every glyph through FreeType's hinter by default ("default"),
#: which costs more than the rendering itself; unhinted glyphs are smoother and slightly softer at small
#: sizes. Measured on the figures of four thesis cases: 1.83 s of CPU against 2.17 s.
TEXT_HINTING = "no_hinting"


def figure_pixels(fig: Figure, dpi: float) -> np.ndarray:
    """``fig`` drawn at ``dpi`` (dots per inch; the figure keeps that dpi and the new canvas) on a new Agg
    canvas, its text unhinted (:data:`TEXT_HINTING`): its pixels, uint8, shape (height, width, 3) when every pixel is opaque, else (height, width, 4)
    (RGBA). Agg's buffer itself, not a copy, in the RGBA case."""
    fig.set_dpi(dpi)
    canvas = FigureCanvasAgg(fig)
    with matplotlib.rc_context({"text.hinting": TEXT_HINTING}):
        canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    return rgba[..., :3] if int(rgba[..., 3].min()) == 255 else rgba


def figure_image(fig: Figure, dpi: float) -> Any:
    """:func:`figure_pixels` as a Pillow image (RGB or RGBA)."""
    from PIL import Image  # noqa: PLC0415 - matplotlib's own dependency, needed only here

    return Image.fromarray(np.array(figure_pixels(fig, dpi)))  # a copy: (h, w, 3) RGB, (h, w, 4) RGBA


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def encode_png(pixels: np.ndarray, level: int = COMPRESS_LEVEL) -> bytes:
    """The PNG file of ``pixels`` (uint8, shape (height, width, 3) RGB or (height, width, 4) RGBA; 8 bits a
    channel, not interlaced), every scanline unfiltered, zlib ``level`` (0-9)."""
    px = np.asarray(pixels)
    if px.dtype != np.uint8 or px.ndim != 3 or px.shape[2] not in (3, 4):
        raise ValueError(f"pixels: need uint8 of shape (height, width, 3 or 4), got {px.dtype} {px.shape}")
    h, w, c = px.shape
    rows = np.empty((h, 1 + w * c), np.uint8)
    rows[:, 0] = 0  # filter type 0 (none) for every scanline
    rows[:, 1:] = px.reshape(h, w * c)
    header = struct.pack(">IIBBBBB", w, h, 8, 2 if c == 3 else 6, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", header) + _chunk(b"IDAT", zlib.compress(rows.tobytes(), level))
            + _chunk(b"IEND", b""))


def write_png(fig: Figure, target: Path | IO[bytes], dpi: float) -> None:
    """Draw ``fig`` at ``dpi`` (dots per inch) and write it as a PNG to ``target`` (a path or a binary file)."""
    data = encode_png(figure_pixels(fig, dpi))
    if isinstance(target, (str, Path)):
        Path(target).write_bytes(data)
    else:
        target.write(data)
