/* Copied from codegen/csrc/agent_batch.h by uavmpc-codegen: edit it there. */
/* uavmpc: the onboard agent's two phases for a whole simulated swarm, one call each (a
 * host convenience: a flight computer calls agent.h for its one agent). */
#ifndef UAVMPC_AGENT_BATCH_H
#define UAVMPC_AGENT_BATCH_H

#include "agent.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Agent i uses works[slot[i]] and inputs[i]; writes msgs[i]. Returns how many agents have
 * nothing to send (uavmpc_agent_broadcast returned 0: their messages are stamped -inf). */
int uavmpc_agent_broadcast_batch(int n, uavmpc_agent_work *works, const int *slot,
                                 const uavmpc_agent_input *inputs, uavmpc_agent_message *msgs);
/* Agent i uses works[slot[i]] and inputs[i]; writes outs[i]. Returns how many QPs failed.
 * The QPs share one scratch, that of works[slot[0]] (uavmpc_agent_step_in). */
int uavmpc_agent_step_batch(int n, uavmpc_agent_work *works, const int *slot,
                            const uavmpc_agent_input *inputs, uavmpc_agent_output *outs);

/* The simulator's record of sample k of the n agents of outs (host only: what
 * uavmpc.sim.onboard.account keeps), into row k of its arrays of N agents, output i at
 * column agent[i]: u, target and cell_center (NaN outside DEPLOY and AVOID), mode, and, of
 * all agents, x_all (row k of x) and u_bar_all (row k of u_bar); qp_time[i] and the solved
 * LPs' times lp_time[0..*n_lp); slack_counts[agent[i]][s] counts slacks[s] > slack_tol.
 * known[agent[i]] is the mode the caller knew, updated; inside[agent[i]] whether x_all's
 * agent is in W (W_H w <= W_theta, m_W edges), updated, with crossed[i] set where it
 * changed. Returns UAVMPC_RECORD_* bits. */
#define UAVMPC_RECORD_FLAGS 1    /* an output has flags */
#define UAVMPC_RECORD_FALLBACK 2 /* an agent fell back */
#define UAVMPC_RECORD_MODE 4     /* an agent changed mode */
#define UAVMPC_RECORD_BORDER 8   /* an agent entered or left W */
int uavmpc_agent_record_batch(int n, const int *agent, int N, const double *x_all,
                              const double *u_bar_all, double *x, double *u_bar, double *u,
                              double *target, double *cell_center, signed char *mode,
                              double *qp_time, double *lp_time, int *n_lp, long long *slack_counts,
                              double slack_tol, int *known, const double *W_H,
                              const double *W_theta, int m_W, unsigned char *inside,
                              unsigned char *crossed, const uavmpc_agent_output *outs, int k);

/* Where each of the n members (msgs[i], the last broadcasts, flagged UAVMPC_MSG_MEMBER) took
 * the members of its table to be after its step (uavmpc_agent_message_site) and itself (its
 * site): seen[slot[i]][id] (N x N x 2, the simulator's RealismRecord.seen row); with the
 * working regions an outgoing agent sees nothing, nor is it seen by an agent that avoids it.
 * Other entries are not written. */
void uavmpc_agent_seen_batch(int n, const uavmpc_agent_work *works, const int *slot,
                             const uavmpc_agent_message *msgs, int N, double *seen);

/* sizeof of uavmpc_agent_message, _config, _input, _output, _work: a binding checks its
 * layouts against them. */
void uavmpc_agent_struct_sizes(size_t sizes[5]);

/* The limits the sources were compiled with: UAVMPC_AGENT_MAX_RECEIVED and
 * UAVMPC_AGENT_MAX_OUTGOING. */
void uavmpc_agent_limits(int limits[2]);

#ifdef __cplusplus
}
#endif

#endif
