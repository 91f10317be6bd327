/* libFuzzer target: the MPC QP (qp_solver.h) and the Chebyshev LP (chebyshev_lp.h) on
 * arbitrary inputs. One input is up to 7 QP solves in a row on one workspace (so the hot
 * start carries from one to the next, as along an agent's samples), each on a parameter
 * vector of UAVMPC_NP reals that is raw bytes or an edit of the last one, then up to 7 LPs
 * on arbitrary rows, with face counts in and out of [0, UAVMPC_MAX_FACES].
 *
 * Build (from the repository root; D = generated or generated/flight, add
 * -DUAVMPC_SINGLE_PRECISION for float; tests/test_fuzz.py does this):
 *
 *     clang -g -O1 -std=c99 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all \
 *         -ID fuzz/fuzz_solvers.c <D's manifest "onboard" sources> D/clock_host.c -lm \
 *         -o fuzz_solvers
 *     ./fuzz_solvers -max_total_time=60 WORK_DIR fuzz/corpus/solvers
 *
 * Checked (abort() on failure, which libFuzzer reports as a crash):
 *   - QP: the status a UAVMPC_QP_*, and info.status the same; on UAVMPC_QP_OPTIMAL every
 *     z (and y, when asked for) finite; on any other status z and y untouched (qp_solver.h);
 *     0 <= info.n_active <= UAVMPC_NZ, info.iterations >= 0;
 *   - LP: the status a UAVMPC_LP_*; on UAVMPC_LP_OPTIMAL the center and radius finite and
 *     the radius >= 0, otherwise both NaN (chebyshev_lp.h); iterations >= 0. The rows are
 *     allocated to exactly max(m, 0) rows, so ASan sees a read past them (for m out of
 *     range the solver must read none).
 *
 * Input format (fuzz_bytes.h: little-endian, zeros past the end; fuzz/make_corpus.py writes
 * it from recorded simulations):
 *
 *   u8 head:  head % 8 QP solves, head / 8 % 8 LPs; bit 6: hot_start = 0
 *   u8 cap:   the QP's max_iter (0: uavmpc_qp_init's default)
 *   each QP:  u8 qkind; qkind % 4: 0 edits of the last p (initially the nominal below),
 *             1 raw: f64 p[UAVMPC_NP], 2 the last p again, 3 edits of the nominal p;
 *             bit 2: y asked for, bit 3: uavmpc_qp_reset before the solve, bit 4: the solve
 *             in a separate scratch (uavmpc_qp_solve_in)
 *             edits: u8 k, then k x { u8 index (mod UAVMPC_NP), u8 op; op % 4: 0: f64 v,
 *             p = v; 1: i16 d, p += d / 4096; 2: i8 s, p *= 1 + s / 128; 3: p = {0, -0,
 *             inf, -inf, NaN, 1e30, -1e30, 1e-310}[op / 4 % 8] }
 *   each LP:  u8 lkind, i8 m, then max(m, 0) rows: lkind & 1: raw: f64 h0, h1, theta; else
 *             u8 a, i16 d: h = s (cos, sin)(2 pi a / 256), theta = s d / 32768 * 15 with
 *             s = 1, or (lkind / 4 % 32) / 4 with lkind & 2 (unnormalised, zero rows);
 *             lkind & 128: iterations = NULL
 *
 * The nominal p: examples/c/main.c's sample (hovering at (-4, 1), its 5-face cell and its
 * Chebyshev center in the paper's 20 m square, lam 0.9, soft constraints), the flight
 * design's further states 0.
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "chebyshev_lp.h"
#include "fuzz_bytes.h"
#include "qp_solver.h"

#define NP UAVMPC_NP
#define NZ UAVMPC_NZ
#define NB UAVMPC_NBASIS
#define SENTINEL ((uavmpc_real)12345.5)

static uavmpc_qp_work work; /* ~100 KB, as on board: static */
static uavmpc_qp_scratch scratch;

