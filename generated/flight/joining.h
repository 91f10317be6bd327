/* Copied from codegen/csrc/joining.h by uavmpc-codegen: edit it there. */
/* uavmpc: the joining cells (the "cells" joining of IV-C, not in the paper; the Python agent's
 * uavmpc.agent.neighbourhood.Neighbourhoods.joining and uavmpc.agent.controller.joining_target).
 *
 * A joining agent's terminal set (23f) is its Voronoi cell among the joining agents and the
 * others not yet LEFT, in a box around W and all of them (its margin UAVMPC_JOINING_BOX_SHARE of
 * W's extent), with the faces it shares with another agent moved in by half the safety distance;
 * its objective is the point closest to it of that cell, contracted about its Chebyshev center, and
 * of W shrunk by UAVMPC_JOIN_MARGIN (where the two do not meet, the point of the contracted cell
 * closest to W's closest point). The cell itself is the agent's (agent.c clips the box with
 * the sites as it clips W); this file holds the rule's geometry. No heap, no global state.
 */
#ifndef UAVMPC_JOINING_H
#define UAVMPC_JOINING_H

#include "polygon.h"

#ifdef __cplusplus
extern "C" {
#endif

/* The box [lo - margin, hi + margin] (lo, hi: the corners of the sites and W; margin:
 * UAVMPC_JOINING_BOX_SHARE of W's extent, the larger side of its bounding box): its CCW
 * vertices v (4 x 2), rows H (4 x 2) and theta, and its bounds box = {x_min, y_min, x_max,
 * y_max}. */
void uavmpc_joining_box(const uavmpc_real lo[2], const uavmpc_real hi[2], uavmpc_real margin,
                        uavmpc_real v[8], uavmpc_real H[8], uavmpc_real theta[4],
                        uavmpc_real box[4]);

/* Moves the faces of a cell (theta, owner, f) shared with another agent (owner >= 0) in by
 * half. */
void uavmpc_joining_buffer(uavmpc_real *theta, const int *owner, int f, uavmpc_real half);

/* The objective of the joining agent at p with the buffered cell (H, theta, f) in box, its
 * Chebyshev center and lam, in W (W_v, W_H, W_theta, m_W). Returns 0, or -1 if even the
 * contracted cell alone has no interior (then the target is W's closest point). */
int uavmpc_joining_target(const uavmpc_real *H, const uavmpc_real *theta, int f,
                          const uavmpc_real center[2], uavmpc_real lam, const uavmpc_real *W_v,
                          const uavmpc_real *W_H, const uavmpc_real *W_theta, int m_W,
                          const uavmpc_real box[4], const uavmpc_real p[2], uavmpc_real target[2]);

#ifdef __cplusplus
}
#endif

#endif
