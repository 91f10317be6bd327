/* Copied from codegen/csrc/checks.c by uavmpc-codegen: edit it there. */
/* uavmpc: the onboard agent's input checks; see checks.h. */
#include "checks.h"

#include <stddef.h>

#define PI UAVMPC_R(3.14159265358979323846)
#define RANGE UAVMPC_R(UAVMPC_CHECK_RANGE)
#define SPEED UAVMPC_R(UAVMPC_CHECK_SPEED)
#define RATE UAVMPC_R(UAVMPC_CHECK_RATE)
/* how far a vertex of W may be off its rows, relative to W's size: rounding, in float too */
#define W_TOL UAVMPC_TOL(1e-8, 1e-4)

int uavmpc_check_within(uavmpc_real v, uavmpc_real bound) { return v >= -bound && v <= bound; }

int uavmpc_check_state(const uavmpc_real *x) {
    /* x y z phi theta psi vx vy vz wx wy wz */
    static const uavmpc_real bound[UAVMPC_PLANT_NX] = {RANGE, RANGE, RANGE, PI / 2, PI / 2, PI,
                                                       SPEED, SPEED, SPEED, RATE,   RATE,   RATE};
    for (int j = 0; j < UAVMPC_PLANT_NX; ++j)
        if (!uavmpc_check_within(x[j], bound[j])) return 0;
    return 1;
}

int uavmpc_check_workspace(const uavmpc_real *v, const uavmpc_real *H, const uavmpc_real *theta,
                           int m) {
    if (m < 3 || m > UAVMPC_MAX_WORKSPACE_EDGES || v == NULL || H == NULL || theta == NULL)
        return 0;
    for (int e = 0; e < m; ++e)
        if (!uavmpc_check_within(v[2 * e], RANGE) || !uavmpc_check_within(v[2 * e + 1], RANGE) ||
            !uavmpc_check_within(H[2 * e], 2) || !uavmpc_check_within(H[2 * e + 1], 2) ||
            !uavmpc_check_within(theta[e], 2 * RANGE))
            return 0;
    uavmpc_real size = 0, area = 0;
    for (int e = 0; e < m; ++e) size = fmax(size, fmax(fabs(v[2 * e]), fabs(v[2 * e + 1])));
    uavmpc_real tol = W_TOL * (1 + size);
    for (int e = 0; e < m; ++e) {
        const uavmpc_real *h = H + 2 * e, *a = v + 2 * e, *b = v + 2 * ((e + 1) % m);
        if (fabs(h[0] * h[0] + h[1] * h[1] - 1) > W_TOL) return 0;
        if (fabs(h[0] * a[0] + h[1] * a[1] - theta[e]) > tol ||
            fabs(h[0] * b[0] + h[1] * b[1] - theta[e]) > tol)
            return 0;
        for (int j = 0; j < m; ++j)
            if (h[0] * v[2 * j] + h[1] * v[2 * j + 1] > theta[e] + tol) return 0;
        area += a[0] * b[1] - b[0] * a[1];
    }
    return area > tol * tol;
}

int uavmpc_check_altitude(uavmpc_real altitude) {
    return altitude != altitude || uavmpc_check_within(altitude, RANGE);
}

int uavmpc_check_fault(int fault, const uavmpc_real effectiveness[4],
                       const uavmpc_real exit_target[2]) {
    if (fault == 0) return 1;
    if (fault != 1) return 0;
    for (int j = 0; j < 4; ++j)
        if (!(effectiveness[j] >= UAVMPC_R(UAVMPC_MIN_EFFECTIVENESS) && effectiveness[j] <= 1))
            return 0;
    return uavmpc_check_within(exit_target[0], RANGE) && uavmpc_check_within(exit_target[1], RANGE);
}
