/* Copied from codegen/csrc/regions.h by uavmpc-codegen: edit it there. */
/* uavmpc: the working regions of several outgoing agents (the "regions" avoidance, after
 * Chevet et al., J. Intell. Robot. Syst. 2020; uavmpc.agent.regions has the construction and
 * its choices, which this file computes for one cooperating agent, as the Python agent does).
 *
 * Outgoing agent j inside W at p_j, leaving towards e_j, with u_j the unit vector from p_j to
 * e_j and n_j its left normal: a point x has s_j = n_j . (x - p_j) and t_j = u_j . (x - p_j).
 * Its corridor {|s_j| < d, t_j > -d} is left free; a cooperating agent keeps to the side of
 * every path it lies deepest in (left s_j >= d, right s_j <= -d, behind t_j <= -d; the depths
 * s_j - d, -s_j - d, -t_j - d), with a hysteresis: the side it kept at the previous sample
 * unless another is deeper by more than the margin (uavmpc_safety keeps them, by the path's
 * agent id; a new path is assigned afresh, a path gone forgotten). Its
 * working region is W on those sides (the same sides at margin 0 where that has no
 * interior), its safety region its Voronoi cell cut by that region (the whole cell if the
 * cut leaves nothing: a blocked agent), its objective the closest point of the safety region
 * contracted about its Chebyshev center (of the working region for a blocked agent), and the
 * polygon of (23d) its working region once inside it, the same sides at margin 0 before.
 *
 * Limits: UAVMPC_AGENT_MAX_OUTGOING paths at once (-DUAVMPC_AGENT_MAX_OUTGOING=n raises it);
 * a region has at most UAVMPC_MAX_WORKSPACE_EDGES + UAVMPC_AGENT_MAX_OUTGOING edges. No heap,
 * no global state.
 */
#ifndef UAVMPC_REGIONS_H
#define UAVMPC_REGIONS_H

#include "polygon.h"

#ifdef __cplusplus
extern "C" {
#endif

#ifndef UAVMPC_AGENT_MAX_OUTGOING
#define UAVMPC_AGENT_MAX_OUTGOING 8
#endif
#define UAVMPC_REGION_EDGES (UAVMPC_MAX_WORKSPACE_EDGES + UAVMPC_AGENT_MAX_OUTGOING)
/* The vertices of a cell or W while it is cut by the paths (one more per path at most) */
#define UAVMPC_REGION_CAPACITY (UAVMPC_MAX_FACES + UAVMPC_REGION_EDGES)
#if UAVMPC_REGION_CAPACITY > UAVMPC_CLIP_CAPACITY
#error "UAVMPC_AGENT_MAX_OUTGOING is too large for the clipping capacity (polygon.h)"
#endif

/* The side of a path an agent keeps to (uavmpc.agent.regions LEFT, RIGHT, BEHIND) */
#define UAVMPC_SIDE_LEFT 0
#define UAVMPC_SIDE_RIGHT 1
#define UAVMPC_SIDE_BEHIND 2

typedef struct {
    int n;                                            /* paths */
    uavmpc_real d;                                    /* half-width of the corridors [m] */
    uavmpc_real margin;                               /* hysteresis of the sides, >= 0 [m] */
    int id[UAVMPC_AGENT_MAX_OUTGOING];                /* the outgoing agent of path j */
    uavmpc_real start[2 * UAVMPC_AGENT_MAX_OUTGOING]; /* p_j */
    uavmpc_real dir[2 * UAVMPC_AGENT_MAX_OUTGOING];   /* u_j */
} uavmpc_corridors;

typedef struct {
    int m; /* edges; 0: no interior */
    uavmpc_real H[2 * UAVMPC_REGION_EDGES], theta[UAVMPC_REGION_EDGES];
    uavmpc_real V[2 * UAVMPC_REGION_EDGES];
} uavmpc_region;

typedef struct {
    int sides[UAVMPC_AGENT_MAX_OUTGOING];     /* UAVMPC_SIDE_* of every path */
    int kept;                                 /* paths of the last sample's sides; 0: none */
    int kept_id[UAVMPC_AGENT_MAX_OUTGOING];   /* their outgoing agents */
    int kept_side[UAVMPC_AGENT_MAX_OUTGOING]; /* and the side kept of each */
    uavmpc_region working;                    /* on those sides, d from every path */
    uavmpc_region clear;                      /* the same sides at margin 0 */
    int blocked;                              /* the cut left nothing: the whole cell is kept */
} uavmpc_safety;

/* No paths, half-width d, hysteresis margin of the sides (>= 0; 0: a side is kept only on an
 * exact tie). */
void uavmpc_corridors_init(uavmpc_corridors *c, uavmpc_real d, uavmpc_real margin);

/* Adds the path of the outgoing agent id at p towards its exit target. Returns 0, -1 if
 * there are UAVMPC_AGENT_MAX_OUTGOING paths already, -2 if p is at the target (not added). */
int uavmpc_corridors_add(uavmpc_corridors *c, int id, const uavmpc_real p[2],
                         const uavmpc_real target[2]);

/* Forgets the sides s kept: the next uavmpc_safety_region assigns every path afresh (a sample
 * without the working regions). uavmpc_safety starts that way zeroed. */
void uavmpc_safety_forget(uavmpc_safety *s);

/* The safety region of the cooperating agent at self, in W (W_v, W_H, W_theta, m_W, of
 * diameter diam). In: its Voronoi cell (H, theta, V, owner, *f: in slots
 * of UAVMPC_MAX_FACES, owner -(e+1) for edge e of W), and in s the sides it kept at the
 * previous sample. Out: the safety region in the same
 * arrays (a face on the side of path j owned by -(m_W + 1 + j); rows past *f disabled), its
 * face count in *f (above UAVMPC_MAX_FACES only the first are written), the sides (kept for
 * the next sample) and the regions in s. Returns 0, or -1 if a side has no interior in W (a
 * path along its border; the cell is left as it was). */
int uavmpc_safety_region(const uavmpc_corridors *c, const uavmpc_real self[2],
                         const uavmpc_real *W_v, const uavmpc_real *W_H, const uavmpc_real *W_theta,
                         int m_W, uavmpc_real diam, uavmpc_real *H, uavmpc_real *theta,
                         uavmpc_real *V, int *owner, int *f, uavmpc_safety *s);

/* The objective of the agent at self (SafetyRegions.target): the closest point of the safety
 * region (H, theta, V, f) contracted by lam about center, or of its working region if it is
 * blocked. */
void uavmpc_safety_target(const uavmpc_safety *s, const uavmpc_real *H, const uavmpc_real *theta,
                          const uavmpc_real *V, int f, const uavmpc_real center[2], uavmpc_real lam,
                          const uavmpc_real self[2], uavmpc_real target[2]);

/* The polygon of (23d) for the agent at self (SafetyRegions.workspace): its working region if
 * it is inside it (to tol), else the clear one; NULL where that has more than
 * UAVMPC_MAX_WORKSPACE_EDGES edges (then W). */
const uavmpc_region *uavmpc_safety_workspace(const uavmpc_safety *s, const uavmpc_real self[2],
                                             uavmpc_real tol);

#ifdef __cplusplus
}
#endif

#endif
