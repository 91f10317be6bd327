"""The onboard C agent's section of ``bench/RESULTS.md`` (issue 11's harness targets)."""

from __future__ import annotations

from tables import Target, target_table


def _scaling(rs: list[dict]) -> list[dict]:
    rows = [r for r in rs if r["group"] == "scaling"]
    return sorted(rows, key=lambda r: r["extra"]["n_agents"])


def targets(rs: list[dict]) -> list[Target]:
    c = next(r for r in rs if r["group"] == "onboard" and r["extra"]["agent"] == "c")
    py = next(r for r in rs if r["group"] == "onboard" and r["extra"]["agent"] == "python")
    sc = _scaling(rs)
    per_agent = [r["extra"]["us_per_agent_step"] for r in sc]
    in_c = [r["extra"].get("us_per_agent_in_c_agents", float("nan")) for r in sc]
    ratios = [r["extra"]["wall_over_agents"] for r in sc]
    sizes = [r["extra"]["n_agents"] for r in sc]
    spread = max(per_agent) / min(per_agent)
    inc = c["extra"]
    return [
        (
            "harness overhead, incoming (wall / inside the C agents)",
            "<= 3x",
            f"{inc['wall_over_agents']:.1f}x ({inc['wall_over_solvers']:.1f}x over the QPs and "
            f"LPs alone); {py['median_us'] / c['median_us']:.1f}x faster than the Python agents",
            inc["wall_over_agents"] <= 3,
        ),
        (
            "harness overhead, N = 10..1000",
            "<= 3x",
            ", ".join(f"{n}: {x:.1f}x" for n, x in zip(sizes, ratios, strict=True)),
            max(ratios) <= 3,
        ),
        (
            "per-agent step cost, N = 10..1000",
            "flat within 1.5x",
            f"{min(per_agent):.1f}-{max(per_agent):.1f} us ({spread:.2f}x); of which inside the "
            "C agents: " + ", ".join(f"{n}: {c:.1f}" for n, c in zip(sizes, in_c, strict=True)),
            spread <= 1.5,
        ),
    ]


def section(rs: list[dict]) -> list[str]:
    if not any(r["group"] == "onboard" for r in rs) or not _scaling(rs):
        return []
    return [
        "",
        "## The onboard C agent in the simulator (issue 11)",
        "",
        "The C agents (`generated/agent.h`, two foreign calls per sample for the whole swarm)",
        "against the Python agents on `incoming`; the harness's overhead is the run's wall time",
        "over the time inside the C agents' calls (cells, LPs, QPs, fallbacks).",
        "",
        *target_table(targets(rs)),
    ]
