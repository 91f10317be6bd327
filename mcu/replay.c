/* Replays recorded closed-loop instances through the onboard solvers, as a flight computer
 * runs them: one QP workspace, hot-started along each agent's stream of QPs (and reset when
 * the stream changes, i.e. for the next agent), and the Chebyshev LP of every recorded
 * cell. The same source runs on a host (io_stdio.c) and on a Cortex-M (io_semihost.c);
 * uavmpc.mcu writes the input and reads the output.
 *
 * Usage: replay [IN OUT] (default replay.in and replay.out, which is what the MCU build
 * opens). All numbers are little-endian; "real" is uavmpc_real (float under
 * -DUAVMPC_SINGLE_PRECISION, else double).
 *
 * IN:  header int32[10] = MAGIC, VERSION, n_qp, n_lp, UAVMPC_NP, UAVMPC_MAX_FACES,
 *                         sizeof(uavmpc_real), 0, max_iter (<= 0: the solver's default),
 *                         time_budget_us (<= 0: none), the worst-case guard's settings
 *      n_qp x { int32 stream; real p[UAVMPC_NP] }
 *      n_lp x { int32 nfaces; real H[UAVMPC_MAX_FACES * 2]; real theta[UAVMPC_MAX_FACES] }
 * OUT: header int32[8] = MAGIC, VERSION, n_qp, n_lp, UAVMPC_NZ, sizeof(uavmpc_real),
 *                        uavmpc_qp_work_size(), 0
 *      n_qp x { int32 status, iterations, n_active, ticks; real z[UAVMPC_NZ] }
 *      n_lp x { int32 status, iterations, ticks, 0; real center[2], radius }
 *      trailer int32[4] = max QP iterations, max LP iterations, stack bytes used (-1: not
 *                         measured), 0
 * ticks: replay_ticks() around the one call, modulo 2^32. z is zero when the QP failed.
 * Exit status 0 when every instance was read and every result written, else 1.
 */
#include <stdint.h>
#include <string.h>

#include "chebyshev_lp.h"
#include "qp_solver.h"
#include "replay_io.h"
#include "uavmpc_platform.h"

#define MAGIC 0x43504d55 /* "UMPC" */
#define VERSION 1

static uavmpc_qp_work work; /* one agent's workspace, static as on board */

typedef struct {
    int in, out;
    int32_t max_qp_iter, max_lp_iter;
    int32_t max_iter, time_budget_us; /* the guard's settings for every solve */
} replay_state;

static int check_header(replay_state *s, int32_t *n_qp, int32_t *n_lp) {
    int32_t h[10];
    if (replay_read(s->in, h, sizeof(h)) != 0) return -1;
    if (h[0] != MAGIC || h[1] != VERSION || h[4] != UAVMPC_NP || h[5] != UAVMPC_MAX_FACES ||
        h[6] != (int32_t)sizeof(uavmpc_real) || h[2] < 0 || h[3] < 0)
        return -1;
    *n_qp = h[2];
    *n_lp = h[3];
    s->max_iter = h[8];
    s->time_budget_us = h[9];
    const int32_t real = (int32_t)sizeof(uavmpc_real), size = (int32_t)uavmpc_qp_work_size();
    const int32_t out[8] = {MAGIC, VERSION, h[2], h[3], UAVMPC_NZ, real, size, 0};
    return replay_write(s->out, out, sizeof(out));
}

static void start_stream(const replay_state *s) {
    uavmpc_qp_init(&work);
    if (s->max_iter > 0) work.settings.max_iter = s->max_iter;
    if (s->time_budget_us > 0) work.settings.time_budget_s = 1e-6 * s->time_budget_us;
}

