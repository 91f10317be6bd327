"""Building mcu/'s programs for a target, running them (under QEMU for an MCU) and
what their counts mean; see :mod:`uavmpc.mcu`."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from uavmpc._build import CFLAGS as LIBRARY_CFLAGS
from uavmpc._build import generated_dir

#: QEMU's -icount shift: 2^3 = 8 ns of virtual time per instruction
ICOUNT_SHIFT = 3
#: the MPS2 boards' timer clock (PCLK), QEMU hw/arm/mps2.c
BOARD_TIMER_HZ = 25e6
#: what every build uses: ISO C99, every warning an error, no FMA contraction (so that the
#: host and the MCU round every operation alike)
CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-ffp-contract=off")
MCU_FLAGS = ("-mthumb", "-ffunction-sections", "-fdata-sections")
MCU_LDFLAGS = ("-nostartfiles", "--specs=nano.specs", "-Wl,--gc-sections")
#: the MCU support around replay.c (startup, semihosting, timer, stack); the host's is
#: io_stdio.c plus the manifest's host clock
MCU_SUPPORT = ("io_semihost.c", "semihost.c", "timer.c", "stack.c", "startup.c")
#: the calibration program (mcu/calibrate.c) and the support it needs
CALIBRATION_SOURCES = ("calibrate.c", "semihost.c", "timer.c", "stack.c", "startup.c")
#: the replay programs: QPs and LPs (mcu/replay.c), the agent's samples (mcu/agent_replay.c)
PROGRAMS = ("replay", "agent_replay")


class McuError(RuntimeError):
    """A build or a run of the replay failed."""


@dataclass(frozen=True)
class Target:
    """Where the replay is built and run.

    Attributes
    ----------
    name : str
        Short name used in reports, e.g. ``"cortex-m4f"``.
    cc : str
        C compiler.
    flags : tuple of str
        Target flags (CPU, FPU, ABI), added to :data:`CFLAGS`.
    single : bool
        Built with ``-DUAVMPC_SINGLE_PRECISION``.
    machine : str or None
        QEMU machine; None for the host.
    chip : str
        The flight chip the estimate is for ("" for the host).
    clock_hz : float
        That chip's core clock [Hz] (0 for the host).
    """

    name: str
    cc: str
    flags: tuple[str, ...]
    single: bool
    machine: str | None = None
    chip: str = ""
    clock_hz: float = 0.0

    @property
    def is_mcu(self) -> bool:
        return self.machine is not None

    @property
    def precision(self) -> str:
        return "float" if self.single else "double"


M4F = Target(
    "cortex-m4f",
    "arm-none-eabi-gcc",
    ("-mcpu=cortex-m4", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"),
    True,
    "mps2-an386",
    "STM32F405",
    168e6,
)
M7 = Target(
    "cortex-m7",
    "arm-none-eabi-gcc",
    ("-mcpu=cortex-m7", "-mfpu=fpv5-d16", "-mfloat-abi=hard"),
    False,
    "mps2-an500",
    "STM32H743",
    480e6,
)
MCU_TARGETS = (M4F, M7)


def host_target(cc: str = "gcc", single: bool = False, optimized: bool = False) -> Target:
    """The host build of the replay with compiler ``cc``, in float or double; ``optimized``:
    with the library's optimisation flags (those of ``uavmpc._build.CFLAGS``, -O3
    -fno-math-errno, which win over :data:`CFLAGS`' -O2), for timings of the solver as
    Python runs it."""
    flags = tuple(f for f in LIBRARY_CFLAGS if f.startswith(("-O", "-fno-"))) if optimized else ()
    return Target(f"host-{cc}" + ("-O3" if optimized else ""), cc, flags, single)


def missing_tools() -> list[str]:
    """The cross-compiler, its size tool and QEMU, those not on ``PATH``."""
    tools = ("arm-none-eabi-gcc", "arm-none-eabi-size", "qemu-system-arm")
    return [t for t in tools if shutil.which(t) is None]


def mcu_dir() -> Path:
    """Directory of the hand-written MCU sources (``mcu/``, packaged as ``uavmpc_mcu``)."""
    import uavmpc_mcu  # a namespace package (no __init__), mapped onto mcu/

    for entry in uavmpc_mcu.__path__:
        if (Path(entry) / "replay.c").is_file():
            return Path(entry).resolve()
    raise McuError("the packaged mcu/ directory has no replay.c")


def _manifest(src: Path) -> dict:
    return json.loads((src / "manifest.json").read_text())


def onboard_sources(src: Path | None = None) -> list[Path]:
    """The manifest's ``"onboard"`` C files of a generated tree (default: the paper's)."""
    src = generated_dir() if src is None else Path(src)
    manifest = _manifest(src)
    if "onboard" not in manifest:
        raise McuError(f'{src / "manifest.json"} lists no "onboard" sources')
    return [src / name for name in manifest["onboard"]]


def host_clock(src: Path) -> Path:
    """The manifest's host-only ``clock_host.c``: the CLOCK_MONOTONIC ``uavmpc_clock_s()``
    the host replay links (an MCU build links ``mcu/timer.c`` instead)."""
    if "clock_host.c" not in _manifest(src).get("host", []):
        raise McuError(f"{src / 'manifest.json'} lists no host clock_host.c")
    return src / "clock_host.c"


@dataclass(frozen=True)
class Build:
    """A built replay program.

    Attributes
    ----------
    target : Target
    program : Path
        Host executable or MCU ELF.
    onboard_objects : tuple of Path
        The objects of the manifest's onboard sources (what flash holds of the solvers).
    src : Path or None
        The generated tree it was built from.
    """

    target: Target
    program: Path
    onboard_objects: tuple[Path, ...]
    src: Path | None = None


def _run(cmd: list[str], what: str, **kwargs) -> subprocess.CompletedProcess:
    run = subprocess.run(cmd, capture_output=True, text=True, **kwargs)
    if run.returncode != 0:
        raise McuError(f"{what} failed ({run.returncode}):\n{' '.join(cmd)}\n{run.stderr[-4000:]}")
    return run


def _compile_flags(target: Target, src: Path) -> list[str]:
    flags = [*CFLAGS, *target.flags, f"-I{src}", f"-I{mcu_dir()}"]
    if target.single:
        flags.append("-DUAVMPC_SINGLE_PRECISION")
    return flags + list(MCU_FLAGS if target.is_mcu else ())


def _compile(target: Target, src: Path, source: Path, out_dir: Path) -> Path:
    obj = out_dir / f"{source.parent.name}-{source.stem}.o"
    cmd = [target.cc, *_compile_flags(target, src), "-c", str(source), "-o", str(obj)]
    _run(cmd, f"compiling {source.name} for {target.name}")
    return obj


def _link_command(target: Target, objs: list[Path], program: Path) -> list[str]:
    cmd = [target.cc, *target.flags, *map(str, objs), "-o", str(program)]
    if target.is_mcu:
        script = mcu_dir() / f"{target.machine}.ld"
        cmd[1:1] = [*MCU_LDFLAGS, f"-L{mcu_dir()}", f"-T{script}"]
    return [*cmd, "-lm"]


def build(target: Target, out_dir: Path, src: Path | None = None, program: str = "replay") -> Build:
    """Compile the onboard sources of ``src`` (default: the paper's generated tree) and a
    replay program for ``target`` into ``out_dir``.

    Parameters
    ----------
    target : Target
    out_dir : Path
        Created if missing; receives the objects and the program.
    src : Path, optional
        A generated tree with a manifest listing ``"onboard"``.
    program : str
        ``"replay"`` (QPs and LPs, ``mcu/replay.c``) or ``"agent_replay"`` (the agent's
        samples, ``mcu/agent_replay.c``).

    Returns
    -------
    Build

    Raises
    ------
    McuError
        If a file does not compile (every warning is an error) or the program does not
        link (for an MCU: also when it does not fit the flight chip's flash and RAM).
    """
    return build_programs(target, out_dir, src, (program,))[program]


def build_programs(
    target: Target, out_dir: Path, src: Path | None = None, programs: tuple[str, ...] = PROGRAMS
) -> dict[str, Build]:
    """:func:`build` for several programs at once, the shared objects compiled once."""
    src = generated_dir() if src is None else Path(src)
    out_dir = Path(out_dir).resolve()  # the programs run from a working directory of their own
    out_dir.mkdir(parents=True, exist_ok=True)
    onboard = onboard_sources(src)
    support = [mcu_dir() / n for n in (MCU_SUPPORT if target.is_mcu else ("io_stdio.c",))]
    extra = [] if target.is_mcu else [host_clock(src)]
    mains = [mcu_dir() / f"{p}.c" for p in programs]
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        compile_ = partial(_compile, target, src, out_dir=out_dir)
        objs = list(pool.map(compile_, [*onboard, *support, *extra, *mains]))
    shared, main_objs = objs[: -len(programs)], objs[-len(programs) :]
    out = {}
    for name, main in zip(programs, main_objs, strict=True):
        exe = out_dir / (f"{name}.elf" if target.is_mcu else name)
        _run(_link_command(target, [*shared, main], exe), f"linking {name} for {target.name}")
        out[name] = Build(target, exe, tuple(objs[: len(onboard)]), src)
    return out


def build_calibration(target: Target, out_dir: Path, src: Path | None = None) -> Path:
    """Build ``mcu/calibrate.c`` (a loop of known length, timed) for an MCU target, with the
    platform header of ``src`` (default: the paper's generated tree); returns the ELF. See
    :func:`calibrate`."""
    src = generated_dir() if src is None else Path(src)
    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    objs = [_compile(target, src, mcu_dir() / n, out_dir) for n in CALIBRATION_SOURCES]
    program = out_dir / "calibrate.elf"
    _run(_link_command(target, objs, program), f"linking the calibration for {target.name}")
    return program


def calibrate(target: Target, program: Path, timeout: float = 30.0) -> tuple[int, int]:
    """``(iterations, ticks)`` that the calibration ELF measured under QEMU: its loop runs
    2 instructions per iteration, so :func:`instructions` of the ticks must be about
    2 iterations."""
    done = _run(qemu_command(target, program), "the calibration", timeout=timeout)
    words = (done.stdout + done.stderr).split()
    at = words.index("calibrate:")
    return int(words[at + 1]), int(words[at + 3])


def _dims(src: Path) -> dict:
    return _manifest(src)["dims"]


def design_digest(src: Path) -> str:
    """The design a generated tree was made for (its manifest's ``design_digest``)."""
    return _manifest(src)["design_digest"]


def _real(single: bool) -> np.dtype:
    return np.dtype("<f4" if single else "<f8")


# ---- running a program ------------------------------------------------------------------
def qemu_command(target: Target, program: Path) -> list[str]:
    """``qemu-system-arm`` on the target's board: no display, no serial, semihosting to the
    host's files (relative to the working directory), counted instructions."""
    return [
        "qemu-system-arm",
        "-M",
        target.machine,
        "-nographic",
        "-monitor",
        "none",
        "-serial",
        "none",
        "-semihosting-config",
        "enable=on,target=native",
        "-icount",
        f"shift={ICOUNT_SHIFT}",
        "-kernel",
        str(program),
    ]


def execute(prog: Build, work: Path, name: str, timeout: float) -> str:
    """Run ``prog`` in ``work`` on ``work/NAME.in`` (it writes ``work/NAME.out``), under QEMU
    for an MCU; returns what it printed."""
    if prog.target.is_mcu:
        cmd = qemu_command(prog.target, prog.program)
    else:
        cmd = [str(prog.program), f"{name}.in", f"{name}.out"]
    try:
        done = _run(cmd, f"{prog.program.name} on {prog.target.name}", cwd=work, timeout=timeout)
    except subprocess.TimeoutExpired as exc:
        raise McuError(f"{prog.program.name} on {prog.target.name} took over {timeout} s") from exc
    return done.stdout + done.stderr


# ---- what it measures ------------------------------------------------------------------
def instructions(ticks: np.ndarray) -> np.ndarray:
    """Instructions executed in ``ticks`` of the board timer under ``-icount shift=S``:
    QEMU's virtual clock advances 2^S ns per instruction and the timer counts at 25 MHz,
    so a tick is 40 ns = 40 / 2^S instructions (5 at S = 3). QEMU counts guest instructions
    as it executes them (no pipeline, no caches, no wait states): a 16-bit and a 32-bit
    Thumb instruction, a VDIV and an ADD each count one."""
    return np.asarray(ticks, dtype=np.float64) * (1e9 / BOARD_TIMER_HZ) / 2**ICOUNT_SHIFT


def estimated_us(instr: np.ndarray, target: Target) -> np.ndarray:
    """Time on the flight chip at its clock, assuming one instruction per cycle (CPI 1)."""
    return np.asarray(instr, dtype=np.float64) / target.clock_hz * 1e6


def flash_bytes(paths: list[Path] | tuple[Path, ...]) -> int:
    """text + rodata + data of object files or an ELF (``arm-none-eabi-size``, Berkeley
    format: its "text" holds .text and .rodata)."""
    out = _run(["arm-none-eabi-size", *map(str, paths)], "arm-none-eabi-size").stdout
    rows = [line.split() for line in out.splitlines()[1:] if line.strip()]
    return sum(int(r[0]) + int(r[1]) for r in rows)
