"""Figures 2-7 of Section V from a run directory (:func:`save_figures`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from uavmpc.plots.drawing import (
    DISTANCE_FLOOR,
    _agent_colour,
    _bottom_legend,
    _draw_path,
    _endpoint_handles,
    _figure,
    _final_tessellation,
    _first_corridors,
    _mode_style,
    _path,
    _plane_figure,
    _save,
    _tessellation_handles,
    _title,
    _workspace_handles,
)
from uavmpc.trajectory import SavedRun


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
