/* libFuzzer target: the onboard agent (agent.h) on arbitrary inputs. One input is one agent:
 * uavmpc_agent_init on a config (any values: init may refuse it, and the input ends there),
 * then 1 to 8 samples, each uavmpc_agent_broadcast and uavmpc_agent_step on an own state, a
 * W, a time, an altitude, a fault command and an inbox of up to 2 * UAVMPC_MAX_AGENTS
 * messages, every one of them raw bytes (NaN, inf, 1e30, negative, out of range, ...) or
 * "plausible" values (near the paper's 20 m square W centred at 0, agents inside it), so that
 * the cells, the LPs and the QPs are reached as well as the input checks.
 *
 * Build (from the repository root; D = generated, generated/flight or generated/setpoint, add
 * -DUAVMPC_SINGLE_PRECISION for float; tests/test_fuzz.py does this):
 *
 *     clang -g -O1 -std=c99 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all \
 *         -ID fuzz/fuzz_agent.c <D's manifest "onboard" sources> D/clock_host.c -lm -o fuzz_agent
 *     ./fuzz_agent -max_total_time=60 WORK_DIR fuzz/corpus/agent
 *
 * Checked after every step (abort() on failure, which libFuzzer reports as a crash):
 *   - every out.u[j] and out.u_tilde[j] finite;
 *   - the rotors' effectiveness (work.effectiveness) and the inputs' eta_j
 *     (work.input_effectiveness) in (0, 1], and |out.u_tilde[j]| <= (b_j + tol) / eta_j, the
 *     QP's input bound (23c) b_j (UAVMPC_INPUT_BOUNDS) on eta_j u_tilde_j within the solver's
 *     allowed violation of it as a row of the working set, tol = max(primal_tol,
 *     feasibility_check_tol * min(1, b_j)) (1.5e-8 in double, 1.5e-4 in float: 1 % of the
 *     rotor bound), plus rounding;
 *   - the setpoint record: the setpoint design's u, heading 0, a finite yaw rate and a
 *     positive thrust; NaN in the rotor-level designs;
 *   - out.mode a UAVMPC_MODE_*, out.qp_status a UAVMPC_QP_* or UAVMPC_AGENT_QP_SKIPPED and
 *     the step's return value, out.fallback a UAVMPC_FALLBACK_*, with has_cell
 *     0 <= nfaces <= UAVMPC_MAX_FACES;
 * and after every broadcast that returned 1 (a message to send): its stamp, position,
 * velocity, site, exit target and fault time finite, its id the config's.
 * The sanitizers check the rest: out-of-bounds reads of the inputs (each allocated to its
 * exact size) and undefined behaviour.
 *
 * Built with -DFUZZ_TRACE it prints each step's outputs (to follow a reproducer: run the
 * binary on the file) and, with FUZZ_DUMP_P=FILE in the environment, appends each solved
 * step's QP parameters (UAVMPC_NP f64) to FILE.
 *
 * fuzz/reproducers/agent/ keeps inputs that failed these checks, named for what they found;
 * tests/test_fuzz.py runs them on every build.
 *
 * Input format (fuzz_bytes.h: little-endian, zeros past the end; fuzz/make_corpus.py writes
 * it from recorded simulations):
 *
 *   config:   u8 ckind, then
 *             ckind & 1: raw: i32 id, i32 initial_mode, f64 lam, w, kappa, exit_radius,
 *                        i32 max_iter, f64 time_budget_s, i32 avoidance, f64 corridor,
 *                        i32 joining, f64 safety_distance, side_margin, neighbour_timeout,
 *                        prediction_limit, hold_time, gate (the struct's order)
 *             else: compact: u8 id (mod UAVMPC_MAX_AGENTS), u8 lam (lam = b / 256 * 0.99),
 *                        u8 safety (safety_distance = b / 32); from ckind: bit 1 initial mode
 *                        INCOMING (else DEPLOY), bit 2 avoidance REGIONS, bit 3 joining
 *                        CELLS, bits 4-5 max_iter 0 (default), 5, 30 or 1000, side_margin
 *                        0.25; the rest 0 (defaults)
 *   u8 n:     1 + n % 8 samples, each:
 *   u8 skind: bit 0 time raw, bit 1 x raw, bit 2 W raw, bit 3 altitude and fault raw (each
 *             else plausible); bit 4 no broadcast (the step checks the inputs itself), bit 5
 *             x = NULL, bit 6 inbox = NULL (its messages are read all the same), bit 7 no
 *             step (broadcast only)
 *   time:     raw: f64 t; plausible: u8 c, t = last t + Ts * {1, 1, 1, 1, 2, 0, -1, 20}[c % 8]
 *             (the first sample's last t is 0)
 *   x:        raw: 12 f64 (absolute, agent.h);
 *             plausible: u8 xk, then xk < 128: 12 i16 v, x_j = v / 32768 * scale_j with
 *             scale = 12 12 2 0.3 0.3 0.3 2 2 0.5 0.5 0.5 0.5 (z: 1 + that); xk >= 128: 12
 *             i8 d, x_j = the last x_j + d / 128 * drift_j (drift = 0.3 0.3 0.05 0.02 0.02
 *             0.02 0.2 0.2 0.05 0.05 0.05 0.05): a consistent flight
 *   W:        raw: i32 m_W, f64 W_v[2E], W_H[2E], W_theta[E] (E = UAVMPC_MAX_WORKSPACE_EDGES);
 *             plausible: u8 shape, u8 size, u8 rot; shape % 8: 0-3 the paper's square (side
 *             20, centred at 0, CCW from (-10, -10)), 4 a regular polygon of 3 + size % 6
 *             vertices, circumradius 6 + (size / 8) / 4, turned by rot / 256 of a turn, 5
 *             the square turned by rot / 256 of a quarter turn and moved by (size % 16 - 8,
 *             size / 16 - 8), 6 a 20 x (0.5 + size / 16) rectangle, 7 a square of side
 *             4 + size / 16; its unused entries NaN
 *   alt/fault: raw: f64 altitude, i32 fault, f64 effectiveness[4], f64 exit_target[2];
 *             plausible: u8 af, u8 eta, u8 tgt: altitude af % 4: NaN, NaN, 1 + (af / 4 % 8)
 *             / 4, 0.2; fault 1 if af / 32 == 7: rotor af / 4 % 4 at (eta + 1) / 254 (eta
 *             254: the smallest subnormal uavmpc_real, 255: the smallest normal one), the
 *             others 1, exit target tgt % 8 of (40, 0) (-40, 0) (0, 40) (0, -40) (5, 5)
 *             (0, 0) (15, 15) (-40, -40); else fault 0
 *   u8 k:     k % (2 UAVMPC_MAX_AGENTS + 1) messages, each u8 mkind, then
 *             mkind & 1: raw: i32 id, i32 flags, f64 stamp, f64 fault_time, f64 position[2],
 *                        velocity[2], site[2], exit_target[2]
 *             else plausible: u8 id (mod UAVMPC_MAX_AGENTS), u8 age, i16 px, py, i8 vx, vy;
 *                        flags by mkind / 2 % 8: MEMBER (0-2), MEMBER | LEAVING, JOINING,
 *                        LEFT, 0, or 7: an echo of the agent's own last broadcast under id,
 *                        moved by (px, py) * 1e-7; stamp t - age * 0.05 for age < 200, else
 *                        t + (age - 200) * 0.002 (ahead of the clock); position (px, py) /
 *                        32768 * 12, velocity (vx, vy) / 128 * 2, site the position clamped
 *                        to [-10, 10]^2, exit target (+-40, 0) by the id's parity, fault time
 *                        the stamp - 1
 */
