/* Copied from codegen/csrc/agent_cell.h by uavmpc-codegen: edit it there. */
/* uavmpc: the onboard agent's cell from its neighbour table (agent_cell.c, for agent.c): the
 * sites it clips W with, the cell (19), its Chebyshev center (21), the outgoing agents to
 * keep clear of, the working regions' safety region, the joining cell and the barycenter of
 * IV-B. Every function reads the sample from the workspace: its time (work->t), its W
 * (work->W_*) and its table (work->nb). */
#ifndef UAVMPC_AGENT_CELL_H
#define UAVMPC_AGENT_CELL_H

#include "agent.h"

#ifdef __cplusplus
extern "C" {
#endif

/* A polygon the agent clips its cell from: W, or the joining agents' box. */
typedef struct {
    const uavmpc_real *v, *H, *theta;
    int m;
} uavmpc_polygon_ref;

/* Whose sites a cell is clipped with: the members (IV-A/B), the members but the outgoing
 * agents (the working regions: they are in no tessellation), every agent not LEFT (the
 * joining cells: where they are, not projected onto W). */
enum { UAVMPC_SITES_MEMBERS, UAVMPC_SITES_COOPERATING, UAVMPC_SITES_JOINING };

/* A scan of the table for a cell (uavmpc_agent_scan_sites): the sites kept in work (n of
 * them), the tolerance and the squared distance of the nearest site left out. */
typedef struct {
    int n;
    uavmpc_real tol, left_out;
} uavmpc_site_scan;

uavmpc_polygon_ref uavmpc_agent_workspace(const uavmpc_agent_work *work);

/* Where the agent takes the sender of m to be, in W: the sender's own site if m is of this
 * sample, else its position (with the flight design moved on at its velocity for the
 * message's age, at most prediction_limit) projected onto W now. */
void uavmpc_agent_message_site(const uavmpc_agent_work *work, const uavmpc_agent_message *m,
                               uavmpc_real site[2]);

/* The sites of this kind around the agent at self in the polygon P, the nearest kept in work
 * by increasing distance; in the same pass, the outgoing agent to keep clear of (the one
 * that failed first, then the lower id), returned (NULL: none). */
const uavmpc_agent_message *uavmpc_agent_scan_sites(uavmpc_agent_work *work,
                                                    const uavmpc_real self[2], int kind,
                                                    const uavmpc_polygon_ref *P,
                                                    uavmpc_agent_output *out,
                                                    uavmpc_site_scan *scan);

/* The outgoing agent inside W to keep clear of, without a scan (NULL: none). */
const uavmpc_agent_message *uavmpc_agent_leaving(const uavmpc_agent_work *work);

/* The cell (19) of the agent at self in P from the scan s into out; returns its face count,
 * 0 if it has none this step (flagged). */
int uavmpc_agent_clip_cell(uavmpc_agent_work *work, const uavmpc_real self[2], int kind,
                           const uavmpc_polygon_ref *P, const uavmpc_site_scan *s,
                           uavmpc_agent_output *out);

/* The Chebyshev center (21) of the cell in out; if the LP fails, the mean of its vertices. */
void uavmpc_agent_center_of(uavmpc_agent_output *out);

/* The "regions" avoidance: the safety region, its center, the objective (out->target) and
 * the polygon of (23d) (*ws, NULL: W). */
void uavmpc_agent_safety_region(uavmpc_agent_work *work, const uavmpc_real self[2],
                                const uavmpc_site_scan *scan, uavmpc_agent_output *out,
                                const uavmpc_region **ws);

/* The joining cell of the agent at self (joining.h) and the box it lies in. */
void uavmpc_agent_joining_cell(uavmpc_agent_work *work, const uavmpc_real self[2],
                               uavmpc_agent_output *out, uavmpc_real box[4]);

/* Section IV-B: the weighted barycenter of the neighbour points around the cell in out, away
 * from the line H of the leaving agent lv at lv_pos. */
void uavmpc_agent_barycenter(const uavmpc_agent_work *work, const uavmpc_agent_output *out,
                             const uavmpc_real self[2], const uavmpc_agent_message *lv,
                             const uavmpc_real lv_pos[2], uavmpc_real target[2]);

#ifdef __cplusplus
}
#endif

#endif
