/* uavmpc: one RK4 step of the nonlinear plant for many agents; see plant.h. */
#include "plant.h"

#include <math.h>
#include <string.h>

#include "uavmpc_plant.h"

int uavmpc_plant_rk4_batch(const double *x, const double *u, const double *eta, double h, int n,
                           double *x_out) {
    const double *arg[UAVMPC_PLANT_SZ_ARG];
    double *res[UAVMPC_PLANT_SZ_RES];
    UAVMPC_CASADI_INT iw[UAVMPC_PLANT_SZ_IW];
    double w[UAVMPC_PLANT_SZ_W];
    double next[UAVMPC_PLANT_NX];
    int bad = 0;
    for (int i = 0; i < n; ++i) {
        arg[0] = x + i * UAVMPC_PLANT_NX;
        arg[1] = u + i * UAVMPC_NU;
        arg[2] = eta + i * UAVMPC_NU;
        arg[3] = &h;
        res[0] = next;
        uavmpc_plant_rk4(arg, res, iw, w, 0);
        for (int k = 0; k < UAVMPC_PLANT_NX; ++k) bad |= !isfinite(next[k]);
        memcpy(x_out + i * UAVMPC_PLANT_NX, next, sizeof(next));
    }
    return bad;
}

int uavmpc_plant_rk4_disturbed_batch(const double *x, const double *r, const double *u,
                                     const double *eta, const double *accel, double h,
                                     double tau, int n, double *x_out, double *r_out) {
    const double *arg[UAVMPC_PLANT_SZ_ARG];
    double *res[UAVMPC_PLANT_SZ_RES];
    UAVMPC_CASADI_INT iw[UAVMPC_PLANT_SZ_IW];
    double w[UAVMPC_PLANT_SZ_W];
    double next[UAVMPC_PLANT_NX], r_next[UAVMPC_NU];
    int bad = 0;
    for (int i = 0; i < n; ++i) {
        arg[0] = x + i * UAVMPC_PLANT_NX;
        arg[1] = r + i * UAVMPC_NU;
        arg[2] = u + i * UAVMPC_NU;
        arg[3] = eta + i * UAVMPC_NU;
        arg[4] = accel + 2 * i;
        arg[5] = &h;
        arg[6] = &tau;
        res[0] = next;
        res[1] = r_next;
        uavmpc_plant_rk4_disturbed(arg, res, iw, w, 0);
        for (int k = 0; k < UAVMPC_PLANT_NX; ++k) bad |= !isfinite(next[k]);
        for (int k = 0; k < UAVMPC_NU; ++k) bad |= !isfinite(r_next[k]);
        memcpy(x_out + i * UAVMPC_PLANT_NX, next, sizeof(next));
        memcpy(r_out + i * UAVMPC_NU, r_next, sizeof(r_next));
    }
    return bad;
}