#include <float.h>
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "agent.h"
#include "uavmpc_estimator.h" /* UAVMPC_TS */
#include "fuzz_bytes.h"

#define E UAVMPC_MAX_WORKSPACE_EDGES
#define NXP UAVMPC_PLANT_NX
#define MAX_INBOX (2 * UAVMPC_MAX_AGENTS)
#define PI 3.14159265358979323846
#ifdef UAVMPC_SINGLE_PRECISION
#define FUZZ_TRUE_MIN 1.40129846e-45f /* FLT_TRUE_MIN (C11) */
#define FUZZ_NORMAL_MIN FLT_MIN
#else
#define FUZZ_TRUE_MIN 4.9406564584124654e-324 /* DBL_TRUE_MIN (C11) */
#define FUZZ_NORMAL_MIN DBL_MIN
#endif

static uavmpc_agent_work work; /* ~63 KB, as on board: static */

/* What the plausible encodings are relative to, kept across the samples of one input. */
typedef struct {
    double t;
    double x[NXP];
    uavmpc_agent_message own; /* the last broadcast */
    int has_own;
} history;

static void read_config(fuzz_bytes *r, uavmpc_agent_config *c) {
    memset(c, 0, sizeof(*c));
    uint8_t kind = fuzz_u8(r);
    if (kind & 1) {
        c->id = fuzz_i32(r);
        c->initial_mode = fuzz_i32(r);
        c->lam = (uavmpc_real)fuzz_f64(r);
        c->w = (uavmpc_real)fuzz_f64(r);
        c->kappa = (uavmpc_real)fuzz_f64(r);
        c->exit_radius = (uavmpc_real)fuzz_f64(r);
        c->max_iter = fuzz_i32(r);
        c->time_budget_s = fuzz_f64(r);
        c->avoidance = fuzz_i32(r);
        c->corridor = (uavmpc_real)fuzz_f64(r);
        c->joining = fuzz_i32(r);
        c->safety_distance = (uavmpc_real)fuzz_f64(r);
        c->side_margin = (uavmpc_real)fuzz_f64(r);
        c->neighbour_timeout = fuzz_f64(r);
        c->prediction_limit = fuzz_f64(r);
        c->hold_time = fuzz_f64(r);
        c->gate = (uavmpc_real)fuzz_f64(r);
        return;
    }
    static const int max_iter[4] = {0, 5, 30, 1000};
    c->id = fuzz_u8(r) % UAVMPC_MAX_AGENTS;
    c->lam = (uavmpc_real)(fuzz_u8(r) / 256.0 * 0.99);
    c->safety_distance = (uavmpc_real)(fuzz_u8(r) / 32.0);
    c->initial_mode = kind & 2 ? UAVMPC_MODE_INCOMING : UAVMPC_MODE_DEPLOY;
    c->avoidance = kind & 4 ? UAVMPC_AVOID_REGIONS : UAVMPC_AVOID_BARYCENTER;
    c->joining = kind & 8 ? UAVMPC_JOIN_CELLS : UAVMPC_JOIN_DIRECT;
    c->max_iter = max_iter[(kind >> 4) & 3];
    c->side_margin = (uavmpc_real)0.25;
}

