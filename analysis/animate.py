"""Animations of a run: a top view of the robot, the reference and the predicted horizon.

:func:`animate_run` draws one frame per ``every``-th control step of a run folder (or a
:class:`~gmpc.record.RunRecord`): the whole reference path (dashed), the executed path
up to the step, the robot as a triangle of its footprint pointing along its heading (to
scale, but at least 3 % and at most 6 % of the view so that it neither vanishes nor hides
the paths), the
reference pose at that time, the obstacles, and — when the run recorded its predicted
horizons (``predictions.npz``, :mod:`gmpc.horizons`; ``gmpc run --record-predictions``) —
the horizon
the controller planned at that step. Without predictions no horizon is drawn.

It is a :class:`matplotlib.animation.FuncAnimation` written by

* ``*.gif``: :class:`analysis.gif_stream.StreamingGifWriter` (Pillow, no ffmpeg needed),
  which writes each frame as it is drawn;
* ``*.mp4``: matplotlib's ffmpeg writer with the ffmpeg binary shipped by the PyPI
  package ``imageio-ffmpeg`` (``pip install 'gmpc[video]'``); without it an MP4 fails
  with one :class:`~gmpc.errors.MissingExtraError` naming the extra and the package.

Both stream: no frame is kept once it is written. Both are staged
(:func:`gmpc.fsio.staged`): the file is written under a temporary name and renamed over
``out`` only when complete, so an interrupted animation leaves a previous file intact.
By default at most :data:`MAX_FRAMES` frames are drawn (spread over the run, with a
warning naming ``--frames`` / ``--every``); ``frames=`` draws as many as asked. A run
whose poses are not finite is refused before any drawing.

MuJoCo runs are drawn the same way (from their recorded poses), not from MuJoCo's
renderer.

Example:
    >>> animate_run("out/run", "out/run.gif", fps=20, every=5)   # doctest: +SKIP
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib.animation import FFMpegWriter, FuncAnimation
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from analysis import style
from analysis.figure_kinds import FORMATS
from analysis.gif_stream import StreamingGifWriter
from analysis.plots import check_drawable
from analysis.tables import read_record
from gmpc.errors import ValidationError, check_output, require_extra
from gmpc.fsio import staged
from gmpc.horizons import Predictions
from gmpc.kinds import keep_outs_of as obstacles_of
from gmpc.record import RunRecord
from gmpc.robots import get_robot

__all__ = ["FORMATS", "MAX_FRAMES", "animate_run", "frame_steps", "footprint", "ffmpeg_exe"]


#: Frames drawn at most when ``frames`` is not given (``--frames`` draws more).
MAX_FRAMES = 2000


def ffmpeg_exe() -> str:
    """Path of the ffmpeg binary of the ``imageio-ffmpeg`` package.

    Raises:
        gmpc.errors.MissingExtraError: ``imageio-ffmpeg`` is not installed (the
            ``video`` extra).

    """
    require_extra("video", "MP4 output")
    import imageio_ffmpeg

    return str(imageio_ffmpeg.get_ffmpeg_exe())


def frame_steps(steps: int, every: int | None = None, frames: int | None = None,
                dt: float = 0.02, fps: int = 25) -> np.ndarray:
    """The control steps drawn as frames.

    Args:
        steps: Steps T of the run.
        every: Draw every ``every``-th step; default: real time at ``fps``
            (``round(1 / (fps dt))``, at least 1).
        frames: At most this many frames, spread evenly over the run (wins over ``every``).
            Without it at most :data:`MAX_FRAMES` are drawn: more are spread over the run
            with a :class:`UserWarning` naming ``--frames`` and ``--every``.
        dt: Control period (s).
        fps: Frames per second of the output.

    Returns:
        Step indices, increasing, the first step first.

    Raises:
        ValidationError: ``every`` or ``frames`` below 1, or ``fps`` not positive.

    """
    if not isinstance(fps, (int, np.integer)) or fps < 1:
        raise ValidationError("fps", f"must be an integer >= 1, got {fps!r}")
    if every is not None and (not isinstance(every, (int, np.integer)) or every < 1):
        raise ValidationError("every", f"must be an integer >= 1, got {every!r}")
    if frames is not None and (not isinstance(frames, (int, np.integer)) or frames < 1):
        raise ValidationError("frames", f"must be an integer >= 1, got {frames!r}")
    if steps < 1:
        raise ValidationError("run", "has no step to draw")
    if every is None:
        every = max(1, round(1.0 / (fps * dt)))
    count = -(-steps // every)  # frames at every-th step, counted before any allocation
    if frames is None and count > MAX_FRAMES:
        warnings.warn(f"{count} frames ({steps} steps, a frame every {every}) is above the default "
                      f"cap of {MAX_FRAMES}: drawing {MAX_FRAMES} spread over the run; pass "
                      "--frames N (frames=N) for more, or --every K for a chosen spacing "
                      "within the cap", UserWarning, stacklevel=2)
        frames = MAX_FRAMES
    if frames is not None and frames < count:
        return np.unique(np.linspace(0, steps - 1, frames).round().astype(int))
    return np.arange(0, steps, every)


def footprint(pose: np.ndarray, length: float, width: float) -> np.ndarray:
    """Corners ``(3, 2)`` of a triangle of ``length`` x ``width`` (m) centred on a pose.

    Args:
        pose: ``(x, y, θ)`` (m, m, rad); the tip points along ``θ``.
        length: Along the heading (m).
        width: Across it (m).

    """
    x, y, th = (float(v) for v in pose)
    local = np.array([[0.6 * length, 0.0], [-0.4 * length, 0.5 * width],
                      [-0.4 * length, -0.5 * width]])
    c, s = np.cos(th), np.sin(th)
    return local @ np.array([[c, s], [-s, c]]) + np.array([x, y])


def _robot_size(record: RunRecord, extent: float) -> tuple[float, float]:
    try:
        size = get_robot(str(record.meta.get("robot"))).size
    except ValidationError:
        size = (0.0, 0.0, 0.0)
    length = min(max(float(size[0]), 0.03 * extent), 0.06 * extent)
    width = min(max(float(size[1]), 0.6 * length), length)
    return length, width


def _prediction_rows(record: RunRecord, pred: Predictions | None,
                     ks: np.ndarray) -> list[np.ndarray | None]:
    """The predicted poses ``(N+1, 3)`` of each drawn step, ``None`` where there is none."""
    if pred is None or pred.horizon == 0:
        return [None] * len(ks)
    t_pred = np.asarray(pred.t, dtype=float)
    xp = np.asarray(pred.x_pred, dtype=float)
    out: list[np.ndarray | None] = []
    tol = 1e-6 * max(record.dt, 1e-9)
    for k in ks:
        i = int(np.searchsorted(t_pred, record.t[k] - tol))
        ok = i < len(t_pred) and abs(t_pred[i] - record.t[k]) <= 1e3 * tol
        row = xp[i] if ok else None
        out.append(row if row is not None and np.all(np.isfinite(row[:, :2])) else None)
    return out


def animate_run(run: str | Path | RunRecord, out: str | Path, *, fps: int = 25,
                every: int | None = None, frames: int | None = None,
                predictions: Predictions | bool = True,
                dpi: int = 100, progress: bool | None = None, title: str | None = None
                ) -> Path:
    """Write an animation of a run (top view) to ``out`` (``.gif`` or ``.mp4``).

    Args:
        run: A run folder or a record.
        out: Output file; its suffix picks the format (:data:`FORMATS`).
        fps: Frames per second.
        every: Draw every ``every``-th step (default: real time, see :func:`frame_steps`).
        frames: At most this many frames, spread over the run (wins over ``every``).
        predictions: ``True``: the run's recorded horizons if it has them
            (``record.predictions``); ``False``: none; or a
            :class:`~gmpc.horizons.Predictions`.
        dpi: Resolution (the figure is 3.5 in square: 350 px at 100 dpi).
        progress: Progress bar on stderr; default: when stdout is a terminal.
        title: Title; default: the run's controller, robot and reference.

    Returns:
        ``out``.

    Raises:
        ValidationError: Bad suffix, ``fps``, ``every`` or ``frames``, or non-finite
            poses, checked before any drawing.
        gmpc.errors.MissingExtraError: An MP4 without ``imageio-ffmpeg``.

    """
    path = check_output("out", out, kind="file")
    if path.suffix.lower() not in FORMATS:
        raise ValidationError("out", f"unknown format {path.suffix or '(no suffix)'!r}; "
                                     f"valid: {', '.join(FORMATS)}")
    if not isinstance(run, RunRecord) and not (Path(run) / "steps.csv").is_file():
        raise ValidationError("run", f"{str(run)!r} is not a run folder (steps.csv, "
                                     "meta.json: gmpc run --out, an experiment's runs/<id>)")
    record = run if isinstance(run, RunRecord) else read_record(run)
    check_drawable(record, "run" if isinstance(run, RunRecord) else str(run))
    ks = frame_steps(record.steps, every, frames, record.dt, fps)
    mp4 = path.suffix.lower() == ".mp4"
    writer: Any = (FFMpegWriter(fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])
                   if mp4 else StreamingGifWriter(fps=fps))
    exe = ffmpeg_exe() if mp4 else None  # before any drawing
    pred = record.predictions if predictions is True else (
        None if predictions is False else predictions)
    rows = _prediction_rows(record, pred, ks)
    if progress is None:
        progress = sys.stdout.isatty()
    with style.rc(), staged(path) as part:  # renamed over ``path`` only when complete
        fig = _draw(record, ks, rows, dpi, title, writer, exe, part, progress, path.name)
    fig.clear()
    return path


def _draw(record: RunRecord, ks: np.ndarray, rows: list[np.ndarray | None], dpi: int,
          title: str | None, writer: Any, exe: str | None, path: Path,
          progress: bool, name: str) -> Figure:
    from tqdm.auto import tqdm

    pose, ref, e_p = record.pose, record.pose_ref, record.e_p
    pts = np.vstack([pose[:, :2], ref[:, :2]] + [r[:, :2] for r in rows if r is not None])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    extent = float(max(hi - lo)) or 1.0
    length, width = _robot_size(record, extent)
    pad = 0.08 * extent + length
    fig = Figure(figsize=(style.COLUMN_WIDTH, style.COLUMN_WIDTH), dpi=dpi,
                 layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True)
    if title is None:
        meta = record.meta
        title = f"{meta.get('label') or meta.get('controller', '')} on " \
                f"{meta.get('robot', '')}/{meta.get('reference', '')}"
    ax.set_title(title)
    colour = style.colors([record.meta.get("label") or "GMPC"])
    c = next(iter(colour.values()))
    ax.plot(ref[:, 0], ref[:, 1], **style.REFERENCE_STYLE, label="reference")
    obstacles = obstacles_of(record.constraints)
    shapes = [ob.patches(color="0.5", alpha=0.6, label="obstacle" if j == 0 else None)[:1]
              for j, ob in enumerate(obstacles)]
    discs = [p for ps in shapes for p in ps]
    for disc in discs:
        ax.add_patch(disc)
    for ob, ps in zip(obstacles, shapes, strict=True):
        ob.place_patches(ax, ps, float(record.t[0]))
    (path_line,) = ax.plot([], [], color=c, lw=1.2, label="executed")
    (horizon,) = ax.plot([], [], "-", marker=".", ms=3, color="tab:orange", lw=1.0,
                         zorder=6, label="predicted horizon")
    (ref_dot,) = ax.plot([], [], "o", ms=3.5, mfc="none", mec="k", mew=0.8,
                         label="reference pose")
    robot = Polygon(footprint(pose[0], length, width), closed=True, fc=c, ec="k", lw=0.6,
                    alpha=0.7, zorder=5)
    ax.add_patch(robot)
    clock = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top",
                    fontsize=style.FONT_SIZE - 1)
    ax.legend(loc="lower right", fontsize=style.FONT_SIZE - 2)

    def update(i: int) -> list[Any]:
        k = int(ks[i])
        path_line.set_data(pose[: k + 1, 0], pose[: k + 1, 1])
        robot.set_xy(footprint(pose[k], length, width))
        ref_dot.set_data([ref[k, 0]], [ref[k, 1]])
        row = rows[i]
        horizon.set_data(([], []) if row is None else (row[:, 0], row[:, 1]))
        for ob, ps in zip(obstacles, shapes, strict=True):
            if ob.moving:
                ob.place_patches(ax, ps, float(record.t[k]))
        clock.set_text(f"t = {record.t[k]:.2f} s, e_p = {e_p[k] * 100:.2f} cm")
        return [path_line, robot, ref_dot, horizon, clock, *discs]

    update(len(ks) - 1)
    fig.canvas.draw()  # lay out once (constrained), then keep the layout for every frame
    fig.set_layout_engine("none")
    anim = FuncAnimation(fig, update, frames=len(ks), blit=False, repeat=False)
    bar = tqdm(total=len(ks), desc=f"animate {name}", unit="frame",
               disable=not progress, file=sys.stderr)
    try:
        with matplotlib.rc_context({"animation.ffmpeg_path": exe} if exe else {}):
            anim.save(str(path), writer=writer, dpi=dpi,
                      progress_callback=lambda _i, _n: bar.update(1))
    finally:
        bar.close()
    return fig
