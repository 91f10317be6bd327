"""The C programs of the repository under AddressSanitizer and UndefinedBehaviorSanitizer
(-fsanitize=address,undefined -fno-sanitize-recover=all: any report is fatal), each run once:
the C examples (examples/c/main.c, examples/c/agent_main.c) and the MCU replay programs
built for the host as tests/test_mcu*.py build them (``uavmpc.mcu.host_target``, the paper's
design, double), fed recorded inputs: every QP and LP of a ``deploy``, and the agent's
samples of the first 22 s of ``outgoing`` (the deploy, then a rotor fault at 20 s).
Each must exit 0 with no sanitizer output. gcc, else clang; skips if neither can build and
run a sanitized program here.

The onboard sources are compiled once (by ``uavmpc.mcu.build_programs``, at -O1: the
sanitizers make -O2 several times slower to compile) and linked into all four programs.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import pytest

from uavmpc._build import generated_dir
from uavmpc.mcu import Build, build_programs, host_target, instances_from
from uavmpc.mcu.agent import read_agent_output, record_agent_samples, write_agent_input
from uavmpc.mcu.build import CFLAGS as MCU_CFLAGS
from uavmpc.mcu.replay import read_output, write_input
from uavmpc.scenarios import builtin
from uavmpc.sim.simulator import simulate

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "c"
SANITIZE = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all")
FLAGS = ("-O1", "-g1", "-fno-omit-frame-pointer", *SANITIZE)
#: what a sanitizer prints; none of it may appear
REPORTS = (
    "AddressSanitizer",
    "LeakSanitizer",
    "UndefinedBehaviorSanitizer",
    "runtime error:",
    "SUMMARY:",
)
ENV = {
    "ASAN_OPTIONS": "abort_on_error=1:detect_stack_use_after_return=1",
    "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1",
}


def sanitizing_compiler(tmp: Path) -> str | None:
    """gcc or clang, the first that builds and runs a sanitized program here."""
    probe = tmp / "probe.c"
    probe.write_text("#include <stdlib.h>\nint main(void) { free(malloc(8)); return 0; }\n")
    for cc in ("gcc", "clang"):
        if shutil.which(cc) is None:
            continue
        exe = tmp / f"probe-{cc}"
        if subprocess.run([cc, *SANITIZE, str(probe), "-o", str(exe)]).returncode == 0:
            if subprocess.run([str(exe)], env={**os.environ, **ENV}).returncode == 0:
                return cc
    return None


def run_clean(cmd: list[str], cwd: Path | None = None, timeout: float = 120) -> str:
    """Run ``cmd``; asserts exit status 0 and no sanitizer report; returns its output."""
    run = subprocess.run(
        cmd, capture_output=True, text=True, cwd=cwd, env={**os.environ, **ENV}, timeout=timeout
    )
    out = run.stdout + run.stderr
    reports = [r for r in REPORTS if r in out]
    assert run.returncode == 0 and not reports, (
        f"{' '.join(cmd)}: exit status {run.returncode}, {reports}\n{out[-6000:]}"
    )
    return out


def sanitized_programs(root: Path) -> dict[str, Build]:
    """The replay programs (and the onboard objects) built with the sanitizers."""
    cc = sanitizing_compiler(root)
    if cc is None:
        pytest.skip("neither gcc nor clang builds and runs -fsanitize=address,undefined here")
    base = host_target(cc)
    target = replace(base, name=f"{base.name}-asan-ubsan", flags=(*base.flags, *FLAGS))
    return build_programs(target, root / "mcu")


def c_examples(prog: Build, out: Path) -> None:
    """examples/c/main.c and agent_main.c, built as their header comments say (with every
    generated source: the onboard ones, already compiled, and the host's and simulator's)."""
    cc, src = prog.target.cc, generated_dir()
    flags = [*MCU_CFLAGS, *FLAGS, f"-I{src}"]
    onboard = {o.name.split("-", 1)[1].removesuffix(".o") for o in prog.onboard_objects}
    rest = []
    for source in sorted(src.glob("[a-z]*.c")):
        if source.stem not in onboard:
            obj = out / f"{source.stem}.o"
            run_clean([cc, *flags, "-c", str(source), "-o", str(obj)])
            rest.append(str(obj))
    objects = [*map(str, prog.onboard_objects), *rest]
    for example in ("main", "agent_main"):
        exe = out / example
        run_clean([cc, *flags, str(EXAMPLES / f"{example}.c"), *objects, "-lm", "-o", str(exe)])
        assert run_clean([str(exe)]).strip(), f"{example} printed nothing"


def qp_and_lp_replay(prog: Build, out: Path) -> None:
    """mcu/replay.c on every QP (7 agents x 201 samples, hot-started) and LP of a deploy."""
    src = generated_dir()
    inst = instances_from(simulate(builtin("deploy"), record=True).recorded)
    write_input(out / "replay.in", inst, False, src)
    run_clean([str(prog.program), "replay.in", "replay.out"], cwd=out)
    res = read_output(out / "replay.out", False, src)
    assert len(res.qp) == len(inst.qp_stream) and len(res.lp) == len(inst.lp_nfaces)


def agent_replay(prog: Build, out: Path) -> None:
    """mcu/agent_replay.c on the onboard agent's recorded samples of a rotor fault: 7 agents
    deploying, then one outgoing at 20 s and the others avoiding it (22 s, 777 samples)."""
    smp = record_agent_samples(builtin("outgoing").with_overrides(duration=22.0))
    write_agent_input(out / "agent.in", smp, False)
    run_clean([str(prog.program), "agent.in", "agent.out"], cwd=out)
    assert len(read_agent_output(out / "agent.out", False).out) == len(smp.inputs)


def test_c_programs_under_sanitizers(tmp_path: Path) -> None:
    """Each program once, one after another (one build of the onboard sources for all);
    every failure reported."""
    programs = sanitized_programs(tmp_path)
    runs = {
        "examples/c": (c_examples, programs["replay"]),
        "mcu/replay.c": (qp_and_lp_replay, programs["replay"]),
        "mcu/agent_replay.c": (agent_replay, programs["agent_replay"]),
    }
    failures = []
    for name, (check, prog) in runs.items():
        out = tmp_path / name.replace("/", "-")
        out.mkdir()
        try:
            check(prog, out)
        except AssertionError as exc:
            failures.append(f"{name}: {exc}")
    assert not failures, "\n\n".join(failures)
