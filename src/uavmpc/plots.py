"""Figures 2-7 and the videos of Section V, drawn from a simulator run directory.

A run directory holds ``trajectory.npz`` and ``summary.json``, read by
:class:`uavmpc.trajectory.SavedRun`.
:func:`save_figures` writes the figures of the paper that the run's modes call for and
:func:`save_animation` a GIF of the swarm (plus an MP4 when ffmpeg is on PATH). Agents are
0-based in the arrays and labelled 1-based in the figures, as in the paper.

Only matplotlib's object-oriented API is used, on Agg canvases: no pyplot, no global backend
switch, so the module works headless and leaves the caller's backend alone.
"""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from PIL import Image

from uavmpc.agent.regions import Corridors, safety_regions
from uavmpc.geometry import voronoi_cells
from uavmpc.trajectory import SavedRun

#: Resolution of the PNG figures.
DPI = 150
#: Resolution of the animation frames (lower than ``DPI`` to keep the GIF small and fast).
ANIMATION_DPI = 100
#: Height [in] of the data area of the plane figures (Figs. 2, 7 and the video), at most.
PLANE_SIZE = 5.6
#: Length of the trails behind the agents in the animation [s].
TRAIL_SECONDS = 3.0
#: Distances below this are drawn at this value on the log axis of Fig. 5 [m].
DISTANCE_FLOOR = 1e-4
#: Fill of the corridors around the outgoing agents' paths (``"regions"`` avoidance).
CORRIDOR_COLOUR = to_rgba("tab:red", 0.12)

#: Distinct agent colours; red is left out (it marks initial positions, as in Fig. 2).
AGENT_COLOURS = (
    "tab:blue",
    "tab:orange",
    "tab:green",
    "tab:purple",
    "tab:brown",
    "tab:pink",
    "tab:olive",
    "tab:cyan",
    "navy",
    "black",
)
#: Colour and marker of each mode; other mode names get ``OTHER_MODE``.
MODE_STYLES = {
    "DEPLOY": ("tab:blue", "o"),
    "AVOID": ("tab:orange", "D"),
    "OUTGOING": ("tab:red", "v"),
    "INCOMING": ("tab:purple", "^"),
    "LEFT": ("0.55", "X"),
}
OTHER_MODE = ("tab:olive", "P")


# --- shared drawing helpers --------------------------------------------------------------
def _figure(layout: str = "constrained", **kwargs) -> Figure:
    fig = Figure(layout=layout, **kwargs)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=DPI)
    return path


def _agent_colour(i: int) -> str:
    return AGENT_COLOURS[i % len(AGENT_COLOURS)]


def _mode_style(name: str) -> tuple[str, str]:
    return MODE_STYLES.get(name, OTHER_MODE)


def _title(fig: Figure, run: SavedRun, figure: str, what: str) -> None:
    fig.suptitle(f"{figure}: {what}\n(Chevet et al., ICUAS 2018; scenario {run.scenario})")


def _plane_figure(
    run: SavedRun, agents: np.ndarray | None = None, dpi: float = DPI, min_width: float = 7.0
) -> tuple[Figure, Axes]:
    """Figure of the horizontal plane, with W drawn and axes in metres.

    The view holds W and the paths of ``agents`` (default all); the figure, at least
    ``min_width`` wide [in], keeps room for a title above and a :func:`_bottom_legend` below.
    """
    lo, hi = _limits(run, agents)
    width, height = hi - lo
    scale = min(PLANE_SIZE / height, 1.8 * PLANE_SIZE / width)  # inches per metre
    size = (max(width * scale + 1.4, min_width), height * scale + 2.4)
    fig = _figure("compressed", figsize=size, dpi=dpi)  # compressed: no gaps around equal aspect
    ax = fig.subplots()
    ax.add_collection(
        PolyCollection(
            [run.workspace.vertices], facecolors="none", edgecolors="k", linewidths=1.6, zorder=3
        )
    )
    if run.workspace_start is not None:  # a time-varying W: where it started
        ax.add_collection(
            PolyCollection(
                [run.workspace_start.vertices],
                facecolors="none",
                edgecolors="0.45",
                linestyles="--",
                linewidths=1.2,
                zorder=3,
            )
        )
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.25)
    return fig, ax


