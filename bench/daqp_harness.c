/* Benchmark harness for DAQP (built at benchmark time against DAQP's own C sources, see
 * bench/peers.py; not part of the generated solvers).
 *
 * One DAQP workspace is set up once on the first QP of a stream; every later QP of the stream
 * is handed over with dqb_step, hot-started from the previous working set, in one of two
 * wirings, each timed inside C with CLOCK_MONOTONIC:
 *
 *   DQB_UPDATE   daqp_update_ldp(UPDATE_M | UPDATE_v | UPDATE_d) then daqp_solve: DAQP's
 *                public API (M = A R^-1 is rebuilt every time, the working set is
 *                re-activated from the constraints' `sense` flags and refactorised);
 *   DQB_CHANGED  only the rows of A that differ from the previous QP get their row of M
 *                (and its normalisation) recomputed, then v and d are updated through the
 *                API; the working set is refactorised only if one of its rows changed.
 *                This is what a hand-written wrapper can do that DAQP's API does not.
 *
 * The time of the update and of daqp_solve are reported apart, so DQB_UPDATE also gives
 * "daqp_solve alone, with the LDP ready-made".
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "api.h"
#include "auxiliary.h"
#include "constants.h"
#include "daqp.h"
#include "types.h"
#include "utils.h"

#define DQB_UPDATE 0
#define DQB_CHANGED 1

typedef struct {
    DAQPWorkspace work;
    DAQPProblem qp;
    DAQPSettings settings;
    DAQPResult res;
    int *sense;
    double *H, *f, *A, *bu, *bl; /* the problem DAQP sees (qp points here) */
    double *A_prev;              /* A of the previous QP (DQB_CHANGED) */
    double *x, *lam, *tmp;
} dqb;

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void free_buffers(dqb *b) {
    free(b->H), free(b->f), free(b->A), free(b->A_prev), free(b->bu), free(b->bl);
    free(b->sense), free(b->x), free(b->lam), free(b->tmp);
    free(b);
}

static void load(dqb *b, const double *f, const double *A, const double *bu, const double *bl) {
    int n = b->qp.n, m = b->qp.m, ms = b->qp.ms;
    memcpy(b->f, f, (size_t)n * sizeof(double));
    memcpy(b->A, A, (size_t)(m - ms) * n * sizeof(double));
    memcpy(b->bu, bu, (size_t)m * sizeof(double));
    memcpy(b->bl, bl, (size_t)m * sizeof(double));
}

/* Set up on the first QP (H constant for the whole stream). primal_tol <= 0: DAQP's default.
 * Returns NULL if DAQP's setup fails. */
void *dqb_new(int n, int m, int ms, const double *H, const double *f, const double *A,
              const double *bu, const double *bl, double primal_tol) {
    dqb *b = calloc(1, sizeof(dqb));
    size_t mA = (size_t)(m - ms) * n;
    b->H = malloc((size_t)n * n * sizeof(double));
    b->f = malloc((size_t)n * sizeof(double));
    b->A = malloc(mA * sizeof(double));
    b->A_prev = malloc(mA * sizeof(double));
    b->bu = malloc((size_t)m * sizeof(double));
    b->bl = malloc((size_t)m * sizeof(double));
    b->sense = calloc((size_t)m, sizeof(int));
    b->x = malloc((size_t)n * sizeof(double));
    b->lam = malloc((size_t)m * sizeof(double));
    b->tmp = malloc((size_t)n * sizeof(double));
    memcpy(b->H, H, (size_t)n * n * sizeof(double));
    b->qp = (DAQPProblem){.n = n, .m = m, .ms = ms, .H = b->H, .f = b->f, .A = b->A,
                          .bupper = b->bu, .blower = b->bl, .sense = b->sense};
    load(b, f, A, bu, bl);
    memcpy(b->A_prev, A, mA * sizeof(double));
    daqp_default_settings(&b->settings);
    if (primal_tol > 0) b->settings.primal_tol = primal_tol;
    b->work.settings = &b->settings;
    b->res.x = b->x;
    b->res.lam = b->lam;
    if (setup_daqp(&b->qp, &b->work, NULL) < 0) { /* DAQP freed its own part */
        free_buffers(b);
        return NULL;
    }
    return b;
}

