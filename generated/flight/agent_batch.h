/* Copied from codegen/csrc/agent_batch.h by uavmpc-codegen: edit it there. */
/* uavmpc: the onboard agent's two phases for a whole simulated swarm, one call each (a
 * host convenience: a flight computer calls agent.h for its one agent). */
#ifndef UAVMPC_AGENT_BATCH_H
#define UAVMPC_AGENT_BATCH_H

#include "agent.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Agent i uses works[slot[i]] and inputs[i]; writes msgs[i]. */
void uavmpc_agent_broadcast_batch(int n, uavmpc_agent_work *works, const int *slot,
                                  const uavmpc_agent_input *inputs, uavmpc_agent_message *msgs);
/* Agent i uses works[slot[i]] and inputs[i]; writes outs[i]. Returns how many QPs failed. */
int uavmpc_agent_step_batch(int n, uavmpc_agent_work *works, const int *slot,
                            const uavmpc_agent_input *inputs, uavmpc_agent_output *outs);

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
