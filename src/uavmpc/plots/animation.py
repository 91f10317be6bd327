"""The animation of a run (:func:`save_animation`): ``swarm.gif``, and ``swarm.mp4`` when
ffmpeg is on PATH."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.colors import to_rgba
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from PIL import Image

from uavmpc.agent.regions import Corridors, safety_regions
from uavmpc.plots.drawing import (
    ANIMATION_DPI,
    CORRIDOR_COLOUR,
    TRAIL_SECONDS,
    _agent_colour,
    _bottom_legend,
    _corridors,
    _inside,
    _mode_style,
    _paths,
    _plane_figure,
)
from uavmpc.trajectory import SavedRun
from uavmpc.voronoi import voronoi_cells


# --- the animation -----------------------------------------------------------------------
def _formation(
    run: SavedRun, k: int, paths: Corridors | None
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Agents in formation at sample ``k`` (inside W, with a cell center) and the vertices of
    their cells: the Voronoi cells, or the safety regions around ``paths``."""
    agents = _inside(run, k)
    agents = agents[np.all(np.isfinite(run.cell_center[k, agents]), axis=1)]
    if agents.size == 0:
        return agents, []
    if paths is None:
        return agents, [c.vertices for c in voronoi_cells(run.positions[k, agents], run.workspace)]
    cells = safety_regions(run.positions[k, agents], run.workspace, paths).cells
    return agents, [cells.vertices[n, :f] for n, f in enumerate(cells.nfaces)]


class _SwarmFrames:
    """The animation figure: static parts drawn once, moving artists blitted per frame."""

    def __init__(self, run: SavedRun) -> None:
        self.run = run
        self.fig, ax = _plane_figure(run, dpi=ANIMATION_DPI, min_width=5.5)
        self.fig.suptitle(f"Swarm, scenario {run.scenario}\n(cf. the videos of Chevet et al. 2018)")
        border = ax.collections[0]  # W, drawn by _plane_figure: redrawn over the cells
        self.corridors = ax.add_collection(
            PolyCollection([], facecolors=CORRIDOR_COLOUR, edgecolors="tab:red", linewidths=0.6)
        )
        self.corridors.set_linestyle("--")
        self.cells = ax.add_collection(PolyCollection([], edgecolors="0.4", linewidths=0.8))
        self.links = ax.add_collection(LineCollection([], colors="0.5", linewidths=0.6))
        self.links.set_linestyle(":")
        (self.centers,) = ax.plot([], [], "kx", ms=7, mew=1.4)
        (self.targets,) = ax.plot([], [], "o", mfc="none", mec="k", ms=7)
        self.trails = [
            ax.plot([], [], color=_agent_colour(i), lw=1.0)[0] for i in range(run.n_agents)
        ]
        self.dots = ax.scatter([], [], s=45, edgecolors="k", linewidths=0.6)
        self.labels = [
            ax.annotate(str(i + 1), (0, 0), xytext=(5, 4), textcoords="offset points", fontsize=8)
            for i in range(run.n_agents)
        ]
        self.title = ax.set_title(" ")
        self.artists = [self.corridors, self.cells, border, self.links, *self.trails]
        self.artists.append(self.centers)
        self.artists += [self.targets, self.dots, *self.labels, self.title]
        for artist in self.artists:
            artist.set_animated(True)
        handles = [
            Line2D([], [], ls="", marker="o", color=_mode_style(m)[0], mec="k", label=m)
            for m in run.mode_names
        ]
        handles += [
            Line2D([], [], color="k", marker="x", ls="", label="Chebyshev center"),
            Line2D([], [], marker="o", mfc="none", mec="k", ls="", label="target"),
        ]
        if run.corridor is not None:
            handles.append(Patch(color=CORRIDOR_COLOUR, label="corridor"))
        _bottom_legend(self.fig, handles, fontsize=8)
        self.fig.canvas.draw()  # lays the figure out once; the frames only blit
        self.background = self.fig.canvas.copy_from_bbox(self.fig.bbox)

    def render(self, k: int) -> Image.Image:
        """The frame of sample ``k``, as a 256-colour image."""
        self._update(k)
        canvas = self.fig.canvas
        canvas.restore_region(self.background)
        for artist in self.artists:
            self.fig.draw_artist(artist)
        rgba = Image.frombuffer("RGBA", canvas.get_width_height(), canvas.buffer_rgba())
        return rgba.convert("RGB").quantize(
            method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE
        )

    def _update(self, k: int) -> None:
        run, p = self.run, self.run.positions[k]
        paths = _paths(run, k)
        self.corridors.set_verts(_corridors(run, paths))
        agents, cells = _formation(run, k, paths)
        self.cells.set_verts(cells)
        self.cells.set_facecolor([to_rgba(_agent_colour(i), 0.15) for i in agents])
        self.centers.set_data(*run.cell_center[k, agents].T)
        on = np.flatnonzero(run.active[k] & np.all(np.isfinite(p), axis=1))
        self.targets.set_data(*run.target[k, on].T)
        self.links.set_segments(np.stack([p[on], run.target[k, on]], axis=1))
        self.dots.set_offsets(p[on].reshape(-1, 2))
        self.dots.set_facecolor([_mode_style(run.mode_names[run.mode[k, i]])[0] for i in on])
        start = np.searchsorted(run.t, run.t[k] - TRAIL_SECONDS)
        for i, (trail, label) in enumerate(zip(self.trails, self.labels, strict=True)):
            trail.set_data(*run.positions[start : k + 1, i].T)
            label.set_visible(i in on)
            label.xy = tuple(p[i])
        self.title.set_text(f"t = {run.t[k]:5.1f} s")


