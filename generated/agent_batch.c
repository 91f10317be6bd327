/* Copied from codegen/csrc/agent_batch.c by uavmpc-codegen: edit it there. */
/* uavmpc: the onboard agent for a whole simulated swarm; see agent_batch.h. */
#include "agent_batch.h"

#include "agent_cell.h"

int uavmpc_agent_broadcast_batch(int n, uavmpc_agent_work *works, const int *slot,
                                 const uavmpc_agent_input *inputs, uavmpc_agent_message *msgs) {
    int silent = 0;
    for (int i = 0; i < n; ++i)
        silent += !uavmpc_agent_broadcast(works + slot[i], inputs + i, msgs + i);
    return silent;
}

int uavmpc_agent_step_batch(int n, uavmpc_agent_work *works, const int *slot,
                            const uavmpc_agent_input *inputs, uavmpc_agent_output *outs) {
    int failed = 0;
    if (n <= 0) return 0;
    uavmpc_qp_scratch *scratch = &works[slot[0]].qp.own; /* one for all: it stays in cache */
    for (int i = 0; i < n; ++i)
        failed += uavmpc_agent_step_in(works + slot[i], scratch, inputs + i, outs + i) !=
                  UAVMPC_QP_OPTIMAL;
    return failed;
}

#define NSLACK (UAVMPC_NZ - UAVMPC_NU * UAVMPC_HORIZON)

int uavmpc_agent_record_batch(int n, const int *agent, int N, const double *x_all,
                              const double *u_bar_all, double *x, double *u_bar, double *u,
                              double *target, double *cell_center, signed char *mode,
                              double *qp_time, double *lp_time, int *n_lp, long long *slack_counts,
                              double slack_tol, int *known, const double *W_H,
                              const double *W_theta, int m_W, unsigned char *inside,
                              unsigned char *crossed, const uavmpc_agent_output *outs, int k) {
    int bits = 0;
    size_t row = (size_t)k * (size_t)N;
    *n_lp = 0;
    for (int i = 0; i < n; ++i) {
        const uavmpc_agent_output *o = outs + i;
        size_t a = (size_t)agent[i], at = row + a;
        int in_cell = o->mode == UAVMPC_MODE_DEPLOY || o->mode == UAVMPC_MODE_AVOID;
        for (int j = 0; j < UAVMPC_PLANT_NX; ++j)
            x[at * UAVMPC_PLANT_NX + j] = x_all[a * UAVMPC_PLANT_NX + j];
        for (int j = 0; j < UAVMPC_NU; ++j) {
            u_bar[at * UAVMPC_NU + j] = u_bar_all[a * UAVMPC_NU + j];
            u[at * UAVMPC_NU + j] = o->u[j];
        }
        for (int j = 0; j < 2; ++j) {
            target[at * 2 + j] = o->target[j];
            cell_center[at * 2 + j] = in_cell ? o->center[j] : (double)NAN;
        }
        mode[at] = (signed char)o->mode;
        qp_time[i] = o->qp_info.solve_time_s;
        if (o->has_cell) lp_time[(*n_lp)++] = o->lp_time_s;
        for (int s = 0; s < NSLACK; ++s) slack_counts[a * NSLACK + s] += o->slacks[s] > slack_tol;
        bits |=
            (o->flags ? UAVMPC_RECORD_FLAGS : 0) | (o->fallback >= 0 ? UAVMPC_RECORD_FALLBACK : 0);
        if (known[a] != o->mode) bits |= UAVMPC_RECORD_MODE, known[a] = o->mode;
        const double *p = x_all + a * UAVMPC_PLANT_NX;
        int in = 1; /* Workspace.contains_finite: H p <= theta + ENTER_TOL */
        for (int e = 0; e < m_W && in; ++e)
            in = W_H[2 * e] * p[0] + W_H[2 * e + 1] * p[1] <= W_theta[e] + UAVMPC_ENTER_TOL;
        crossed[i] = in != inside[a];
        if (crossed[i]) bits |= UAVMPC_RECORD_BORDER, inside[a] = (unsigned char)in;
    }
    return bits;
}

void uavmpc_agent_seen_batch(int n, const uavmpc_agent_work *works, const int *slot,
                             const uavmpc_agent_message *msgs, int N, double *seen) {
    for (int i = 0; i < n; ++i) {
        const uavmpc_agent_work *work = works + slot[i];
        const uavmpc_agent_message *own = msgs + i;
        /* with the regions the leaving are in no tessellation, and have no cell themselves */
        int regions = work->config.avoidance == UAVMPC_AVOID_REGIONS;
        int avoiding = regions && uavmpc_agent_leaving(work) != NULL;
        if (!(own->flags & UAVMPC_MSG_MEMBER) || (regions && (own->flags & UAVMPC_MSG_LEAVING)))
            continue;
        double *row = seen + (size_t)slot[i] * (size_t)N * 2;
        row[2 * slot[i]] = own->site[0], row[2 * slot[i] + 1] = own->site[1];
        for (int k = 0; k < work->nb.n; ++k) {
            const uavmpc_agent_message *m = uavmpc_neighbour(&work->nb, k);
            if (!(m->flags & UAVMPC_MSG_MEMBER) || (avoiding && (m->flags & UAVMPC_MSG_LEAVING)))
                continue;
            uavmpc_real q[2];
            uavmpc_agent_message_site(work, m, q);
            row[2 * m->id] = q[0], row[2 * m->id + 1] = q[1];
        }
    }
}

void uavmpc_agent_struct_sizes(size_t sizes[5]) {
    sizes[0] = sizeof(uavmpc_agent_message);
    sizes[1] = sizeof(uavmpc_agent_config);
    sizes[2] = sizeof(uavmpc_agent_input);
    sizes[3] = sizeof(uavmpc_agent_output);
    sizes[4] = sizeof(uavmpc_agent_work);
}

void uavmpc_agent_limits(int limits[2]) {
    limits[0] = UAVMPC_AGENT_MAX_RECEIVED;
    limits[1] = UAVMPC_AGENT_MAX_OUTGOING;
}
