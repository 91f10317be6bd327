"""What the figures and the animation share: resolutions, colours, the plane figure with W,
the paths, the tessellations, the corridors and the legends."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PolyCollection
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from uavmpc.agent.regions import Corridors
from uavmpc.trajectory import SavedRun
from uavmpc.voronoi import voronoi_cells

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