def _limits(run: SavedRun, agents: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Corners of a box around W and the positions of ``agents`` (None: all), with a margin."""
    p = run.positions if agents is None else run.positions[:, agents]
    p = p[np.all(np.isfinite(p), axis=-1)]
    start = [] if run.workspace_start is None else [run.workspace_start.vertices]
    pts = np.vstack([run.workspace.vertices, *start, p])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.05 * float(np.max(hi - lo))
    return lo - pad, hi + pad


def _bottom_legend(fig: Figure, handles: list[Line2D], fontsize: float = 9) -> None:
    """Legend below the axes, in as many columns as the figure width allows."""
    ncol = max(1, min(len(handles), int(fig.get_figwidth() * 9 / fontsize / 2.2)))
    fig.legend(handles=handles, loc="outside lower center", ncol=ncol, fontsize=fontsize)


def _workspace_handles(run: SavedRun) -> list[Line2D]:
    final = "final workspace W" if run.workspace_start is not None else "workspace W"
    handles = [Line2D([], [], color="k", lw=1.6, label=final)]
    if run.workspace_start is not None:
        handles.append(Line2D([], [], color="0.45", ls="--", lw=1.2, label="W at t = 0"))
    return handles


def _path(run: SavedRun, agent: int) -> np.ndarray:
    """(n, 2) positions of ``agent`` at the samples where it is present."""
    p = run.positions[:, agent]
    return p[run.active[:, agent] & np.all(np.isfinite(p), axis=1)]


def _inside(run: SavedRun, k: int) -> np.ndarray:
    """Agents present at sample ``k`` and inside W."""
    p = run.positions[k]
    ok = run.active[k] & np.all(np.isfinite(p), axis=1)
    ok[ok] = run.workspace.contains(p[ok])
    return np.flatnonzero(ok)


def _final_tessellation(ax: Axes, run: SavedRun) -> None:
    """Voronoi cells of the agents inside W at the end, and their Chebyshev centers."""
    agents = _inside(run, -1)
    if agents.size == 0:
        return
    cells = voronoi_cells(run.positions[-1, agents], run.workspace)
    ax.add_collection(
        PolyCollection(
            [c.vertices for c in cells], facecolors="none", edgecolors="0.45", linewidths=0.9
        )
    )
    c = run.cell_center[-1, agents]
    ax.plot(c[:, 0], c[:, 1], "kx", ms=8, mew=1.4, zorder=7)


def _paths(run: SavedRun, k: int) -> Corridors | None:
    """The outgoing agents' paths at sample ``k`` under the ``"regions"`` avoidance: those of
    the agents in mode OUTGOING inside W; None if there is none or the rule is another."""
    if run.corridor is None:
        return None
    leaving = np.intersect1d(_inside(run, k), np.flatnonzero(run.in_mode("OUTGOING")[k]))
    if leaving.size == 0:
        return None
    return Corridors.through(run.positions[k, leaving], run.target[k, leaving], run.corridor)


def _corridors(run: SavedRun, paths: Corridors | None) -> list[np.ndarray]:
    """Vertices of the corridors of ``paths`` in W (none for None)."""
    if paths is None:
        return []
    polygons = (paths.corridor(run.workspace, j) for j in range(len(paths.starts)))
    return [c.vertices for c in polygons if c is not None]


def _first_corridors(ax: Axes, run: SavedRun) -> list[Patch]:
    """Draw the corridors at the first sample that has some; their legend entry."""
    for k in np.flatnonzero(run.in_mode("OUTGOING").any(axis=1)):
        if polygons := _corridors(run, _paths(run, k)):
            style = {"facecolors": CORRIDOR_COLOUR, "edgecolors": "tab:red", "linewidths": 0.6}
            ax.add_collection(PolyCollection(polygons, linestyles="--", **style))
            return [Patch(color=CORRIDOR_COLOUR, label=f"corridors at t = {run.t[k]:.1f} s")]
    return []


def _tessellation_handles() -> list[Line2D]:
    return [
        Line2D([], [], color="0.45", lw=0.9, label="final Voronoi cells"),
        Line2D([], [], color="k", marker="x", ls="", ms=8, mew=1.6, label="Chebyshev centers"),
    ]


def _endpoint_handles() -> list[Line2D]:
    return [
        Line2D([], [], color="red", marker="o", ls="", ms=7, mec="darkred", label="initial"),
        Line2D([], [], color="0.6", marker="s", ls="", ms=6, mec="k", label="final"),
    ]


def _draw_path(ax: Axes, run: SavedRun, agent: int, lw: float = 1.3) -> None:
    """Trajectory, red filled initial point, final square and number of ``agent``."""
    p, colour = _path(run, agent), _agent_colour(agent)
    ax.plot(p[:, 0], p[:, 1], color=colour, lw=lw)
    ax.plot(*p[0], "o", color="red", mec="darkred", ms=7, zorder=6)
    ax.plot(*p[-1], "s", color=colour, mec="k", ms=6, zorder=6)
    ax.annotate(
        str(agent + 1),
        p[-1],
        xytext=(5, 5),
        textcoords="offset points",
        color=colour,
        fontsize=10,
        fontweight="bold",
        zorder=7,
    )


# --- the figures -------------------------------------------------------------------------
def _fig2_trajectories(run: SavedRun) -> Figure:
    what = "trajectories, final Voronoi tessellation and Chebyshev centers"
    fig, ax = _plane_figure(run)
    _title(fig, run, "Fig. 2", what)
    _final_tessellation(ax, run)
    corridors = _first_corridors(ax, run)
    for i in range(run.n_agents):
        if run.active[:, i].any():
            _draw_path(ax, run, i)
    handles = [*_workspace_handles(run), *_tessellation_handles(), *_endpoint_handles(), *corridors]
    _bottom_legend(fig, handles)
    return fig


@dataclass(frozen=True)
class _ControlsView:
    """Which agent a control-signal figure shows, from which sample, under which name."""

    filename: str
    agent: int
    start: int
    figure: str
    what: str


def _controls_views(run: SavedRun, agent: int | None) -> list[_ControlsView]:
    """Fig. 4 for a faulty agent, Fig. 6 for a joining one, else Fig. 3; or ``agent``'s."""
    faulty, joining = run.agents_in_mode("OUTGOING"), run.agents_in_mode("INCOMING")
    first = run.active.argmax(axis=0)
    fault = run.in_mode("OUTGOING").argmax(axis=0)
    if agent is not None:
        if not (1 <= agent <= run.n_agents and run.active[:, agent - 1].any()):
            raise ValueError(f"agent {agent} is not one of the agents 1..{run.n_agents} present")
        i = agent - 1
        start = fault[i] if i in faulty else first[i]
        return [_ControlsView(f"controls_agent{agent}.png", i, start, "Cf. Figs. 3, 4, 6", "")]
    views = []
    if faulty.size:
        i = faulty[0]
        views.append(
            _ControlsView(
                "fig4_controls_faulty.png", i, fault[i], "Fig. 4", "from fault detection onward"
            )
        )
    if joining.size:
        i = 8 if 8 in joining else joining[0]
        views.append(_ControlsView("fig6_controls_joining.png", i, first[i], "Fig. 6", "joining"))
    if not views:
        i = min(2, run.n_agents - 1)
        views.append(_ControlsView("fig3_controls.png", i, first[i], "Fig. 3", "deployment"))
    return views


def _mode_strip(ax: Axes, run: SavedRun, agent: int, ks: np.ndarray) -> list[str]:
    """Colour the time axis of ``ax`` by the mode of ``agent`` over samples ``ks``."""
    m = np.where(run.active[ks, agent], run.mode[ks, agent], -1)
    cut = np.flatnonzero(np.diff(m)) + 1
    names = []
    for a, b in zip(np.r_[0, cut], np.r_[cut, len(ks) - 1], strict=True):
        if m[a] >= 0:
            names.append(run.mode_names[m[a]])
            ax.axvspan(run.t[ks[a]], run.t[ks[b]], color=_mode_style(names[-1])[0], lw=0)
    ax.set_yticks([])
    ax.set_ylabel("mode", rotation=0, ha="right", va="center")
    return [n for n in run.mode_names if n in names]


def _fig_controls(run: SavedRun, view: _ControlsView) -> Figure:
    fig = _figure(figsize=(8.0, 7.5))
    strip, *axes = fig.subplots(5, 1, sharex=True, height_ratios=[0.22, 1, 1, 1, 1])
    ks = np.arange(view.start, np.flatnonzero(run.active[:, view.agent])[-1] + 1)
    t, u, u_bar = run.t[ks], run.u[ks, view.agent], run.u_bar[ks, view.agent]
    modes = _mode_strip(strip, run, view.agent, ks)
    span = np.nanmax(np.abs(u - u_bar)) + 1e-4
    for r, ax in enumerate(axes):
        ax.plot(t, u[:, r], color="tab:blue", lw=1.1)
        ax.plot(t, u_bar[:, r], "k--", lw=1.1)
        ax.set_ylim(np.nanmin(u_bar) - 1.1 * span, np.nanmax(u_bar) + 1.1 * span)
        ax.set_ylabel(f"$u_{r + 1}$ [V]")
        ax.grid(alpha=0.25)
    axes[-1].set_xlabel("t [s]")
    axes[-1].set_xlim(t[0], t[-1])
    handles = [
        Line2D([], [], color="tab:blue", lw=1.1, label="rotor input $u_i$"),
        Line2D([], [], color="k", ls="--", lw=1.1, label=r"hover input $\bar u_i$"),
        *(Patch(color=_mode_style(m)[0], label=f"mode {m}") for m in modes),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 4), fontsize=9)
    what = f" ({view.what})" if view.what else ""
    _title(fig, run, view.figure, f"control signals of agent {view.agent + 1}{what}")
    return fig


