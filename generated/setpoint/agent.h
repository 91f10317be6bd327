/* Copied from codegen/csrc/agent.h by uavmpc-codegen: edit it there. */
/* uavmpc: what one UAV runs at every sampling instant (Section IV of Chevet et al., ICUAS
 * 2018): its mode, its Voronoi cell (19) from what it heard of the others, the cell's
 * Chebyshev center (21), its objective, the MPC QP (23) and, if the QP fails, a fallback.
 *
 * One sample is two calls, as a decentralised swarm runs it:
 *   1. uavmpc_agent_broadcast: the sample's own inputs checked (its measurement, W, the
 *      altitude, any fault command), its own mode switches (IV-A/C: INCOMING -> DEPLOY inside
 *      W, OUTGOING -> LEFT at the exit target), and the message it sends (position, velocity,
 *      time, flags);
 *   2. uavmpc_agent_step: the messages that arrived since the last step merged into its
 *      neighbour table (neighbours.h), whether a faulty agent is inside W (DEPLOY <-> AVOID,
 *      IV-B), the cell, the LP, the objective (the Chebyshev center in DEPLOY, the weighted
 *      barycenter in AVOID, or with the regions the closest point of its contracted safety
 *      region, the closest point of W in INCOMING, or with the cells that of its contracted
 *      joining cell in W, the exit target when OUTGOING or LEFT), the QP and the rotor
 *      commands. A step without a broadcast in its sample checks the own inputs itself.
 * Scope: both designs (the flight design's estimate, estimator.h, and reference governor
 * included), both avoidances of outgoing agents (IV-B's "barycenter" of the neighbours, or
 * the "regions": corridors around every outgoing agent's path and the safety regions,
 * regions.h), both ways of joining (IV-C's "direct" flight, or the joining "cells",
 * joining.h), any W per sample (time-varying workspaces) and any altitude, on any network.
 *
 * What the agent takes from the others. Its neighbour table keeps the last message of every
 * sender it heard (UAVMPC_MAX_AGENTS senders, ids in [0, UAVMPC_MAX_AGENTS)); a message
 * older than the sample is taken where its sender has moved since (the flight design moves
 * it on at its velocity for its age, at most prediction_limit; the paper design takes it
 * where it was). A sender silent longer than neighbour_timeout is dropped: the agent's cell
 * no longer has its face, and the others spread over its part of W. As it may still be there
 * (its link lost, not crashed), a dropped member stays a ghost until it is heard again: every
 * cell keeps out of safety_distance around its last known position (its face in the cell is
 * the half-plane that far from it, facing the agent; the bisector where the agent is nearer).
 * An agent that has heard others but none for neighbour_timeout (its radio, or the swarm's,
 * is gone) holds its position (UAVMPC_AGENT_ALONE) rather than take all of W, where the others
 * keep out of its way; one that never heard anybody is alone in W and takes it all.
 *
 * What the agent does with bad inputs (checks.h lists the checks, each with its flag bit and
 * counter). A rejected measurement (UAVMPC_AGENT_HELD): the flight design acts on its
 * estimate predicted through it; the paper design, which has none, holds its last accepted
 * measurement (it broadcasts it, its cell is about it) and goes on with the plan it made from
 * it (qp_status UAVMPC_AGENT_QP_SKIPPED, fallback SHIFTED_PLAN) rather than plan anew from
 * a stale state. Once none has been accepted for hold_time the agent hovers without solving
 * (UAVMPC_AGENT_NO_MEASUREMENT, fallback HOVER) until one is. The flight design also rejects a
 * measurement whose innovation fails the chi-square gate (UAVMPC_CHECK_OUTLIER), but never
 * for longer than hold_time: then the measurement re-initialises the estimate. A rejected W
 * or altitude: the last accepted one (none yet: no cell, the position held). A rejected
 * fault command is ignored. A bad clock (t not finite or going back) is taken as the last
 * sample's time plus Ts. A rejected message never enters the table.
 *
 * Cells: the agent clips W with the sites of the nearest UAVMPC_AGENT_MAX_RECEIVED members,
 * nearest first, until no farther site can cut its cell (one farther than twice the cell's
 * farthest vertex); if one it left out still could (a large cell among many members), a
 * second pass over the table clips with each that does. The cell is exact either way; the
 * limit (-DUAVMPC_AGENT_MAX_RECEIVED=n) only sets how often the second pass runs. With the
 * "regions" avoidance it keeps clear of at most UAVMPC_AGENT_MAX_OUTGOING outgoing agents at
 * once (the first to fail; more are flagged UAVMPC_AGENT_TOO_MANY_OUTGOING:
 * -DUAVMPC_AGENT_MAX_OUTGOING=n raises the limit).
 *
 * Memory: everything is in uavmpc_agent_work (no heap, no globals): one per agent and
 * thread.
 */
