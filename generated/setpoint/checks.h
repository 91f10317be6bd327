/* Copied from codegen/csrc/checks.h by uavmpc-codegen: edit it there. */
/* uavmpc: the onboard agent's input checks. Whatever a flight computer's sensors and radio
 * hand the agent, a value that is not finite or not physically possible is rejected before
 * it reaches the cell, the estimator or the QP. Each kind of rejection has its own flag bit
 * in uavmpc_agent_output.flags (UAVMPC_CHECK_BIT) and its own counter
 * (uavmpc_agent_output.rejections); what the agent does instead is in agent.h.
 *
 * The plausible ranges below are wide on purpose (a sensor glitch is far outside them, a real
 * flight never is); each may be changed with -D<name>=value.
 */
#ifndef UAVMPC_CHECKS_H
#define UAVMPC_CHECKS_H

#include "uavmpc_config.h"
#include "uavmpc_platform.h"

#ifdef __cplusplus
extern "C" {
#endif

/* The kinds of rejection: own inputs of a sample, then a received message's */
#define UAVMPC_CHECK_TIME 0           /* t beyond UAVMPC_CHECK_TIME_RANGE, or before the last */
#define UAVMPC_CHECK_STATE 1          /* own state not finite or outside the ranges below */
#define UAVMPC_CHECK_OUTLIER 2        /* own state failed the innovation gate (flight design) */
#define UAVMPC_CHECK_WORKSPACE 3      /* W not a convex CCW polygon of 3..MAX_WORKSPACE_EDGES */
#define UAVMPC_CHECK_ALTITUDE 4       /* altitude not NaN (z_bar) and not a finite height */
#define UAVMPC_CHECK_FAULT 5          /* fault not 0/1, effectiveness out of range, bad target */
#define UAVMPC_CHECK_MSG_FIELD 6      /* a message field not finite or out of range, bad flags */
#define UAVMPC_CHECK_MSG_ID 7         /* sender id outside [0, UAVMPC_MAX_AGENTS) */
#define UAVMPC_CHECK_MSG_OWN 8        /* the agent's own id */
#define UAVMPC_CHECK_MSG_FUTURE 9     /* stamp later than t + UAVMPC_CHECK_CLOCK_SKEW */
#define UAVMPC_CHECK_MSG_OLD 10       /* stamp older than the neighbour timeout */
#define UAVMPC_CHECK_MSG_DUPLICATE 11 /* not newer than the sender's message kept */
#define UAVMPC_CHECKS 12
/* The uavmpc_agent_output.flags bit of a kind */
#define UAVMPC_CHECK_BIT(kind) (256 << (kind))

/* Plausible ranges: positions, W, sites and targets within UAVMPC_CHECK_RANGE of the origin
 * [m]; speeds per axis up to UAVMPC_CHECK_SPEED [m/s]; body rates up to UAVMPC_CHECK_RATE
 * [rad/s] (a gyro's full scale is 35 rad/s); roll and pitch within pi/2 (beyond, the
 * quadrotor is upside down and the model (3)-(12) meaningless), yaw within pi. */
#ifndef UAVMPC_CHECK_RANGE
#define UAVMPC_CHECK_RANGE 1e4
#endif
#ifndef UAVMPC_CHECK_SPEED
#define UAVMPC_CHECK_SPEED 50.0
#endif
#ifndef UAVMPC_CHECK_RATE
#define UAVMPC_CHECK_RATE 50.0
#endif
/* |t| at most this [s] (32 years): a double's resolution there, 0.1 us, keeps t + Ts > t */
#ifndef UAVMPC_CHECK_TIME_RANGE
#define UAVMPC_CHECK_TIME_RANGE 1e9
#endif
/* A rotor's effectiveness at least this (model.py's MIN_EFFECTIVENESS): below it the hover
 * input m g / (4 K eta) is over 100 times a healthy rotor's, and near zero it overflows. */
#define UAVMPC_MIN_EFFECTIVENESS 0.01
/* How far ahead of the agent's clock a message's stamp may be [s]: the swarm's clocks agree
 * to this (a stamp ahead is taken as of now). */
#ifndef UAVMPC_CHECK_CLOCK_SKEW
#define UAVMPC_CHECK_CLOCK_SKEW 0.05
#endif

/* Whether |v| <= bound (false for NaN and, with a finite bound, for inf). */
int uavmpc_check_within(uavmpc_real v, uavmpc_real bound);

/* Whether the own state x (UAVMPC_PLANT_NX, absolute) is finite and within the ranges. */
int uavmpc_check_state(const uavmpc_real *x);

/* Whether (v, H, theta, m) is a workspace the agent can use: 3 <= m <= UAVMPC_MAX_WORKSPACE_EDGES
 * CCW vertices within the range, rows of unit norm, edge e on row e through vertices e and
 * e + 1, every vertex inside every row, a positive area. */
int uavmpc_check_workspace(const uavmpc_real *v, const uavmpc_real *H, const uavmpc_real *theta,
                           int m);

/* Whether altitude is NaN (hold z_bar) or a finite height within the range. */
int uavmpc_check_altitude(uavmpc_real altitude);

/* Whether a fault command is usable: fault 0, or 1 with every effectiveness in
 * [UAVMPC_MIN_EFFECTIVENESS, 1] and an exit target within the range. */
int uavmpc_check_fault(int fault, const uavmpc_real effectiveness[4],
                       const uavmpc_real exit_target[2]);

#ifdef __cplusplus
}
#endif

#endif