def _fig5_distances(run: SavedRun) -> Figure:
    fig = _figure(figsize=(9.0, 5.5))
    ax = fig.subplots()
    d = np.maximum(np.linalg.norm(run.positions - run.target, axis=-1), DISTANCE_FLOOR)
    bold = {*run.agents_in_mode("OUTGOING"), *run.agents_in_mode("INCOMING")}
    modes_seen = set()
    for i in range(run.n_agents):
        di = np.where(run.active[:, i], d[:, i], np.nan)
        ax.plot(run.t, di, color=_agent_colour(i), lw=2.2 if i in bold else 1.1)
        for k, name in run.mode_changes(i):
            colour, marker = _mode_style(name)
            ax.plot(run.t[k], di[k], marker, color=colour, mec="k", ms=7, zorder=5)
            modes_seen.add(name)
    ax.set_yscale("log")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"distance to objective [m] (floored at {DISTANCE_FLOOR:g})")
    ax.set_xlim(run.t[0], run.t[-1])
    ax.grid(alpha=0.25, which="both")
    agents = [
        Line2D([], [], color=_agent_colour(i), lw=2.2 if i in bold else 1.1, label=f"{i + 1}")
        for i in range(run.n_agents)
    ]
    first = ax.legend(handles=agents, title="agent", loc="upper left", bbox_to_anchor=(1.01, 1))
    modes = [
        Line2D([], [], ls="", marker=_mode_style(m)[1], color=_mode_style(m)[0], mec="k", label=m)
        for m in run.mode_names
        if m in modes_seen
    ]
    if modes:
        ax.add_artist(first)  # keep it: the next call replaces the axes' legend
        ax.legend(handles=modes, title="enters mode", loc="lower left", bbox_to_anchor=(1.01, 0))
    _title(fig, run, "Fig. 5", "distance of each agent to its objective")
    return fig


