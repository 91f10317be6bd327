/* Copied from codegen/csrc/neighbours.h by uavmpc-codegen: edit it there. */
/* uavmpc: what an onboard agent remembers of the others, its neighbour table: the last
 * message heard from each sender, checked on arrival (checks.h), kept until the sender has
 * been silent longer than the timeout.
 *
 * A step's inbox is only what arrived since the last step: it may be empty, repeat a sender
 * or hold stale messages. uavmpc_neighbours_merge keeps, per sender, the newest message that
 * passes the checks; uavmpc_neighbours_expire drops a sender last heard more than the
 * timeout ago. A dropped member becomes a ghost: no longer a site of the tessellation (the
 * others spread over its part of W), but its last known position stays a keep-out (agent.h)
 * until it is heard again, as it may still be there (a lost link, not a crash). The table
 * holds UAVMPC_MAX_AGENTS senders, indexed by id: ids lie in [0, UAVMPC_MAX_AGENTS)
 * (uavmpc_config.h; raised by uavmpc-codegen --max-agents), a message with another id is
 * rejected (UAVMPC_CHECK_MSG_ID). The live entries are listed in order[0 .. n), sorted by
 * uavmpc_neighbours_sort: the outgoing agents first, then by site x (a table whose entries
 * are all of this sample is then read only near the agent); the ghosts follow them, in
 * order[n .. n + ghosts).
 *
 * No heap, no global state: the table lives in the agent's workspace.
 */
#ifndef UAVMPC_NEIGHBOURS_H
#define UAVMPC_NEIGHBOURS_H

#include "checks.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Message flags */
#define UAVMPC_MSG_MEMBER 1  /* in the tessellation: has a cell (a neighbour's face) */
#define UAVMPC_MSG_LEAVING 2 /* faulty and inside W: the others avoid it (IV-B) */
#define UAVMPC_MSG_JOINING 4 /* INCOMING: on its way into W (IV-C) */
#define UAVMPC_MSG_LEFT 8    /* LEFT: out of W at its exit target, part of nothing */

typedef struct {
    int id;                     /* the sender, in [0, UAVMPC_MAX_AGENTS) */
    int flags;                  /* UAVMPC_MSG_*: 0, MEMBER, MEMBER | LEAVING, JOINING or LEFT */
    double stamp;               /* time of the measurement [s] */
    uavmpc_real position[2];    /* measured horizontal position [m] */
    uavmpc_real velocity[2];    /* measured horizontal velocity [m/s] */
    uavmpc_real site[2];        /* with UAVMPC_MSG_MEMBER: its site, position projected onto W */
    uavmpc_real exit_target[2]; /* with UAVMPC_MSG_LEAVING: its line H (IV-B), its path */
    double fault_time;          /* with UAVMPC_MSG_LEAVING: when it failed (the first avoided) */
} uavmpc_agent_message;

typedef struct {
    uavmpc_agent_message entry[UAVMPC_MAX_AGENTS]; /* the last message of sender id */
    int slot[UAVMPC_MAX_AGENTS];                   /* where sender id is in order, -1: none */
    int order[UAVMPC_MAX_AGENTS]; /* the live senders, order[0 .. n), then the ghosts */
    int n, ghosts;
    /* copies of the entries' stamps and sort keys, by id: the loops over the table in its
     * order read these, not the entries (a large table's entries come from memory) */
    double stamp[UAVMPC_MAX_AGENTS];
    uavmpc_real key[UAVMPC_MAX_AGENTS];
    int fresh; /* how many live entries are stamped fresh_t, the last merge's time */
    double fresh_t;
    int heard; /* whether any message was ever accepted */
} uavmpc_neighbours;

void uavmpc_neighbours_clear(uavmpc_neighbours *nb);

/* The n messages of inbox merged at time t by the agent self: each passes the checks of
 * uavmpc_check_message or is rejected, counted in counts[kind] and flagged in the returned
 * UAVMPC_CHECK_BIT bits; an accepted message replaces its sender's entry. */
int uavmpc_neighbours_merge(uavmpc_neighbours *nb, int self, double t, double timeout,
                            const uavmpc_agent_message *inbox, int n, unsigned *counts);

/* Drops the senders last heard more than timeout before t, the members among them kept as
 * ghosts; returns how many. */
int uavmpc_neighbours_expire(uavmpc_neighbours *nb, double t, double timeout);

/* order[0 .. n) by the key of a sorted table: the outgoing agents (UAVMPC_MSG_LEAVING) first,
 * then by nondecreasing site[0] (an insertion sort from the last order, nearly sorted where
 * the swarm moved little). */
void uavmpc_neighbours_sort(uavmpc_neighbours *nb);

/* The k-th entry: live for k in [0, n), a ghost for k in [n, n + ghosts). */
static inline const uavmpc_agent_message *uavmpc_neighbour(const uavmpc_neighbours *nb, int k) {
    return nb->entry + nb->order[k];
}

#ifdef __cplusplus
}
#endif

#endif
