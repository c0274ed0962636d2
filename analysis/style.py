r"""Figure style of every plot and animation: sizes, fonts, colours, in one place.

The figures of :mod:`analysis.plots` and :mod:`analysis.animate` are drawn at the size
they are printed at: :data:`COLUMN_WIDTH` (one column of a two-column paper, 3.5 in) for
single panels and stacked panels, :data:`TEXT_WIDTH` (7.16 in, both columns) only for
grids of more than two panels side by side. Fonts are then :data:`FONT_SIZE` pt on paper
(``\includegraphics[width=\columnwidth]`` keeps them at that size).

Colours: a controller keeps its colour in every figure of every experiment. Known labels
(:data:`CONTROLLER_COLORS`: ``GMPC`` blue, ``NMPC`` orange, ``FBC`` green, ...) have a fixed
colour; other groups take the next unused colour of ``tab10`` in their order.

Log axes of tracking errors are floored at :data:`LOG_FLOOR` (1e-8 m or rad): a run that
starts on the reference of the exact kinematic plant tracks it to round-off (1e-16), and
those values would otherwise fill most of the decades of the panel; values below the
floor are drawn at the floor.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import matplotlib
from matplotlib.colors import to_rgba

__all__ = [
    "COLUMN_WIDTH",
    "TEXT_WIDTH",
    "FONT_SIZE",
    "DPI",
    "LOG_FLOOR",
    "RC",
    "CONTROLLER_COLORS",
    "REFERENCE_STYLE",
    "LIMIT_STYLE",
    "START_STYLE",
    "colors",
    "figsize",
    "rc",
]

#: Width of one column of a two-column paper (in).
COLUMN_WIDTH = 3.5
#: Width of the text of a two-column paper, both columns (in).
TEXT_WIDTH = 7.16
#: Base font size (pt) at the printed size.
FONT_SIZE = 8.0
#: Resolution of the PNG files (dots per inch): 700 px across a column.
DPI = 200
#: Lowest value of a logarithmic error axis (m or rad); smaller values are drawn at it.
LOG_FLOOR = 1e-8

#: Matplotlib settings of every figure (see :func:`rc`).
RC: dict[str, Any] = {
    "font.size": FONT_SIZE,
    "axes.titlesize": FONT_SIZE,
    "axes.labelsize": FONT_SIZE,
    "figure.titlesize": FONT_SIZE + 1,
    "legend.fontsize": FONT_SIZE - 1,
    "xtick.labelsize": FONT_SIZE - 1,
    "ytick.labelsize": FONT_SIZE - 1,
    "lines.linewidth": 1.1,
    "lines.markersize": 3.0,
    "axes.linewidth": 0.6,
    "grid.linewidth": 0.4,
    "grid.alpha": 0.35,
    "legend.frameon": False,
    "legend.handlelength": 1.6,
    "legend.borderaxespad": 0.3,
    "svg.fonttype": "none",
    "path.simplify": True,
    "savefig.dpi": DPI,
}

#: Fixed colours of the controllers of the experiments (exact label, or label prefix).
CONTROLLER_COLORS: dict[str, str] = {
    "GMPC": "#1f77b4",
    "GMPC improved": "#1f77b4",
    "GMPC naive": "#d62728",
    "GMPC naive-code": "#9467bd",
    "GMPC CBF": "#17becf",
    "GMPC + servo lag": "#8c564b",
    "NMPC": "#ff7f0e",
    "NMPC Euler": "#ff7f0e",
    "NMPC Lie": "#e377c2",
    "FBC": "#2ca02c",
}
#: The reference (path, input): dashed black.
REFERENCE_STYLE: dict[str, Any] = {"color": "k", "ls": "--", "lw": 0.9}
#: Input limits: dotted red.
LIMIT_STYLE: dict[str, Any] = {"color": "tab:red", "ls": ":", "lw": 0.9}
#: Start markers: open black circles.
START_STYLE: dict[str, Any] = {"marker": "o", "ls": "none", "mfc": "none", "mec": "k",
                               "ms": 3.5, "mew": 0.7}


def colors(groups: Sequence[Any]) -> dict[Any, tuple[float, float, float, float]]:
    """A colour (RGBA) per group: the fixed controller colours, then ``tab10`` / ``tab20``.

    Args:
        groups: Group names in drawing order.

    Returns:
        Group -> RGBA; a group named in :data:`CONTROLLER_COLORS` gets its colour unless
        another group of the same figure already took it.

    """
    out: dict[Any, tuple[float, float, float, float]] = {}
    used: set[tuple[float, float, float, float]] = set()
    for g in groups:
        fixed = CONTROLLER_COLORS.get(str(g))
        if fixed is not None and to_rgba(fixed) not in used:
            out[g] = to_rgba(fixed)
            used.add(out[g])
    cmap = matplotlib.colormaps["tab10" if len(groups) <= 10 else "tab20"]
    cycle = (to_rgba(cmap(i % cmap.N)) for i in range(10 * cmap.N))
    for g in groups:
        if g in out:
            continue
        c = next(cycle)
        while c in used:
            c = next(cycle)
        out[g] = c
        used.add(c)
    return out


def figsize(ncols: int = 1, height: float = 2.4) -> tuple[float, float]:
    """Figure size (in): a column wide for up to two panels across, else the text width.

    Args:
        ncols: Panels side by side.
        height: Height of the figure (in).

    """
    return (COLUMN_WIDTH if ncols <= 2 else TEXT_WIDTH, height)


@contextmanager
def rc() -> Iterator[None]:
    """Context in which figures are built and saved with :data:`RC`."""
    with matplotlib.rc_context(RC):  # type: ignore[arg-type]
        yield
