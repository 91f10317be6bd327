/* Copied from codegen/csrc/qp_solver.h by uavmpc-codegen: edit it there. */
/* uavmpc: dual active-set solver for the condensed MPC QP of eq. (23).
 *
 * Problem (sizes fixed at code generation, see uavmpc_config.h):
 *     min_z 1/2 z'Hz + f(p)'z   s.t.  lo_i(p) <= sum_t coef_it(p) y_b(it)(z) <= hi_i(p)
 * where y(z) = S z + T p are the basis values (predicted states, inputs, slacks).
 * H = R'R is factorised at code generation; with u = R (z - z*) the problem becomes the
 * least-distance problem min 1/2 |u|^2 s.t. dlo <= M u <= dhi, solved by a dual active-set
 * method with a recursive LDL' factorisation of M_W M_W' (the method of DAQP, Arnstrom,
 * Bemporad and Axehill, IEEE TAC 2022), hot-started from the previous solve's working set.
 *
 * No heap: all memory is in uavmpc_qp_work, which the caller allocates once.
 * Not thread-safe per workspace; use one workspace per agent or thread.
 */
#ifndef UAVMPC_QP_SOLVER_H
#define UAVMPC_QP_SOLVER_H

#include <stddef.h>

#include "uavmpc_config.h"
#include "uavmpc_platform.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Rows a full violation check keeps as the next ones to try (see qp_solver.c). */
#ifndef UAVMPC_QP_CANDIDATES
#define UAVMPC_QP_CANDIDATES 8
#endif

/* Solver status, also in uavmpc_qp_info.status. */
#define UAVMPC_QP_OPTIMAL 0
#define UAVMPC_QP_INFEASIBLE 1 /* the (hard) constraints admit no solution */
#define UAVMPC_QP_MAX_ITER 2   /* iteration limit reached */
#define UAVMPC_QP_INVALID 3    /* NaN in the parameters, or a row with lo > hi */
#define UAVMPC_QP_NUMERICAL 4  /* numerical breakdown: the final point fails its own check */
#define UAVMPC_QP_TIME_LIMIT 5 /* settings.time_budget_s ran out */

typedef struct {
    int status;
    int iterations;      /* active-set changes */
    int n_active;        /* size of the final working set */
    double solve_time_s; /* time inside uavmpc_qp_solve, by uavmpc_clock_s() */
} uavmpc_qp_info;

/* The worst-case guard is max_iter and time_budget_s: past either the solve stops with
 * UAVMPC_QP_MAX_ITER or UAVMPC_QP_TIME_LIMIT and writes nothing; the caller falls back
 * (the agent: the previous plan shifted by one step, else hover). */
typedef struct {
    int max_iter;           /* active-set changes allowed per solve */
    double time_budget_s;   /* <= 0: none; checked once per iteration through uavmpc_clock_s */
    uavmpc_real primal_tol; /* allowed row violation, in the rows' units */
    uavmpc_real feasibility_check_tol; /* allowed violation of a working-set row at the end
                                        * (times the half-width of a row narrower than 2) */
    uavmpc_real dual_tol;              /* allowed wrong-sign multiplier */
    uavmpc_real zero_tol;              /* relative pivot below which a row counts as dependent */
    int hot_start;                     /* 1: start from the previous working set, 0: cold */
} uavmpc_qp_settings;

/* What one solve computes and leaves behind unread (all of it set again before it is read
 * in the next): a workspace holds its own, and solves done one after another on one
 * thread may share one (uavmpc_qp_solve_in), which keeps it in cache across agents. */
