"""The command lines: ``uavmpc-sim`` (:mod:`uavmpc.cli.sim`) and what it shares with
``uavmpc-sweep`` (:mod:`uavmpc.cli.common`)."""

from uavmpc.cli.common import Parser, UserError, fresh_directory
from uavmpc.cli.sim import format_summary, main

__all__ = ["Parser", "UserError", "format_summary", "fresh_directory", "main"]
