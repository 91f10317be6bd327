/* A swarm of onboard agents in plain C (generated/agent.h), no Python: five quadrotors deploy
 * in the paper's 20 m square, each running its own sample in two calls (broadcast, then step
 * on what its radio received), the simulator's plant moving them between samples. The radio
 * loses each message to each receiver with probability LOSS (the first argument, default
 * 0.3): an agent's inbox holds only what arrived at this sample, and its neighbour table
 * (neighbours.h) keeps the last message of each sender for the rest. Build from the
 * repository root (onboard sources, the host clock hook and the plant):
 *
 *     cc -O2 -std=c99 -Igenerated examples/c/agent_main.c generated/[a-z]*.c -lm -o agents
 *     ./agents 0.3
 *
 * Prints, per agent, its final position, its cell's Chebyshev center and its QP fallbacks,
 * then the closest approach; exits 0 if every agent ended within 0.1 m of its center and no
 * two came within 1 m (tests/test_c_example.py runs it). A flight computer runs the same two
 * calls for its one agent, with its own radio between them and its own uavmpc_clock_s.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "agent.h"
#include "plant.h"

#define N 5
#define SAMPLES 150 /* 30 s at Ts = 0.2 s */
#define SUBSTEPS 10

static uavmpc_agent_work agents[N]; /* one workspace per agent (~68 KB each): static */

/* A uniform number in [0, 1) from a fixed-seed generator: the same losses every run. */
static double uniform(void) {
    static unsigned state = 1;
    state = state * 1103515245u + 12345u;
    return (double)((state >> 8) & 0xffffff) / 16777216.0;
}

int main(int argc, char **argv) {
    const double loss = argc > 1 ? atof(argv[1]) : 0.3;
    const double W_v[8] = {-10, -10, 10, -10, 10, 10, -10, 10}; /* CCW */
    const double W_H[8] = {0, -1, 1, 0, 0, 1, -1, 0};           /* edge e: W_v[e] -> W_v[e+1] */
    const double W_theta[4] = {10, 10, 10, 10};
    const double start[N][2] = {{-8, -8}, {-7, -8.5}, {-8.5, -6}, {-6, -6.5}, {-9, -9}};
    double x[N][UAVMPC_PLANT_NX], u[N][UAVMPC_NU], eta[N][UAVMPC_NU], peak[N][UAVMPC_PLANT_NX];
    double closest[4] = {INFINITY, 0, -1, -1};
    int order[N], sent[N], fallbacks[N] = {0};
    uavmpc_agent_message msgs[N], inbox[N];
    uavmpc_agent_output out[N];

    memset(x, 0, sizeof(x));
    for (int i = 0; i < N; ++i) {
        /* the rest 0: IV-B and IV-C's rules, the documented defaults (agent.h) */
        uavmpc_agent_config config = {.id = i, .initial_mode = UAVMPC_MODE_DEPLOY, .lam = 0.9};
        if (uavmpc_agent_init(&agents[i], &config) != 0) return 2;
        order[i] = i; /* the plant's sort of the agents by x, kept from call to call */
        x[i][0] = start[i][0], x[i][1] = start[i][1], x[i][2] = UAVMPC_Z_BAR; /* hovering */
        for (int j = 0; j < UAVMPC_NU; ++j) eta[i][j] = 1.0;
    }
    for (int k = 0; k < SAMPLES; ++k) {
        uavmpc_agent_input in = {0};
        in.t = 0.2 * k, in.W_v = W_v, in.W_H = W_H, in.W_theta = W_theta, in.m_W = 4;
        in.altitude = NAN, in.inbox = inbox;
        for (int i = 0; i < N; ++i) { /* phase 1: every agent broadcasts */
            in.x = x[i];
            sent[i] = uavmpc_agent_broadcast(&agents[i], &in, &msgs[i]);
        }
        for (int i = 0; i < N; ++i) { /* phase 2: each steps on what arrived */
            in.x = x[i], in.n = 0;
            for (int j = 0; j < N; ++j)
                if (j != i && sent[j] && uniform() >= loss) inbox[in.n++] = msgs[j];
            if (uavmpc_agent_step(&agents[i], &in, &out[i]) != UAVMPC_QP_OPTIMAL) ++fallbacks[i];
            memcpy(u[i], out[i].u, sizeof(u[i]));
        }
        memset(peak, 0, sizeof(peak));
        if (uavmpc_plant_advance(N, &x[0][0], &u[0][0], &eta[0][0], 0.2 / SUBSTEPS, SUBSTEPS,
                                 &peak[0][0], closest, order) != 0)
            return 3;
    }
    int converged = 1;
    for (int i = 0; i < N; ++i) {
        double gap = hypot(x[i][0] - out[i].center[0], x[i][1] - out[i].center[1]);
        printf("agent %d position %.10f %.10f center %.10f %.10f fallbacks %d\n", i, x[i][0],
               x[i][1], out[i].center[0], out[i].center[1], fallbacks[i]);
        converged &= gap <= 0.1;
    }
    printf("closest %.4f\n", closest[0]);
    return converged && closest[0] > 1.0 ? 0 : 1;
}
