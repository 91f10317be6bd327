/* Copied from codegen/csrc/neighbours.c by uavmpc-codegen: edit it there. */
/* uavmpc: the onboard agent's neighbour table; see neighbours.h. */
#include "neighbours.h"

#include <string.h>

void uavmpc_neighbours_clear(uavmpc_neighbours *nb) {
    memset(nb, 0, sizeof(*nb));
    for (int id = 0; id < UAVMPC_MAX_AGENTS; ++id) nb->slot[id] = -1;
}

/* The flags an agent broadcasts in one of its modes (agent.c, uavmpc_agent_broadcast) */
static int valid_flags(int flags) {
    return flags == 0 || flags == UAVMPC_MSG_MEMBER ||
           flags == (UAVMPC_MSG_MEMBER | UAVMPC_MSG_LEAVING) || flags == UAVMPC_MSG_JOINING ||
           flags == UAVMPC_MSG_LEFT;
}

#define RANGE UAVMPC_R(UAVMPC_CHECK_RANGE)
#define SPEED UAVMPC_R(UAVMPC_CHECK_SPEED)

static int fields_ok(const uavmpc_agent_message *m) {
    const uavmpc_real *points[3] = {m->position, m->site, m->exit_target};
    for (int k = 0; k < 3; ++k)
        if (!uavmpc_check_within(points[k][0], RANGE) || !uavmpc_check_within(points[k][1], RANGE))
            return 0;
    return valid_flags(m->flags) && uavmpc_check_within(m->velocity[0], SPEED) &&
           uavmpc_check_within(m->velocity[1], SPEED) && m->stamp == m->stamp &&
           m->fault_time > -HUGE_VAL && m->fault_time < HUGE_VAL;
}

/* The kind of rejection of m arriving at time t at the agent self (UAVMPC_CHECK_MSG_*), -1 if
 * it is accepted. */
static int message_check(const uavmpc_neighbours *nb, const uavmpc_agent_message *m, int self,
                         double t, double timeout) {
    if (m->id < 0 || m->id >= UAVMPC_MAX_AGENTS) return UAVMPC_CHECK_MSG_ID;
    if (m->id == self) return UAVMPC_CHECK_MSG_OWN;
    if (!fields_ok(m)) return UAVMPC_CHECK_MSG_FIELD;
    if (m->stamp > t + UAVMPC_CHECK_CLOCK_SKEW) return UAVMPC_CHECK_MSG_FUTURE;
    if (!(t - m->stamp <= timeout)) return UAVMPC_CHECK_MSG_OLD;
    if (nb->slot[m->id] >= 0 && !(m->stamp > nb->stamp[m->id])) return UAVMPC_CHECK_MSG_DUPLICATE;
    return -1;
}

static void place(uavmpc_neighbours *nb, int id, int k) { nb->order[k] = id, nb->slot[id] = k; }

/* Sender id among the live entries (new, or a ghost heard again), at order[n - 1]. */
static void live(uavmpc_neighbours *nb, int id) {
    int k = nb->slot[id], first_ghost = nb->n;
    if (k >= 0 && k < nb->n) return;
    if (k < 0) { /* new: the first ghost moves to the end of the ghosts */
        if (nb->ghosts > 0) place(nb, nb->order[first_ghost], first_ghost + nb->ghosts);
    } else { /* a ghost: it swaps with the first ghost, which leaves the ghosts */
        place(nb, nb->order[first_ghost], k);
        --nb->ghosts;
    }
    place(nb, id, first_ghost);
    ++nb->n;
}

static uavmpc_real sort_key(const uavmpc_agent_message *m) {
    return m->flags & UAVMPC_MSG_LEAVING ? -UAVMPC_HUGE : m->site[0];
}

int uavmpc_neighbours_merge(uavmpc_neighbours *nb, int self, double t, double timeout,
                            const uavmpc_agent_message *inbox, int n, unsigned *counts) {
    int flags = 0;
    if (t != nb->fresh_t) nb->fresh = 0, nb->fresh_t = t; /* entries of earlier samples */
    for (int k = 0; k < n; ++k) {
        const uavmpc_agent_message *m = inbox + k;
        int kind = message_check(nb, m, self, t, timeout);
        if (kind >= 0) {
            ++counts[kind], flags |= UAVMPC_CHECK_BIT(kind);
            continue;
        }
        int id = m->id, was_fresh = nb->slot[id] >= 0 && nb->slot[id] < nb->n && nb->stamp[id] == t;
        live(nb, id);
        nb->entry[id] = *m;
        nb->stamp[id] = m->stamp, nb->key[id] = sort_key(m);
        nb->fresh += (m->stamp == t) - was_fresh;
        nb->heard = 1;
    }
    return flags;
}

int uavmpc_neighbours_expire(uavmpc_neighbours *nb, double t, double timeout) {
    int kept = 0, n = nb->n, ghosts = nb->ghosts, fresh_ghosts[UAVMPC_MAX_AGENTS], g = 0, old = 0;
    for (int k = 0; k < n && !old; ++k) old = t - nb->stamp[nb->order[k]] > timeout;
    if (!old) return 0;
    for (int k = 0; k < n; ++k) {
        int id = nb->order[k];
        if (!(t - nb->stamp[id] > timeout)) {
            place(nb, id, kept++);
        } else if (nb->entry[id].flags & UAVMPC_MSG_MEMBER) {
            fresh_ghosts[g++] = id;
        } else {
            nb->slot[id] = -1;
        }
    }
    for (int k = 0; k < ghosts; ++k) place(nb, nb->order[n + k], kept + k);
    for (int k = 0; k < g; ++k) place(nb, fresh_ghosts[k], kept + ghosts + k);
    nb->n = kept, nb->ghosts = ghosts + g;
    return n - kept;
}

void uavmpc_neighbours_sort(uavmpc_neighbours *nb) {
    int *order = nb->order;
    const uavmpc_real *keys = nb->key;
    for (int a = 1; a < nb->n; ++a) {
        int id = order[a], b = a;
        uavmpc_real key = keys[id];
        for (; b > 0 && keys[order[b - 1]] > key; --b) order[b] = order[b - 1];
        order[b] = id;
    }
    for (int k = 0; k < nb->n; ++k) nb->slot[order[k]] = k;
}