static void nominal(uavmpc_real *p) {
    static const double cell_H[10] = {1, 0, 0, 1, -1, 0, 0, -1, 0.6, 0.8};
    static const double cell_theta[5] = {6, 7, 1, 0, 6.5};
    static const double W_H[8] = {1, 0, -1, 0, 0, 1, 0, -1};
    static const double x_max[6] = UAVMPC_STATE_BOUNDS;
    uavmpc_real H[10], theta[5], center[2], radius;
    for (int k = 0; k < 10; ++k) H[k] = (uavmpc_real)cell_H[k];
    for (int k = 0; k < 5; ++k) theta[k] = (uavmpc_real)cell_theta[k];
    if (uavmpc_chebyshev_center(H, theta, 5, center, &radius, NULL) != UAVMPC_LP_OPTIMAL) abort();
    memset(p, 0, NP * sizeof(*p));
    p[UAVMPC_P_X0 + 0] = -4, p[UAVMPC_P_X0 + 1] = 1;
    p[UAVMPC_P_X_OBJ + 0] = center[0], p[UAVMPC_P_X_OBJ + 1] = center[1];
    static const double u_max[UAVMPC_NU] = UAVMPC_INPUT_BOUNDS;
    for (int j = 0; j < UAVMPC_NU; ++j) {
        p[UAVMPC_P_U_MIN + j] = (uavmpc_real)-u_max[j];
        p[UAVMPC_P_U_MAX + j] = (uavmpc_real)u_max[j];
    }
    for (int k = 0; k < 6; ++k) {
        p[UAVMPC_P_X_MIN + k] = (uavmpc_real)-x_max[k];
        p[UAVMPC_P_X_MAX + k] = (uavmpc_real)x_max[k];
    }
    for (int e = 0; e < UAVMPC_MAX_WORKSPACE_EDGES; ++e) { /* unused rows: h = 0, theta = inf */
        p[UAVMPC_P_WORKSPACE_THETA + e] = e < 4 ? 10 : UAVMPC_HUGE;
        if (e < 4) {
            p[UAVMPC_P_WORKSPACE_H + 2 * e] = (uavmpc_real)W_H[2 * e];
            p[UAVMPC_P_WORKSPACE_H + 2 * e + 1] = (uavmpc_real)W_H[2 * e + 1];
        }
    }
    for (int f = 0; f < UAVMPC_MAX_FACES; ++f) {
        p[UAVMPC_P_CELL_THETA + f] = f < 5 ? theta[f] : UAVMPC_HUGE;
        if (f < 5)
            p[UAVMPC_P_CELL_H + 2 * f] = H[2 * f], p[UAVMPC_P_CELL_H + 2 * f + 1] = H[2 * f + 1];
    }
    p[UAVMPC_P_CELL_CENTER + 0] = center[0], p[UAVMPC_P_CELL_CENTER + 1] = center[1];
    p[UAVMPC_P_LAM] = (uavmpc_real)0.9;
    for (int g = UAVMPC_P_SLACK_MAX; g < NP; ++g) p[g] = UAVMPC_HUGE;
}

static void edit(fuzz_bytes *r, uavmpc_real *p) {
    static const double special[8] = {0, -0.0, INFINITY, -INFINITY, NAN, 1e30, -1e30, 1e-310};
    int k = fuzz_u8(r);
    for (int e = 0; e < k; ++e) {
        int i = fuzz_u8(r) % NP, op = fuzz_u8(r);
        switch (op % 4) {
        case 0:
            p[i] = (uavmpc_real)fuzz_f64(r);
            break;
        case 1:
            p[i] += (uavmpc_real)(fuzz_i16(r) / 4096.0);
            break;
        case 2:
            p[i] *= (uavmpc_real)(1 + fuzz_i8(r) / 128.0);
            break;
        default:
            p[i] = (uavmpc_real)special[op / 4 % 8];
            break;
        }
    }
}

