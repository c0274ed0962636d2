"""A GIF movie writer for matplotlib that streams its frames to the file.

matplotlib's :class:`~matplotlib.animation.PillowWriter` keeps every frame in memory
until the end (an RGB image per frame: 2000 frames of 350 x 350 px hold about 0.7 GB).
:class:`StreamingGifWriter` writes each frame when it is grabbed and keeps only the
previous frame: the first frame whole, then the rectangle that changed since the previous
one (offset into the canvas, the rest of the picture kept), each with its own 256-colour
palette, with a looping extension — the file any GIF reader plays.

Used by :func:`analysis.animate.animate_run` for ``*.gif`` output.
"""

from __future__ import annotations

import io
from typing import IO, Any

import numpy as np
from matplotlib.animation import AbstractMovieWriter
from matplotlib.figure import Figure
from PIL import GifImagePlugin, Image

__all__ = ["StreamingGifWriter"]

#: Application extension that makes readers loop the animation forever.
_LOOP = b"!\xff\x0bNETSCAPE2.0\x03\x01\x00\x00\x00"


class StreamingGifWriter(AbstractMovieWriter):
    """Writes a looping GIF frame by frame (a matplotlib movie writer).

    Args:
        fps: Frames per second (the frame delay is ``round(1000 / fps)`` ms, at least 10).

    """

    def __init__(self, fps: int = 5) -> None:
        super().__init__(fps=fps)
        self._fh: IO[bytes] | None = None
        self._prev: np.ndarray | None = None
        self.frames = 0

    def setup(self, fig: Figure, outfile: Any, dpi: float | None = None) -> None:
        """Open ``outfile`` for writing (see :class:`~matplotlib.animation.AbstractMovieWriter`)."""
        super().setup(fig, outfile, dpi=dpi)
        self._fh = open(outfile, "wb")  # noqa: SIM115 - closed by finish()
        self._prev = None
        self.frames = 0

    def grab_frame(self, **savefig_kwargs: Any) -> None:
        """Render the figure and append it to the file (only what changed)."""
        assert self._fh is not None, "setup() first"
        buf = io.BytesIO()
        self.fig.savefig(buf, **{**savefig_kwargs, "format": "rgba", "dpi": self.dpi})
        w, h = self.frame_size
        rgb = np.frombuffer(buf.getbuffer(), dtype=np.uint8).reshape(h, w, 4)[..., :3].copy()
        delay = max(10, round(1000 / self.fps))
        if self._prev is None:
            box = (0, 0, w, h)
        else:
            changed = np.any(rgb != self._prev, axis=2)
            rows, cols = np.flatnonzero(changed.any(axis=1)), np.flatnonzero(changed.any(axis=0))
            box = (0, 0, 1, 1) if not rows.size else (
                int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1)
        x0, y0, x1, y1 = box
        part = Image.fromarray(rgb[y0:y1, x0:x1]).quantize(colors=256,
                                                           dither=Image.Dither.NONE)
        if self._prev is None:
            header, _ = GifImagePlugin.getheader(part)
            head = b"".join(header)
            self._fh.write(b"GIF89a" + head[6:])  # 89a: frames carry a delay
            self._fh.write(_LOOP)
        self._fh.write(b"".join(GifImagePlugin.getdata(part, offset=(x0, y0), duration=delay,
                                                       include_color_table=True)))
        self._prev = rgb
        self.frames += 1

    def finish(self) -> None:
        """Write the trailer and close the file."""
        if self._fh is not None:
            self._fh.write(b";")
            self._fh.close()
            self._fh = None
        self._prev = None
