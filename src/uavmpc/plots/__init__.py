"""Figures 2-7 and the videos of Section V, drawn from a simulator run directory.

A run directory holds ``trajectory.npz`` and ``summary.json``, read by
:class:`uavmpc.trajectory.SavedRun`.
:func:`save_figures` writes the figures of the paper that the run's modes call for and
:func:`save_animation` a GIF of the swarm (plus an MP4 when ffmpeg is on PATH). Agents are
0-based in the arrays and labelled 1-based in the figures, as in the paper.

Only matplotlib's object-oriented API is used, on Agg canvases: no pyplot, no global backend
switch, so the module works headless and leaves the caller's backend alone.
"""

from uavmpc.plots.animation import save_animation
from uavmpc.plots.figures import save_figures
from uavmpc.plots.realism import realism_figure

__all__ = ["realism_figure", "save_animation", "save_figures"]
