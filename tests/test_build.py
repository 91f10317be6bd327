"""Building the committed C on first use, into a cache keyed by the sources' hash."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from uavmpc import _build


@pytest.fixture
def sources(tmp_path: Path) -> Path:
    """A copy of the QP-free part of generated/ (the LP) that compiles in a second."""
    src = tmp_path / "src"
    src.mkdir()
    for name in (
        "chebyshev_lp.c",
        "chebyshev_lp.h",
        "uavmpc_config.h",
        "uavmpc_platform.h",
        "manifest.json",
    ):
        shutil.copy(_build.generated_dir() / name, src / name)
    return src


def test_build_is_cached_by_source_hash(sources: Path, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("UAVMPC_CACHE_DIR", str(tmp_path / "cache"))
    lib = _build.build_library(sources)
    assert lib.parent == tmp_path / "cache" / _build.source_digest(sources)
    stamp = lib.stat().st_mtime_ns
    assert _build.build_library(sources) == lib and lib.stat().st_mtime_ns == stamp  # reused
    (sources / "chebyshev_lp.c").write_text((sources / "chebyshev_lp.c").read_text() + "\n")
    rebuilt = _build.build_library(sources)
    assert rebuilt != lib and rebuilt.exists()  # an edited source never loads a stale build


def test_missing_compiler_is_named(sources: Path, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("UAVMPC_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", "no-such-compiler-xyz")
    with pytest.raises(_build.BuildError, match="no C compiler found.*set CC"):
        _build.build_library(sources)


def test_compile_error_shows_the_command(sources: Path, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("UAVMPC_CACHE_DIR", str(tmp_path / "cache"))
    (sources / "chebyshev_lp.c").write_text("this is not C\n")
    with pytest.raises(_build.BuildError, match="compiling .*chebyshev_lp.c failed"):
        _build.build_library(sources)


def test_empty_directory_says_to_run_codegen(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("UAVMPC_CACHE_DIR", str(tmp_path / "cache"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(_build.BuildError, match="uavmpc-codegen"):
        _build.build_library(tmp_path / "empty")
