/* Copied from codegen/csrc/chebyshev_lp.h by uavmpc-codegen: edit it there. */
/* uavmpc: exact Chebyshev center of a 2-D polygon (eq. 21 of Chevet et al., ICUAS 2018).
 *
 *     max r  s.t.  r >= 0,  h_j' c + |h_j| r <= theta_j,  j = 1..m,
 *
 * for the polygon P = {w : H w <= theta}. Solved by a dual simplex on three variables,
 * with no heap and no global state (reentrant); see chebyshev_lp.c for the method and
 * its tolerances. At most UAVMPC_MAX_FACES rows (from uavmpc_config.h).
 */
#ifndef UAVMPC_CHEBYSHEV_LP_H
#define UAVMPC_CHEBYSHEV_LP_H

#include "uavmpc_config.h"
#include "uavmpc_platform.h"

#ifdef __cplusplus
extern "C" {
#endif

/* status codes */
#define UAVMPC_LP_OPTIMAL 0
#define UAVMPC_LP_INFEASIBLE 1 /* empty polygon */
#define UAVMPC_LP_UNBOUNDED                                                                        \
    2                       /* polygon unbounded, so no canonical center (radius may be infinite) */
#define UAVMPC_LP_INVALID 3 /* m < 0 or m > UAVMPC_MAX_FACES, NaN/inf in H, NaN/-inf theta */

/* H: m x 2, row-major; theta: m. Rows with theta = +inf are ignored, and so are rows with
 * h = 0 and theta >= 0 (h = 0 and theta < 0 makes the polygon empty). Rows need not be
 * normalised. On UAVMPC_LP_OPTIMAL writes the center and radius (when the center is not
 * unique, the midpoint of the segment of centers); otherwise sets them to NaN.
 * iterations (may be NULL) receives the number of simplex pivots. Returns the status. */
int uavmpc_chebyshev_center(const uavmpc_real *H, const uavmpc_real *theta, int m,
                            uavmpc_real center[2], uavmpc_real *radius, int *iterations);

#ifdef __cplusplus
}
#endif

#endif /* UAVMPC_CHEBYSHEV_LP_H */
