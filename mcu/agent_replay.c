/* Replays recorded samples of the onboard agent (agent.h) as a flight computer runs them:
 * one agent workspace, initialised when the agent changes, then at every sample
 * uavmpc_agent_broadcast and uavmpc_agent_step on that sample's recorded measurement, W,
 * fault command and received messages. The same source runs on a host (io_stdio.c) and on
 * a Cortex-M (io_semihost.c); uavmpc.mcu writes the input and reads the output.
 *
 * Usage: agent_replay [IN OUT] (default agent.in and agent.out). Little-endian; "real" is
 * uavmpc_real.
 *
 * Any generated tree's agent (a design's inputs are UAVMPC_NU: the rotors' 4, the setpoint
 * design's 3); the header names the sizes the samples are of, and a replay built from
 * another tree refuses them.
 *
 * IN:  header int32[8] = MAGIC, VERSION, n_samples, UAVMPC_PLANT_NX,
 *                        UAVMPC_MAX_WORKSPACE_EDGES (E), sizeof(uavmpc_real), UAVMPC_NU, 0
 *      config double[12] = lam, w, kappa, exit_radius, time_budget_s, corridor,
 *                          safety_distance, side_margin, neighbour_timeout,
 *                          prediction_limit, hold_time, gate;
 *             int32[4] = max_iter, avoidance, joining, 0
 *      n_samples x {
 *          int32[6] = agent id, initial mode, fault, m_W, n arrived since its last sample, 0
 *          double t
 *          real x[UAVMPC_PLANT_NX], W_v[2 E], W_H[2 E], W_theta[E], altitude,
 *               effectiveness[4], exit_target[2]
 *          n received x { int32[2] = id, flags; double[2] = stamp, fault_time;
 *                         real[8] = position, velocity, site, exit_target }
 *      }
 * OUT: header int32[8] = MAGIC, VERSION, n_samples, sizeof(uavmpc_real),
 *                        uavmpc_agent_work_size(), UAVMPC_NU, 0, 0
 *      n_samples x { int32[8] = mode, flags, qp_status, fallback, has_cell, lp_status,
 *                               QP iterations, ticks (broadcast + step);
 *                    real[2 UAVMPC_NU + 10] = u[UAVMPC_NU], u_tilde[UAVMPC_NU], target[2],
 *                        center[2], radius, setpoint (roll, pitch, yaw, yaw_rate, thrust;
 *                        NaN but in the setpoint design) }
 *      trailer int32[4] = max QP iterations, stack bytes used (-1: not measured), 0, 0
 * Exit status 0 when every sample was read and every result written, else 1.
 */
#include <stdint.h>
#include <string.h>

#include "agent.h"
#include "replay_io.h"
#include "uavmpc_platform.h"

#define MAGIC 0x47414d55 /* "UMAG" */
#define VERSION 5
#define E UAVMPC_MAX_WORKSPACE_EDGES
#define NXP UAVMPC_PLANT_NX
/* the most messages that may arrive at one sample (the agent keeps one per sender) */
#define MAX_INBOX 256
/* an output record's reals: u, u_tilde, target, center, radius, setpoint */
#define NV (2 * UAVMPC_NU + 10)

static uavmpc_agent_work work; /* one agent's workspace, static as on board */
static uavmpc_agent_message inbox[MAX_INBOX];

typedef struct {
    int in, out, agent;
    int32_t max_qp_iter;
    uavmpc_agent_config config;
} replay_state;

/* One sample's arrays, as read. */
typedef struct {
    uavmpc_real x[NXP], W_v[2 * E], W_H[2 * E], W_theta[E], tail[7];
} sample_arrays;

static int read_header(replay_state *s, int32_t *n) {
    int32_t h[8], limits[4];
    double c[12];
    if (replay_read(s->in, h, sizeof(h)) != 0 || replay_read(s->in, c, sizeof(c)) != 0 ||
        replay_read(s->in, limits, sizeof(limits)) != 0)
        return -1;
    if (h[0] != MAGIC || h[1] != VERSION || h[2] < 0 || h[3] != NXP || h[4] != E ||
        h[5] != (int32_t)sizeof(uavmpc_real) || h[6] != UAVMPC_NU)
        return -1;
    *n = h[2];
    s->config.lam = (uavmpc_real)c[0], s->config.w = (uavmpc_real)c[1];
    s->config.kappa = (uavmpc_real)c[2], s->config.exit_radius = (uavmpc_real)c[3];
    s->config.time_budget_s = c[4], s->config.max_iter = limits[0];
    s->config.corridor = (uavmpc_real)c[5], s->config.safety_distance = (uavmpc_real)c[6];
    s->config.side_margin = (uavmpc_real)c[7], s->config.neighbour_timeout = c[8];
    s->config.prediction_limit = c[9], s->config.hold_time = c[10];
    s->config.gate = (uavmpc_real)c[11];
    s->config.avoidance = limits[1], s->config.joining = limits[2];
    const int32_t size = (int32_t)uavmpc_agent_work_size(), real = (int32_t)sizeof(uavmpc_real);
    const int32_t out[8] = {MAGIC, VERSION, h[2], real, size, UAVMPC_NU, 0, 0};
    return replay_write(s->out, out, sizeof(out));
}

