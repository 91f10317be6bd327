/* Copied from codegen/csrc/polygon.c by uavmpc-codegen: edit it there. */
/* uavmpc: convex polygons; see polygon.h. */
#include "polygon.h"

#include <string.h>

#define CAP UAVMPC_CLIP_CAPACITY
#define HCAP UAVMPC_HALFPLANES_CAPACITY

int uavmpc_polygon_clip(const uavmpc_real *P, const int *own, int n, const uavmpc_real h[2],
                        uavmpc_real t, int new_owner, uavmpc_real tol, uavmpc_real *Q, int *qown,
                        int cap) {
    uavmpc_real s[CAP];
    int outside = 0;
    if (n > cap || cap > CAP) return -1;
    for (int k = 0; k < n; ++k) {
        s[k] = h[0] * P[2 * k] + h[1] * P[2 * k + 1] - t;
        if (fabs(s[k]) <= tol) s[k] = 0; /* on the line: its zero-length edge is dropped */
        outside |= s[k] > 0;
    }
    if (!outside) {
        memcpy(Q, P, 2 * n * sizeof(uavmpc_real));
        memcpy(qown, own, n * sizeof(int));
        return n;
    }
    int m = 0;
    for (int k = 0; k < n; ++k) {
        int nk = (k + 1) % n, in_k = s[k] <= 0, in_n = s[nk] <= 0;
        if (m + 2 > cap) return -1;
        if (in_k) {
            Q[2 * m] = P[2 * k], Q[2 * m + 1] = P[2 * k + 1], qown[m++] = own[k];
        }
        if (in_k != in_n) { /* leaving starts the new edge, entering continues edge k */
            uavmpc_real a = s[k] / (s[k] - s[nk]);
            Q[2 * m] = P[2 * k] + a * (P[2 * nk] - P[2 * k]);
            Q[2 * m + 1] = P[2 * k + 1] + a * (P[2 * nk + 1] - P[2 * k + 1]);
            qown[m++] = in_k ? new_owner : own[k];
        }
    }
    return m;
}

int uavmpc_polygon_long_edges(uavmpc_real *P, int *own, int n, uavmpc_real tol) {
    uavmpc_real first[2] = {P[0], P[1]}; /* the successor of the last vertex */
    int f = 0;
    for (int k = 0; k < n; ++k) {
        const uavmpc_real *b = k + 1 < n ? P + 2 * (k + 1) : first;
        uavmpc_real dx = b[0] - P[2 * k], dy = b[1] - P[2 * k + 1];
        if (!(sqrt(dx * dx + dy * dy) > tol)) continue;
        P[2 * f] = P[2 * k], P[2 * f + 1] = P[2 * k + 1], own[f++] = own[k];
    }
    return f;
}

int uavmpc_polygon_contains(const uavmpc_real *H, const uavmpc_real *theta, int m,
                            const uavmpc_real p[2], uavmpc_real tol) {
    for (int e = 0; e < m; ++e)
        if (H[2 * e] * p[0] + H[2 * e + 1] * p[1] > theta[e] + tol) return 0;
    return 1;
}

void uavmpc_polygon_closest_point(const uavmpc_real *H, const uavmpc_real *theta,
                                  const uavmpc_real *V, int m, const uavmpc_real p[2],
                                  uavmpc_real q[2]) {
    uavmpc_real best = UAVMPC_HUGE;
    q[0] = p[0], q[1] = p[1];
    if (uavmpc_polygon_contains(H, theta, m, p, 0)) return;
    for (int e = 0; e < m; ++e) {
        const uavmpc_real *a = V + 2 * e, *b = V + 2 * ((e + 1) % m);
        uavmpc_real ex = b[0] - a[0], ey = b[1] - a[1];
        uavmpc_real s = ((p[0] - a[0]) * ex + (p[1] - a[1]) * ey) / (ex * ex + ey * ey);
        s = s < 0 ? 0 : s > 1 ? 1 : s;
        uavmpc_real px = a[0] + s * ex, py = a[1] + s * ey;
        uavmpc_real d = sqrt((p[0] - px) * (p[0] - px) + (p[1] - py) * (p[1] - py));
        if (d < best) best = d, q[0] = px, q[1] = py;
    }
}

uavmpc_real uavmpc_polygon_diameter(const uavmpc_real *P, int n) {
    uavmpc_real d2 = 0; /* one root: the root is monotonic */
    for (int a = 0; a < n; ++a) {
        for (int b = a + 1; b < n; ++b) {
            uavmpc_real dx = P[2 * a] - P[2 * b], dy = P[2 * a + 1] - P[2 * b + 1];
            if (dx * dx + dy * dy > d2) d2 = dx * dx + dy * dy;
        }
    }
    return sqrt(d2);
}

uavmpc_real uavmpc_polygon_area(const uavmpc_real *P, int n) {
    uavmpc_real a = 0, b = 0;
    for (int k = 0; k < n; ++k) {
        int nk = (k + 1) % n;
        a += P[2 * k] * P[2 * nk + 1], b += P[2 * nk] * P[2 * k + 1];
    }
    return UAVMPC_R(0.5) * (a - b);
}

int uavmpc_polygon_from_halfplanes(const uavmpc_real *H, const uavmpc_real *theta, int k,
                                   const uavmpc_real box[4], uavmpc_real *oH, uavmpc_real *otheta,
                                   uavmpc_real *oV) {
    uavmpc_real nH[2 * HCAP], nt[HCAP], buf[2][2 * HCAP];
    int own[2][HCAP], cur = 0, n = 4;
    if (k > UAVMPC_HALFPLANES_MAX) return 0;
    const uavmpc_real corners[8] = {box[0], box[1], box[2], box[1], box[2], box[3], box[0], box[3]};
    memcpy(buf[0], corners, sizeof(corners));
    for (int c = 0; c < 4; ++c) own[0][c] = -1;
    for (int j = 0; j < k && n > 0; ++j) {
        uavmpc_real norm = sqrt(H[2 * j] * H[2 * j] + H[2 * j + 1] * H[2 * j + 1]);
        nH[2 * j] = H[2 * j] / norm, nH[2 * j + 1] = H[2 * j + 1] / norm, nt[j] = theta[j] / norm;
        n = uavmpc_polygon_clip(buf[cur], own[cur], n, nH + 2 * j, nt[j], j, 0, buf[1 - cur],
                                own[1 - cur], HCAP);
        cur = 1 - cur;
    }
    if (n <= 0) return 0;
    uavmpc_real tol = UAVMPC_EDGE_TOL * uavmpc_polygon_diameter(buf[cur], n);
    n = uavmpc_polygon_long_edges(buf[cur], own[cur], n, tol);
    if (n < 3) return 0;
    for (int f = 0; f < n; ++f) {
        int r = own[cur][f];
        if (r < 0) return 0; /* an edge of the box: unbounded */
        oH[2 * f] = nH[2 * r], oH[2 * f + 1] = nH[2 * r + 1], otheta[f] = nt[r];
    }
    for (int f = 0; f < n; ++f) { /* vertex f: rows f - 1 and f meet (geometry._meet) */
        const uavmpc_real *a = oH + 2 * ((f + n - 1) % n), *b = oH + 2 * f;
        uavmpc_real ta = otheta[(f + n - 1) % n], tb = otheta[f];
        uavmpc_real det = a[0] * b[1] - a[1] * b[0];
        oV[2 * f] = (ta * b[1] - a[1] * tb) / det;
        oV[2 * f + 1] = (a[0] * tb - ta * b[0]) / det;
    }
    return n;
}
