"""The summary of a campaign (``summary.json``, the printed table) and its figures."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy.stats import binomtest

from uavmpc.scenarios import (
    DEFAULT_SAFETY_DISTANCE,
)
from uavmpc.sweep.table import COLUMNS


# --- the summary -----------------------------------------------------------------------------
def wilson(successes: int, trials: int) -> dict[str, Any]:
    """Count, rate and 95 % Wilson confidence interval (``scipy.stats.binomtest``)."""
    if trials == 0:
        return {"count": successes, "trials": 0, "rate": math.nan, "ci95": [math.nan, math.nan]}
    ci = binomtest(successes, trials).proportion_ci(0.95, method="wilson")
    return {
        "count": successes,
        "trials": trials,
        "rate": successes / trials,
        "ci95": [float(ci.low), float(ci.high)],
    }


def _stats(values: pd.Series) -> dict[str, Any]:
    v = values.dropna().to_numpy(dtype=float)
    if v.size == 0:
        return {"count": 0}
    p = np.percentile(v, [5, 50, 95])
    return {
        "count": int(v.size),
        "mean": float(v.mean()),
        "min": float(v.min()),
        "p5": float(p[0]),
        "median": float(p[1]),
        "p95": float(p[2]),
        "max": float(v.max()),
    }


def _seeds(df: pd.DataFrame, mask: pd.Series) -> list[int]:
    return sorted(int(s) for s in df.loc[mask.fillna(False).astype(bool), "seed"])


def campaign_summary(df: pd.DataFrame, safety_distance: float = DEFAULT_SAFETY_DISTANCE) -> dict:
    """The numbers of a campaign's table.

    Rates: success and convergence over all trials (a trial that raised counts as failed),
    collisions over the trials that ran. Convergence-time statistics over the converged
    trials, minimum separation over the trials that ran.
    """
    ran = df["error"] == ""
    n, n_ran = len(df), int(ran.sum())
    by_n = []
    for n_agents, group in df.groupby("n_agents"):
        by_n.append(
            {
                "n_agents": int(n_agents),
                **wilson(int(group["success"].fillna(False).sum()), len(group)),
            }
        )
    counts = {
        c: int(df.loc[ran, c].sum()) for c in COLUMNS if c.startswith(("slack_", "fallback_"))
    }
    return {
        "scenario": sorted(set(df["scenario"])),
        "trials": n,
        "trials_ran": n_ran,
        "safety_distance": safety_distance,
        "success": wilson(int(df["success"].fillna(False).sum()), n),
        "converged": wilson(int(df["converged"].fillna(False).sum()), n),
        "collision": wilson(int(df.loc[ran, "collision"].sum()), n_ran),
        "failures": {
            "errors": n - n_ran,
            "not_converged": n_ran - int(df.loc[ran, "converged"].sum()),
            "collisions": int(df.loc[ran, "collision"].sum()),
            "trials_with_bound_violations": int((df.loc[ran, "bound_violations"] > 0).sum()),
            "qp_failures": int(df.loc[ran, "qp_failures"].sum()),
            "trials_with_qp_failures": int((df.loc[ran, "qp_failures"] > 0).sum()),
            "lp_failures": int(df.loc[ran, "lp_failures"].sum()),
            **counts,
        },
        "convergence_time_s": _stats(df.loc[df["converged"].fillna(False), "convergence_time"]),
        "min_separation_m": _stats(df.loc[ran, "min_separation"]),
        "wall_time_s": {**_stats(df["wall_time"]), "total": float(df["wall_time"].sum())},
        "by_n_agents": by_n,
        "seeds": {
            "error": _seeds(df, ~ran),
            "not_successful": _seeds(df, ran & ~df["success"].fillna(False)),
            "collision": _seeds(df, df["collision"]),
        },
    }


def _pct(r: dict) -> str:
    if not r["trials"]:
        return f"{r['count']}/0"
    lo, hi = r["ci95"]
    return (
        f"{r['count']}/{r['trials']} = {100 * r['rate']:.1f} % "
        f"(95 % Wilson CI {100 * lo:.1f}-{100 * hi:.1f} %)"
    )


def _dist(s: dict, unit: str) -> str:
    if not s["count"]:
        return "-"
    return (
        f"mean {s['mean']:.2f} {unit}, min {s['min']:.2f}, p5 {s['p5']:.2f}, "
        f"median {s['median']:.2f}, p95 {s['p95']:.2f}, max {s['max']:.2f} ({s['count']} trials)"
    )


def _seed_list(seeds: list[int], limit: int = 20) -> str:
    more = f" ... (+{len(seeds) - limit})" if len(seeds) > limit else ""
    return ", ".join(map(str, seeds[:limit])) + more if seeds else "-"


def format_summary(summary: dict) -> str:
    """The printed summary of :func:`campaign_summary`."""
    f = summary["failures"]
    fallbacks = ", ".join(
        f"{k.removeprefix('fallback_')} {v}" for k, v in f.items() if k.startswith("fallback_")
    )
    slacks = ", ".join(
        f"{k.removeprefix('slack_')} {v}" for k, v in f.items() if k.startswith("slack_")
    )
    return "\n".join(
        [
            f"{'/'.join(summary['scenario'])}: {summary['trials']} trials, "
            f"{summary['trials_ran']} ran",
            f"success (all criteria of check_success): {_pct(summary['success'])}",
            f"converged: {_pct(summary['converged'])}",
            f"collisions (closer than {summary['safety_distance']} m): "
            f"{_pct(summary['collision'])}",
            f"errors {f['errors']}, not converged {f['not_converged']}, bound violations in "
            f"{f['trials_with_bound_violations']} trials, QP failures {f['qp_failures']} (in "
            f"{f['trials_with_qp_failures']} trials), LP failures {f['lp_failures']}",
            f"fallbacks: {fallbacks}; slack activations: {slacks}",
            f"convergence time: {_dist(summary['convergence_time_s'], 's')}",
            f"min separation: {_dist(summary['min_separation_m'], 'm')}",
            f"wall time per trial: {_dist(summary['wall_time_s'], 's')}, total "
            f"{summary['wall_time_s']['total']:.0f} s",
            f"seeds with an error: {_seed_list(summary['seeds']['error'])}",
            f"seeds not successful: {_seed_list(summary['seeds']['not_successful'])}",
            f"seeds with a collision: {_seed_list(summary['seeds']['collision'])}",
        ]
    )


def save_figures(df: pd.DataFrame, summary: dict, out: Path) -> list[Path]:
    """``success_vs_n.png`` (success rate vs N, Wilson 95 % error bars) and
    ``min_separation.png`` (histogram, safety distance marked), on Agg canvases."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    paths = []
    fig = Figure(figsize=(6.4, 4.0))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    rows = summary["by_n_agents"]
    if rows:
        n = np.array([r["n_agents"] for r in rows])
        rate = np.array([r["rate"] for r in rows])
        ci = np.array([r["ci95"] for r in rows])
        yerr = np.vstack([rate - ci[:, 0], ci[:, 1] - rate])
        ax.errorbar(n, rate, yerr=yerr, fmt="o", capsize=3, label="success, 95 % Wilson CI")
    ax.set(xlabel="number of agents N", ylabel="success rate", ylim=(-0.05, 1.05))
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_title(f"{'/'.join(summary['scenario'])}: {summary['trials']} trials")
    ax.grid(alpha=0.3)
    if rows:
        ax.legend(loc="best")
    paths.append(out / "success_vs_n.png")
    fig.savefig(paths[-1], dpi=120, bbox_inches="tight")

    fig = Figure(figsize=(6.4, 4.0))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    d = df.loc[df["error"] == "", "min_separation"].dropna().to_numpy(dtype=float)
    if d.size:
        ax.hist(d, bins=min(50, max(10, d.size // 5)), color="tab:blue", alpha=0.8)
    safety = summary["safety_distance"]
    ax.axvline(safety, color="tab:red", ls="--", label=f"safety distance {safety:g} m")
    ax.set(xlabel="minimum separation over the run [m]", ylabel="trials")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_title(f"{'/'.join(summary['scenario'])}: closest approach of two agents")
    ax.legend()
    paths.append(out / "min_separation.png")
    fig.savefig(paths[-1], dpi=120, bbox_inches="tight")
    return paths
