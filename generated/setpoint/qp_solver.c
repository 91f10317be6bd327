/* Copied from codegen/csrc/qp_solver.c by uavmpc-codegen: edit it there. */
/* uavmpc: dual active-set solver for the condensed MPC QP; see qp_solver.h.
 *
 * Working set W with sides s_k (+1 upper, -1 lower); multipliers lam_k with s_k lam_k >= 0.
 * Each iteration solves M_W M_W' lam* = -b_W. If lam* has the right signs, u = -M_W' lam*
 * and the most violated row (by distance |viol| / |M_i|) joins W; otherwise lam moves
 * towards lam* until a multiplier reaches zero and that row leaves W. A row that is linearly
 * dependent on W (zero pivot) enters through a dual step that keeps u fixed; if no
 * multiplier blocks that step the constraints are infeasible. The violation check works
 * in z-space: w = R^-1 u, then the basis values by simulating the dynamics (generated
 * straight-line code over the nonzeros of F and G), far fewer flops than forming M.
 * That full check keeps its most violated rows as candidates; while one of them is still
 * violated at the next points (tested by its row of M, M_i u), it joins W without a new
 * full check (partial pricing), and only a full check declares a point optimal.
 */
#include "qp_solver.h"

#include <string.h>

#include "uavmpc_kernels.h"
#include "uavmpc_qp_data.h"

#define NZ UAVMPC_NZ
#define NB UAVMPC_NBASIS
#define NR UAVMPC_NROWS
#define NT UAVMPC_TERMS
#define MID (UAVMPC_HORIZON * UAVMPC_NX + NZ) /* first mid-interval basis value */
#define MAX_ENTRIES 6                         /* times a row may enter W in one solve */
/* uavmpc_qp_blocks, one row per block of rows (see uavmpc_qp_data.c) */
#define BLK_FIRST 0
#define BLK_ROWS 1
#define BLK_TERMS 2
#define BLK_ONE_SIDED 3
#define BLK_VARYING 4
#define BLK_B1 5
#define BLK_B2 6
#define BLK_SIZE 7

size_t uavmpc_qp_work_size(void) { return sizeof(uavmpc_qp_work); }

size_t uavmpc_qp_scratch_size(void) { return sizeof(uavmpc_qp_scratch); }

const char *uavmpc_design_digest(void) { return UAVMPC_DESIGN_DIGEST; }

void uavmpc_qp_reset(uavmpc_qp_work *work) {
    work->prev_nw = 0;
    work->nw = 0;
}

void uavmpc_qp_init(uavmpc_qp_work *work) {
    memset(work, 0, sizeof(*work));
    for (int i = 0; i < NR; ++i) work->nrm[i] = -1.0; /* constant rows keep theirs */
    work->settings.max_iter = 1000; /* aggressive soft instances need up to ~250 */
    work->settings.time_budget_s = 0.0;
    /* float: of five settings tried, the fewest fallbacks in deploy, incoming, outgoing */
    work->settings.primal_tol = UAVMPC_TOL(1e-9, 1e-4);
    work->settings.feasibility_check_tol = UAVMPC_TOL(1e-6, 1e-2);
    work->settings.dual_tol = UAVMPC_TOL(1e-12, 1e-6);
    work->settings.zero_tol = UAVMPC_TOL(1e-11, 1e-5);
    work->settings.hot_start = 1;
}

/* a . b with four independent partial sums: a single running sum is a chain of dependent
 * adds (4 cycles each), which made the products by R^-1 and Kz latency-bound. */
static uavmpc_real dot(const uavmpc_real *a, const uavmpc_real *b, int n) {
    uavmpc_real s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
    int j = 0;
    for (; j + 4 <= n; j += 4) {
        s0 += a[j] * b[j];
        s1 += a[j + 1] * b[j + 1];
        s2 += a[j + 2] * b[j + 2];
        s3 += a[j + 3] * b[j + 3];
    }
    for (; j < n; ++j) s0 += a[j] * b[j];
    return (s0 + s1) + (s2 + s3);
}

/* ---- per-solve data ------------------------------------------------------------------- */

static int row_data(uavmpc_qp_scratch *s, const uavmpc_real *p, uavmpc_real *coef, uavmpc_real *lo,
                    uavmpc_real *hi) {
    s->cas_arg[0] = p;
    s->cas_res[0] = coef;
    s->cas_res[1] = lo;
    s->cas_res[2] = hi;
    return uavmpc_qp_row_data(s->cas_arg, s->cas_res, s->cas_iw, s->cas_w, 0);
}

/* Row i's coefficients: a constant of the tables, or where the kernel put them in s */
static const uavmpc_real *coef_in(const uavmpc_qp_scratch *s, int i) {
    int slot = uavmpc_qp_coef_slot[i];
    return slot < 0 ? uavmpc_qp_coef_const + i * NT : s->coef + slot * NT;
}

