/* Copied from codegen/csrc/joining.c by uavmpc-codegen: edit it there. */
/* uavmpc: the joining cells; see joining.h. The Python agent does the same arithmetic, so that
 * both fly the same trajectories. */
#include "joining.h"

#define HCAP UAVMPC_HALFPLANES_CAPACITY

void uavmpc_joining_box(const uavmpc_real lo[2], const uavmpc_real hi[2], uavmpc_real margin,
                        uavmpc_real v[8], uavmpc_real H[8], uavmpc_real theta[4],
                        uavmpc_real box[4]) {
    box[0] = lo[0] - margin, box[1] = lo[1] - margin;
    box[2] = hi[0] + margin, box[3] = hi[1] + margin;
    const uavmpc_real corners[8] = {box[0], box[1], box[2], box[1], box[2], box[3], box[0], box[3]};
    const uavmpc_real rows[8] = {0, -1, 1, 0, 0, 1, -1, 0}; /* bottom, right, top, left */
    for (int k = 0; k < 8; ++k) v[k] = corners[k], H[k] = rows[k];
    theta[0] = -box[1], theta[1] = box[2], theta[2] = box[3], theta[3] = -box[0];
}

void uavmpc_joining_buffer(uavmpc_real *theta, const int *owner, int f, uavmpc_real half) {
    for (int j = 0; j < f; ++j)
        if (owner[j] >= 0) theta[j] -= half;
}

int uavmpc_joining_target(const uavmpc_real *H, const uavmpc_real *theta, int f,
                          const uavmpc_real center[2], uavmpc_real lam, const uavmpc_real *W_v,
                          const uavmpc_real *W_H, const uavmpc_real *W_theta, int m_W,
                          const uavmpc_real box[4], const uavmpc_real p[2], uavmpc_real target[2]) {
    uavmpc_real rows_H[2 * UAVMPC_HALFPLANES_MAX], rows_t[UAVMPC_HALFPLANES_MAX];
    uavmpc_real oH[2 * HCAP], ot[HCAP], oV[2 * HCAP];
    /* the contracted cell (contract_cell) and W shrunk by the margin, in a box around both */
    const uavmpc_real outer[4] = {box[0] - 1, box[1] - 1, box[2] + 1, box[3] + 1};
    for (int j = 0; j < f; ++j) {
        uavmpc_real hc = H[2 * j] * center[0] + H[2 * j + 1] * center[1];
        rows_H[2 * j] = H[2 * j], rows_H[2 * j + 1] = H[2 * j + 1];
        rows_t[j] = lam * theta[j] + (1 - lam) * hc;
    }
    for (int e = 0; e < m_W; ++e) {
        rows_H[2 * (f + e)] = W_H[2 * e], rows_H[2 * (f + e) + 1] = W_H[2 * e + 1];
        rows_t[f + e] = W_theta[e] - UAVMPC_R(UAVMPC_JOIN_MARGIN);
    }
    int n = uavmpc_polygon_from_halfplanes(rows_H, rows_t, f + m_W, outer, oH, ot, oV);
    if (n >= 3) {
        uavmpc_polygon_closest_point(oH, ot, oV, n, p, target);
        return 0;
    }
    /* they do not meet (the cell does not reach into W yet): the point of the contracted cell
     * closest to W's closest point */
    uavmpc_real q[2];
    uavmpc_polygon_closest_point(W_H, W_theta, W_v, m_W, p, q);
    n = uavmpc_polygon_from_halfplanes(rows_H, rows_t, f, outer, oH, ot, oV);
    target[0] = q[0], target[1] = q[1];
    if (n < 3) return -1;
    uavmpc_polygon_closest_point(oH, ot, oV, n, q, target);
    return 0;
}
