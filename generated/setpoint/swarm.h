/* Copied from codegen/csrc/swarm.h by uavmpc-codegen: edit it there. */
/* uavmpc: one call per sampling step for a whole swarm, for a simulator on the host.
 *
 * Batched forms of the per-agent solvers (each agent's problem is still its own: the batch
 * only saves the caller one foreign call per agent) and the Voronoi cells (19) of all
 * agents. No heap, no global state; the caller owns every array. Not onboard code: an
 * agent calls the single-agent functions.
 */
#ifndef UAVMPC_SWARM_H
#define UAVMPC_SWARM_H

#include "chebyshev_lp.h"
#include "qp_solver.h"
#include "voronoi_cell.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Voronoi cells (19) of n agents at pos (n x 2) inside W (see uavmpc_voronoi_cell): cell i
 * is W clipped by the bisectors with the candidates nbr[indptr[i] .. indptr[i+1]) (the
 * Delaunay neighbours: every face is one of them), written in slot i of H, theta, vertices,
 * owner, with its face count in nfaces[i]. Returns 0, or i + 1 for the first agent whose
 * cell has more than UAVMPC_MAX_FACES faces (then nfaces[i] is how many, or
 * UAVMPC_CLIP_CAPACITY + 1 if clipping overflowed). */
int uavmpc_voronoi_cells(int n, const uavmpc_real *pos, const uavmpc_real *W_v,
                         const uavmpc_real *W_H, const uavmpc_real *W_theta, int m_W,
                         const int *indptr, const int *nbr, uavmpc_real tol, uavmpc_real *H,
                         uavmpc_real *theta, uavmpc_real *vertices, int *owner, int *nfaces);

/* Chebyshev centers (21) of n polygons in slots of UAVMPC_MAX_FACES rows (as written by
 * uavmpc_voronoi_cells; rows beyond nfaces[i] are ignored). Writes center (n x 2), radius
 * and status (UAVMPC_LP_*) per polygon. Returns how many are not optimal. */
int uavmpc_chebyshev_batch(int n, const uavmpc_real *H, const uavmpc_real *theta, const int *nfaces,
                           uavmpc_real *center, uavmpc_real *radius, int *status);

/* uavmpc_qp_solve for n agents: agent i uses workspace works[slot[i]] (an array of
 * uavmpc_qp_work), parameters p[i] (UAVMPC_NP), and writes z[i] (UAVMPC_NZ), y[i]
 * (UAVMPC_NBASIS) and info[i]. Returns how many are not optimal. */
int uavmpc_qp_solve_batch(int n, uavmpc_qp_work *works, const int *slot, const uavmpc_real *p,
                          uavmpc_real *z, uavmpc_real *y, uavmpc_qp_info *info);

#ifdef __cplusplus
}
#endif

#endif