int uavmpc_qp_rows(uavmpc_qp_work *work, const uavmpc_real *p, uavmpc_real *coef, uavmpc_real *lo,
                   uavmpc_real *hi) {
    uavmpc_qp_scratch *s = &work->own;
    int status = row_data(s, p, s->coef, lo, hi);
    for (int i = 0; i < NR; ++i) memcpy(coef + i * NT, coef_in(s, i), NT * sizeof(uavmpc_real));
    return status;
}

static int call_row_data(uavmpc_qp_work *work, const uavmpc_real *p) {
    uavmpc_qp_scratch *s = work->s;
    return row_data(s, p, s->coef, s->lo, s->hi);
}

/* Basis values y = [x_1..x_Np, v_0..v_{Np-1}, s, tilt mid-interval] for z = [v, s] and
 * initial state x0 (NULL: zero, which gives the increments of a change of z): the
 * prediction (23c). */
static void basis_values(uavmpc_qp_work *work, const uavmpc_real *z, const uavmpc_real *x0,
                         uavmpc_real *y) {
    uavmpc_qp_scratch *const sc = work->s;
    static const uavmpc_real zero[UAVMPC_NX] = {0};
    const uavmpc_real *x = x0 != NULL ? x0 : zero;
    for (int l = 0; l < UAVMPC_HORIZON; ++l) {
        sc->cas_arg[0] = x;
        sc->cas_arg[1] = z + l * UAVMPC_NU;
        sc->cas_res[0] = y + l * UAVMPC_NX;
        uavmpc_qp_step(sc->cas_arg, sc->cas_res, sc->cas_iw, sc->cas_w, 0);
        if (UAVMPC_NMID > 0) {
            sc->cas_res[0] = y + MID + l * UAVMPC_NMID;
            uavmpc_qp_midpoint(sc->cas_arg, sc->cas_res, sc->cas_iw, sc->cas_w, 0);
        }
        x = y + l * UAVMPC_NX;
    }
    memcpy(y + UAVMPC_HORIZON * UAVMPC_NX, z, NZ * sizeof(uavmpc_real));
}

static uavmpc_real row_value(const uavmpc_qp_work *work, int i, const uavmpc_real *y) {
    const uavmpc_real *c = coef_in(work->s, i);
    const int *b = uavmpc_qp_row_basis + i * NT;
    uavmpc_real v = 0.0;
    for (int t = 0; t < NT; ++t) v += c[t] * y[b[t]];
    return v;
}

static int setup(uavmpc_qp_work *work, const uavmpc_real *p) {
    uavmpc_qp_scratch *const sc = work->s;
    for (int k = 0; k < UAVMPC_NP; ++k)
        if (isnan(p[k])) return UAVMPC_QP_INVALID;
    if (call_row_data(work, p) != 0) return UAVMPC_QP_INVALID;
    /* lo <= hi on the two-sided rows (the full check finds a NaN hi of a one-sided row);
     * the norms of rows whose coefficients depend on p are recomputed when needed */
    for (const int *blk = uavmpc_qp_blocks; blk < uavmpc_qp_blocks + UAVMPC_NBLOCKS * BLK_SIZE;
         blk += BLK_SIZE) {
        const int first = blk[BLK_FIRST], end = first + blk[BLK_ROWS];
        if (!blk[BLK_ONE_SIDED])
            for (int i = first; i < end; ++i)
                if (!(sc->lo[i] <= sc->hi[i])) return UAVMPC_QP_INVALID;
        if (blk[BLK_VARYING])
            for (int i = first; i < end; ++i) work->nrm[i] = -1.0;
    }
    /* z* = Kz p[Kz_params] + kz0, the set points' share kept while they stay the same */
    enum { MOVING = UAVMPC_NKP_MOVING, SET = UAVMPC_NKP - UAVMPC_NKP_MOVING };
    uavmpc_real pk[UAVMPC_NKP + 1];
    for (int q = 0; q < UAVMPC_NKP; ++q) pk[q] = p[uavmpc_qp_Kz_params[q]];
    int same = work->kz_set_valid;
    for (int q = 0; q < SET && same; ++q) same = pk[MOVING + q] == work->kz_set_p[q];
    if (!same) {
        for (int j = 0; j < NZ; ++j)
            work->kz_set[j] =
                uavmpc_qp_kz0[j] +
                (j < UAVMPC_KZ_ROWS ? dot(uavmpc_qp_Kz + j * UAVMPC_NKP + MOVING, pk + MOVING, SET)
                                    : 0);
        memcpy(work->kz_set_p, pk + MOVING, SET * sizeof(pk[0]));
        work->kz_set_valid = 1;
    }
    for (int j = 0; j < UAVMPC_KZ_ROWS; ++j)
        sc->zstar[j] = work->kz_set[j] + dot(uavmpc_qp_Kz + j * UAVMPC_NKP, pk, MOVING);
    for (int j = UAVMPC_KZ_ROWS; j < NZ; ++j) sc->zstar[j] = work->kz_set[j];
    memcpy(sc->x0, p + UAVMPC_P_X0, sizeof(sc->x0));
    basis_values(work, sc->zstar, sc->x0, sc->y0);
    memset(sc->in_ws, 0, sizeof(sc->in_ws));
    memset(sc->shifted, 0, sizeof(sc->shifted));
    memset(sc->excluded, 0, sizeof(sc->excluded));
    memset(sc->entered, 0, sizeof(sc->entered));
    sc->nexcluded = 0;
    sc->ncand = 0;
    return UAVMPC_QP_OPTIMAL;
}