def _frame_samples(n_samples: int, max_frames: int) -> np.ndarray:
    """At most ``max_frames`` evenly spread samples, first and last included."""
    return np.unique(np.linspace(0, n_samples - 1, min(n_samples, max_frames)).round().astype(int))


def _gif_to_mp4(ffmpeg: str, gif: Path) -> Path:
    mp4 = gif.with_suffix(".mp4")
    cmd = [ffmpeg, "-y", "-loglevel", "error", "-i", str(gif), "-movflags", "+faststart"]
    cmd += ["-pix_fmt", "yuv420p", "-vf", "scale=trunc(iw/2)*2:trunc(ih/2)*2", str(mp4)]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"ffmpeg could not write {mp4}: {done.stderr.strip()}")
    return mp4


def save_animation(run_dir: Path | str, fps: int = 10, max_frames: int = 300) -> Path:
    """Write ``swarm.gif`` (and ``swarm.mp4`` when ffmpeg is on PATH) in ``run_dir``.

    Each frame shows W, the Voronoi cells of the agents in formation (recomputed with
    :func:`~uavmpc.voronoi.voronoi_cells`; under the ``"regions"`` avoidance, while agents
    leave, the corridors around their paths and the others' safety regions, recomputed
    with :func:`~uavmpc.agent.regions.safety_regions`), their Chebyshev centers, every
    agent's target, trails of the last ``TRAIL_SECONDS`` and the agents coloured by mode.

    Parameters
    ----------
    run_dir : path
        Directory with ``trajectory.npz`` and ``summary.json``.
    fps : int
        Frames per second of the video.
    max_frames : int
        The samples are thinned evenly to at most this many frames.

    Returns
    -------
    Path
        The GIF; the MP4, if written, is beside it.
    """
    if fps <= 0 or max_frames < 1:
        raise ValueError(f"need fps > 0 and max_frames >= 1, got {fps} and {max_frames}")
    run = SavedRun.load(run_dir)
    swarm = _SwarmFrames(run)
    frames = (swarm.render(int(k)) for k in _frame_samples(len(run.t), max_frames))
    gif = Path(run_dir) / "swarm.gif"
    first = next(frames)
    first.save(gif, save_all=True, append_images=frames, duration=round(1000 / fps), loop=0)
    if ffmpeg := shutil.which("ffmpeg"):
        _gif_to_mp4(ffmpeg, gif)
    return gif
