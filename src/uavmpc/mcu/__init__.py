"""The onboard C on flight microcontrollers: cross-compiled, run under QEMU, measured.

The manifest's ``"onboard"`` sources (what a flight computer compiles) are built with
``mcu/replay.c``, a program that replays recorded closed-loop QPs and LPs as an agent's
flight computer solves them (one workspace, hot-started along the agent's stream), for

- a Cortex-M4F in single precision (QEMU ``mps2-an386``; the STM32F405 of a Crazyflie 2.1),
- a Cortex-M7 in double precision (QEMU ``mps2-an500``; the STM32H743 of a Pixhawk 6),
- the host (gcc or clang, either precision), the reference the MCU runs must equal.

The MCU programs talk to the host through semihosting; QEMU runs them with
``-icount shift=ICOUNT_SHIFT``, under which its virtual clock advances 2^shift ns per
executed instruction, so the board's 25 MHz timer counts instructions (see
:func:`instructions`). The module lives in the package (not in ``bench/``) because the tests
and the benchmark report both drive it, and a user can point it at another generated tree.
"""

from uavmpc.mcu.build import (
    BOARD_TIMER_HZ,
    ICOUNT_SHIFT,
    M4F,
    M7,
    MCU_TARGETS,
    Build,
    McuError,
    Target,
    build,
    build_calibration,
    build_programs,
    calibrate,
    estimated_us,
    execute,
    flash_bytes,
    host_target,
    instructions,
    mcu_dir,
    missing_tools,
    onboard_sources,
    qemu_command,
)
from uavmpc.mcu.replay import Guard, Instances, ReplayResult, instances_from, run

__all__ = [
    "BOARD_TIMER_HZ",
    "ICOUNT_SHIFT",
    "M4F",
    "M7",
    "MCU_TARGETS",
    "Build",
    "Guard",
    "Instances",
    "McuError",
    "ReplayResult",
    "Target",
    "build",
    "build_calibration",
    "build_programs",
    "calibrate",
    "estimated_us",
    "execute",
    "flash_bytes",
    "host_target",
    "instances_from",
    "instructions",
    "mcu_dir",
    "missing_tools",
    "onboard_sources",
    "qemu_command",
    "run",
]
