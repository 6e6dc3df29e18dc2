"""PNG files of matplotlib figures, drawn straight on the Agg canvas (no backend selected, no pyplot state).

:func:`write_png` renders a :class:`matplotlib.figure.Figure` and writes its pixels with Pillow
(matplotlib's own dependency). The report's figures are opaque, so the alpha channel of Agg's RGBA
buffer carries nothing; it is dropped when every pixel is opaque (and kept otherwise). zlib level 3
instead of Pillow's default 6: measured on the 27 figures of the thesis report, encoding takes
0.64 s instead of 0.99 s of CPU and the files are 2.77 MB instead of matplotlib's 2.96 MB (RGBA,
level 6); the pixels are the same.
"""

from __future__ import annotations

from pathlib import Path
from typing import IO, Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["write_png", "figure_image", "COMPRESS_LEVEL"]

#: zlib compression level of the PNG files (0-9).
COMPRESS_LEVEL = 3


def figure_image(fig: Figure, dpi: float) -> Any:
    """``fig`` drawn at ``dpi`` (dots per inch; the figure keeps that dpi and the new canvas) on a new Agg
    canvas, as a Pillow image: RGB when every pixel is opaque, else RGBA (Agg's buffer read in place,
    no copy through NumPy)."""
    from PIL import Image  # noqa: PLC0415 - matplotlib's own dependency, needed only here

    fig.set_dpi(dpi)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    image = Image.frombuffer("RGBA", (rgba.shape[1], rgba.shape[0]), rgba, "raw", "RGBA", 0, 1)
    return image.convert("RGB") if int(rgba[..., 3].min()) == 255 else image.copy()


def write_png(fig: Figure, target: Path | IO[bytes], dpi: float) -> None:
    """Draw ``fig`` at ``dpi`` (dots per inch) and write it as a PNG to ``target`` (a path or a binary file)."""
    figure_image(fig, dpi).save(target, format="png", compress_level=COMPRESS_LEVEL)
