/* One agent's sampling instant in plain C, no Python: the Chebyshev center of its Voronoi
 * cell (eq. 21), then the MPC QP (eq. 23) that tracks it. Build from the repository root:
 *
 *     cc -O2 -std=c99 -Igenerated examples/c/main.c generated/[a-z]*.c -lm -o uavmpc-example
 *
 * Prints the center, the radius and the first rotor input deviations with full precision
 * (tests/test_c_example.py compares them with the Python API).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "chebyshev_lp.h"
#include "qp_solver.h"

#define NCELL 5

static uavmpc_qp_work work; /* ~100 KB: static, not on the stack */

int main(void) {
    /* the agent's cell {w : H w <= theta}, inside the paper's 20 m square */
    const double cell_H[NCELL * 2] = {1, 0, 0, 1, -1, 0, 0, -1, 0.6, 0.8};
    const double cell_theta[NCELL] = {6, 7, 1, 0, 6.5};
    const double W_H[4 * 2] = {1, 0, -1, 0, 0, 1, 0, -1};
    const double W_theta[4] = {10, 10, 10, 10};
    const double pi = 3.14159265358979323846;
    const double x_max[6] = {pi / 12, pi / 12, 0.01, 5, 5, 0.1};

    double center[2], radius;
    int lp_iter;
    int lp = uavmpc_chebyshev_center(cell_H, cell_theta, NCELL, center, &radius, &lp_iter);
    printf("lp %d %.17g %.17g %.17g\n", lp, center[0], center[1], radius);
    if (lp != UAVMPC_LP_OPTIMAL) return 1;

    double p[UAVMPC_NP];
    memset(p, 0, sizeof(p));
    p[UAVMPC_P_X0 + 0] = -4.0; /* hovering at (-4, 1), model coordinates */
    p[UAVMPC_P_X0 + 1] = 1.0;
    p[UAVMPC_P_X_OBJ + 0] = center[0]; /* objective: the extended Chebyshev center */
    p[UAVMPC_P_X_OBJ + 1] = center[1];
    for (int j = 0; j < UAVMPC_NU; ++j) {
        p[UAVMPC_P_U_MIN + j] = -0.015;
        p[UAVMPC_P_U_MAX + j] = 0.015;
    }
    for (int k = 0; k < 6; ++k) {
        p[UAVMPC_P_X_MIN + k] = -x_max[k];
        p[UAVMPC_P_X_MAX + k] = x_max[k];
    }
    for (int e = 0; e < UAVMPC_MAX_WORKSPACE_EDGES; ++e) { /* unused rows: h = 0, theta = inf */
        p[UAVMPC_P_WORKSPACE_THETA + e] = e < 4 ? W_theta[e] : INFINITY;
        if (e < 4) memcpy(p + UAVMPC_P_WORKSPACE_H + 2 * e, W_H + 2 * e, 2 * sizeof(double));
    }
    for (int f = 0; f < UAVMPC_MAX_FACES; ++f) {
        p[UAVMPC_P_CELL_THETA + f] = f < NCELL ? cell_theta[f] : INFINITY;
        if (f < NCELL) memcpy(p + UAVMPC_P_CELL_H + 2 * f, cell_H + 2 * f, 2 * sizeof(double));
    }
    p[UAVMPC_P_CELL_CENTER + 0] = center[0];
    p[UAVMPC_P_CELL_CENTER + 1] = center[1];
    p[UAVMPC_P_LAM] = 0.9;
    for (int g = 0; g < 3; ++g) p[UAVMPC_P_SLACK_MAX + g] = INFINITY; /* soft constraints */

    uavmpc_qp_init(&work);
    double z[UAVMPC_NZ];
    uavmpc_qp_info info;
    int qp = uavmpc_qp_solve(&work, p, z, NULL, &info);
    printf("qp %d %.17g %.17g %.17g %.17g\n", qp, z[0], z[1], z[2], z[3]);
    return qp == UAVMPC_QP_OPTIMAL ? 0 : 1;
}