/* ---- rows of M = A R^-1 ---------------------------------------------------------------- */

static void form_row(const uavmpc_qp_work *work, int i, uavmpc_real *m) {
    const uavmpc_real *coef = coef_in(work->s, i);
    memset(m, 0, NZ * sizeof(uavmpc_real));
    for (int t = 0; t < NT; ++t) {
        uavmpc_real c = coef[t];
        if (c == 0) continue;
        int b = uavmpc_qp_row_basis[i * NT + t];
        const uavmpc_real *row = uavmpc_qp_B + b * NZ;
        for (int j = uavmpc_qp_B_start[b]; j < NZ; ++j) m[j] += c * row[j];
    }
}

static uavmpc_real row_norm(uavmpc_qp_work *work, int i) {
    if (work->nrm[i] < 0) {
        const uavmpc_real *c = coef_in(work->s, i);
        const uavmpc_real *g = uavmpc_qp_row_gram + i * NT * NT;
        uavmpc_real s = 0.0;
        for (int a = 0; a < NT; ++a)
            for (int b = 0; b < NT; ++b) s += c[a] * c[b] * g[a * NT + b];
        work->nrm[i] = sqrt(s > 0 ? s : 0);
    }
    return work->nrm[i];
}

/* ---- LDL' of M_W M_W' ------------------------------------------------------------------ */

/* Pivot of appending the scratch's mnew to W; fills row nw of L (not yet counted in nw). */
static uavmpc_real ldl_append(uavmpc_qp_work *work) {
    uavmpc_qp_scratch *const sc = work->s;
    int n = work->nw;
    uavmpc_real *l = work->L + n * NZ;
    uavmpc_real d = dot(sc->mnew, sc->mnew, NZ);
    for (int k = 0; k < n; ++k) {
        uavmpc_real r = dot(work->Mw + k * NZ, sc->mnew, NZ);
        const uavmpc_real *Lk = work->L + k * NZ;
        for (int c = 0; c < k; ++c) r -= Lk[c] * l[c] * work->D[c];
        l[k] = r / work->D[k];
        d -= l[k] * l[k] * work->D[k];
    }
    return d;
}

static void ws_push(uavmpc_qp_work *work, int row, int side, uavmpc_real pivot, uavmpc_real lam) {
    uavmpc_qp_scratch *const sc = work->s;
    int n = work->nw;
    memcpy(work->Mw + n * NZ, sc->mnew, NZ * sizeof(uavmpc_real));
    work->D[n] = pivot;
    work->ws_row[n] = row;
    work->ws_side[n] = (signed char)side;
    work->lam[n] = lam;
    sc->in_ws[row] = (signed char)side;
    memcpy(work->ws_coef + n * NT, coef_in(sc, row), NT * sizeof(uavmpc_real));
    work->nw = n + 1;
}

/* Remove entry j of W: rank-one update of the trailing factor, then shift. */
static void ws_remove(uavmpc_qp_work *work, int j) {
    uavmpc_qp_scratch *const sc = work->s;
    int n = work->nw;
    uavmpc_real *L = work->L, *D = work->D, *z = sc->tmp;
    uavmpc_real alpha = D[j];
    for (int r = j + 1; r < n; ++r) z[r] = L[r * NZ + j];
    for (int k = j + 1; k < n; ++k) {
        uavmpc_real p = z[k], dbar = D[k] + alpha * p * p;
        uavmpc_real beta = p * alpha / dbar;
        alpha = D[k] * alpha / dbar;
        D[k] = dbar;
        for (int r = k + 1; r < n; ++r) {
            z[r] -= p * L[r * NZ + k];
            L[r * NZ + k] += beta * z[r];
        }
    }
    sc->in_ws[work->ws_row[j]] = 0;
    for (int r = j; r < n - 1; ++r) {
        uavmpc_real *dst = L + r * NZ;
        const uavmpc_real *src = L + (r + 1) * NZ;
        for (int c = 0; c < j; ++c) dst[c] = src[c];
        for (int c = j; c < r; ++c) dst[c] = src[c + 1];
        D[r] = D[r + 1];
        memcpy(work->Mw + r * NZ, work->Mw + (r + 1) * NZ, NZ * sizeof(uavmpc_real));
        work->ws_row[r] = work->ws_row[r + 1];
        work->ws_side[r] = work->ws_side[r + 1];
        work->lam[r] = work->lam[r + 1];
        memcpy(work->ws_coef + r * NT, work->ws_coef + (r + 1) * NT, NT * sizeof(uavmpc_real));
    }
    work->nw = n - 1;
}

