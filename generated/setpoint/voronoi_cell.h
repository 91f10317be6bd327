/* Copied from codegen/csrc/voronoi_cell.h by uavmpc-codegen: edit it there. */
/* uavmpc: one agent's Voronoi cell (19), clipped from the workspace by the bisectors with
 * the sites it knows. No heap, no global state. Sizes: UAVMPC_MAX_FACES rows per cell and
 * UAVMPC_MAX_WORKSPACE_EDGES edges of W (uavmpc_config.h; raised by uavmpc-codegen
 * --max-faces / --max-workspace-edges).
 */
#ifndef UAVMPC_VORONOI_CELL_H
#define UAVMPC_VORONOI_CELL_H

#include "polygon.h"

#ifdef __cplusplus
extern "C" {
#endif

/* The cell of the agent at self in the workspace W, the CCW polygon with vertices W_v
 * (m_W x 2) whose edge e (W_v[e] -> W_v[e+1]) lies on the row W_H[e] w <= W_theta[e]: W
 * clipped by the bisector half-planes with the n candidates, in order. Candidate c is at
 * sites + 2 pick[c] (sites + 2 c if pick is NULL) and is called pick[c] (or c) in owner. With dist
 * (the candidates' distances to self, increasing) the clipping stops at the first candidate farther
 * than twice the cell's farthest vertex, which no longer cuts it; NULL clips by every candidate. A
 * vertex within tol of a clipping line counts as on it, and edges not longer than tol are dropped
 * with their rows. Writes, in slots of UAVMPC_MAX_FACES: H (x 2), theta, the CCW vertices (x 2;
 * edge j from vertex j to j+1 lies on row j) and owner (the other agent of a bisector row, -(e+1)
 * for edge e of W); unused rows get theta = inf. Returns the face count: above UAVMPC_MAX_FACES the
 * rows past it are not written (and UAVMPC_CLIP_CAPACITY + 1 means clipping overflowed); -1 if m_W
 * is not in [3, UAVMPC_CLIP_CAPACITY] (W may itself be a cell, clipped further); 0 if the cell is
 * empty. */
int uavmpc_voronoi_cell(const uavmpc_real self[2], int n, const uavmpc_real *sites, const int *pick,
                        const uavmpc_real *dist, const uavmpc_real *W_v, const uavmpc_real *W_H,
                        const uavmpc_real *W_theta, int m_W, uavmpc_real tol, uavmpc_real *H,
                        uavmpc_real *theta, uavmpc_real *vertices, int *owner);

/* The largest distance from self to a vertex of the polygon P (n x 2): a site farther
 * from self than twice it cannot cut self's cell P. */
uavmpc_real uavmpc_polygon_reach(const uavmpc_real *P, int n, const uavmpc_real self[2]);

#ifdef __cplusplus
}
#endif

#endif
