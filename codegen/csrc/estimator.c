/* uavmpc: the flight design's on-board estimate; see estimator.h. The Python filter
 * (uavmpc.agent.estimation.KalmanEstimator) does the same products. */
#include "estimator.h"

#include <string.h>

#define NX UAVMPC_NX
#define NY UAVMPC_PLANT_NX

static uavmpc_real dot(const uavmpc_real *a, const uavmpc_real *b, int n) {
    uavmpc_real s = 0;
    for (int j = 0; j < n; ++j) s += a[j] * b[j];
    return s;
}

void uavmpc_estimator_correct(uavmpc_real *x, int *started, const uavmpc_real *y) {
    if (!*started) {
        memset(x, 0, NX * sizeof(uavmpc_real));
        memcpy(x, y, NY * sizeof(uavmpc_real));
        *started = 1;
        return;
    }
    uavmpc_real r[NY], dx[NX];
    for (int j = 0; j < NY; ++j) r[j] = y[j] - x[j];
    for (int i = 0; i < NX; ++i) dx[i] = dot(uavmpc_est_L + i * NY, r, NY);
    for (int i = 0; i < NX; ++i) x[i] = x[i] + dx[i];
}

void uavmpc_estimator_restart(uavmpc_real *x, const uavmpc_real *y) {
    memcpy(x, y, NY * sizeof(uavmpc_real));
}

uavmpc_real uavmpc_estimator_innovation(const uavmpc_real *x, const uavmpc_real *y) {
    uavmpc_real r[NY], d2 = 0;
    for (int j = 0; j < NY; ++j) r[j] = y[j] - x[j];
    for (int i = 0; i < NY; ++i) d2 += r[i] * dot(uavmpc_est_Sinv + i * NY, r, NY);
    return d2;
}

void uavmpc_estimator_predict(uavmpc_real *x, const uavmpc_real *v) {
    uavmpc_real next[NX];
    for (int i = 0; i < NX; ++i)
        next[i] =
            dot(uavmpc_est_F + i * NX, x, NX) + dot(uavmpc_est_G + i * UAVMPC_NU, v, UAVMPC_NU);
    memcpy(x, next, sizeof(next));
}

void uavmpc_estimator_input_fault(uavmpc_real *x, const uavmpc_real *e_old,
                                  const uavmpc_real *e_new) {
#if UAVMPC_NLAG
    static const int lag_inputs[UAVMPC_NLAG] = UAVMPC_LAG_INPUTS;
    static const uavmpc_real hover[UAVMPC_NU] = UAVMPC_HOVER_INPUT;
    for (int i = 0; i < UAVMPC_NLAG; ++i) {
        int j = lag_inputs[i];
        uavmpc_real r = x[NY + i];
        x[NY + i] = e_new[j] / e_old[j] * (r + hover[j]) - hover[j];
    }
#else
    (void)x, (void)e_old, (void)e_new;
#endif
}

void uavmpc_estimator_attitude_fault(uavmpc_real *x, const uavmpc_real *eta_old,
                                     const uavmpc_real *eta_new) {
#if UAVMPC_SETPOINTS && UAVMPC_DISTURBANCE
    static const uavmpc_real offsets[8] = UAVMPC_FAULT_OFFSETS;
    for (int a = 0; a < 2; ++a)
        for (int i = 0; i < 4; ++i)
            x[UAVMPC_DISTURBANCE_START + 3 + a] += offsets[4 * a + i] * (eta_new[i] - eta_old[i]);
#else
    (void)x, (void)eta_old, (void)eta_new;
#endif
}