/* x = L'^-1 x in place, for the current working set */
static void ldl_back(const uavmpc_qp_work *work, uavmpc_real *x) {
    /* by rows of L (contiguous), each finished x[r] subtracted from the ones before it */
    for (int r = work->nw - 1; r > 0; --r) {
        const uavmpc_real *Lr = work->L + r * NZ, xr = x[r];
        for (int c = 0; c < r; ++c) x[c] -= Lr[c] * xr;
    }
}

/* x = (L D L')^-1 rhs, for the current working set */
static void ldl_solve(const uavmpc_qp_work *work, const uavmpc_real *rhs, uavmpc_real *x) {
    int n = work->nw;
    for (int k = 0; k < n; ++k) {
        const uavmpc_real *Lk = work->L + k * NZ;
        uavmpc_real s = rhs[k];
        for (int c = 0; c < k; ++c) s -= Lk[c] * x[c];
        x[k] = s;
    }
    for (int k = 0; k < n; ++k) x[k] /= work->D[k];
    ldl_back(work, x);
}

/* A row with lo == hi (a slack fixed at 0 in hard mode) is an equality: its multiplier
 * may take either sign, so it never blocks a dual step and never leaves W. */
static int is_equality(const uavmpc_qp_work *work, int row) {
    uavmpc_qp_scratch *const sc = work->s;
    return sc->lo[row] == sc->hi[row];
}

/* The bound of a working-set row in the least-distance variables, lo/hi minus the row at
 * z*; computed when the row first enters W in a solve (most rows never do, and the
 * violation check works on the full basis values y0 + dy against lo/hi instead). */
static uavmpc_real active_bound(uavmpc_qp_work *work, int row, int side) {
    uavmpc_qp_scratch *const sc = work->s;
    if (!sc->shifted[row]) {
        uavmpc_real g = row_value(work, row, sc->y0);
        sc->dlo[row] = sc->lo[row] - g;
        sc->dhi[row] = sc->hi[row] - g;
        sc->shifted[row] = 1;
    }
    return side > 0 ? sc->dhi[row] : sc->dlo[row];
}

static int bound_is_finite(const uavmpc_qp_work *work, int row, int side) {
    uavmpc_qp_scratch *const sc = work->s;
    return isfinite(side > 0 ? sc->hi[row] : sc->lo[row]);
}

/* ---- primal check ---------------------------------------------------------------------- */

/* u = -M_W' lam, the least-distance point of the current multipliers */
static void primal_u(uavmpc_qp_work *work) {
    uavmpc_real *restrict u = work->s->u;
    const uavmpc_real *restrict m = work->Mw;
    memset(u, 0, NZ * sizeof(uavmpc_real));
    for (int k = 0; k < work->nw; ++k, m += NZ) {
        uavmpc_real lk = work->lam[k];
        for (int j = 0; j < NZ; ++j) u[j] -= lk * m[j];
    }
}

/* w = R^-1 u and the basis values y of the point z* + w, simulated from x0 (one pass,
 * not y0 plus the increments of w) */
static void primal_basis(uavmpc_qp_work *work) {
    uavmpc_qp_scratch *const sc = work->s;
    /* w = R^-1 u (upper triangular) */
    for (int i = 0; i < NZ; ++i)
        sc->w[i] = dot(uavmpc_qp_Rinv + i * NZ + i, sc->u + i, uavmpc_qp_Rinv_end[i] - i);
    uavmpc_real z[NZ];
    for (int j = 0; j < NZ; ++j) z[j] = sc->zstar[j] + sc->w[j];
    basis_values(work, z, sc->x0, sc->y);
}

/* Keep row i, at distance dist, among the UAVMPC_QP_CANDIDATES most violated (sorted, the
 * first of equals first). */
static void keep_candidate(uavmpc_qp_work *work, int i, uavmpc_real dist) {
    uavmpc_qp_scratch *const sc = work->s;
    int q;
    if (sc->ncand < UAVMPC_QP_CANDIDATES)
        q = sc->ncand++;
    else if (dist > sc->cand_dist[UAVMPC_QP_CANDIDATES - 1])
        q = UAVMPC_QP_CANDIDATES - 1;
    else
        return;
    for (; q > 0 && sc->cand_dist[q - 1] < dist; --q) {
        sc->cand[q] = sc->cand[q - 1];
        sc->cand_dist[q] = sc->cand_dist[q - 1];
        sc->cand_formed[q] = 0;
    }
    sc->cand[q] = i;
    sc->cand_dist[q] = dist;
    sc->cand_formed[q] = 0;
}