static void read_time(fuzz_bytes *r, int raw, history *h, double *t) {
    static const double steps[8] = {1, 1, 1, 1, 2, 0, -1, 20};
    if (raw)
        *t = fuzz_f64(r);
    else
        *t = h->t + UAVMPC_TS * steps[fuzz_u8(r) % 8];
    if (*t == *t) h->t = *t; /* NaN: the next plausible time is from the last number */
}

static void read_state(fuzz_bytes *r, int raw, history *h, uavmpc_real *x) {
    static const double scale[NXP] = {12, 12, 2, 0.3, 0.3, 0.3, 2, 2, 0.5, 0.5, 0.5, 0.5};
    static const double drift[NXP] = {0.3, 0.3, 0.05, 0.02, 0.02, 0.02,
                                      0.2, 0.2, 0.05, 0.05, 0.05, 0.05};
    if (raw) {
        for (int j = 0; j < NXP; ++j) x[j] = (uavmpc_real)(h->x[j] = fuzz_f64(r));
        return;
    }
    uint8_t kind = fuzz_u8(r);
    for (int j = 0; j < NXP; ++j) {
        if (kind < 128)
            h->x[j] = fuzz_i16(r) / 32768.0 * scale[j] + (j == 2 ? 1.0 : 0.0);
        else
            h->x[j] += fuzz_i8(r) / 128.0 * drift[j];
        x[j] = (uavmpc_real)h->x[j];
    }
}

