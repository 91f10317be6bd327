/* Copied from codegen/csrc/swarm.c by uavmpc-codegen: edit it there. */
/* uavmpc: batched calls for a whole swarm; see swarm.h. */
#include "swarm.h"

#define MAXF UAVMPC_MAX_FACES

int uavmpc_voronoi_cells(int n, const uavmpc_real *pos, const uavmpc_real *W_v,
                         const uavmpc_real *W_H, const uavmpc_real *W_theta, int m_W,
                         const int *indptr, const int *nbr, uavmpc_real tol, uavmpc_real *H,
                         uavmpc_real *theta, uavmpc_real *vertices, int *owner, int *nfaces) {
    int first_bad = 0;
    for (int i = 0; i < n; ++i) {
        nfaces[i] =
            uavmpc_voronoi_cell(pos + 2 * i, indptr[i + 1] - indptr[i], pos, nbr + indptr[i], NULL,
                                W_v, W_H, W_theta, m_W, tol, H + 2 * MAXF * i, theta + MAXF * i,
                                vertices + 2 * MAXF * i, owner + MAXF * i);
        if ((nfaces[i] > MAXF || nfaces[i] < 0) && !first_bad) first_bad = i + 1;
    }
    return first_bad;
}

int uavmpc_chebyshev_batch(int n, const uavmpc_real *H, const uavmpc_real *theta, const int *nfaces,
                           uavmpc_real *center, uavmpc_real *radius, int *status) {
    int failed = 0;
    for (int i = 0; i < n; ++i) {
        status[i] = uavmpc_chebyshev_center(H + 2 * MAXF * i, theta + MAXF * i, nfaces[i],
                                            center + 2 * i, radius + i, NULL);
        failed += status[i] != UAVMPC_LP_OPTIMAL;
    }
    return failed;
}

int uavmpc_qp_solve_batch(int n, uavmpc_qp_work *works, const int *slot, const uavmpc_real *p,
                          uavmpc_real *z, uavmpc_real *y, uavmpc_qp_info *info) {
    int failed = 0;
    for (int i = 0; i < n; ++i) {
        int st =
            uavmpc_qp_solve(works + slot[i], p + (size_t)i * UAVMPC_NP, z + (size_t)i * UAVMPC_NZ,
                            y + (size_t)i * UAVMPC_NBASIS, info + i);
        failed += st != UAVMPC_QP_OPTIMAL;
    }
    return failed;
}