/* A row of the full check past primal_tol (viol NaN: a NaN bound of a one-sided row) */
static int check_violated(uavmpc_qp_work *work, int i, uavmpc_real viol) {
    uavmpc_qp_scratch *const sc = work->s;
    if (isnan(viol)) return 1;
    if (sc->in_ws[i] || sc->excluded[i]) return 0;
    uavmpc_real nrm = row_norm(work, i);
    if (nrm > 0) keep_candidate(work, i, viol / nrm);
    return 0;
}

/* The rows of a block of the check: value v of row i (coefficients c, basis b of its term 0,
 * y1, y2 the block's shared basis values of terms 1 and 2), then its violation. */
#define CHECK_BLOCK(VALUE, VIOL)                                                                   \
    for (int i = first; i < end; ++i) {                                                            \
        const uavmpc_real *c = coef + (i - first) * NT, v = (VALUE);                               \
        uavmpc_real viol = (VIOL);                                                                 \
        if (!(viol <= tol) && check_violated(work, i, viol)) return -2;                            \
    }
#define V1 (c[0] * y[b0[i * NT]])
#define V2 (c[0] * y[b0[i * NT]] + c[1] * y1)
#define V3 (c[0] * y[b0[i * NT]] + c[1] * y1 + c[2] * y2)
#define ONE_SIDED (v - hi[i])
#define TWO_SIDED (v - hi[i] > lo[i] - v ? v - hi[i] : lo[i] - v)

/* Most violated row not in W, checked on every row by the blocks of uavmpc_qp_blocks (the
 * basis values shared by a block loaded once, no work on structurally zero terms); returns
 * its index (side in *side), -1 if none, -2 if a bound is NaN. The most violated ones are
 * kept as candidates for the next iterations. */
static int most_violated(uavmpc_qp_work *work, int *side) {
    uavmpc_qp_scratch *const sc = work->s;
    const uavmpc_real tol = work->settings.primal_tol, *y = sc->y;
    const uavmpc_real *lo = sc->lo, *hi = sc->hi;
    const int *b0 = uavmpc_qp_row_basis;
    sc->ncand = 0;
    /* branch-free but for the rare violated row (disabled rows have infinite bounds and are
     * never violated; the rows of W are screened out after the test) */
    for (const int *blk = uavmpc_qp_blocks; blk < uavmpc_qp_blocks + UAVMPC_NBLOCKS * BLK_SIZE;
         blk += BLK_SIZE) {
        const int first = blk[BLK_FIRST], end = first + blk[BLK_ROWS];
        const uavmpc_real *coef = coef_in(sc, first); /* the block's rows, one after another */
        const uavmpc_real y1 = blk[BLK_B1] >= 0 ? y[blk[BLK_B1]] : 0;
        const uavmpc_real y2 = blk[BLK_B2] >= 0 ? y[blk[BLK_B2]] : 0;
        const int kind = 2 * blk[BLK_TERMS] + blk[BLK_ONE_SIDED];
        switch (kind) {
        case 2:
            CHECK_BLOCK(V1, TWO_SIDED) break;
        case 3:
            CHECK_BLOCK(V1, ONE_SIDED) break;
        case 4:
            CHECK_BLOCK(V2, TWO_SIDED) break;
        case 5:
            CHECK_BLOCK(V2, ONE_SIDED) break;
        case 6:
            CHECK_BLOCK(V3, TWO_SIDED) break;
        default:
            CHECK_BLOCK(V3, ONE_SIDED) break;
        }
    }
    if (sc->ncand == 0) return -1;
    int best = sc->cand[0];
    uavmpc_real v = row_value(work, best, sc->y);
    *side = v - sc->hi[best] > sc->lo[best] - v ? 1 : -1;
    return best;
}
#undef CHECK_BLOCK
#undef V1
#undef V2
#undef V3
#undef ONE_SIDED
#undef TWO_SIDED

/* Candidate q's row of M, formed when first needed after the full check that found it */
static const uavmpc_real *candidate_row(uavmpc_qp_work *work, int q) {
    uavmpc_qp_scratch *const sc = work->s;
    uavmpc_real *m = sc->cand_m + q * NZ;
    if (!sc->cand_formed[q]) {
        form_row(work, sc->cand[q], m);
        sc->cand_formed[q] = 1;
    }
    return m;
}