static void solve_qp(fuzz_bytes *r, uavmpc_real *last) {
    uint8_t kind = fuzz_u8(r);
    switch (kind % 4) {
    case 1:
        for (int i = 0; i < NP; ++i) last[i] = (uavmpc_real)fuzz_f64(r);
        break;
    case 2:
        break;
    case 3:
        nominal(last);
        edit(r, last);
        break;
    default:
        edit(r, last);
        break;
    }
    uavmpc_real *p = malloc(NP * sizeof(*p)), z[NZ], y[NB];
    if (p == NULL) abort();
    memcpy(p, last, NP * sizeof(*p));
    for (int j = 0; j < NZ; ++j) z[j] = SENTINEL;
    for (int j = 0; j < NB; ++j) y[j] = SENTINEL;
    uavmpc_real *yp = kind & 4 ? y : NULL;
    uavmpc_qp_info info;
    memset(&info, 0xff, sizeof(info));
    if (kind & 8) uavmpc_qp_reset(&work);
    int status = kind & 16 ? uavmpc_qp_solve_in(&work, &scratch, p, z, yp, &info)
                           : uavmpc_qp_solve(&work, p, z, yp, &info);
    free(p);
    FUZZ_CHECK(status >= UAVMPC_QP_OPTIMAL && status <= UAVMPC_QP_TIME_LIMIT, "QP status %d",
               status);
    FUZZ_CHECK(info.status == status, "info.status %d, returned %d", info.status, status);
    FUZZ_CHECK(info.iterations >= 0 && info.n_active >= 0 && info.n_active <= NZ,
               "iterations %d, n_active %d", info.iterations, info.n_active);
    for (int j = 0; j < NZ; ++j) {
        if (status == UAVMPC_QP_OPTIMAL)
            FUZZ_CHECK(isfinite(z[j]), "QP optimal, z[%d] = %g", j, (double)z[j]);
        else
            FUZZ_CHECK(z[j] == SENTINEL, "QP status %d wrote z[%d] = %g", status, j, (double)z[j]);
    }
    for (int j = 0; j < NB && yp != NULL; ++j) {
        if (status == UAVMPC_QP_OPTIMAL)
            FUZZ_CHECK(isfinite(y[j]), "QP optimal, y[%d] = %g", j, (double)y[j]);
        else
            FUZZ_CHECK(y[j] == SENTINEL, "QP status %d wrote y[%d] = %g", status, j, (double)y[j]);
    }
}

static void solve_lp(fuzz_bytes *r) {
    uint8_t kind = fuzz_u8(r);
    int m = fuzz_i8(r), rows = m > 0 ? m : 0;
    uavmpc_real *H = malloc(2 * rows * sizeof(*H) + 1), *theta = malloc(rows * sizeof(*H) + 1);
    if (H == NULL || theta == NULL) abort();
    double s = kind & 2 ? (kind / 4 % 32) / 4.0 : 1;
    for (int j = 0; j < rows; ++j) {
        if (kind & 1) {
            H[2 * j] = (uavmpc_real)fuzz_f64(r);
            H[2 * j + 1] = (uavmpc_real)fuzz_f64(r);
            theta[j] = (uavmpc_real)fuzz_f64(r);
        } else {
            double a = fuzz_u8(r) * (2 * 3.14159265358979323846 / 256), d = fuzz_i16(r);
            H[2 * j] = (uavmpc_real)(s * cos(a));
            H[2 * j + 1] = (uavmpc_real)(s * sin(a));
            theta[j] = (uavmpc_real)(s * d / 32768 * 15);
        }
    }
    uavmpc_real center[2], radius;
    int iterations = -12345;
    int status =
        uavmpc_chebyshev_center(H, theta, m, center, &radius, kind & 128 ? NULL : &iterations);
    free(H), free(theta);
    FUZZ_CHECK(status >= UAVMPC_LP_OPTIMAL && status <= UAVMPC_LP_INVALID, "LP status %d", status);
    FUZZ_CHECK((kind & 128) || iterations >= 0, "LP iterations %d", iterations);
    if (status == UAVMPC_LP_OPTIMAL)
        FUZZ_CHECK(isfinite(center[0]) && isfinite(center[1]) && isfinite(radius) && radius >= 0,
                   "LP optimal (m = %d): center (%g, %g), radius %g", m, (double)center[0],
                   (double)center[1], (double)radius);
    else
        FUZZ_CHECK(isnan(center[0]) && isnan(center[1]) && isnan(radius),
                   "LP status %d (m = %d): center (%g, %g), radius %g, not NaN", status, m,
                   (double)center[0], (double)center[1], (double)radius);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    fuzz_bytes r = {data, size};
    uint8_t head = fuzz_u8(&r), cap = fuzz_u8(&r);
    uavmpc_qp_init(&work);
    if (cap > 0) work.settings.max_iter = cap;
    if (head & 64) work.settings.hot_start = 0;
    uavmpc_real last[NP];
    nominal(last);
    for (int q = 0; q < head % 8; ++q) solve_qp(&r, last);
    for (int l = 0; l < head / 8 % 8; ++l) solve_lp(&r);
    return 0;
}
