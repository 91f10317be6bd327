"""What the commands share: :class:`UserError`, the :class:`Parser` that raises it, and the
default output folder (:func:`fresh_directory`)."""

from __future__ import annotations

import argparse
from datetime import datetime
from pathlib import Path


class UserError(Exception):
    """Bad command-line input: reported on one line, exit code 2."""


class Parser(argparse.ArgumentParser):
    """The parser of the commands: a usage error raises :class:`UserError`."""

    def error(self, message: str) -> None:  # one line, no usage dump
        raise UserError(message)


def fresh_directory(prefix: str) -> Path:
    """``./PREFIX-TIME`` (with ``-2``, ``-3``, ... if that exists): a run's default folder."""
    stem = f"{prefix}-{datetime.now():%Y%m%d-%H%M%S}"
    out, n = Path.cwd() / stem, 1
    while out.exists():
        n += 1
        out = Path.cwd() / f"{stem}-{n}"
    return out