/* Partial pricing (the candidate lists of the simplex method, e.g. Maros 2003, ch. 9): the
 * most violated of the candidates of the last full check, by their rows of M at u; -1 if
 * none is violated, and a full check follows. Any violated row gives a dual step (Goldfarb
 * and Idnani 1983), and optimality is only declared after a full check. Returns the
 * candidate's place in the list (its row in the scratch's cand). */
static int violated_candidate(uavmpc_qp_work *work, int *side) {
    uavmpc_qp_scratch *const sc = work->s;
    int best = -1;
    uavmpc_real best_dist = 0.0, tol = work->settings.primal_tol;
    for (int q = 0; q < sc->ncand; ++q) {
        int i = sc->cand[q];
        if (sc->in_ws[i] || sc->excluded[i]) continue;
        uavmpc_real mu = dot(candidate_row(work, q), sc->u, NZ);
        uavmpc_real viol_hi = mu - active_bound(work, i, 1),
                    viol_lo = active_bound(work, i, -1) - mu;
        uavmpc_real viol = viol_hi > viol_lo ? viol_hi : viol_lo;
        if (viol <= tol) continue;
        uavmpc_real dist = viol / work->nrm[i];
        if (dist > best_dist) {
            best_dist = dist;
            best = q;
            *side = viol_hi > viol_lo ? 1 : -1;
        }
    }
    return best;
}

/* Whether row i holds at the current point to feasibility_check_tol, relative to the
 * half-width of a two-sided row narrower than 2 (an input bound of 0.015 must not pass
 * 1e-2 off in float), never below primal_tol */
static int row_holds(const uavmpc_qp_work *work, int i) {
    const uavmpc_qp_scratch *sc = work->s;
    uavmpc_real v = row_value(work, i, sc->y), half = UAVMPC_R(0.5) * (sc->hi[i] - sc->lo[i]);
    uavmpc_real tol = work->settings.feasibility_check_tol * (half < 1 ? half : 1);
    if (tol < work->settings.primal_tol) tol = work->settings.primal_tol;
    return !(v - sc->hi[i] > tol || sc->lo[i] - v > tol);
}

/* The working-set rows hold as equalities only as far as the LDL' solve is accurate: check
 * them too before calling a point optimal (an ill-conditioned W must not pass silently). */
static int working_set_holds(const uavmpc_qp_work *work) {
    for (int k = 0; k < work->nw; ++k)
        if (!row_holds(work, work->ws_row[k])) return 0;
    for (int i = 0; i < NR && work->s->nexcluded > 0; ++i) /* and the rows set aside */
        if (work->s->excluded[i] && !row_holds(work, i)) return 0;
    return 1;
}

/* Multipliers that run off along a dual ray, M_W' lam ~ 0 with b_W' lam < 0 (a Farkas
 * certificate), prove the constraints infeasible; rounding can otherwise hide the
 * unbounded dual step and make the iterations cycle. Checked once |lam| is huge. */
static int dual_ray(uavmpc_qp_work *work) {
    int n = work->nw;
    uavmpc_real lmax = 0.0, bmax = 0.0, mmax = 0.0, blam = 0.0, rmax = 0.0;
    for (int k = 0; k < n; ++k) {
        uavmpc_real a = fabs(work->lam[k]);
        lmax = a > lmax ? a : lmax;
    }
    if (lmax < UAVMPC_R(1e10)) return 0;
    for (int k = 0; k < n; ++k) {
        uavmpc_real b = active_bound(work, work->ws_row[k], work->ws_side[k]);
        bmax = fmax(bmax, fabs(b));
        blam += b * work->lam[k];
    }
    for (int j = 0; j < NZ; ++j) {
        uavmpc_real r = 0.0;
        for (int k = 0; k < n; ++k) {
            r += work->lam[k] * work->Mw[k * NZ + j];
            mmax = fmax(mmax, fabs(work->Mw[k * NZ + j]));
        }
        rmax = fmax(rmax, fabs(r));
    }
    return rmax <= UAVMPC_TOL(1e-8, 1e-4) * lmax * mmax &&
           blam < -UAVMPC_TOL(1e-8, 1e-4) * lmax * bmax;
}

/* ---- the dual iterations --------------------------------------------------------------- */

/* Step t in [0, 1) from lam towards lam* at which the first wrong-signed multiplier of
 * lam* reaches zero; returns its entry, or -1 if lam* has the right signs. */
static int ratio_test(const uavmpc_qp_work *work, uavmpc_real *t_out) {
    int block = -1;
    uavmpc_real t_min = 1.0;
    for (int k = 0; k < work->nw; ++k) {
        uavmpc_real s = work->ws_side[k], target = s * work->s->lam_star[k];
        if (target >= -work->settings.dual_tol || is_equality(work, work->ws_row[k])) continue;
        uavmpc_real now = s * work->lam[k];
        uavmpc_real t = now / (now - target);
        if (t < t_min) {
            t_min = t;
            block = k;
        }
    }
    *t_out = t_min;
    return block;
}

