/* Copied from codegen/csrc/estimator.h by uavmpc-codegen: edit it there. */
/* uavmpc: the flight design's on-board estimate (uavmpc.agent.estimation): a stationary
 * Kalman filter on the prediction model, with the rotors' effective inputs and a constant
 * acceleration disturbance (x, y, z) as states (offset-free MPC, Pannocchia and Rawlings
 * 2003), and the innovation's covariance for a gate on outliers. Its tables (F, G, L, Sinv)
 * are generated data (uavmpc_estimator.c); onboard only in a
 * design whose prediction state is longer than the quadrotor's. */
#ifndef UAVMPC_ESTIMATOR_FILTER_H
#define UAVMPC_ESTIMATOR_FILTER_H

#include "uavmpc_config.h"
#include "uavmpc_estimator.h"

#ifdef __cplusplus
extern "C" {
#endif

/* The estimate x (UAVMPC_NX) after the measurement y (UAVMPC_PLANT_NX, model coordinates);
 * the first (*started == 0) initialises it: rotors at hover, no disturbance. */
void uavmpc_estimator_correct(uavmpc_real *x, int *started, const uavmpc_real *y);
/* The estimate restarted from the measurement y after a gap (none accepted for the hold
 * time): its quadrotor states are y, the rotors and the disturbance are kept. */
void uavmpc_estimator_restart(uavmpc_real *x, const uavmpc_real *y);
/* The chi-square statistic r' S^-1 r of the innovation r = y - x[:12] (S: its stationary
 * covariance, the table uavmpc_est_Sinv), UAVMPC_PLANT_NX degrees of freedom. */
uavmpc_real uavmpc_estimator_innovation(const uavmpc_real *x, const uavmpc_real *y);
/* The estimate at the next sample for the effective input v = eta u_tilde (UAVMPC_NU). */
void uavmpc_estimator_predict(uavmpc_real *x, const uavmpc_real *v);
/* A change of the inputs' effectiveness (a rotor fault): the physical inputs of the lagging
 * states (the rotors, or the thrust) stay continuous, so their effective deviations e u -
 * hover jump. */
void uavmpc_estimator_input_fault(uavmpc_real *x, const uavmpc_real *e_old,
                                  const uavmpc_real *e_new);
/* The setpoint design's setpoint offsets that a change of rotor effectiveness eta (4) brings
 * (MpcDesign.fault_offsets); nothing in the other designs. */
void uavmpc_estimator_attitude_fault(uavmpc_real *x, const uavmpc_real *eta_old,
                                     const uavmpc_real *eta_new);

#ifdef __cplusplus
}
#endif

#endif