#ifndef UAVMPC_AGENT_H
#define UAVMPC_AGENT_H

#include "chebyshev_lp.h"
#include "joining.h"
#include "neighbours.h"
#include "qp_solver.h"
#include "regions.h"
#include "voronoi_cell.h"

#ifdef __cplusplus
extern "C" {
#endif

#ifndef UAVMPC_AGENT_MAX_RECEIVED
#define UAVMPC_AGENT_MAX_RECEIVED 32
#endif

/* Modes (Section IV), the values of uavmpc.controllers.Mode */
#define UAVMPC_MODE_DEPLOY 0
#define UAVMPC_MODE_AVOID 1
#define UAVMPC_MODE_OUTGOING 2
#define UAVMPC_MODE_INCOMING 3
#define UAVMPC_MODE_LEFT 4

/* uavmpc_agent_config.avoidance and .joining (ControllerSettings.avoidance, .joining) */
#define UAVMPC_AVOID_BARYCENTER 0 /* IV-B: the weighted barycenter of the neighbours */
#define UAVMPC_AVOID_REGIONS 1    /* the working regions of several outgoing agents */
#define UAVMPC_JOIN_DIRECT 0      /* IV-C: straight to the closest point of W */
#define UAVMPC_JOIN_CELLS 1       /* each joining agent keeps to its own cell */

/* Fallbacks (uavmpc.controllers.Fallback); -1: none, the QP's answer was applied */
#define UAVMPC_FALLBACK_NONE (-1)
#define UAVMPC_FALLBACK_SHIFTED_PLAN 0
#define UAVMPC_FALLBACK_HOVER 1
/* uavmpc_agent_output.qp_status when no QP was solved (UAVMPC_AGENT_HELD in the paper
 * design, UAVMPC_AGENT_NO_MEASUREMENT) */
#define UAVMPC_AGENT_QP_SKIPPED (-1)

/* Step flags (uavmpc_agent_output.flags); the input checks' bits are UAVMPC_CHECK_BIT(kind) */
#define UAVMPC_AGENT_LP_FALLBACK 1        /* the LP failed: the center is the vertex mean */
#define UAVMPC_AGENT_TOO_MANY_FACES 2     /* cell beyond UAVMPC_MAX_FACES: no cell this step */
#define UAVMPC_AGENT_COINCIDENT 4         /* a received site at its own position: skipped */
#define UAVMPC_AGENT_NEIGHBOUR_LOST 8     /* a neighbour timed out at this step: dropped */
#define UAVMPC_AGENT_TOO_MANY_OUTGOING 16 /* over UAVMPC_AGENT_MAX_OUTGOING: the first avoided */
#define UAVMPC_AGENT_NO_REGION 32 /* a side of a path without interior in W: own cell and W */
#define UAVMPC_AGENT_BLOCKED 64   /* regions: no part of the cell in the working region */
#define UAVMPC_AGENT_NO_JOINING_TARGET 128 /* cells: the contracted cell is empty */
#define UAVMPC_AGENT_BAD_TIME UAVMPC_CHECK_BIT(UAVMPC_CHECK_TIME)
#define UAVMPC_AGENT_BAD_STATE UAVMPC_CHECK_BIT(UAVMPC_CHECK_STATE)
#define UAVMPC_AGENT_OUTLIER UAVMPC_CHECK_BIT(UAVMPC_CHECK_OUTLIER)
#define UAVMPC_AGENT_BAD_WORKSPACE UAVMPC_CHECK_BIT(UAVMPC_CHECK_WORKSPACE)
#define UAVMPC_AGENT_BAD_ALTITUDE UAVMPC_CHECK_BIT(UAVMPC_CHECK_ALTITUDE)
#define UAVMPC_AGENT_BAD_FAULT UAVMPC_CHECK_BIT(UAVMPC_CHECK_FAULT)
#define UAVMPC_AGENT_HELD (1 << 20)           /* measurement rejected: the held/predicted state */
#define UAVMPC_AGENT_NO_MEASUREMENT (1 << 21) /* none accepted for hold_time: hovering */
#define UAVMPC_AGENT_ALONE (1 << 22)          /* heard nobody for the timeout: holds position */

/* The defaults of the config's zero fields are the generated UAVMPC_DEFAULT_* of
 * uavmpc_config.h (uavmpc.agent.controller.ControllerSettings, where their reasons are). */
typedef struct {
    int id;                      /* in [0, UAVMPC_MAX_AGENTS) */
    int initial_mode;            /* UAVMPC_MODE_DEPLOY inside W, UAVMPC_MODE_INCOMING outside */
    uavmpc_real lam;             /* contraction of the terminal set (23f), in [0, 1) */
    uavmpc_real w, kappa;        /* barycenter weights (IV-B): w > 0, kappa > 1; 0: default */
    uavmpc_real exit_radius;     /* a faulty agent this close to its exit target has left [m]; 0:
                                  * default */
    int max_iter;                /* QP iteration cap (uavmpc_qp_settings.max_iter); 0: default */
    double time_budget_s;        /* QP time budget, <= 0: none */
    int avoidance;               /* UAVMPC_AVOID_* */
    uavmpc_real corridor;        /* with UAVMPC_AVOID_REGIONS: half-width of the corridors, > 0 [m];
                                  * 0: default */
    int joining;                 /* UAVMPC_JOIN_* */
    uavmpc_real safety_distance; /* how near two agents may come, > 0 [m]: the keep-out of a
                                  * ghost; with UAVMPC_JOIN_CELLS twice the buffer; 0: default */
    uavmpc_real side_margin;     /* with UAVMPC_AVOID_REGIONS: hysteresis of the sides, >= 0 [m] */
    double neighbour_timeout;    /* a sender silent longer is dropped, > 0 [s]; 0: default */
    double prediction_limit;     /* the flight design predicts a stale message at most this
                                  * far, > 0 [s]; 0: default */
    double hold_time;            /* acts on a held or predicted state at most this long, then
                                  * hovers, > 0 [s]; 0: default */
    uavmpc_real gate;            /* the flight design's innovation gate: chi-square (12
                                  * degrees of freedom) threshold, > 0; 0: default */
} uavmpc_agent_config;

typedef struct {
    double t;               /* sample time [s] */
    const uavmpc_real *x;   /* own measured state, UAVMPC_PLANT_NX, absolute */
    const uavmpc_real *W_v; /* W: CCW vertices (m_W x 2) */
    const uavmpc_real *W_H; /* edge e on W_H[e] w <= W_theta[e] */
    const uavmpc_real *W_theta;
    int m_W;
    uavmpc_real altitude;         /* altitude to hold [m]; NaN: z_bar */
    int fault;                    /* 1: a rotor fault diagnosed at this sample */
    uavmpc_real effectiveness[4]; /* with fault: the rotors' effectiveness, in [0.01, 1] */
    uavmpc_real exit_target[2];   /* with fault: where to leave W to */
    /* the messages that arrived since the last step (step only): inbox[0 .. n), any order,
     * any senders, repeats and stale ones included */
    const uavmpc_agent_message *inbox;
    int n;
} uavmpc_agent_input;

/* What the setpoint design sends the vehicle's own attitude loop (uavmpc.autopilot maps it to
 * RotorPy's cmd_ctatt and cflib's send_setpoint). Frames: world z up, body x forward, y left,
 * z up; ZYX Euler angles (body to world Rz(yaw) Ry(pitch) Rx(roll)): a positive pitch tilts
 * the nose down and accelerates +x, a positive roll accelerates -y; the yaw rate is positive
 * counter-clockwise seen from above. */
typedef struct {
    uavmpc_real roll, pitch; /* [rad] */
    uavmpc_real yaw;         /* the heading held [rad]: 0 */
    uavmpc_real yaw_rate;    /* [rad/s]: -yaw error / the yaw loop's time constant */
    uavmpc_real thrust;      /* collective, along body z [N] */
} uavmpc_setpoint;

typedef struct {
    int mode;                       /* UAVMPC_MODE_* after this sample's switches */
    int flags;                      /* UAVMPC_AGENT_* and UAVMPC_CHECK_BIT(kind) */
    uavmpc_real u[UAVMPC_NU];       /* absolute commands: hover + u_tilde (rotor inputs, or
                                     * the setpoint design's roll, pitch [rad], thrust [N]) */
    uavmpc_real u_tilde[UAVMPC_NU]; /* input deviations applied */
    uavmpc_real target[2];          /* position of the objective x_obj */
    int has_cell;                   /* cell, center and radius below are set */
    int nfaces;
    uavmpc_real cell_H[2 * UAVMPC_MAX_FACES];
    uavmpc_real cell_theta[UAVMPC_MAX_FACES];
    uavmpc_real cell_vertices[2 * UAVMPC_MAX_FACES];
    int cell_owner[UAVMPC_MAX_FACES]; /* the neighbour's (or ghost's) id, -(e+1): edge e of W */
    uavmpc_real center[2], radius;
    int lp_status;    /* UAVMPC_LP_* (with has_cell) */
    double lp_time_s; /* time in the LP, by uavmpc_clock_s() */
    int qp_status;    /* UAVMPC_QP_*, or UAVMPC_AGENT_QP_SKIPPED */
    int fallback;     /* UAVMPC_FALLBACK_* */
    uavmpc_real slacks[UAVMPC_NZ - UAVMPC_NU * UAVMPC_HORIZON]; /* NaN after a failure */
    uavmpc_qp_info qp_info;
    int neighbours;                     /* senders in the neighbour table */
    unsigned rejections[UAVMPC_CHECKS]; /* inputs rejected since init, by kind (checks.h) */
    uavmpc_setpoint setpoint;           /* the setpoint design's commands; NaN in the others */
} uavmpc_agent_output;

typedef struct {
    uavmpc_agent_config config; /* with the defaults in place of its zero fields */
    int mode;
    uavmpc_real effectiveness[4];
    uavmpc_real input_effectiveness[UAVMPC_NU]; /* of the inputs (MpcDesign.input_effectiveness) */
    uavmpc_real exit_target[2];
    double fault_time;
    int inside;                                  /* own position in W at the last broadcast */
    uavmpc_real u_prev[UAVMPC_NU];               /* u_tilde applied at the last sample */
    uavmpc_real plan[UAVMPC_HORIZON][UAVMPC_NU]; /* the last optimal plan, u_tilde */
    int plan_next;                               /* its next unused input; -1: no plan */
    /* the sample's own inputs after their checks (checked: by this sample's broadcast) */
    int checked, sample_flags, started;
    double t;                              /* the sample's time */
    uavmpc_real x[UAVMPC_PLANT_NX];        /* the own state acted on: measured, held or predicted */
    double x_time;                         /* when the last accepted measurement was taken */
    double x_stamp;                        /* the time x is of, as broadcast */
    uavmpc_real measured[UAVMPC_PLANT_NX]; /* the last accepted measurement */
    int has_W;                             /* the last accepted W: */
    uavmpc_real W_v[2 * UAVMPC_MAX_WORKSPACE_EDGES], W_H[2 * UAVMPC_MAX_WORKSPACE_EDGES];
    uavmpc_real W_theta[UAVMPC_MAX_WORKSPACE_EDGES];
    int m_W;
    uavmpc_real altitude; /* the last accepted altitude, NaN: z_bar */
    unsigned rejections[UAVMPC_CHECKS];
    uavmpc_neighbours nb; /* the last message of every sender heard */
    int holding;          /* UAVMPC_AGENT_ALONE since the last sample: it holds hold */
    uavmpc_real hold[2];
    uavmpc_real sites[2 * UAVMPC_AGENT_MAX_RECEIVED];
    int site_msg[UAVMPC_AGENT_MAX_RECEIVED];
    uavmpc_real dist[UAVMPC_AGENT_MAX_RECEIVED];
    uavmpc_real reach;          /* of its last cell (uavmpc_polygon_reach); 0: none yet */
    uavmpc_real est[UAVMPC_NX]; /* the flight design's estimate (estimator.h) */
    int est_started;
    uavmpc_real objective[2]; /* the flight design's governed objective */
    int has_objective;
    uavmpc_corridors corridors; /* the "regions" avoidance: the outgoing agents' paths */
    uavmpc_safety safety;       /* this agent's side of them (kept between samples), regions */
    uavmpc_real p[UAVMPC_NP];
    uavmpc_real z[UAVMPC_NZ];
    uavmpc_qp_work qp;
} uavmpc_agent_work;

size_t uavmpc_agent_work_size(void);
/* Returns 0, or -1 for a config outside the ranges above (nothing is initialised then). */
int uavmpc_agent_init(uavmpc_agent_work *work, const uavmpc_agent_config *config);
/* Phase 1 of a sample: the own inputs checked, own mode switches and the message to send.
 * Returns 1, or 0 if the agent has nothing to send (no measurement accepted yet: msg is then
 * stamped -inf, which every receiver rejects). */
int uavmpc_agent_broadcast(uavmpc_agent_work *work, const uavmpc_agent_input *in,
                           uavmpc_agent_message *msg);
/* Phase 2: from the messages that arrived, the commands for the next sampling period.
 * Returns the QP status (UAVMPC_AGENT_QP_SKIPPED: none solved). */
int uavmpc_agent_step(uavmpc_agent_work *work, const uavmpc_agent_input *in,
                      uavmpc_agent_output *out);
/* uavmpc_agent_step with its QP's scratch in *scratch (NULL: its own; uavmpc_qp_solve_in):
 * agents stepped one after another on one thread may share one, with the same outputs. */
int uavmpc_agent_step_in(uavmpc_agent_work *work, uavmpc_qp_scratch *scratch,
                         const uavmpc_agent_input *in, uavmpc_agent_output *out);
/* The parameters (UAVMPC_NP, layout in manifest.json) of the last step's QP. */
const uavmpc_real *uavmpc_agent_qp_params(const uavmpc_agent_work *work);

#ifdef __cplusplus
}
#endif

#endif
