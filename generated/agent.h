/* Copied from codegen/csrc/agent.h by uavmpc-codegen: edit it there. */
/* uavmpc: what one UAV runs at every sampling instant (Section IV of Chevet et al., ICUAS
 * 2018): its mode, its Voronoi cell (19) from the broadcasts it received, the cell's
 * Chebyshev center (21), its objective, the MPC QP (23) and, if the QP fails, a fallback.
 *
 * One sample is two calls, as a decentralised swarm runs it:
 *   1. uavmpc_agent_broadcast: from the agent's own measurement, W and any fault command,
 *      its own mode switches (IV-A/C: INCOMING -> DEPLOY inside W, OUTGOING -> LEFT at the
 *      exit target), and the message it sends (position, velocity, time, flags);
 *   2. uavmpc_agent_step: from the messages received, whether a faulty agent is inside W
 *      (DEPLOY <-> AVOID, IV-B), the cell, the LP, the objective (the Chebyshev center in
 *      DEPLOY, the weighted barycenter in AVOID, or with the regions the closest point of its
 *      contracted safety region, the closest point of W in INCOMING, or with the cells that
 *      of its contracted joining cell in W, the exit target when OUTGOING or LEFT), the QP
 *      and the rotor commands.
 * Scope: both designs (the flight design's estimate, estimator.h, and reference governor
 * included), both avoidances of outgoing agents (IV-B's "barycenter" of the neighbours, or
 * the "regions": corridors around every outgoing agent's path and the safety regions,
 * regions.h), both ways of joining (IV-C's "direct" flight, or the joining "cells",
 * joining.h), any W per sample (time-varying workspaces) and any altitude, on any network (a
 * message older than the sample is taken where its sender has moved since).
 *
 * An agent may receive any number of messages. It clips W with the sites of the nearest
 * UAVMPC_AGENT_MAX_RECEIVED members, nearest first, until no farther site can cut its cell
 * (one farther than twice the cell's farthest vertex); if one it left out still could (a
 * large cell among many members), a second pass over the messages clips with each that
 * does. The cell is exact either way; the limit (-DUAVMPC_AGENT_MAX_RECEIVED=n) only sets
 * how often the second pass runs. With the "regions" avoidance it keeps clear of at most
 * UAVMPC_AGENT_MAX_OUTGOING outgoing agents at once (the first to fail; more are flagged
 * UAVMPC_AGENT_TOO_MANY_OUTGOING: -DUAVMPC_AGENT_MAX_OUTGOING=n raises the limit).
 *
 * Memory: everything is in uavmpc_agent_work (no heap, no globals): one per agent and
 * thread.
 */
#ifndef UAVMPC_AGENT_H
#define UAVMPC_AGENT_H

#include "chebyshev_lp.h"
#include "joining.h"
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

/* Message flags */
#define UAVMPC_MSG_MEMBER 1  /* in the tessellation: has a cell (a neighbour's face) */
#define UAVMPC_MSG_LEAVING 2 /* faulty and inside W: the others avoid it (IV-B) */
#define UAVMPC_MSG_JOINING 4 /* INCOMING: on its way into W (IV-C) */
#define UAVMPC_MSG_LEFT 8    /* LEFT: out of W at its exit target, part of nothing */

/* uavmpc_agent_config.avoidance and .joining (ControllerSettings.avoidance, .joining) */
#define UAVMPC_AVOID_BARYCENTER 0 /* IV-B: the weighted barycenter of the neighbours */
#define UAVMPC_AVOID_REGIONS 1    /* the working regions of several outgoing agents */
#define UAVMPC_JOIN_DIRECT 0      /* IV-C: straight to the closest point of W */
#define UAVMPC_JOIN_CELLS 1       /* each joining agent keeps to its own cell */

/* Fallbacks (uavmpc.controllers.Fallback); -1: none, the QP's answer was applied */
#define UAVMPC_FALLBACK_NONE (-1)
#define UAVMPC_FALLBACK_SHIFTED_PLAN 0
#define UAVMPC_FALLBACK_HOVER 1

/* Step flags (uavmpc_agent_output.flags) */
#define UAVMPC_AGENT_LP_FALLBACK 1        /* the LP failed: the center is the vertex mean */
#define UAVMPC_AGENT_TOO_MANY_FACES 2     /* cell beyond UAVMPC_MAX_FACES: no cell this step */
#define UAVMPC_AGENT_COINCIDENT 4         /* a received site at its own position: skipped */
#define UAVMPC_AGENT_BAD_WORKSPACE 8      /* W with fewer than 3 or too many edges */
#define UAVMPC_AGENT_TOO_MANY_OUTGOING 16 /* over UAVMPC_AGENT_MAX_OUTGOING: the first avoided */
#define UAVMPC_AGENT_NO_REGION 32 /* a side of a path without interior in W: own cell and W */
#define UAVMPC_AGENT_BLOCKED 64   /* regions: no part of the cell in the working region */
#define UAVMPC_AGENT_NO_JOINING_TARGET 128 /* cells: the contracted cell is empty */

typedef struct {
    int id;
    int flags;                  /* UAVMPC_MSG_* */
    double stamp;               /* time of the measurement [s] */
    uavmpc_real position[2];    /* measured horizontal position [m] */
    uavmpc_real velocity[2];    /* measured horizontal velocity [m/s] */
    uavmpc_real site[2];        /* with UAVMPC_MSG_MEMBER: its site, position projected onto W */
    uavmpc_real exit_target[2]; /* with UAVMPC_MSG_LEAVING: its line H (IV-B), its path */
    double fault_time;          /* with UAVMPC_MSG_LEAVING: when it failed (the first avoided) */
} uavmpc_agent_message;