static int read_messages(const replay_state *s, int n) {
    for (int k = 0; k < n; ++k) {
        int32_t ids[2];
        double times[2];
        uavmpc_real v[8];
        if (replay_read(s->in, ids, sizeof(ids)) != 0 ||
            replay_read(s->in, times, sizeof(times)) != 0 || replay_read(s->in, v, sizeof(v)) != 0)
            return -1;
        uavmpc_agent_message *m = &inbox[k];
        m->id = ids[0], m->flags = ids[1], m->stamp = times[0], m->fault_time = times[1];
        memcpy(m->position, v, sizeof(m->position));
        memcpy(m->velocity, v + 2, sizeof(m->velocity));
        memcpy(m->site, v + 4, sizeof(m->site));
        memcpy(m->exit_target, v + 6, sizeof(m->exit_target));
    }
    return 0;
}

/* The next sample's input (its arrays in a); initialises the workspace for a new agent. */
static int read_sample(replay_state *s, sample_arrays *a, uavmpc_agent_input *in) {
    int32_t h[6];
    double t;
    if (replay_read(s->in, h, sizeof(h)) != 0 || replay_read(s->in, &t, sizeof(t)) != 0 ||
        replay_read(s->in, a, sizeof(*a)) != 0)
        return -1;
    if (h[3] < 0 || h[3] > E || h[4] < 0 || h[4] > MAX_INBOX) return -1;
    if (h[0] != s->agent) { /* the next agent: its own workspace from scratch */
        s->config.id = h[0], s->config.initial_mode = h[1], s->agent = h[0];
        if (uavmpc_agent_init(&work, &s->config) != 0) return -1;
    }
    memset(in, 0, sizeof(*in));
    in->t = t, in->x = a->x, in->W_v = a->W_v, in->W_H = a->W_H, in->W_theta = a->W_theta;
    in->m_W = h[3], in->fault = h[2], in->altitude = a->tail[0];
    memcpy(in->effectiveness, a->tail + 1, sizeof(in->effectiveness));
    memcpy(in->exit_target, a->tail + 5, sizeof(in->exit_target));
    in->inbox = inbox, in->n = h[4];
    return read_messages(s, h[4]);
}

static int write_output(const replay_state *s, const uavmpc_agent_output *o, uint32_t ticks) {
    const int32_t head[8] = {o->mode,     o->flags,     o->qp_status,          o->fallback,
                             o->has_cell, o->lp_status, o->qp_info.iterations, (int32_t)ticks};
    const uavmpc_setpoint *sp = &o->setpoint;
    uavmpc_real v[NV];
    memcpy(v, o->u, sizeof(o->u));
    memcpy(v + UAVMPC_NU, o->u_tilde, sizeof(o->u_tilde));
    uavmpc_real *rest = v + 2 * UAVMPC_NU;
    memcpy(rest, o->target, sizeof(o->target));
    memcpy(rest + 2, o->center, sizeof(o->center));
    rest[4] = o->radius, rest[5] = sp->roll, rest[6] = sp->pitch, rest[7] = sp->yaw;
    rest[8] = sp->yaw_rate, rest[9] = sp->thrust;
    if (replay_write(s->out, head, sizeof(head)) != 0) return -1;
    return replay_write(s->out, v, sizeof(v));
}

static int replay_sample(replay_state *s) {
    sample_arrays a;
    uavmpc_agent_input in;
    uavmpc_agent_message msg;
    uavmpc_agent_output out;
    if (read_sample(s, &a, &in) != 0) return -1;
    uint32_t t0 = replay_ticks();
    uavmpc_agent_broadcast(&work, &in, &msg);
    uavmpc_agent_step(&work, &in, &out);
    uint32_t ticks = replay_ticks() - t0;
    if (out.qp_info.iterations > s->max_qp_iter) s->max_qp_iter = out.qp_info.iterations;
    return write_output(s, &out, ticks);
}

static int run(replay_state *s) {
    int32_t n;
    if (read_header(s, &n) != 0) return -1;
    for (int32_t i = 0; i < n; ++i)
        if (replay_sample(s) != 0) return -1;
    const int32_t trailer[4] = {s->max_qp_iter, replay_stack_used(), 0, 0};
    if (replay_write(s->out, trailer, sizeof(trailer)) != 0) return -1;
    replay_print("agent_replay: done\n");
    return 0;
}

int main(int argc, char **argv) {
    replay_state s;
    memset(&s, 0, sizeof(s));
    s.agent = -1;
    s.in = replay_open(argc >= 3 ? argv[1] : "agent.in", 0);
    s.out = replay_open(argc >= 3 ? argv[2] : "agent.out", 1);
    int ok = s.in >= 0 && s.out >= 0 && run(&s) == 0;
    if (s.in >= 0) replay_close(s.in);
    if (s.out >= 0) replay_close(s.out);
    if (!ok) replay_print("agent_replay: failed (unreadable input, wrong sizes or config)\n");
    return ok ? 0 : 1;
}
