/* Copied from codegen/csrc/plant.c by uavmpc-codegen: edit it there. */
/* uavmpc: the nonlinear plant for many agents; see plant.h. */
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
        arg[1] = u + i * UAVMPC_NROTORS;
        arg[2] = eta + i * UAVMPC_NROTORS;
        arg[3] = &h;
        res[0] = next;
        uavmpc_plant_rk4(arg, res, iw, w, 0);
        for (int k = 0; k < UAVMPC_PLANT_NX; ++k) bad |= !isfinite(next[k]);
        memcpy(x_out + i * UAVMPC_PLANT_NX, next, sizeof(next));
    }
    return bad;
}

int uavmpc_plant_rk4_disturbed_batch(const double *x, const double *r, const double *u,
                                     const double *eta, const double *accel, double h, double tau,
                                     int n, double *x_out, double *r_out) {
    const double *arg[UAVMPC_PLANT_SZ_ARG];
    double *res[UAVMPC_PLANT_SZ_RES];
    UAVMPC_CASADI_INT iw[UAVMPC_PLANT_SZ_IW];
    double w[UAVMPC_PLANT_SZ_W];
    double next[UAVMPC_PLANT_NX], r_next[UAVMPC_NROTORS];
    int bad = 0;
    for (int i = 0; i < n; ++i) {
        arg[0] = x + i * UAVMPC_PLANT_NX;
        arg[1] = r + i * UAVMPC_NROTORS;
        arg[2] = u + i * UAVMPC_NROTORS;
        arg[3] = eta + i * UAVMPC_NROTORS;
        arg[4] = accel + 2 * i;
        arg[5] = &h;
        arg[6] = &tau;
        res[0] = next;
        res[1] = r_next;
        uavmpc_plant_rk4_disturbed(arg, res, iw, w, 0);
        for (int k = 0; k < UAVMPC_PLANT_NX; ++k) bad |= !isfinite(next[k]);
        for (int k = 0; k < UAVMPC_NROTORS; ++k) bad |= !isfinite(r_next[k]);
        memcpy(x_out + i * UAVMPC_PLANT_NX, next, sizeof(next));
        memcpy(r_out + i * UAVMPC_NROTORS, r_next, sizeof(r_next));
    }
    return bad;
}

/* Closest pair of the n points x[i*UAVMPC_PLANT_NX + 0..1] by a sweep along the first axis;
 * order is kept sorted by insertion (nearly sorted from the last sub-step). */
static void closest_pair(int n, const double *x, int *order, double *best, int *a, int *b) {
    for (int k = 1; k < n; ++k) {
        int o = order[k], j = k - 1;
        double key = x[o * UAVMPC_PLANT_NX];
        while (j >= 0 && x[order[j] * UAVMPC_PLANT_NX] > key) order[j + 1] = order[j], --j;
        order[j + 1] = o;
    }
    for (int k = 0; k < n; ++k) {
        const double *p = x + order[k] * UAVMPC_PLANT_NX;
        for (int l = k + 1; l < n; ++l) {
            const double *q = x + order[l] * UAVMPC_PLANT_NX;
            double dx = q[0] - p[0], dy = q[1] - p[1];
            if (dx >= *best) break;
            if (fabs(dy) >= *best) continue; /* most pairs of the band: no hypot (slow) */
            double d = hypot(dx, dy);
            if (d < *best) *best = d, *a = order[k], *b = order[l];
        }
    }
}

/* The sub-steps of uavmpc_plant_advance(_disturbed): the paper's plant if rotor is NULL. */
static int advance(int n, double *x, double *rotor, const double *u, const double *eta,
                   const double *accel, double tau, double h, int substeps, double *peak,
                   double *closest, int *order) {
    const double *arg[UAVMPC_PLANT_SZ_ARG];
    double *res[UAVMPC_PLANT_SZ_RES];
    UAVMPC_CASADI_INT iw[UAVMPC_PLANT_SZ_IW];
    double w[UAVMPC_PLANT_SZ_W], next[UAVMPC_PLANT_NX], r_next[UAVMPC_NROTORS];
    for (int s = 1; s <= substeps; ++s) {
        for (int i = 0; i < n; ++i) {
            double *xi = x + i * UAVMPC_PLANT_NX, *pk = peak + i * UAVMPC_PLANT_NX;
            res[0] = next;
            if (rotor) {
                arg[0] = xi, arg[1] = rotor + i * UAVMPC_NROTORS, arg[2] = u + i * UAVMPC_NROTORS;
                arg[3] = eta + i * UAVMPC_NROTORS, arg[4] = accel + 2 * i, arg[5] = &h,
                arg[6] = &tau;
                res[1] = r_next;
                uavmpc_plant_rk4_disturbed(arg, res, iw, w, 0);
                for (int k = 0; k < UAVMPC_NROTORS; ++k) {
                    if (!isfinite(r_next[k])) return i + 1;
                }
                memcpy(rotor + i * UAVMPC_NROTORS, r_next, sizeof(r_next));
            } else {
                arg[0] = xi, arg[1] = u + i * UAVMPC_NROTORS, arg[2] = eta + i * UAVMPC_NROTORS,
                arg[3] = &h;
                uavmpc_plant_rk4(arg, res, iw, w, 0);
            }
            for (int k = 0; k < UAVMPC_PLANT_NX; ++k) {
                if (!isfinite(next[k])) return i + 1;
                xi[k] = next[k];
                if (!(fabs(next[k]) <= pk[k])) pk[k] = fabs(next[k]); /* NaN peak: first */
            }
        }
        double best = closest[0];
        int a = -1, b = -1;
        closest_pair(n, x, order, &best, &a, &b);
        if (a >= 0) closest[0] = best, closest[1] = s, closest[2] = a, closest[3] = b;
    }
    return 0;
}

int uavmpc_plant_advance(int n, double *x, const double *u, const double *eta, double h,
                         int substeps, double *peak, double *closest, int *order) {
    return advance(n, x, NULL, u, eta, NULL, 0.0, h, substeps, peak, closest, order);
}

int uavmpc_plant_advance_disturbed(int n, double *x, double *rotor, const double *u,
                                   const double *eta, const double *accel, double tau, double h,
                                   int substeps, double *peak, double *closest, int *order) {
    return advance(n, x, rotor, u, eta, accel, tau, h, substeps, peak, closest, order);
}
