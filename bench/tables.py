"""Markdown pieces shared by the sections of ``bench/RESULTS.md``."""

from __future__ import annotations

#: One target of an issue: (what, goal, what was measured, whether it is met).
Target = tuple[str, str, str, bool]


def target_table(targets: list[Target]) -> list[str]:
    """The ``| target | goal | measured | met |`` table of ``targets``."""
    rows = [f"| {t} | {g} | {m} | {'yes' if ok else 'no'} |" for t, g, m, ok in targets]
    return ["| target | goal | measured | met |", "|---|---|---|---|", *rows]