typedef struct {
    uavmpc_real zstar[UAVMPC_NZ];
    uavmpc_real y0[UAVMPC_NBASIS]; /* basis values at z* */
    uavmpc_real x0[UAVMPC_NX];     /* the initial state of this solve */
    uavmpc_real y[UAVMPC_NBASIS];  /* basis values y0 + dy of the current point */
    /* the coefficients of the rows that depend on p (uavmpc_qp_coef_slot) */
    uavmpc_real coef[(UAVMPC_NVARYING > 0 ? UAVMPC_NVARYING : 1) * UAVMPC_TERMS];
    uavmpc_real lo[UAVMPC_NROWS], hi[UAVMPC_NROWS];
    uavmpc_real dlo[UAVMPC_NROWS], dhi[UAVMPC_NROWS]; /* valid where shifted[i] */
    signed char shifted[UAVMPC_NROWS];
    uavmpc_real u[UAVMPC_NZ], w[UAVMPC_NZ];
    signed char in_ws[UAVMPC_NROWS];
    signed char excluded[UAVMPC_NROWS];  /* set aside for this solve against cycling */
    int nexcluded;                       /* rows set aside in this solve */
    unsigned char entered[UAVMPC_NROWS]; /* times each row entered W in this solve */
    /* partial pricing: the most violated rows of the last full check, tried first */
    int ncand;
    int cand[UAVMPC_QP_CANDIDATES];
    uavmpc_real cand_dist[UAVMPC_QP_CANDIDATES];
    signed char cand_formed[UAVMPC_QP_CANDIDATES];        /* cand_m holds its M-row */
    uavmpc_real cand_m[UAVMPC_QP_CANDIDATES * UAVMPC_NZ]; /* their rows of M = A R^-1 */
    uavmpc_real lam_star[UAVMPC_NZ], tmp[UAVMPC_NZ], mnew[UAVMPC_NZ];
    /* CasADi function work */
    const uavmpc_real *cas_arg[UAVMPC_CASADI_SZ_ARG];
    uavmpc_real *cas_res[UAVMPC_CASADI_SZ_RES];
    UAVMPC_CASADI_INT cas_iw[UAVMPC_CASADI_SZ_IW];
    uavmpc_real cas_w[UAVMPC_CASADI_SZ_W];
} uavmpc_qp_scratch;

typedef struct {
    uavmpc_qp_settings settings;
    uavmpc_qp_scratch *s; /* the scratch of the solve under way: own, or shared */
    uavmpc_qp_scratch own;
    /* kz0 + the set points' share of z*, for the set points in kz_set_p (if kz_set_valid) */
    uavmpc_real kz_set[UAVMPC_NZ];
    uavmpc_real kz_set_p[UAVMPC_NKP - UAVMPC_NKP_MOVING + 1];
    int kz_set_valid;
    uavmpc_real nrm[UAVMPC_NROWS]; /* |M_i|, computed lazily (< 0: not yet) */
    /* working set and its factorisation, kept for the next solve */
    int nw;
    int ws_row[UAVMPC_NZ];
    signed char ws_side[UAVMPC_NZ];                /* +1 upper bound active, -1 lower */
    uavmpc_real ws_coef[UAVMPC_NZ * UAVMPC_TERMS]; /* the rows' coefficients when they entered */
    uavmpc_real Mw[UAVMPC_NZ * UAVMPC_NZ];
    uavmpc_real L[(UAVMPC_NZ + 1) * UAVMPC_NZ]; /* one spare row: a full W's dependent candidate */
    uavmpc_real D[UAVMPC_NZ + 1];
    uavmpc_real lam[UAVMPC_NZ];
    /* hot start: the last optimal working set */
    int prev_nw;
    int prev_row[UAVMPC_NZ];
    signed char prev_side[UAVMPC_NZ];
} uavmpc_qp_work;

size_t uavmpc_qp_work_size(void);
size_t uavmpc_qp_scratch_size(void);
void uavmpc_qp_init(uavmpc_qp_work *work);
/* Forget the hot-start working set (done after a failed solve, except past max_iter or
 * time_budget_s, which keep the last optimal one). */
void uavmpc_qp_reset(uavmpc_qp_work *work);

/* Solve for parameters p (layout in manifest.json / UAVMPC_P_*). On UAVMPC_QP_OPTIMAL writes
 * z (UAVMPC_NZ: inputs v_0..v_{Np-1} then slacks) and, if y is not NULL, the basis values
 * (UAVMPC_NBASIS: x_1..x_Np, v_0..v_{Np-1}, slacks). On any other status z and y are
 * left untouched. info may be NULL. Returns the status. */
int uavmpc_qp_solve(uavmpc_qp_work *work, const uavmpc_real *p, uavmpc_real *z, uavmpc_real *y,
                    uavmpc_qp_info *info);
/* uavmpc_qp_solve with the scratch of the solve in *scratch (NULL: the workspace's own); the
 * result is the same. */
int uavmpc_qp_solve_in(uavmpc_qp_work *work, uavmpc_qp_scratch *scratch, const uavmpc_real *p,
                       uavmpc_real *z, uavmpc_real *y, uavmpc_qp_info *info);

/* The inequality rows (23d-f) for p: coefficients (UAVMPC_NROWS x UAVMPC_TERMS, row-major,
 * on the basis values uavmpc_qp_row_basis names) and bounds, from which the standard forms
 * for other solvers are assembled (uavmpc.forms). Returns nonzero if the kernel failed. */
int uavmpc_qp_rows(uavmpc_qp_work *work, const uavmpc_real *p, uavmpc_real *coef, uavmpc_real *lo,
                   uavmpc_real *hi);

/* SHA-256 of the model and design this code was generated for. */
const char *uavmpc_design_digest(void);

#ifdef __cplusplus
}
#endif

#endif