/* Add row (new, side) whose M-row is in mnew. Returns status. */
static int add_row(uavmpc_qp_work *work, int row, int side) {
    uavmpc_qp_scratch *const sc = work->s;
    uavmpc_real nrm2 = dot(sc->mnew, sc->mnew, NZ);
    uavmpc_real lam_new = 0.0;
    for (;;) {
        uavmpc_real pivot = ldl_append(work);
        if (work->nw < NZ && pivot > work->settings.zero_tol * nrm2) {
            ws_push(work, row, side, pivot, lam_new);
            return UAVMPC_QP_OPTIMAL;
        }
        /* dependent: mnew = M_W' q with q = (M_W M_W')^-1 M_W mnew = L'^-1 l, l the row
         * ldl_append just computed; move lam_new by side * t and lam_W by -side * t q */
        int n = work->nw;
        uavmpc_real *dir = sc->tmp;
        memcpy(dir, work->L + n * NZ, n * sizeof(uavmpc_real));
        ldl_back(work, dir);
        for (int k = 0; k < n; ++k) dir[k] *= -side;
        int block = -1;
        uavmpc_real t_min = INFINITY;
        for (int k = 0; k < n; ++k) {
            uavmpc_real sd = work->ws_side[k] * dir[k];
            if (sd >= -work->settings.dual_tol || is_equality(work, work->ws_row[k])) continue;
            uavmpc_real tk = -(work->ws_side[k] * work->lam[k]) / sd;
            if (tk < t_min) {
                t_min = tk;
                block = k;
            }
        }
        if (block < 0) return UAVMPC_QP_INFEASIBLE;
        uavmpc_real t = t_min < 0 ? 0 : t_min;
        for (int k = 0; k < n; ++k) work->lam[k] += t * dir[k];
        lam_new += side * t;
        work->lam[block] = 0.0;
        ws_remove(work, block);
    }
}

/* The previous working set's factorisation still holds if its rows are unchanged (their
 * M-rows depend only on the coefficients; the bounds do not enter the factorisation). */
static int same_rows(const uavmpc_qp_work *work) {
    for (int k = 0; k < work->nw; ++k) {
        int row = work->ws_row[k];
        if (!bound_is_finite(work, row, work->ws_side[k])) return 0;
        if (memcmp(coef_in(work->s, row), work->ws_coef + k * NT, NT * sizeof(uavmpc_real)) != 0)
            return 0;
    }
    return 1;
}

static void hot_start(uavmpc_qp_work *work) {
    uavmpc_qp_scratch *const sc = work->s;
    if (work->nw > 0 && same_rows(work)) {
        for (int k = 0; k < work->nw; ++k) {
            sc->in_ws[work->ws_row[k]] = work->ws_side[k];
            work->lam[k] = 0.0;
        }
        return;
    }
    work->nw = 0;
    for (int k = 0; k < work->prev_nw; ++k) {
        int row = work->prev_row[k], side = work->prev_side[k];
        if (!bound_is_finite(work, row, side) || sc->in_ws[row]) continue;
        form_row(work, row, sc->mnew);
        uavmpc_real nrm2 = dot(sc->mnew, sc->mnew, NZ);
        if (nrm2 <= 0) continue;
        uavmpc_real pivot = ldl_append(work);
        if (work->nw < NZ && pivot > work->settings.zero_tol * nrm2)
            ws_push(work, row, side, pivot, 0.0);
    }
}

/* The first working set of a stream (or after a reset): the slacks at their lower bound 0,
 * where the L1 penalty keeps them unless a soft row must give (z* has every slack < 0,
 * so a cold start adds these rows first, one full check each). */
static void first_working_set(uavmpc_qp_work *work) {
    const int first = (UAVMPC_NX + UAVMPC_NU) * UAVMPC_HORIZON; /* basis index of slack 0 */
    work->prev_nw = 0;
    for (int i = 0; i < NR; ++i) {
        const int *b = uavmpc_qp_row_basis + i * NT;
        int slack = b[0] >= first && b[0] < first + NZ - UAVMPC_NU * UAVMPC_HORIZON;
        for (int t = 1; t < NT; ++t) slack = slack && b[t] == b[0];
        if (!slack || work->prev_nw == NZ) continue;
        work->prev_row[work->prev_nw] = i;
        work->prev_side[work->prev_nw++] = -1;
    }
}

/* deadline: uavmpc_clock_s() past which the solve gives up, if timed (an int: a float build
 * then does no double arithmetic per iteration unless it has a budget) */
