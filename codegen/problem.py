"""The MPC QP of eq. (23) and the Chebyshev LP of eq. (21), built symbolically in CasADi.

Decision variables of the sparse QP: effective inputs ``v_l = eta * u_tilde_l`` (the faulty
agent's modified ``G`` of eq. 23c is absorbed into them, so every matrix stays constant),
predicted states ``x_1 .. x_Np`` and four soft-constraint slacks (attitude and velocity
bounds of X, workspace W, terminal cell). Every inequality row is a combination of at most
three *basis values* (a predicted state, an input or a slack) with parameter-dependent
coefficients; the condensed
form replaces the predicted states by their expressions in the inputs. The generated solver
works on the condensed form; ``MpcSolver.qp_data`` returns either form from the same
expressions.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from uavmpc.design import (
    BOUNDED_STATES,
    INTERSAMPLE_STATES,
    SLACK_GROUPS,
    STATE_SLACK,
    MpcDesign,
)

TERMS = 3  # basis values per row


@dataclass(frozen=True)
class RowGroup:
    """A block of inequality rows ``lo <= sum_t coef_t * y[basis_t] <= hi``."""

    name: str
    start: int
    count: int
    slack: int  # index into SLACK_GROUPS, or -1 for hard rows


def param_layout(design: MpcDesign) -> list[tuple[str, tuple[int, ...]]]:
    """Names and shapes of the solver parameters, in the order of the flat vector."""
    E, M = design.max_workspace_edges, design.max_faces
    nb = len(BOUNDED_STATES)
    return [
        ("x0", (design.nx,)),
        ("x_obj", (design.nx,)),
        ("u_obj", (design.nu,)),
        ("u_prev", (design.nu,)),
        ("u_min", (design.nu,)),
        ("u_max", (design.nu,)),
        ("x_min", (nb,)),
        ("x_max", (nb,)),
        ("workspace_H", (E, 2)),
        ("workspace_theta", (E,)),
        ("cell_H", (M, 2)),
        ("cell_theta", (M,)),
        ("cell_center", (2,)),
        ("lam", (1,)),
        ("slack_max", (len(SLACK_GROUPS),)),
    ]


def _split_params(design: MpcDesign) -> tuple[ca.SX, dict[str, ca.SX]]:
    layout = param_layout(design)
    p = ca.SX.sym("p", sum(int(np.prod(s)) for _, s in layout))
    parts, offset = {}, 0
    for name, shape in layout:
        size = int(np.prod(shape))
        flat = p[offset : offset + size]
        # row-major matrices, as numpy lays them out
        parts[name] = ca.reshape(flat, shape[1], shape[0]).T if len(shape) == 2 else flat
        offset += size
    return p, parts


def _finite_or_inf(theta: ca.SX, value: ca.SX) -> ca.SX:
    """Keep +inf (a padded, disabled row) as +inf instead of letting 0 * inf become NaN."""
    return ca.if_else(theta == ca.inf, ca.inf, value)


@dataclass(frozen=True)
class StandardForm:
    """One standard form of eq. (23) in CasADi symbols: variables ``w``, the cost (23a),
    the equality rows (``= 0``) and the basis values whose combinations are the rows."""

    name: str
    w: ca.SX
    cost: ca.SX
    equalities: ca.SX
    basis: ca.SX


def _csc_pattern(sp: ca.Sparsity) -> dict[str, object]:
    return {"shape": [sp.size1(), sp.size2()], "colind": list(sp.colind()), "row": list(sp.row())}


def _constant_csc(expr: ca.SX, p: ca.SX) -> dict[str, object]:
    """``expr`` as CSC (its structural pattern and values); it must not depend on p."""
    if ca.depends_on(expr, p):
        raise AssertionError("a map of the standard form depends on the parameters")
    value = ca.Function("constant", [p], [expr])(np.zeros(p.shape[0]))
    return {**_csc_pattern(expr.sparsity()), "data": [float(v) for v in value.nonzeros()]}


def _at_zero(expr: ca.SX, p: ca.SX) -> list[float]:
    value = ca.Function("at_zero", [p], [ca.densify(expr)])(np.zeros(p.shape[0]))
    return [float(v) for v in np.array(value).ravel(order="F")]


class QpProblem:
    """Symbolic eq. (23) for one ``MpcDesign``; see the module docstring."""

    def __init__(self, design: MpcDesign) -> None:
        self.design = design
        self.N = N = design.horizon
        self.nx, self.nu = design.nx, design.nu
        self.F, self.G = design.prediction_model()
        # to the middle of a sampling interval
        self.F_half, self.G_half = design.prediction_model(design.params.Ts / 2)
        self.n_mid = len(INTERSAMPLE_STATES) if design.intersample else 0
        self.P = design.terminal_weight()
        self.p, self.par = _split_params(design)
        self.nz = self.nu * N + len(SLACK_GROUPS)
        self.nbasis = (self.nx + self.nu) * N + len(SLACK_GROUPS) + self.n_mid * N
        self._build_rows()

    # --- basis values: x_1..x_N, v_0..v_{N-1}, slacks -------------------------------------
    def basis_index_state(self, l: int, j: int) -> int:
        """Basis index of state j of x_{l+1}."""
        return self.nx * l + j

    def basis_index_input(self, l: int, j: int) -> int:
        return self.nx * self.N + self.nu * l + j

    def basis_index_slack(self, g: int) -> int:
        return (self.nx + self.nu) * self.N + g

    def basis_index_mid(self, l: int, k: int) -> int:
        """Basis index of ``INTERSAMPLE_STATES[k]`` in the middle of the interval from x_l to
        x_{l+1}."""
        return (self.nx + self.nu) * self.N + len(SLACK_GROUPS) + self.n_mid * l + k

    def predicted_states(self, v: ca.SX, x0: ca.SX) -> ca.SX:
        """Eq. (23c) rolled out: columns x_1..x_N for inputs v (nu x N)."""
        F, G = ca.DM(self.F), ca.DM(self.G)
        x, cols = x0, []
        for l in range(self.N):
            x = ca.mtimes(F, x) + ca.mtimes(G, v[:, l])
            cols.append(x)
        return ca.horzcat(*cols)

    def midpoints(self, x: ca.SX, v: ca.SX) -> ca.SX:
        """``INTERSAMPLE_STATES`` half a sampling interval after state x with input v held."""
        x_half = ca.mtimes(ca.sparsify(ca.DM(self.F_half)), x) + ca.mtimes(
            ca.sparsify(ca.DM(self.G_half)), v
        )
        return x_half[list(INTERSAMPLE_STATES[: self.n_mid])]

    def basis_values(self, X: ca.SX, V: ca.SX, s: ca.SX, x0: ca.SX) -> ca.SX:
        """``[x_1..x_N, v_0..v_{N-1}, s, INTERSAMPLE_STATES mid-interval 0..N-1]``."""
        starts = ca.horzcat(x0, X[:, :-1])
        mids = [self.midpoints(starts[:, l], V[:, l]) for l in range(self.N)] if self.n_mid else []
        return ca.vertcat(ca.vec(X), ca.vec(V), s, *mids)

    # --- inequality rows --------------------------------------------------------------------
    def _build_rows(self) -> None:
        par, N, d = self.par, self.N, self.design
        basis: list[list[int]] = []
        coef: list[list[ca.SX]] = []
        lo: list[ca.SX] = []
        hi: list[ca.SX] = []
        self.groups: list[RowGroup] = []

        def group(name: str, slack: int, rows: list) -> None:
            self.groups.append(RowGroup(name, len(lo), len(rows), slack))
            for b, c, lo_i, hi_i in rows:
                pad = TERMS - len(b)
                basis.append(b + [b[0]] * pad)
                coef.append(list(c) + [ca.SX(0)] * pad)
                lo.append(lo_i)
                hi.append(hi_i)

        inf = ca.SX(ca.inf)
        one, minus_one = ca.SX(1), ca.SX(-1)
        # (23e) input set U, hard
        group(
            "inputs",
            -1,
            [
                ([self.basis_index_input(l, j)], [one], par["u_min"][j], par["u_max"][j])
                for l in range(N)
                for j in range(self.nu)
            ],
        )
        # slack bounds 0 <= s_g <= slack_max_g (0 makes the group hard)
        group(
            "slacks",
            -1,
            [
                ([self.basis_index_slack(g)], [one], ca.SX(0), par["slack_max"][g])
                for g in range(len(SLACK_GROUPS))
            ],
        )
        # (16)-(17) state bounds X on x_1..x_N, one-sided rows so each side has its slack sign,
        # and between samples (MpcDesign.intersample) in the middle of each interval
        mid_states = INTERSAMPLE_STATES[: self.n_mid]

        def index(where: str, l: int, j: int) -> int | None:
            if where == "state":
                return self.basis_index_state(l, j)
            return self.basis_index_mid(l, mid_states.index(j)) if j in mid_states else None

        for g, kind in enumerate(("attitude", "velocity")):
            s_g = self.basis_index_slack(g)
            bounded = [b for b, slack in enumerate(STATE_SLACK) if slack == g]
            for where in ("state", "intersample"):
                for side, sign in (("upper", one), ("lower", minus_one)):
                    rows = []
                    for l in range(N):
                        for b in bounded:
                            i = index(where, l, BOUNDED_STATES[b])
                            bound = par["x_max"][b] if side == "upper" else -par["x_min"][b]
                            if i is not None:
                                rows.append(([i, s_g], [sign, minus_one], -inf, bound))
                    if rows:
                        group(f"{where}_{kind}_{side}", g, rows)
        # (23d) workspace W on the predicted positions x_1..x_N
        s_w = self.basis_index_slack(2)
        H, th = par["workspace_H"], par["workspace_theta"]
        rows = []
        for l in range(N):
            for e in range(d.max_workspace_edges):
                b = [self.basis_index_state(l, 0), self.basis_index_state(l, 1), s_w]
                rows.append((b, [H[e, 0], H[e, 1], minus_one], -inf, th[e]))
        group("workspace", 2, rows)
        # (23f) terminal set V_lambda = c + lam (V - c)
        s_c = self.basis_index_slack(3)
        H, th, c, lam = par["cell_H"], par["cell_theta"], par["cell_center"], par["lam"]
        rows = []
        for f in range(d.max_faces):
            theta_lam = _finite_or_inf(th[f], lam * th[f] + (1 - lam) * ca.dot(H[f, :].T, c))
            b = [self.basis_index_state(N - 1, 0), self.basis_index_state(N - 1, 1), s_c]
            rows.append((b, [H[f, 0], H[f, 1], minus_one], -inf, theta_lam))
        group("terminal_cell", 3, rows)

        self.row_basis = np.array(basis, dtype=np.int32)
        self.row_coef = ca.vertcat(*[ca.vertcat(*c) for c in coef])  # row-major m x TERMS
        #: rows whose coefficients depend on p (the workspace's and the terminal set's); the
        #: others' are constants, a table of the generated code, never computed per solve
        self.varying_rows = [i for i, c in enumerate(coef) if not all(t.is_constant() for t in c)]
        self.row_coef_varying = ca.vertcat(*[ca.vertcat(*coef[i]) for i in self.varying_rows])
        self.row_lo = ca.vertcat(*lo)
        self.row_hi = ca.vertcat(*hi)
        self.nrows = len(lo)

    def row_values(self, y: ca.SX) -> ca.SX:
        c = ca.reshape(self.row_coef, TERMS, self.nrows).T
        return ca.vertcat(
            *[
                sum(c[i, t] * y[int(self.row_basis[i, t])] for t in range(TERMS))
                for i in range(self.nrows)
            ]
        )

    # --- objective (23a) --------------------------------------------------------------------
    def cost(self, X: ca.SX, V: ca.SX, s: ca.SX) -> ca.SX:
        par, d = self.par, self.design
        Q, R1, R2, P = (ca.DM(a) for a in (d.Q_prediction, d.R1, d.R2, self.P))
        J = 0
        v_prev = par["u_prev"]
        for l in range(self.N):
            ex = X[:, l] - par["x_obj"]
            eu = V[:, l] - par["u_obj"]
            du = V[:, l] - v_prev
            J += ca.bilin(Q, ex) + ca.bilin(R1, eu) + ca.bilin(R2, du)
            v_prev = V[:, l]
        eN = X[:, -1] - par["x_obj"]
        J += ca.bilin(P, eN)
        J += ca.dot(ca.DM(d.slack_weights), s) + 0.5 * d.slack_quadratic * ca.sumsqr(s)
        return J

    # --- the two standard forms, as constant tables ----------------------------------------
    def sparse_form(self) -> StandardForm:
        """``w = [v_0, x_1, ..., v_{N-1}, x_N, s]``; the dynamics (23c) as equality rows."""
        N = self.N
        V = ca.SX.sym("v", self.nu, N)
        X = ca.SX.sym("x", self.nx, N)
        s = ca.SX.sym("s", len(SLACK_GROUPS))
        w = ca.vertcat(*[ca.vertcat(V[:, l], X[:, l]) for l in range(N)], s)
        F, G = ca.DM(self.F), ca.DM(self.G)
        starts = ca.horzcat(self.par["x0"], X[:, :-1])
        dyn = [X[:, l] - ca.mtimes(F, starts[:, l]) - ca.mtimes(G, V[:, l]) for l in range(N)]
        y = self.basis_values(X, V, s, self.par["x0"])
        return StandardForm("sparse", w, self.cost(X, V, s), ca.vertcat(*dyn), y)

    def condensed_form(self) -> StandardForm:
        """``z = [v_0, ..., v_{N-1}, s]``, the states eliminated: the problem the C solves."""
        z, V, s, X = self.condensed_variables()
        y = self.basis_values(X, V, s, self.par["x0"])
        return StandardForm("condensed", z, self.cost(X, V, s), ca.SX(0, 1), y)

    def condensed_variables(self) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        z = ca.SX.sym("z", self.nz)
        V = ca.reshape(z[: self.nu * self.N], self.nu, self.N)
        s = z[self.nu * self.N :]
        return z, V, s, self.predicted_states(V, self.par["x0"])

    def form_tables(self, form: StandardForm) -> dict[str, object]:
        """The constant maps from which ``uavmpc.forms`` assembles ``form`` numerically.

        The cost is quadratic in w and p, the equality rows and the basis values are affine;
        only the inequality rows' coefficients depend nonlinearly on p, and those come from
        the generated row kernel. So the data is ``P``; ``q = Jq p + q0``;
        ``offset = 1/2 p'Ho p + go'p + c0``; equalities ``Ew w + Ep p = 0``; basis values
        ``y = Sw w + Sp p``; and the CSC pattern of A (rows: equalities, then the
        inequality rows ``sum_t coef_t y[basis_t]``).
        """
        w, p, J = form.w, self.p, form.cost
        zero_w = ca.DM.zeros(w.shape)
        q = ca.substitute(ca.gradient(J, w), w, zero_w)
        offset = ca.substitute(J, w, zero_w)
        rows = self.row_values(form.basis)
        a_pattern = ca.jacobian(ca.vertcat(form.equalities, rows), w).sparsity()
        return {
            "P": _constant_csc(ca.hessian(J, w)[0], p),
            "Jq": _constant_csc(ca.jacobian(q, p), p),
            "q0": _at_zero(q, p),
            "Ho": _constant_csc(ca.hessian(offset, p)[0], p),
            "go": _at_zero(ca.gradient(offset, p), p),
            "c0": float(_at_zero(offset, p)[0]),
            "Ew": _constant_csc(ca.jacobian(form.equalities, w), p),
            "Ep": _constant_csc(ca.jacobian(form.equalities, p), p),
            "Sw": _constant_csc(ca.jacobian(form.basis, w), p),
            "Sp": _constant_csc(ca.jacobian(form.basis, p), p),
            "A_pattern": _csc_pattern(a_pattern),
        }

    # --- what the generated solver needs -----------------------------------------------------
    def condensed_hessian(self) -> np.ndarray:
        z, V, s, X = self.condensed_variables()
        H = ca.Function("H", [self.p], [ca.hessian(self.cost(X, V, s), z)[0]])
        return np.array(H(np.zeros(self.p.shape[0])))

    def step_function(self) -> ca.Function:
        """``x+ = F x + G v``, eq. (22), as straight-line code over the nonzeros of F and G."""
        x = ca.SX.sym("x", self.nx)
        v = ca.SX.sym("v", self.nu)
        x_next = ca.mtimes(ca.sparsify(ca.DM(self.F)), x) + ca.mtimes(ca.sparsify(ca.DM(self.G)), v)
        return ca.Function("uavmpc_qp_step", [x, v], [x_next], ["x", "v"], ["x_next"])

    def midpoint_function(self) -> ca.Function:
        """The tilt angles half an interval after (x, v), for the intersample rows."""
        x = ca.SX.sym("x", self.nx)
        v = ca.SX.sym("v", self.nu)
        return ca.Function(
            "uavmpc_qp_midpoint", [x, v], [self.midpoints(x, v)], ["x", "v"], ["mid"]
        )

    def row_data_function(self) -> ca.Function:
        """``(coef, lo, hi) = row_data(p)``: the rows' bounds (eq. 23d-f) and the coefficients
        of the rows whose coefficients depend on p (``varying_rows``, in order)."""
        return ca.Function(
            "uavmpc_qp_row_data",
            [self.p],
            [self.row_coef_varying, self.row_lo, self.row_hi],
            ["p"],
            ["coef", "lo", "hi"],
        )

    def constant_coefficients(self) -> np.ndarray:
        """(nrows, TERMS) the coefficients of the rows that are constant; zero in the rows
        that vary (``varying_rows``)."""
        at_zero = ca.substitute(self.row_coef, self.p, ca.DM.zeros(self.p.shape[0]))
        coef = np.array(ca.evalf(at_zero)).reshape(self.nrows, TERMS)
        coef[self.varying_rows] = 0.0
        return coef

    def linear_maps(self, H: np.ndarray) -> dict[str, np.ndarray]:
        """Constant matrices of the condensed QP, evaluated from the symbolic problem.

        ``z* = Kz p + kz0`` is the unconstrained minimiser (the gradient is affine in p);
        ``S`` maps z to the basis values (at x0 = 0).
        """
        z, V, s, X = self.condensed_variables()
        J = self.cost(X, V, s)
        zero_z, zero_p = ca.DM.zeros(self.nz), np.zeros(self.p.shape[0])
        grad = ca.substitute(ca.gradient(J, z), z, zero_z)
        y = self.basis_values(X, V, s, self.par["x0"])
        maps = ca.Function("maps", [self.p], [ca.jacobian(grad, self.p), grad, ca.jacobian(y, z)])
        Jp, g0, S = (np.array(a) for a in maps(zero_p))
        Hinv = np.linalg.inv(H)
        return {"Kz": -Hinv @ Jp, "kz0": (-Hinv @ g0).ravel(), "S": S}