/* A convex polygon from its CCW vertices (v: m x 2 doubles) into W_v, W_H, W_theta. */
static void polygon(const double *v, int m, uavmpc_real *W_v, uavmpc_real *W_H,
                    uavmpc_real *W_theta) {
    for (int e = 0; e < m; ++e) {
        const double *a = v + 2 * e, *b = v + 2 * ((e + 1) % m);
        double dx = b[0] - a[0], dy = b[1] - a[1], n = sqrt(dx * dx + dy * dy);
        double hx = dy / n, hy = -dx / n;
        W_v[2 * e] = (uavmpc_real)a[0], W_v[2 * e + 1] = (uavmpc_real)a[1];
        W_H[2 * e] = (uavmpc_real)hx, W_H[2 * e + 1] = (uavmpc_real)hy;
        W_theta[e] = (uavmpc_real)(0.5 * (hx * a[0] + hy * a[1] + hx * b[0] + hy * b[1]));
    }
}

static int read_workspace(fuzz_bytes *r, int raw, uavmpc_real *W_v, uavmpc_real *W_H,
                          uavmpc_real *W_theta) {
    if (raw) {
        int m = fuzz_i32(r);
        for (int k = 0; k < 2 * E; ++k) W_v[k] = (uavmpc_real)fuzz_f64(r);
        for (int k = 0; k < 2 * E; ++k) W_H[k] = (uavmpc_real)fuzz_f64(r);
        for (int k = 0; k < E; ++k) W_theta[k] = (uavmpc_real)fuzz_f64(r);
        return m;
    }
    uint8_t shape = fuzz_u8(r), size = fuzz_u8(r), rot = fuzz_u8(r);
    double v[2 * E], turn = 0, radius = 10 * sqrt(2.0), ox = 0, oy = 0, sx = 1, sy = 1;
    int m = 4, square = shape % 8 != 4;
    switch (shape % 8) {
    case 4:
        m = 3 + size % 6 <= E ? 3 + size % 6 : E;
        radius = 6 + (size / 8) / 4.0;
        turn = rot / 256.0 * 2 * PI;
        break;
    case 5:
        turn = rot / 256.0 * PI / 2;
        ox = size % 16 - 8, oy = size / 16 - 8;
        break;
    case 6:
        sy = (0.5 + size / 16.0) / 20;
        break;
    case 7:
        sx = sy = (4 + size / 16.0) / 20;
        break;
    default:
        break;
    }
    for (int k = 0; k < m; ++k) { /* a square from (-10, -10) */
        double a = turn + (square ? -0.75 * PI : -PI / 2) + 2 * PI * k / m;
        v[2 * k] = ox + sx * radius * cos(a);
        v[2 * k + 1] = oy + sy * radius * sin(a);
        if (square && turn == 0) { /* exact corners, as Workspace.square */
            v[2 * k] = ox + sx * (k == 0 || k == 3 ? -10 : 10);
            v[2 * k + 1] = oy + sy * (k < 2 ? -10 : 10);
        }
    }
    for (int k = 0; k < 2 * E; ++k) W_v[k] = W_H[k] = (uavmpc_real)NAN;
    for (int k = 0; k < E; ++k) W_theta[k] = (uavmpc_real)NAN;
    polygon(v, m, W_v, W_H, W_theta);
    return m;
}

