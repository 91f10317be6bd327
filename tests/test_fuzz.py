"""Fuzzing is a test: the libFuzzer targets of fuzz/ (the onboard agent, fuzz_agent.c; the
QP and the Chebyshev LP, fuzz_solvers.c) built with clang -fsanitize=fuzzer,address,undefined
-fno-sanitize-recover=all (UBSan fatal) from each design's manifest "onboard" sources and the
host clock, then run over the committed seed corpus (fuzz/corpus/, written by
fuzz/make_corpus.py) plus a fresh working corpus in a temporary directory.

- the normal suite: a short smoke run of every build (``SMOKE_RUNS`` inputs each from a
  fixed seed, about 1 s);
- ``pytest -m slow tests/test_fuzz.py``: every build one after another for
  ``UAVMPC_FUZZ_SECONDS`` (default 22 s: over 2 minutes of executions in all), printing
  the executions and the coverage (``cov``/``ft``) libFuzzer reports at the end.

Before its smoke run, every build runs the inputs of fuzz/reproducers/<target>/ once each:
inputs that made a build fail, kept as regression tests of what was found.

Each fails on a crash, a sanitizer report, a failed check of the target (it aborts) or a
timeout, with libFuzzer's report and the saved input (reproduce: ``BINARY INPUT``; the
binaries and inputs stay in pytest's temporary directory). Skips, with the reason, without
clang or its libFuzzer runtime. Nothing is cached in the repository.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest

from uavmpc._build import generated_dir

ROOT = Path(__file__).resolve().parents[1]
FUZZ = ROOT / "fuzz"
SANITIZERS = "address,undefined"
CFLAGS = ("-g", "-O1", "-std=c99", "-fno-omit-frame-pointer", "-fno-sanitize-recover=all")
#: CasADi's generated kernels are straight-line float arithmetic on arrays at constant
#: offsets: no branch for coverage to see and no integer arithmetic for UBSan, whose checks
#: (its alignment check above all) would triple the build's compile time; they are built
#: with AddressSanitizer alone (so an access past CasADi's work arrays is still caught)
KERNELS = {"uavmpc_kernels.c": "-fsanitize=address"}
PRECISIONS = {"double": (), "single": ("-DUAVMPC_SINGLE_PRECISION",)}
#: (target, design, precision): the agent in the rotor-level designs in both precisions and
#: the setpoint design in both; the solvers in the paper's design in double, the flight
#: design in float and the setpoint design in double (every design and both precisions)
BUILDS = (
    ("agent", "paper", "double"),
    ("agent", "paper", "single"),
    ("agent", "flight", "double"),
    ("agent", "flight", "single"),
    ("agent", "setpoint", "double"),
    ("agent", "setpoint", "single"),
    ("solvers", "paper", "double"),
    ("solvers", "flight", "single"),
    ("solvers", "setpoint", "double"),
)
#: the smoke run: this many inputs (the committed corpus's included) from a fixed seed, so
#: that it is the same run every time (about 1 s each under the sanitizers), at most
#: SMOKE_SECONDS
SMOKE_RUNS, SMOKE_SECONDS = 300, 10
SLOW_SECONDS = float(os.environ.get("UAVMPC_FUZZ_SECONDS", "22"))
#: libFuzzer's limits: input length (128 raw messages take 11 KB), per-input time [s], memory
#: (peak RSS measured 190 MB after 40 s under ASan; its quarantine holds 256 MB)
MAX_LEN, TIMEOUT, RSS_LIMIT_MB = 16384, 30, 1024
#: what in libFuzzer's output means a failure
FAILURE = re.compile(
    r"ERROR: (AddressSanitizer|LeakSanitizer|UndefinedBehaviorSanitizer|libFuzzer)|"
    r"runtime error:|uavmpc fuzz check failed|SUMMARY: |==\d+==ERROR"
)
ENV = {
    "ASAN_OPTIONS": "abort_on_error=1:detect_stack_use_after_return=1:strict_string_checks=1",
    "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1",
}


def libfuzzer_missing(tmp: Path) -> str | None:
    """Why the targets cannot be built here, or None."""
    if shutil.which("clang") is None:
        return "clang is not installed (Debian package clang)"
    probe = tmp / "probe.c"
    probe.write_text("int LLVMFuzzerTestOneInput(const char *d, unsigned long n) { return 0; }\n")
    cmd = ["clang", f"-fsanitize=fuzzer,{SANITIZERS}", str(probe), "-o", str(tmp / "probe")]
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0:
        return f"clang cannot link a libFuzzer target here: {run.stderr.strip()[-300:]}"
    return None


def _compile(cmd: list[str]) -> None:
    run = subprocess.run(cmd, capture_output=True, text=True)
    assert run.returncode == 0, f"{' '.join(cmd)}\n{run.stderr[-3000:]}"


class Builder:
    """The targets, built on demand into a temporary directory: each design's onboard
    objects once per precision (instrumented for libFuzzer), linked with each harness."""

    def __init__(self, root: Path) -> None:
        self.root, self.objects, self.programs = root, {}, {}

    def _objects(self, design: str, precision: str) -> list[Path]:
        key = (design, precision)
        if key not in self.objects:
            src = generated_dir(design)
            names = [*json.loads((src / "manifest.json").read_text())["onboard"], "clock_host.c"]
            out = self.root / f"{design}-{precision}"
            out.mkdir(parents=True, exist_ok=True)
            flags = [*CFLAGS, *PRECISIONS[precision], f"-I{src}"]
            cmds, objs = [], []
            for name in names:
                obj = out / (Path(name).stem + ".o")
                san = KERNELS.get(name, f"-fsanitize=fuzzer-no-link,{SANITIZERS}")
                cmds.append(["clang", *flags, san, "-c", str(src / name), "-o", str(obj)])
                objs.append(obj)
            with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
                list(pool.map(_compile, cmds))
            self.objects[key] = objs
        return self.objects[key]

    def program(self, target: str, design: str, precision: str) -> Path:
        key = (target, design, precision)
        if key not in self.programs:
            objs = self._objects(design, precision)
            src, out = generated_dir(design), self.root / f"{design}-{precision}"
            exe = out / f"fuzz_{target}"
            flags = [*CFLAGS, *PRECISIONS[precision], f"-I{src}", f"-I{FUZZ}"]
            warn = ["-Wall", "-Wextra", "-Werror"]
            harness = [str(FUZZ / f"fuzz_{target}.c"), *map(str, objs), "-lm"]
            san = f"-fsanitize=fuzzer,{SANITIZERS}"
            _compile(["clang", *flags, *warn, san, *harness, "-o", str(exe)])
            self.programs[key] = exe
        return self.programs[key]


@pytest.fixture(scope="session")
def fuzzers(tmp_path_factory: pytest.TempPathFactory) -> Builder:
    root = tmp_path_factory.mktemp("fuzz")
    reason = libfuzzer_missing(root)
    if reason:
        pytest.skip(reason)
    return Builder(root)


@dataclass
class FuzzRun:
    """One libFuzzer run: its executions, coverage and what went wrong (empty: nothing)."""

    name: str
    executions: int
    exec_per_s: int
    cov: int
    ft: int
    corpus: int
    seconds: float
    problems: list[str]

    def row(self) -> str:
        return (
            f"{self.name:24s} {self.executions:>8d} execs {self.exec_per_s:>5d}/s "
            f"cov {self.cov:>5d} ft {self.ft:>6d} corpus {self.corpus:>5d}"
            + (f"{self.seconds:5.0f} s" if self.seconds == self.seconds else "  (stopped)")
        )


def _stat(text: str, name: str) -> int:
    found = re.findall(rf"stat::{name}:\s+(\d+)", text)
    return int(found[-1]) if found else -1


def run_fuzzer(
    exe: Path, target: str, work: Path, seconds: float, runs: int = -1, seed: int = 0
) -> FuzzRun:
    """``exe`` for ``seconds`` (or ``runs`` inputs, if fewer; seed 0: a random one) over a
    fresh working corpus ``work/corpus`` (written) and the committed ``fuzz/corpus/<target>``
    (only read); the inputs that fail go to ``work/artifacts``."""
    corpus, artifacts = work / "corpus", work / "artifacts"
    corpus.mkdir(parents=True)
    artifacts.mkdir()
    cmd = [
        str(exe),
        f"-max_total_time={max(1, round(seconds))}",
        "-print_final_stats=1",
        f"-max_len={MAX_LEN}",
        f"-timeout={TIMEOUT}",
        f"-rss_limit_mb={RSS_LIMIT_MB}",
        f"-dict={FUZZ / 'uavmpc.dict'}",
        f"-artifact_prefix={artifacts}/",
        f"-runs={runs}",
        f"-seed={seed}",
        str(corpus),
        str(FUZZ / "corpus" / target),
    ]
    env = {**os.environ, **ENV}
    limit = seconds + 4 * TIMEOUT + 120
    try:
        run = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=limit)
    except subprocess.TimeoutExpired as exc:
        log = exc.stderr.decode(errors="replace") if isinstance(exc.stderr, bytes) else ""
        run = subprocess.CompletedProcess(cmd, -1, "", log + f"\n(killed after {limit} s)")
    log = run.stdout + run.stderr
    (work / "fuzz.log").write_text(log)
    problems = []
    if run.returncode != 0:
        problems.append(f"exit status {run.returncode}")
    problems += sorted({m.group(0) for m in FAILURE.finditer(log)})
    saved = sorted(artifacts.iterdir())
    if saved:
        problems.append("saved inputs: " + ", ".join(map(str, saved)))
    lines = re.findall(r"^#(\d+)\s+\w+\s+cov: (\d+) ft: (\d+) corp: (\d+)", log, re.M)
    cov, ft, units = (int(v) for v in lines[-1][1:]) if lines else (-1, -1, -1)
    spent = re.findall(r"Done \d+ runs in (\d+) second", log)
    return FuzzRun(
        exe.parent.name + "/" + exe.name,
        _stat(log, "number_of_executed_units"),
        _stat(log, "average_exec_per_sec"),
        cov,
        ft,
        units,
        float(spent[-1]) if spent else float("nan"),
        problems,
    )


def failure_report(res: FuzzRun, exe: Path, work: Path) -> str:
    log = (work / "fuzz.log").read_text()
    at = FAILURE.search(log)
    excerpt = log[max(0, at.start() - 500) : at.start() + 6000] if at else log[-6000:]
    return (
        f"{res.name}: {'; '.join(res.problems)}\nreproduce: {exe} <saved input>\n"
        f"log: {work / 'fuzz.log'}\n{excerpt}"
    )


def reproducers(target: str) -> list[Path]:
    return sorted((FUZZ / "reproducers" / target).glob("*.bin"))


def run_reproducers(exe: Path, target: str, work: Path) -> list[str]:
    """The inputs of fuzz/reproducers/<target>/ (that once made a build fail, each named for
    what it found), run once each; what still fails."""
    failures = []
    for path in reproducers(target):
        cmd = [str(exe), f"-rss_limit_mb={RSS_LIMIT_MB}", f"-timeout={TIMEOUT}", str(path)]
        run = subprocess.run(
            cmd, capture_output=True, text=True, env={**os.environ, **ENV}, cwd=work
        )
        log = run.stdout + run.stderr
        found = FAILURE.search(log)
        if run.returncode != 0 or found:
            at = found.start() if found else max(0, len(log) - 3000)
            failures.append(
                f"{exe.parent.name}/{exe.name} on fuzz/reproducers/{target}/{path.name} (still "
                f"fails; reproduce: {exe} {path}): exit status {run.returncode}\n"
                f"{log[at : at + 3000]}"
            )
    return failures


@pytest.mark.parametrize("build", BUILDS, ids=["-".join(b) for b in BUILDS])
def test_fuzz_smoke(build, fuzzers: Builder, tmp_path: Path) -> None:
    """Every build on the reproducers of its target (regression tests of the findings),
    then over the committed corpus and a few hundred fuzzed inputs from seed 1."""
    exe = fuzzers.program(*build)
    failures = run_reproducers(exe, build[0], tmp_path)
    res = run_fuzzer(exe, build[0], tmp_path / "smoke", SMOKE_SECONDS, SMOKE_RUNS, seed=1)
    if res.problems:
        failures.append(failure_report(res, exe, tmp_path / "smoke"))
    assert not failures, "\n\n".join(failures)
    assert res.executions > 0 and res.cov > 0, res.row()


@pytest.mark.slow
def test_fuzz_long(fuzzers: Builder, tmp_path: Path, capsys, record_property) -> None:
    """Every build for SLOW_SECONDS, one after another (two cores: never two at once)."""
    programs = {build: fuzzers.program(*build) for build in BUILDS}  # all built first
    results, failures = [], []
    for build, exe in programs.items():
        work = tmp_path / "-".join(build)
        res = run_fuzzer(exe, build[0], work, SLOW_SECONDS)
        results.append(res)
        record_property("-".join(build), res.row())
        if res.problems:
            failures.append(failure_report(res, exe, work))
    total = sum(r.executions for r in results)
    with capsys.disabled():
        print(f"\nlibFuzzer, {SLOW_SECONDS:g} s per build ({total} executions in all):")
        for res in results:
            print("  " + res.row() + ("  FAILED" if res.problems else ""))
    assert not failures, "\n\n".join(failures)
    assert all(r.executions > 0 and r.cov > 0 for r in results)
