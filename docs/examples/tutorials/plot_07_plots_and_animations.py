"""
Pictures of a run: plots and animations
=======================================

Any run folder — written by ``gmpc run --out DIR``, by
:meth:`~gmpc.record.RunRecord.save`, or one of an experiment's ``runs/<id>`` — can be
drawn without writing plotting code:

.. code-block:: console

    gmpc run --x0 -0.1,-0.1,0.3 --record-predictions --out runs/gmpc
    gmpc run --formulation fbc --x0 -0.1,-0.1,0.3 --out runs/fbc
    gmpc plot runs/gmpc runs/fbc --out runs/figures        # one series per folder
    gmpc plot out/fig6 --group-by label --out out/fig6_figs  # pool runs: median, band
    gmpc animate runs/gmpc --out runs/gmpc.gif --every 5   # or .mp4 (the 'video' extra)

``gmpc plot`` writes ``paths``, ``errors``, ``inputs`` (with the controllers' box limits,
declared rate limits and the first second enlarged), ``controller_time`` and, for each
run that recorded its predicted horizons, ``predictions_<name>``, each as PNG and SVG.
Series are labelled by folder name; ``--group-by FIELD`` (a step-table column such as
``controller`` or ``horizon``) pools runs, and warns when a group mixes runs whose other
settings differ. ``gmpc animate`` draws a top view — the robot (a triangle of its
footprint), the reference, the executed path and, when recorded, the horizon the
controller planned at that step. Both show a progress bar when run in a terminal.

The same from Python: :func:`analysis.plots.run_figures` and
:func:`analysis.animate.animate_run`. Figure sizes, fonts and colours are set in one place,
:mod:`analysis.style`: figures are drawn a paper column wide (3.5 in) with 8 pt fonts, a
controller keeps its colour in every figure, and log error axes stop at 1e-8 so that
round-off does not fill the panel.
"""

# %%
# Two runs, one with its predicted horizons
# -----------------------------------------
# GMPC and the feedback law FBC from the same start, 8 s of the circle; GMPC records the
# plan of every step (``Spec(record_predictions=True)``, ``--record-predictions``).

import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.image import imread
from PIL import Image

from analysis import animate, plots
from gmpc import KinematicPlant, Spec, closed_loop
from gmpc.controllers import make_controller
from gmpc.references import circle

ref = circle(mu=0.15, omega=0.2, dt=0.02, steps=400)
start = (-0.1, -0.1, 0.3)
tmp = Path(tempfile.mkdtemp())
for name, spec in [("GMPC", Spec(record_predictions=True)), ("FBC", None)]:
    ctrl = make_controller(name.lower(), ref, spec)
    rec = closed_loop(ctrl, KinematicPlant("turtlebot3"), ref, start=start)
    rec.save(tmp / name)
    print(name, f"e_p RMSE {rec.summary()['e_p_rmse']:.4f} m,",
          "predictions:", None if rec.predictions is None else rec.predictions.x_pred.shape)

# %%
# ``gmpc plot``
# -------------
# :func:`~analysis.plots.run_figures` is what ``gmpc plot`` calls; below are the PNG files
# it wrote, shown as they are.

written = plots.run_figures([tmp / "GMPC", tmp / "FBC"], tmp / "figures")
print(sorted(written))

fig, axes = plt.subplots(1, 3, figsize=(12, 4.6), layout="constrained")
for ax, kind in zip(axes, ["paths", "inputs", "predictions_GMPC"], strict=True):
    ax.imshow(imread(written[kind][0]))
    ax.set_axis_off()
    ax.set_title(f"{kind}.png", fontsize=9)
plt.show()

# %%
# ``gmpc animate``
# ----------------
# A GIF of every 20th step (Pillow, no ffmpeg needed); a few of its frames:

gif = animate.animate_run(tmp / "GMPC", tmp / "gmpc.gif", every=20, fps=5)
im = Image.open(gif)
print(f"{gif.name}: {im.n_frames} frames of {im.size[0]}x{im.size[1]} px")
fig, axes = plt.subplots(1, 4, figsize=(12, 3.2), layout="constrained")
for ax, i in zip(axes, np.linspace(0, im.n_frames - 1, 4).round().astype(int), strict=True):
    im.seek(int(i))
    ax.imshow(np.asarray(im.convert("RGB")))
    ax.set_axis_off()
    ax.set_title(f"frame {i}", fontsize=9)
plt.show()

# %%
# The orange line is GMPC's predicted horizon (N = 10 steps, 0.2 s) at the drawn step;
# the FBC run has none, so its animation would show the robot and paths only. An MP4
# (``--out FILE.mp4``) needs the ffmpeg binary of the PyPI package ``imageio-ffmpeg``
# (``pip install 'gmpc[video]'``); without it ``gmpc animate`` stops with one line saying
# so. MuJoCo runs are drawn from their recorded poses the same way, not by MuJoCo's
# renderer.