def _fig7_joining(run: SavedRun) -> Figure:
    joining = run.agents_in_mode("INCOMING")
    fig, ax = _plane_figure(run, agents=joining)
    _title(fig, run, "Fig. 7", "joining agents entering W and converging to their cells")
    _final_tessellation(ax, run)
    for i in set(range(run.n_agents)) - set(joining):
        p = _path(run, i)
        ax.plot(p[:, 0], p[:, 1], color="0.7", lw=0.9)
    handles = [*_workspace_handles(run), *_tessellation_handles(), *_endpoint_handles()]
    handles.append(Line2D([], [], color="0.7", lw=0.9, label="other agents"))
    incoming = run.in_mode("INCOMING")
    for i in joining:
        _draw_path(ax, run, i, lw=1.8)
        after = np.flatnonzero(run.active[:, i] & ~incoming[:, i])
        after = after[after > incoming[:, i].argmax()]
        if after.size:
            star = {"marker": "*", "color": _agent_colour(i), "mec": "k", "ms": 15}
            ax.plot(*run.positions[after[0], i], **star, zorder=8)
            label = f"{i + 1} enters W at t = {run.t[after[0]]:.1f} s"
            handles.append(Line2D([], [], ls="", **star, label=label))
    _bottom_legend(fig, handles)
    return fig


