/* Copied from codegen/csrc/agent_batch.c by uavmpc-codegen: edit it there. */
/* uavmpc: the onboard agent for a whole simulated swarm; see agent_batch.h. */
#include "agent_batch.h"

void uavmpc_agent_broadcast_batch(int n, uavmpc_agent_work *works, const int *slot,
                                  const uavmpc_agent_input *inputs, uavmpc_agent_message *msgs) {
    for (int i = 0; i < n; ++i) uavmpc_agent_broadcast(works + slot[i], inputs + i, msgs + i);
}

int uavmpc_agent_step_batch(int n, uavmpc_agent_work *works, const int *slot,
                            const uavmpc_agent_input *inputs, uavmpc_agent_output *outs) {
    int failed = 0;
    for (int i = 0; i < n; ++i)
        failed += uavmpc_agent_step(works + slot[i], inputs + i, outs + i) != UAVMPC_QP_OPTIMAL;
    return failed;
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