static void read_fault(fuzz_bytes *r, int raw, uavmpc_agent_input *in) {
    if (raw) {
        in->altitude = (uavmpc_real)fuzz_f64(r);
        in->fault = fuzz_i32(r);
        for (int j = 0; j < 4; ++j) in->effectiveness[j] = (uavmpc_real)fuzz_f64(r);
        for (int j = 0; j < 2; ++j) in->exit_target[j] = (uavmpc_real)fuzz_f64(r);
        return;
    }
    static const double targets[8][2] = {{40, 0}, {-40, 0}, {0, 40},  {0, -40},
                                         {5, 5},  {0, 0},   {15, 15}, {-40, -40}};
    uint8_t af = fuzz_u8(r), eta = fuzz_u8(r), tgt = fuzz_u8(r);
    static const double altitude[4] = {NAN, NAN, 1, 0.2};
    in->altitude = (uavmpc_real)(altitude[af % 4] + (af % 4 == 2 ? (af / 4 % 8) / 4.0 : 0));
    in->fault = af / 32 == 7;
    for (int j = 0; j < 4; ++j) in->effectiveness[j] = 1;
    if (in->fault) /* the extremes of (0, 1] too: the smallest subnormal and normal reals */
        in->effectiveness[af / 4 % 4] = eta == 254   ? FUZZ_TRUE_MIN
                                        : eta == 255 ? FUZZ_NORMAL_MIN
                                                     : (uavmpc_real)((eta + 1) / 254.0);
    in->exit_target[0] = (uavmpc_real)targets[tgt % 8][0];
    in->exit_target[1] = (uavmpc_real)targets[tgt % 8][1];
}

static uavmpc_real clamp10(double v) { return (uavmpc_real)(v < -10 ? -10 : v > 10 ? 10 : v); }

static void read_message(fuzz_bytes *r, double t, const history *h, uavmpc_agent_message *m) {
    uint8_t kind = fuzz_u8(r);
    memset(m, 0, sizeof(*m));
    if (kind & 1) {
        m->id = fuzz_i32(r);
        m->flags = fuzz_i32(r);
        m->stamp = fuzz_f64(r);
        m->fault_time = fuzz_f64(r);
        uavmpc_real *v[4] = {m->position, m->velocity, m->site, m->exit_target};
        for (int k = 0; k < 8; ++k) v[k / 2][k % 2] = (uavmpc_real)fuzz_f64(r);
        return;
    }
    static const int flags[7] = {UAVMPC_MSG_MEMBER,
                                 UAVMPC_MSG_MEMBER,
                                 UAVMPC_MSG_MEMBER,
                                 UAVMPC_MSG_MEMBER | UAVMPC_MSG_LEAVING,
                                 UAVMPC_MSG_JOINING,
                                 UAVMPC_MSG_LEFT,
                                 0};
    int id = fuzz_u8(r) % UAVMPC_MAX_AGENTS, age = fuzz_u8(r), sel = kind / 2 % 8;
    double px = fuzz_i16(r), py = fuzz_i16(r), vx = fuzz_i8(r), vy = fuzz_i8(r);
    if (sel == 7 && h->has_own) { /* an echo of its own broadcast, under another id */
        *m = h->own;
        m->id = id;
        m->position[0] += (uavmpc_real)(px * 1e-7), m->position[1] += (uavmpc_real)(py * 1e-7);
        m->site[0] += (uavmpc_real)(px * 1e-7), m->site[1] += (uavmpc_real)(py * 1e-7);
        return;
    }
    m->id = id;
    m->flags = flags[sel % 7];
    m->stamp = age < 200 ? t - age * 0.05 : t + (age - 200) * 0.002;
    m->fault_time = m->stamp - 1;
    m->position[0] = (uavmpc_real)(px / 32768 * 12),
    m->position[1] = (uavmpc_real)(py / 32768 * 12);
    m->velocity[0] = (uavmpc_real)(vx / 128 * 2), m->velocity[1] = (uavmpc_real)(vy / 128 * 2);
    m->site[0] = clamp10(px / 32768 * 12), m->site[1] = clamp10(py / 32768 * 12);
    m->exit_target[0] = (uavmpc_real)(id % 2 ? 40 : -40);
}