/* Row i (general constraint, 0-based among the m - ms rows) of M = A R^-1, normalised as
 * daqp_update_M + daqp_normalize_M do (R^-1 packed upper triangular, its first ms rows
 * scaled by scaling[0..ms)). Returns 0 if the row is (numerically) zero: the caller then
 * falls back to DAQP's own update, which handles zero rows specially. */
static int form_M_row(dqb *b, int i) {
    DAQPWorkspace *w = &b->work;
    const int n = w->n, ms = w->ms;
    const double *a = b->A + (size_t)i * n;
    double *mrow = w->M + (size_t)i * n, *t = b->tmp, s = 0.0;
    int normalized = (w->state & DAQP_STATE_RINV_NORMALIZED) != 0;
    for (int j = 0; j < n; ++j) t[j] = (normalized && j < ms) ? a[j] / w->scaling[j] : a[j];
    for (int c = 0; c < n; ++c) {
        double acc = 0.0;
        for (int j = 0; j <= c; ++j) acc += t[j] * w->Rinv[DAQP_R_OFFSET(j, n) + c];
        mrow[c] = acc;
        s += acc * acc;
    }
    if (s < w->settings->zero_tol) return 0;
    s = 1.0 / sqrt(s);
    w->scaling[ms + i] = s;
    for (int c = 0; c < n; ++c) mrow[c] *= s;
    return 1;
}

static int update_changed_rows(dqb *b, int *changed) {
    DAQPWorkspace *w = &b->work;
    const int n = w->n, ms = w->ms, mA = w->m - ms;
    int refactor = 0, full = 0;
    *changed = 0;
    for (int i = 0; i < mA; ++i) {
        double *prev = b->A_prev + (size_t)i * n;
        const double *a = b->A + (size_t)i * n;
        if (memcmp(prev, a, (size_t)n * sizeof(double)) == 0) continue;
        ++*changed;
        memcpy(prev, a, (size_t)n * sizeof(double));
        if (w->sense[ms + i] & DAQP_ZERO_ROW || !form_M_row(b, i)) full = 1;
        if (w->sense[ms + i] & DAQP_ACTIVE) refactor = 1;
    }
    if (full) return daqp_update_ldp(DAQP_UPDATE_M | DAQP_UPDATE_v | DAQP_UPDATE_d, w, &b->qp);
    int flag = daqp_update_ldp(DAQP_UPDATE_v | DAQP_UPDATE_d, w, &b->qp);
    if (flag >= 0 && refactor && w->n_active > 0) flag = daqp_reactivate_constraints(w);
    return flag;
}

/* One QP of the stream. Writes x (n), the update and solve times [s], DAQP's iterations and
 * the number of rows of A that changed; returns DAQP's exit flag (> 0: solved). */
int dqb_step(void *handle, int wiring, const double *f, const double *A, const double *bu,
             const double *bl, double *x, double *t_update, double *t_solve, int *iterations,
             int *changed) {
    dqb *b = handle;
    DAQPWorkspace *w = &b->work;
    load(b, f, A, bu, bl);
    double t0 = now_s();
    int flag;
    *changed = -1;
    if (wiring == DQB_CHANGED)
        flag = update_changed_rows(b, changed);
    else
        flag = daqp_update_ldp(DAQP_UPDATE_M | DAQP_UPDATE_v | DAQP_UPDATE_d, w, &b->qp);
    double t1 = now_s();
    if (flag >= 0) {
        daqp_solve(&b->res, w);
        flag = b->res.exitflag;
    }
    double t2 = now_s();
    *t_update = t1 - t0;
    *t_solve = t2 - t1;
    *iterations = w->iterations;
    memcpy(x, b->x, (size_t)w->n * sizeof(double));
    if (flag < 0) { /* a failed working set poisons the next hot start */
        daqp_deactivate_constraints(w);
        daqp_reactivate_constraints(w);
    }
    return flag;
}

void dqb_free(void *handle) {
    dqb *b = handle;
    if (b == NULL) return;
    b->work.settings = NULL; /* ours, not DAQP's to free */
    free_daqp_workspace(&b->work);
    free_daqp_ldp(&b->work);
    free_buffers(b);
}