def save_figures(run_dir: Path | str, agent: int | None = None) -> list[Path]:
    """Write the paper's figures that apply to a run, as PNG files in ``run_dir``.

    Always ``fig2_trajectories.png`` (with the corridors at the first fault under the
    ``"regions"`` avoidance) and ``fig5_distances.png`` (all agents; the paper shows
    agents 3 and 5). Control signals: ``fig4_controls_faulty.png`` for the first agent in
    mode OUTGOING, from then on, if any; ``fig6_controls_joining.png`` for agent 9 if it is
    ever INCOMING, else the first INCOMING agent, if any; ``fig3_controls.png`` for agent 3
    when nobody leaves or joins. ``fig7_joining.png`` when some agent is ever INCOMING.

    Parameters
    ----------
    run_dir : path
        Directory with ``trajectory.npz`` and ``summary.json``.
    agent : int, optional
        1-based number of the agent whose control signals to draw instead, written to
        ``controls_agent<agent>.png`` (from its fault detection on if it is faulty).

    Returns
    -------
    list of Path
        The files written.
    """
    run = SavedRun.load(run_dir)
    out = Path(run_dir)
    paths = [_save(_fig2_trajectories(run), out / "fig2_trajectories.png")]
    for view in _controls_views(run, agent):
        paths.append(_save(_fig_controls(run, view), out / view.filename))
    paths.append(_save(_fig5_distances(run), out / "fig5_distances.png"))
    if run.agents_in_mode("INCOMING").size:
        paths.append(_save(_fig7_joining(run), out / "fig7_joining.png"))
    return paths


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
    :func:`~uavmpc.geometry.voronoi_cells`; under the ``"regions"`` avoidance, while agents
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


# --- the realism sweep (docs/realism.png) ---------------------------------------------------
#: Units of the ``Realism`` fields, for the axes.
REALISM_UNITS = {
    "rotor_tau": "s",
    "position_noise": "m",
    "velocity_noise": "m/s",
    "delay": "s",
    "packet_loss": "probability",
    "wind_mean": "m/s^2, along +x",
    "wind_gust": "m/s^2",
    "wind_tau": "s",
}


