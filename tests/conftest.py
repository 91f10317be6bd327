"""Fixtures shared by test files."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def mcu_programs(tmp_path_factory: pytest.TempPathFactory):
    """``get(target) -> {"replay": Build, "agent_replay": Build}``: mcu/'s replay programs
    built (with -Werror) once per target and session, for test_mcu*.py."""
    from uavmpc.mcu import build_programs

    root, cache = tmp_path_factory.mktemp("mcu-builds"), {}

    def get(target):
        key = f"{target.name}-{target.precision}"
        if key not in cache:
            cache[key] = build_programs(target, root / key)
        return cache[key]

    return get
