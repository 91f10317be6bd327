/* Copied from codegen/csrc/plant.h by uavmpc-codegen: edit it there. */
/* uavmpc: the nonlinear quadrotor of eqs. (3)-(14) for many agents: one RK4 step, or a
 * whole sampling period with the closest pair watched. Simulator-only (the controller never
 * calls it) and always in double, whatever UAVMPC_SINGLE_PRECISION says. No heap;
 * reentrant. */
#ifndef UAVMPC_PLANT_H
#define UAVMPC_PLANT_H

#include "uavmpc_config.h"

#ifdef __cplusplus
extern "C" {
#endif

/* x_out[i] = RK4 step of length h from x[i] (12) with absolute rotor inputs u[i] (4) held and
 * rotor effectiveness eta[i] (4), for i < n (row-major arrays). x_out may alias x.
 * Returns 0, or 1 if a state is not finite afterwards. */
int uavmpc_plant_rk4_batch(const double *x, const double *u, const double *eta, double h, int n,
                           double *x_out);

/* The same for the disturbed plant (uavmpc.realism): applied rotor inputs r[i] (4) following
 * u[i] with time constant tau (tau <= 0: none), and a horizontal acceleration accel[i] (2)
 * added to (vx', vy'); writes x_out[i] and r_out[i] (may alias x, r). Same returns. */
int uavmpc_plant_rk4_disturbed_batch(const double *x, const double *r, const double *u,
                                     const double *eta, const double *accel, double h, double tau,
                                     int n, double *x_out, double *r_out);

/* Advance n agents over `substeps` RK4 steps of length h with inputs u (n x 4) held and
 * rotor effectiveness eta (n x 4). x (n x 12) is updated in place; peak (n x 12) keeps the
 * largest |x| seen at any sub-step. closest[0..3] keeps the smallest distance between two
 * agents seen at any sub-step, the sub-step (1-based) and the two agents' rows; it is only
 * replaced by a smaller distance. order (n ints) is a permutation of 0..n-1 that the call
 * leaves sorted by x: keep it from call to call (the sort is then nearly free; 0..n-1 the
 * first time). Returns 0, or i + 1 for the first agent whose state is not finite. */
int uavmpc_plant_advance(int n, double *x, const double *u, const double *eta, double h,
                         int substeps, double *peak, double *closest, int *order);

/* uavmpc_plant_advance for the disturbed plant (uavmpc.realism): rotor (n x 4) holds the
 * applied rotor inputs, which follow the commanded u as rotor' = (u - rotor) / tau (solved
 * exactly over each sub-step; tau <= 0: rotor = u, no lag), updated in place; accel (n x 2)
 * is a horizontal acceleration added to (vx', vy'), held. Same returns. */
int uavmpc_plant_advance_disturbed(int n, double *x, double *rotor, const double *u,
                                   const double *eta, const double *accel, double tau, double h,
                                   int substeps, double *peak, double *closest, int *order);

#ifdef __cplusplus
}
#endif

#endif