typedef struct {
    int id;
    int initial_mode;        /* UAVMPC_MODE_DEPLOY inside W, UAVMPC_MODE_INCOMING outside */
    uavmpc_real lam;         /* contraction of the terminal set (23f), in [0, 1) */
    uavmpc_real w, kappa;    /* barycenter weights (IV-B): w > 0, kappa > 1 */
    uavmpc_real exit_radius; /* a faulty agent this close to its exit target has left [m] */
    int max_iter;            /* QP iteration cap (uavmpc_qp_settings.max_iter) */
    double time_budget_s;    /* QP time budget, <= 0: none */
    int avoidance;           /* UAVMPC_AVOID_* */
    uavmpc_real corridor;    /* with UAVMPC_AVOID_REGIONS: half-width of the corridors, > 0 [m] */
    int joining;             /* UAVMPC_JOIN_* */
    uavmpc_real safety_distance; /* with UAVMPC_JOIN_CELLS: twice the buffer, >= 0 [m] */
    uavmpc_real side_margin;     /* with UAVMPC_AVOID_REGIONS: hysteresis of the sides, >= 0 [m] */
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
    uavmpc_real effectiveness[4]; /* with fault: the rotors' effectiveness, in (0, 1] */
    uavmpc_real exit_target[2];   /* with fault: where to leave W to */
    /* messages received (step only): inbox[0 .. n), in any order */
    const uavmpc_agent_message *inbox;
    int n;
    /* 1: the inbox is one sample's broadcasts (every stamp t, as where all hear all) as
     * uavmpc_agent_sort_inbox leaves them: the agent then reads only the messages near it
     * along x, with the same outputs. 0: any messages, in any order. */
    int sorted;
} uavmpc_agent_input;

typedef struct {
    int mode;               /* UAVMPC_MODE_* after this sample's switches */
    int flags;              /* UAVMPC_AGENT_* */
    uavmpc_real u[4];       /* absolute rotor commands: hover + u_tilde */
    uavmpc_real u_tilde[4]; /* rotor input deviations applied */
    uavmpc_real target[2];  /* position of the objective x_obj */
    int has_cell;           /* cell, center and radius below are set */
    int nfaces;
    uavmpc_real cell_H[2 * UAVMPC_MAX_FACES];
    uavmpc_real cell_theta[UAVMPC_MAX_FACES];
    uavmpc_real cell_vertices[2 * UAVMPC_MAX_FACES];
    int cell_owner[UAVMPC_MAX_FACES]; /* the neighbour's id, or -(e+1) for edge e of W */
    uavmpc_real center[2], radius;
    int lp_status;    /* UAVMPC_LP_* (with has_cell) */
    double lp_time_s; /* time in the LP, by uavmpc_clock_s() */
    int qp_status;    /* UAVMPC_QP_* */
    int fallback;     /* UAVMPC_FALLBACK_* */
    uavmpc_real slacks[UAVMPC_NZ - UAVMPC_NU * UAVMPC_HORIZON]; /* NaN after a failure */
    uavmpc_qp_info qp_info;
} uavmpc_agent_output;

typedef struct {
    uavmpc_agent_config config;
    int mode;
    uavmpc_real effectiveness[4];
    uavmpc_real exit_target[2];
    double fault_time;
    int inside;                          /* own position in W at the last broadcast */
    uavmpc_real u_prev[4];               /* u_tilde applied at the last sample */
    uavmpc_real plan[UAVMPC_HORIZON][4]; /* the last optimal plan, u_tilde */
    int plan_next;                       /* its next unused input; -1: no plan */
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
/* Phase 1 of a sample: own mode switches and the message to send. */
void uavmpc_agent_broadcast(uavmpc_agent_work *work, const uavmpc_agent_input *in,
                            uavmpc_agent_message *msg);
/* Phase 2: from the messages received, the commands for the next sampling period. Returns
 * the QP status. */
int uavmpc_agent_step(uavmpc_agent_work *work, const uavmpc_agent_input *in,
                      uavmpc_agent_output *out);
/* uavmpc_agent_step with its QP's scratch in *scratch (NULL: its own; uavmpc_qp_solve_in):
 * agents stepped one after another on one thread may share one, with the same outputs. */
int uavmpc_agent_step_in(uavmpc_agent_work *work, uavmpc_qp_scratch *scratch,
                         const uavmpc_agent_input *in, uavmpc_agent_output *out);
/* msgs[0 .. n) into sorted[0 .. n) for uavmpc_agent_input.sorted: those flagged
 * UAVMPC_MSG_LEAVING first, then the others by nondecreasing site[0]. order holds a
 * permutation of 0 .. n-1 on entry (the last sample's: an insertion sort, which a swarm
 * that moved little leaves nearly as it is) and the order of sorted on return. Returns 0,
 * or -1 if the stamps differ or a site is NaN (sorted is then not written). */
int uavmpc_agent_sort_inbox(const uavmpc_agent_message *msgs, int n, int *order,
                            uavmpc_agent_message *sorted);
/* The parameters (UAVMPC_NP, layout in manifest.json) of the last step's QP. */
const uavmpc_real *uavmpc_agent_qp_params(const uavmpc_agent_work *work);

#ifdef __cplusplus
}
#endif

#endif