static int iterate(uavmpc_qp_work *work, int *iterations, int timed, double deadline) {
    uavmpc_qp_scratch *const sc = work->s;
    uavmpc_real *b = sc->tmp;
    for (int it = 0; it < work->settings.max_iter; ++it) {
        int n = work->nw;
        *iterations = it;
        if (timed && uavmpc_clock_s() > deadline) return UAVMPC_QP_TIME_LIMIT;
        if (dual_ray(work)) return UAVMPC_QP_INFEASIBLE;
        for (int k = 0; k < n; ++k) b[k] = -active_bound(work, work->ws_row[k], work->ws_side[k]);
        ldl_solve(work, b, sc->lam_star);
        uavmpc_real t;
        int block = ratio_test(work, &t);
        if (block >= 0) {
            for (int k = 0; k < n; ++k) work->lam[k] += t * (sc->lam_star[k] - work->lam[k]);
            ws_remove(work, block);
            continue;
        }
        memcpy(work->lam, sc->lam_star, n * sizeof(uavmpc_real));
        primal_u(work);
        int side = 0, q = violated_candidate(work, &side);
        if (q < 0) {
            primal_basis(work);
            int best = most_violated(work, &side);
            if (best == -2) return UAVMPC_QP_INVALID;
            q = best >= 0 ? 0 : -1;
        }
        if (q < 0) return working_set_holds(work) ? UAVMPC_QP_OPTIMAL : UAVMPC_QP_NUMERICAL;
        int row = sc->cand[q];
        /* a row entering W a seventh time is cycling on rounding (in float, of the z-space
         * prediction): it is set aside for this solve, and must hold to
         * feasibility_check_tol at the end (working_set_holds) */
        if (++sc->entered[row] > MAX_ENTRIES) {
            sc->excluded[row] = 1;
            sc->nexcluded++;
            continue;
        }
        memcpy(sc->mnew, candidate_row(work, q), NZ * sizeof(uavmpc_real));
        int status = add_row(work, row, side);
        if (status != UAVMPC_QP_OPTIMAL) return status;
    }
    *iterations = work->settings.max_iter;
    return UAVMPC_QP_MAX_ITER;
}

/* A slack is z* + w with |z*| = weight / slack_quadratic (up to 1e4): one that rounding
 * leaves within primal_tol of zero is zero (its L1 weight, up to 1e8, would otherwise
 * show 1e-12 of rounding as 1e-4 of cost). */
static void snap_slacks(const uavmpc_qp_work *work, uavmpc_real *z, uavmpc_real *y) {
    const int first = UAVMPC_NU * UAVMPC_HORIZON, in_y = (UAVMPC_NX + UAVMPC_NU) * UAVMPC_HORIZON;
    for (int g = 0; g < NZ - first; ++g) {
        if (fabs(z[first + g]) <= work->settings.primal_tol) {
            z[first + g] = 0.0;
            if (y != NULL) y[in_y + g] = 0.0;
        }
    }
}

int uavmpc_qp_solve(uavmpc_qp_work *work, const uavmpc_real *p, uavmpc_real *z, uavmpc_real *y,
                    uavmpc_qp_info *info) {
    return uavmpc_qp_solve_in(work, NULL, p, z, y, info);
}

int uavmpc_qp_solve_in(uavmpc_qp_work *work, uavmpc_qp_scratch *scratch, const uavmpc_real *p,
                       uavmpc_real *z, uavmpc_real *y, uavmpc_qp_info *info) {
    uavmpc_qp_scratch *const sc = work->s = scratch != NULL ? scratch : &work->own;
    double t0 = uavmpc_clock_s(), budget = work->settings.time_budget_s;
    int iterations = 0;
    int status = setup(work, p);
    if (status == UAVMPC_QP_OPTIMAL) {
        if (work->settings.hot_start) {
            if (work->prev_nw == 0) first_working_set(work);
            hot_start(work);
        } else {
            work->nw = 0;
        }
        status = iterate(work, &iterations, budget > 0, t0 + budget);
    }
    if (status == UAVMPC_QP_OPTIMAL) {
        for (int j = 0; j < NZ; ++j) z[j] = sc->zstar[j] + sc->w[j];
        if (y != NULL) memcpy(y, sc->y, NB * sizeof(uavmpc_real));
        snap_slacks(work, z, y);
        work->prev_nw = work->nw;
        memcpy(work->prev_row, work->ws_row, work->nw * sizeof(int));
        memcpy(work->prev_side, work->ws_side, work->nw * sizeof(signed char));
    } else {
        /* a failed working set would poison the next hot start; past the iteration cap or
         * the time budget the last optimal one is kept (a cold start would cost more and
         * stop again under a tight guard) */
        work->nw = 0;
        if (status != UAVMPC_QP_MAX_ITER && status != UAVMPC_QP_TIME_LIMIT) uavmpc_qp_reset(work);
    }
    if (info != NULL) {
        info->status = status;
        info->iterations = iterations;
        info->n_active = work->nw;
        info->solve_time_s = uavmpc_clock_s() - t0;
    }
    return status;
}
