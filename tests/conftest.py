"""Fixtures shared by test files."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def mcu_programs(tmp_path_factory: pytest.TempPathFactory):
    """``get(target, src=None) -> {"replay": Build, "agent_replay": Build}``: mcu/'s replay
    programs built (with -Werror) from the generated tree ``src`` (default: the paper's) once
    per target, tree and session, for test_mcu*.py."""
    from uavmpc.mcu import build_programs

    root, cache, trees = tmp_path_factory.mktemp("mcu-builds"), {}, {}

    def get(target, src=None):
        tree = trees.setdefault(src, f"tree{len(trees)}") if src is not None else "paper"
        key = f"{target.name}-{target.precision}-{tree}"
        if key not in cache:
            cache[key] = build_programs(target, root / key, src)
        return cache[key]

    return get
