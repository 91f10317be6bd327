"""The MPC QP (23) in standard form, for other solvers (``MpcSolver.qp_data``).

``min 1/2 w'Pw + q'w + offset  s.t.  l <= A w <= u`` is assembled numerically from the
tables that ``uavmpc-codegen`` writes into ``generated/uavmpc_forms.json`` and from the
rows' coefficients and bounds that the generated row kernel computes (the same kernel the
solver uses). The cost is quadratic and the prediction affine in the parameters, so
everything but the rows is a constant map of ``p`` (``uavmpc_codegen.problem.form_tables``):
data that grows with the problem, never expanded code to compile.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp

FORMS = ("sparse", "condensed")


@dataclass(frozen=True)
class QpData:
    """``min 1/2 z'Pz + q'z + offset  s.t.  l <= A z <= u`` (sparse CSC matrices).

    ``offset`` is the constant part of the cost (23a), so that the optimal value equals it.
    Equality rows have ``l == u``.
    """

    P: sp.csc_matrix
    q: np.ndarray
    A: sp.csc_matrix
    l: np.ndarray
    u: np.ndarray
    offset: float


def _csc(table: dict) -> sp.csc_matrix:
    return sp.csc_matrix(
        (table.get("data", np.zeros(len(table["row"]))), table["row"], table["colind"]),
        shape=table["shape"],
    )


class _Form:
    """The constant maps of one form (see ``uavmpc_codegen.problem.form_tables``)."""

    def __init__(self, tables: dict) -> None:
        self.P = _csc(tables["P"])
        self.Jq, self.Ho = _csc(tables["Jq"]), _csc(tables["Ho"])
        self.Ew, self.Ep = _csc(tables["Ew"]), _csc(tables["Ep"])
        self.Sw, self.Sp = _csc(tables["Sw"]), _csc(tables["Sp"])
        self.q0, self.go, self.c0 = np.array(tables["q0"]), np.array(tables["go"]), tables["c0"]
        pattern = _csc(tables["A_pattern"])
        self.A_shape = pattern.shape
        self.A_indptr, self.A_indices = pattern.indptr, pattern.indices
        self.A_keys = _keys(pattern)
        # the parameters the cost and the prediction depend on (x0, objectives, u_prev)
        used = [m.tocoo().col for m in (self.Jq, self.Ho, self.Ep, self.Sp)]
        self.linear_params = np.union1d(np.concatenate(used), np.flatnonzero(self.go))


def _keys(m: sp.csc_matrix) -> np.ndarray:
    """``column * rows + row`` of every stored entry, in CSC order (increasing)."""
    cols = np.repeat(np.arange(m.shape[1]), np.diff(m.indptr))
    return cols.astype(np.int64) * m.shape[0] + m.indices


class StandardForms:
    """The tables of ``uavmpc_forms.json`` of one generated library."""

    def __init__(self, path: Path) -> None:
        data = json.loads(Path(path).read_text())
        self.design_digest: str = data["design_digest"]
        self.row_basis = np.array(data["row_basis"], dtype=np.int64)
        self.forms = {name: _Form(data[name]) for name in FORMS}

    def assemble(
        self, form: str, p: np.ndarray, coef: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> QpData:
        """The QP of ``form`` for parameters ``p`` and the rows' ``coef`` (row-major,
        rows x terms), ``lo`` and ``hi`` from the row kernel."""
        f = self.forms[form]
        nrows, terms = self.row_basis.shape
        # rows = C y with C[i, basis[i, t]] = coef[i, t]; padding terms carry 0 and are summed
        C = sp.csr_matrix(
            (coef.ravel(), self.row_basis.ravel(), np.arange(0, nrows * terms + 1, terms)),
            shape=(nrows, f.Sw.shape[0]),
        )
        p_lin = np.zeros_like(p)
        p_lin[f.linear_params] = p[f.linear_params]  # the other parameters may be inf
        y0 = f.Sp @ p_lin  # basis values at w = 0
        g0 = np.concatenate([f.Ep @ p_lin, C @ y0])
        zeros = np.zeros(f.Ew.shape[0])
        A = self._in_pattern(f, sp.vstack([f.Ew, C @ f.Sw], format="csc"))
        return QpData(
            P=f.P.copy(),
            q=f.Jq @ p_lin + f.q0,
            A=A,
            l=np.concatenate([zeros, lo]) - g0,
            u=np.concatenate([zeros, hi]) - g0,
            offset=float(0.5 * p_lin @ (f.Ho @ p_lin) + f.go @ p_lin + f.c0),
        )

    @staticmethod
    def _in_pattern(f: _Form, A: sp.csc_matrix) -> sp.csc_matrix:
        """``A``'s values in the structural pattern CasADi found (a fixed pattern per form,
        whatever entries happen to be zero for this p)."""
        A.sum_duplicates()
        A.eliminate_zeros()
        keys = _keys(A)
        where = np.minimum(np.searchsorted(f.A_keys, keys), len(f.A_keys) - 1)
        if np.any(f.A_keys[where] != keys):
            raise AssertionError("a nonzero of A lies outside its generated pattern")
        data = np.zeros(len(f.A_keys))
        data[where] = A.data
        return sp.csc_matrix((data, f.A_indices, f.A_indptr), shape=f.A_shape)