static int finite(double v) { return isfinite(v) != 0; }

static void check_message(const uavmpc_agent_message *m) {
    FUZZ_CHECK(m->id == work.config.id, "message id %d, config id %d", m->id, work.config.id);
    FUZZ_CHECK(finite(m->stamp) && finite(m->fault_time), "stamp %g fault_time %g", m->stamp,
               m->fault_time);
    const uavmpc_real *v[4] = {m->position, m->velocity, m->site, m->exit_target};
    for (int k = 0; k < 8; ++k)
        FUZZ_CHECK(finite(v[k / 2][k % 2]), "message real %d (position, velocity, site, exit) = %g",
                   k, (double)v[k / 2][k % 2]);
}

/* The setpoint record: the setpoint design's inputs, the heading 0 and a finite yaw rate;
 * NaN in the rotor-level designs. */
static void check_setpoint(const uavmpc_agent_output *out) {
    const uavmpc_setpoint *sp = &out->setpoint;
#if UAVMPC_SETPOINTS
    FUZZ_CHECK(sp->roll == out->u[0] && sp->pitch == out->u[1] && sp->thrust == out->u[2],
               "setpoint %g %g %g, u %g %g %g", (double)sp->roll, (double)sp->pitch,
               (double)sp->thrust, (double)out->u[0], (double)out->u[1], (double)out->u[2]);
    FUZZ_CHECK(sp->yaw == 0 && finite(sp->yaw_rate) && sp->thrust > 0,
               "setpoint yaw %g, yaw_rate %g, thrust %g", (double)sp->yaw, (double)sp->yaw_rate,
               (double)sp->thrust);
#else
    FUZZ_CHECK(isnan(sp->roll) && isnan(sp->pitch) && isnan(sp->yaw) && isnan(sp->yaw_rate) &&
                   isnan(sp->thrust),
               "a rotor-level design's setpoint record is not NaN (roll %g)", (double)sp->roll);
#endif
}

static void check_output(const uavmpc_agent_output *out, int status) {
    /* the solver's allowed violation of an input bound, a row of W at the end (qp_solver.c's
     * row_holds: feasibility_check_tol relative to the bound, at least primal_tol) */
    static const double bounds[UAVMPC_NU] = UAVMPC_INPUT_BOUNDS;
    const uavmpc_qp_settings *st = &work.qp.settings;
    for (int j = 0; j < 4; ++j)
        FUZZ_CHECK(work.effectiveness[j] > 0 && work.effectiveness[j] <= 1,
                   "effectiveness[%d] = %g", j, (double)work.effectiveness[j]);
    for (int j = 0; j < UAVMPC_NU; ++j) {
        double eta = work.input_effectiveness[j], u = out->u[j], ut = out->u_tilde[j];
        double tol = fmax(st->primal_tol, st->feasibility_check_tol * fmin(1.0, bounds[j]));
        FUZZ_CHECK(finite(u) && finite(ut), "u[%d] = %g, u_tilde[%d] = %g (eta %g, mode %d)", j, u,
                   j, ut, eta, out->mode);
        FUZZ_CHECK(eta > 0 && eta <= 1, "input_effectiveness[%d] = %g", j, eta);
        double bound = (bounds[j] + tol) / eta * (1 + 16 * UAVMPC_EPS);
        FUZZ_CHECK(fabs(ut) <= bound, "|u_tilde[%d]| = %.17g > %.17g (eta %g, fallback %d)", j,
                   fabs(ut), bound, eta, out->fallback);
    }
    check_setpoint(out);
    FUZZ_CHECK(out->mode >= UAVMPC_MODE_DEPLOY && out->mode <= UAVMPC_MODE_LEFT, "mode %d",
               out->mode);
    FUZZ_CHECK(out->qp_status == status, "qp_status %d, returned %d", out->qp_status, status);
    FUZZ_CHECK(status >= UAVMPC_AGENT_QP_SKIPPED && status <= UAVMPC_QP_TIME_LIMIT, "status %d",
               status);
    FUZZ_CHECK(out->fallback >= UAVMPC_FALLBACK_NONE && out->fallback <= UAVMPC_FALLBACK_HOVER,
               "fallback %d", out->fallback);
    FUZZ_CHECK(!out->has_cell || (out->nfaces >= 0 && out->nfaces <= UAVMPC_MAX_FACES), "nfaces %d",
               out->nfaces);
}

