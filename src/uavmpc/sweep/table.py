"""The table of a campaign's trials, one row per trial (CSV or Parquet), appended as the
trials finish."""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pandas as pd

from uavmpc.agent.settings import SLACK_NAMES, Fallback
from uavmpc.cli.common import UserError

#: Table file and the other outputs in ``--out``.
TABLE = "trials"
FORMATS = ("csv", "parquet")

#: The columns of a row and their pandas dtypes (nullable, so that the row of a failed trial
#: keeps its seed and has NA elsewhere). Booleans and counts are missing when the trial raised.
COLUMNS: dict[str, str] = {
    "seed": "Int64",
    "scenario": "string",
    "n_agents": "Int64",
    "n_joining": "Int64",
    "fault_agent": "Int64",  # 1-based, as in the paper
    "fault_rotor": "Int64",  # 1-based
    "effectiveness": "float64",
    "fault_time": "float64",
    "exit_side": "string",
    "link_down": "float64",  # lost-link: how long [s]
    "duration": "float64",
    "success": "boolean",  # check_success met every criterion
    "converged": "boolean",  # every agent ended where it should, at its center
    "convergence_time": "float64",
    "min_separation": "float64",
    "min_separation_time": "float64",
    "collision": "boolean",  # min_separation < safety distance
    "bound_violations": "Int64",  # bounds exceeded beyond check_success's tolerances
    "tilt_excess": "float64",
    "speed_excess": "float64",
    "input_excess": "float64",
    "max_outside_w": "float64",
    **{f"slack_{name}": "Int64" for name in SLACK_NAMES},
    "slack_total": "Int64",
    "qp_failures": "Int64",
    "lp_failures": "Int64",
    **{f"fallback_{f.name.lower()}": "Int64" for f in Fallback},
    "wall_time": "float64",
    "failures": "string",  # check_success's messages, "; "-joined
    "error": "string",  # empty when the trial ran
}
_STRINGS = [c for c, t in COLUMNS.items() if t == "string"]
#: CSV floats are read as text and converted by Python's float(), which round-trips what
#: pandas wrote (the shortest repr) exactly, whatever the version of pandas' own parser.
_CSV_DTYPES = {c: object if t == "float64" else t for c, t in COLUMNS.items()}


# --- the table -------------------------------------------------------------------------------
def as_table(rows: Iterable[dict[str, Any]] | pd.DataFrame) -> pd.DataFrame:
    """Rows as a DataFrame with the columns and dtypes of ``COLUMNS``."""
    df = pd.DataFrame(rows)
    df = df.reindex(columns=list(COLUMNS))
    for col in _STRINGS:
        df[col] = df[col].fillna("")
    return df.astype(COLUMNS)


class TrialTable:
    """``trials.csv`` or ``trials.parquet``: read back and appended to, row by row.

    CSV rows are appended to the file and flushed; Parquet (which cannot be appended to) is
    rewritten to a temporary file that replaces the table atomically. Either way an
    interrupted campaign leaves a readable table of its finished rows.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.format = path.suffix.lstrip(".")
        self._frame: pd.DataFrame | None = None

    def read(self) -> pd.DataFrame:
        """The rows so far (none if there is no file); a cut-off last CSV line is dropped.

        Raises
        ------
        UserError
            The file has other columns than ``COLUMNS`` (another version wrote it), so that
            rows appended now would not line up.
        """
        if self.format == "csv" and self.path.exists():
            self._repair()
        if not self.path.exists() or self.path.stat().st_size == 0:
            self._frame = as_table([])
            return self._frame
        if self.format == "csv":
            frame = pd.read_csv(self.path, dtype=str, keep_default_na=False, nrows=0)
            self._check_columns(list(frame.columns))
            frame = pd.read_csv(self.path, dtype=_CSV_DTYPES, keep_default_na=False, na_values=[""])
        else:
            frame = pd.read_parquet(self.path)
            self._check_columns(list(frame.columns))
        self._frame = as_table(frame)
        return self._frame

    def _check_columns(self, columns: list[str]) -> None:
        if columns == list(COLUMNS) or not columns:
            return
        missing = [c for c in COLUMNS if c not in columns]
        extra = [c for c in columns if c not in COLUMNS]
        raise UserError(
            f"{self.path}: written with other columns (missing: {', '.join(missing) or '-'}; "
            f"unknown: {', '.join(extra) or '-'}); use another --out, or convert the table"
        )

    def _repair(self) -> None:
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            with self.path.open("r+b") as f:
                f.truncate(data.rfind(b"\n") + 1)

    def append(self, rows: list[dict[str, Any]]) -> None:
        new = as_table(rows)
        if self.format == "csv":
            header = not self.path.exists() or self.path.stat().st_size == 0
            with self.path.open("a", newline="") as f:
                new.to_csv(f, header=header, index=False)
                f.flush()
            return
        frame = self.read() if self._frame is None else self._frame
        self._frame = new if frame.empty else pd.concat([frame, new], ignore_index=True)
        tmp = self.path.with_suffix(".parquet.tmp")
        self._frame.to_parquet(tmp, index=False)
        os.replace(tmp, self.path)
