"""The figure of the realism sweep (``docs/realism.png``, :func:`realism_figure`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D

from uavmpc.plots.drawing import (
    _figure,
    _save,
)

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