/* A copy of n items on the heap, exactly that large (so that ASan sees any read past it). */
static void *exact(const void *src, size_t size) {
    void *p = malloc(size > 0 ? size : 1);
    if (p == NULL) abort();
    memcpy(p, src, size);
    return p;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    fuzz_bytes r = {data, size};
    uavmpc_agent_config config;
    read_config(&r, &config);
    if (uavmpc_agent_init(&work, &config) != 0) return 0;
    history h;
    memset(&h, 0, sizeof(h));
    h.x[2] = 1;
    int samples = 1 + fuzz_u8(&r) % 8;
    for (int s = 0; s < samples; ++s) {
        uint8_t kind = fuzz_u8(&r);
        uavmpc_agent_input in;
        uavmpc_real x[NXP], W_v[2 * E], W_H[2 * E], W_theta[E];
        static uavmpc_agent_message inbox[MAX_INBOX];
        memset(&in, 0, sizeof(in));
        read_time(&r, kind & 1, &h, &in.t);
        read_state(&r, kind & 2, &h, x);
        in.m_W = read_workspace(&r, kind & 4, W_v, W_H, W_theta);
        read_fault(&r, kind & 8, &in);
        int n = fuzz_u8(&r) % (MAX_INBOX + 1);
        for (int k = 0; k < n; ++k) read_message(&r, in.t, &h, &inbox[k]);
        uavmpc_real *xs = exact(x, sizeof(x));
        uavmpc_real *wv = exact(W_v, sizeof(W_v)), *wh = exact(W_H, sizeof(W_H));
        uavmpc_real *wt = exact(W_theta, sizeof(W_theta));
        uavmpc_agent_message *box = exact(inbox, n * sizeof(*inbox));
        in.x = kind & 32 ? NULL : xs;
        in.W_v = wv, in.W_H = wh, in.W_theta = wt;
        in.inbox = kind & 64 ? NULL : box;
        in.n = n;
        if (!(kind & 16)) {
            uavmpc_agent_message msg;
            memset(&msg, 0, sizeof(msg));
            if (uavmpc_agent_broadcast(&work, &in, &msg)) {
                check_message(&msg);
                h.own = msg, h.has_own = 1;
            }
        }
        if (!(kind & 128)) {
            uavmpc_agent_output out;
            int status = uavmpc_agent_step(&work, &in, &out);
#ifdef FUZZ_TRACE /* -DFUZZ_TRACE: what each step did, to follow a reproducer */
            fprintf(stderr, "step %d: t %.17g mode %d flags %d qp %d fallback %d u_tilde", s,
                    work.t, out.mode, out.flags, status, out.fallback);
            for (int j = 0; j < UAVMPC_NU; ++j) fprintf(stderr, " %.17g", (double)out.u_tilde[j]);
            fprintf(stderr, " center %.17g %.17g\n", (double)out.center[0], (double)out.center[1]);
            const char *dump = getenv("FUZZ_DUMP_P"); /* each step's QP parameters, f64 */
            FILE *f = dump != NULL && status != UAVMPC_AGENT_QP_SKIPPED ? fopen(dump, "ab") : NULL;
            for (int i = 0; f != NULL && i < UAVMPC_NP; ++i) {
                double v = uavmpc_agent_qp_params(&work)[i];
                fwrite(&v, sizeof(v), 1, f);
            }
            if (f != NULL) fclose(f);
#endif
            check_output(&out, status);
        }
        free(xs), free(wv), free(wh), free(wt), free(box);
    }
    return 0;
}