def realism_figure(
    rows: list[dict],
    path: Path | str,
    duration: float,
    safety_distance: float,
    title: str | None = None,
) -> Path:
    """How each realism option alone degrades convergence and separation (``uavmpc.realism``;
    the sweep is ``docs/realism_sweep.py``).

    Parameters
    ----------
    rows : list of dict
        One per run: ``option`` (a ``Realism`` field), ``level``, ``seed``,
        ``convergence_time`` [s] (NaN: not converged), ``min_separation`` [m] and
        ``success`` (bool); the rows of level 0 are the paper's plant, shown in every panel.
    path : path
        The PNG to write.
    duration : float
        Simulated time of the runs [s]: non-converged runs are drawn at it.
    safety_distance : float
        Drawn as a dashed line [m].
    title : str, optional
        Added to the figure's title (e.g. the controller design).

    Returns
    -------
    Path
    """
    options = list(dict.fromkeys(r["option"] for r in rows if r["level"] != 0))
    cols = 4
    fig = _figure(figsize=(3.3 * cols, 2.9 * ((len(options) + cols - 1) // cols)))
    axes = fig.subplots((len(options) + cols - 1) // cols, cols, squeeze=False).ravel()
    base = [r for r in rows if r["level"] == 0]
    for ax, option in zip(axes, options, strict=False):
        runs = base + [r for r in rows if r["option"] == option and r["level"] != 0]
        levels = sorted({r["level"] for r in runs})
        sep = ax.twinx()
        for j, level in enumerate(levels):
            here = [r for r in runs if r["level"] == level]
            t = np.array([r["convergence_time"] for r in here], dtype=float)
            d = np.array([r["min_separation"] for r in here], dtype=float)
            jitter = np.linspace(-0.12, 0.12, len(here))
            ok = np.isfinite(t)
            ax.scatter(j + jitter[ok], t[ok], s=14, color="tab:blue", zorder=3)
            ax.scatter(
                j + jitter[~ok],
                np.full((~ok).sum(), duration),
                s=22,
                marker="x",
                color="tab:blue",
                zorder=3,
            )
            sep.scatter(
                j + jitter,
                np.clip(d, 0, None),
                s=14,
                marker="s",
                color="tab:red",
                alpha=0.7,
                zorder=3,
            )
            passed = sum(bool(r["success"]) for r in here)
            ax.annotate(
                f"{passed}/{len(here)}",
                (j, 0),
                xytext=(0, 2),
                textcoords="offset points",
                ha="center",
                va="bottom",
                fontsize=7,
                color="0.3",
            )
        median = [
            np.nanmedian(
                [
                    r["convergence_time"] if np.isfinite(r["convergence_time"]) else duration
                    for r in runs
                    if r["level"] == lv
                ]
            )
            for lv in levels
        ]
        ax.plot(range(len(levels)), median, color="tab:blue", lw=1)
        sep_median = [
            np.median([r["min_separation"] for r in runs if r["level"] == lv]) for lv in levels
        ]
        sep.plot(range(len(levels)), np.clip(sep_median, 0, None), color="tab:red", lw=1)
        sep.axhline(safety_distance, color="tab:red", ls="--", lw=0.8)
        ax.set_xticks(range(len(levels)), [f"{lv:.3g}" for lv in levels], fontsize=8)
        ax.set_ylim(0, duration * 1.08)
        sep.set_ylim(0, max(4.0, sep.get_ylim()[1]))
        ax.set_title(f"{option} [{REALISM_UNITS.get(option, '-')}]", fontsize=9)
        ax.set_ylabel("convergence [s]", color="tab:blue", fontsize=8)
        sep.set_ylabel("min separation [m]", color="tab:red", fontsize=8)
        ax.tick_params(labelsize=7)
        sep.tick_params(labelsize=7)
    for ax in axes[len(options) :]:
        ax.axis("off")
        ax.legend(
            handles=[
                Line2D([], [], color="tab:blue", marker="o", ls="-", label="convergence time"),
                Line2D([], [], color="tab:blue", marker="x", ls="", label="not converged"),
                Line2D([], [], color="tab:red", marker="s", ls="-", label="closest approach"),
                Line2D([], [], color="tab:red", ls="--", label="safety distance"),
            ],
            loc="center",
            fontsize=8,
            title="k/n: runs meeting the criteria",
            title_fontsize=8,
        )
    what = "Each realism option alone (deploy, 7 agents; seeds as dots, median line)"
    fig.suptitle(f"{what}: {title}" if title else what, fontsize=10)
    return _save(fig, Path(path))
