/* Copied from codegen/csrc/polygon.h by uavmpc-codegen: edit it there. */
/* uavmpc: convex polygons, as uavmpc.geometry handles them: a Sutherland-Hodgman cut by a
 * half-plane, the edges worth keeping, membership, the closest point (Workspace.closest_point)
 * and a polygon from half-planes (Workspace.from_halfspaces). A polygon is n CCW vertices P
 * (n x 2) whose edge k (P[k] -> P[k+1]) lies on row k, H[k] w <= theta[k]. No heap, no
 * global state.
 */
#ifndef UAVMPC_POLYGON_H
#define UAVMPC_POLYGON_H

#include "uavmpc_config.h"
#include "uavmpc_platform.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Vertices a polygon may have while it is clipped (a cut adds at most one). */
#define UAVMPC_CLIP_CAPACITY (4 * UAVMPC_MAX_FACES + UAVMPC_MAX_WORKSPACE_EDGES)
/* Rows of uavmpc_polygon_from_halfplanes (a cell's and W's), and the vertices it may write */
#define UAVMPC_HALFPLANES_MAX (UAVMPC_MAX_FACES + UAVMPC_MAX_WORKSPACE_EDGES)
#define UAVMPC_HALFPLANES_CAPACITY (UAVMPC_HALFPLANES_MAX + 4)
/* uavmpc.geometry.EDGE_TOL: an edge not longer than this times the diameter is dropped */
#define UAVMPC_EDGE_TOL UAVMPC_TOL(1e-10, 1e-5)

/* The cut of (P, own, n) by h . w <= t into (Q, qown), which hold cap vertices (cap <=
 * UAVMPC_CLIP_CAPACITY): a vertex within tol of the line is on it; the edge the cut creates
 * gets new_owner. Returns the new count, or -1 past cap. */
int uavmpc_polygon_clip(const uavmpc_real *P, const int *own, int n, const uavmpc_real h[2],
                        uavmpc_real t, int new_owner, uavmpc_real tol, uavmpc_real *Q, int *qown,
                        int cap);

/* Keeps, in place, the vertices (and owners) whose edge to the next vertex is longer than tol;
 * returns how many. */
int uavmpc_polygon_long_edges(uavmpc_real *P, int *own, int n, uavmpc_real tol);

/* Whether H[e] p <= theta[e] + tol for every row e < m. */
int uavmpc_polygon_contains(const uavmpc_real *H, const uavmpc_real *theta, int m,
                            const uavmpc_real p[2], uavmpc_real tol);

/* The closest point q of the polygon (H, theta, V, m) to p: p itself inside, else the nearest
 * point of the nearest edge (the first on a tie). */
void uavmpc_polygon_closest_point(const uavmpc_real *H, const uavmpc_real *theta,
                                  const uavmpc_real *V, int m, const uavmpc_real p[2],
                                  uavmpc_real q[2]);

/* The largest distance between two of the n vertices P. */
uavmpc_real uavmpc_polygon_diameter(const uavmpc_real *P, int n);

/* The signed area of the n vertices P (> 0 counter-clockwise). */
uavmpc_real uavmpc_polygon_area(const uavmpc_real *P, int n);

/* The polygon {w : H w <= theta} of k rows (any norm, any order; k <= UAVMPC_HALFPLANES_MAX),
 * bounded and inside the box [box[0], box[2]] x [box[1], box[3]]: the box clipped by each row,
 * the edges not longer than UAVMPC_EDGE_TOL times its diameter dropped. Writes its normalised
 * rows and vertices (vertex j: the meet of rows j - 1 and j), at most
 * UAVMPC_HALFPLANES_CAPACITY. Returns the edge count, 0 if the set has no interior (empty, a
 * segment or a point). */
int uavmpc_polygon_from_halfplanes(const uavmpc_real *H, const uavmpc_real *theta, int k,
                                   const uavmpc_real box[4], uavmpc_real *oH, uavmpc_real *otheta,
                                   uavmpc_real *oV);

#ifdef __cplusplus
}
#endif

#endif