static int replay_qp(replay_state *s, int32_t *stream) {
    int32_t id;
    uavmpc_real p[UAVMPC_NP], z[UAVMPC_NZ];
    uavmpc_qp_info info;
    if (replay_read(s->in, &id, sizeof(id)) != 0 || replay_read(s->in, p, sizeof(p)) != 0)
        return -1;
    if (id != *stream) start_stream(s); /* the next agent: its own cold start */
    *stream = id;
    memset(z, 0, sizeof(z));
    uint32_t t0 = replay_ticks();
    int status = uavmpc_qp_solve(&work, p, z, NULL, &info);
    uint32_t ticks = replay_ticks() - t0;
    if (info.iterations > s->max_qp_iter) s->max_qp_iter = info.iterations;
    const int32_t head[4] = {status, info.iterations, info.n_active, (int32_t)ticks};
    if (replay_write(s->out, head, sizeof(head)) != 0) return -1;
    return replay_write(s->out, z, sizeof(z));
}

static int replay_lp(replay_state *s) {
    int32_t m;
    uavmpc_real H[UAVMPC_MAX_FACES * 2], theta[UAVMPC_MAX_FACES], out[3];
    int iterations = 0;
    if (replay_read(s->in, &m, sizeof(m)) != 0 || replay_read(s->in, H, sizeof(H)) != 0 ||
        replay_read(s->in, theta, sizeof(theta)) != 0)
        return -1;
    uint32_t t0 = replay_ticks();
    int status = uavmpc_chebyshev_center(H, theta, (int)m, out, &out[2], &iterations);
    uint32_t ticks = replay_ticks() - t0;
    if (iterations > s->max_lp_iter) s->max_lp_iter = iterations;
    const int32_t head[4] = {status, iterations, (int32_t)ticks, 0};
    if (replay_write(s->out, head, sizeof(head)) != 0) return -1;
    return replay_write(s->out, out, sizeof(out));
}

/* "replay: N QPs (max iterations K), M LPs (max iterations L)\n", without stdio. */
static void print_summary(int32_t n_qp, int32_t max_qp, int32_t n_lp, int32_t max_lp) {
    const char *parts[4] = {"replay: ", " QPs (max iterations ", "), ", " LPs (max iterations "};
    const int32_t nums[4] = {n_qp, max_qp, n_lp, max_lp};
    char line[160], *c = line;
    for (int k = 0; k < 4; ++k) {
        for (const char *q = parts[k]; *q;) *c++ = *q++;
        char digits[12];
        int n = 0;
        uint32_t v = (uint32_t)nums[k];
        for (; n == 0 || v != 0; v /= 10) digits[n++] = (char)('0' + v % 10);
        while (n > 0) *c++ = digits[--n];
    }
    memcpy(c, ")\n", 3);
    replay_print(line);
}

static int run(replay_state *s) {
    int32_t n_qp, n_lp, stream = -1;
    if (check_header(s, &n_qp, &n_lp) != 0) return -1;
    for (int32_t i = 0; i < n_qp; ++i)
        if (replay_qp(s, &stream) != 0) return -1;
    for (int32_t i = 0; i < n_lp; ++i)
        if (replay_lp(s) != 0) return -1;
    const int32_t trailer[4] = {s->max_qp_iter, s->max_lp_iter, replay_stack_used(), 0};
    if (replay_write(s->out, trailer, sizeof(trailer)) != 0) return -1;
    print_summary(n_qp, s->max_qp_iter, n_lp, s->max_lp_iter);
    return 0;
}

int main(int argc, char **argv) {
    replay_state s = {-1, -1, 0, 0, 0, 0};
    s.in = replay_open(argc >= 3 ? argv[1] : "replay.in", 0);
    s.out = replay_open(argc >= 3 ? argv[2] : "replay.out", 1);
    int ok = s.in >= 0 && s.out >= 0 && run(&s) == 0;
    if (s.in >= 0) replay_close(s.in);
    if (s.out >= 0) replay_close(s.out);
    if (!ok) replay_print("replay: failed (unreadable input, wrong sizes or unwritable output)\n");
    return ok ? 0 : 1;
}
