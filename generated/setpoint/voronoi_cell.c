/* Copied from codegen/csrc/voronoi_cell.c by uavmpc-codegen: edit it there. */
/* uavmpc: one agent's Voronoi cell (19) from the sites it knows; see voronoi_cell.h. */
#include "voronoi_cell.h"

#include <string.h>

#define CAP UAVMPC_CLIP_CAPACITY
#define MAXF UAVMPC_MAX_FACES

static const uavmpc_real *site(const uavmpc_real *sites, const int *pick, int c) {
    return sites + 2 * (pick != NULL ? pick[c] : c);
}

static void bisector(const uavmpc_real *xi, const uavmpc_real *xj, uavmpc_real h[2],
                     uavmpc_real *t) {
    uavmpc_real dx = xj[0] - xi[0], dy = xj[1] - xi[1], len = sqrt(dx * dx + dy * dy);
    h[0] = dx / len, h[1] = dy / len;
    *t = h[0] * UAVMPC_R(0.5) * (xi[0] + xj[0]) + h[1] * UAVMPC_R(0.5) * (xi[1] + xj[1]);
}

/* Whether normal a comes before normal b by angle in (-pi, pi] */
static int comes_first(const uavmpc_real *a, const uavmpc_real *b) {
    int upper_a = a[1] > 0 || (a[1] == 0 && a[0] < 0),
        upper_b = b[1] > 0 || (b[1] == 0 && b[0] < 0);
    if (upper_a != upper_b) return upper_b;
    return a[0] * b[1] - a[1] * b[0] > 0;
}

/* The f rows turned (CCW order kept) to start at the normal of least angle: the same
 * polygon then has the same rows in the same order whatever order its sites were clipped
 * in, and so the same Chebyshev center to the last bit. */
static void canonical_start(uavmpc_real *H, uavmpc_real *theta, uavmpc_real *vertices, int *owner,
                            int f) {
    int s = 0;
    for (int k = 1; k < f; ++k)
        if (comes_first(H + 2 * k, H + 2 * s)) s = k;
    if (s == 0) return;
    uavmpc_real h[2 * MAXF], t[MAXF], v[2 * MAXF];
    int o[MAXF];
    for (int k = 0; k < f; ++k) {
        int j = (k + s) % f;
        h[2 * k] = H[2 * j], h[2 * k + 1] = H[2 * j + 1], t[k] = theta[j];
        v[2 * k] = vertices[2 * j], v[2 * k + 1] = vertices[2 * j + 1], o[k] = owner[j];
    }
    memcpy(H, h, 2 * (size_t)f * sizeof(uavmpc_real));
    memcpy(theta, t, (size_t)f * sizeof(uavmpc_real));
    memcpy(vertices, v, 2 * (size_t)f * sizeof(uavmpc_real));
    memcpy(owner, o, (size_t)f * sizeof(int));
}

/* Keep the edges longer than tol of cell i and write its rows, from the canonical start;
 * returns its face count. */
static int write_cell(const uavmpc_real *self, const uavmpc_real *sites, const int *pick,
                      const uavmpc_real *P, const int *own, int n, const uavmpc_real *W_H,
                      const uavmpc_real *W_theta, uavmpc_real tol, uavmpc_real *H,
                      uavmpc_real *theta, uavmpc_real *vertices, int *owner) {
    int f = 0;
    for (int k = 0; k < n; ++k) {
        int nk = (k + 1) % n;
        if (hypot(P[2 * nk] - P[2 * k], P[2 * nk + 1] - P[2 * k + 1]) <= tol) continue;
        if (f < MAXF) {
            int o = own[k]; /* >= 0: candidate o, else edge -1 - o of W */
            if (o >= 0) {
                bisector(self, site(sites, pick, o), H + 2 * f, theta + f);
            } else {
                H[2 * f] = W_H[2 * (-1 - o)], H[2 * f + 1] = W_H[2 * (-1 - o) + 1];
                theta[f] = W_theta[-1 - o];
            }
            vertices[2 * f] = P[2 * k], vertices[2 * f + 1] = P[2 * k + 1];
            owner[f] = o >= 0 && pick != NULL ? pick[o] : o;
        }
        ++f;
    }
    if (f <= MAXF) canonical_start(H, theta, vertices, owner, f);
    for (int k = f; k < MAXF; ++k) { /* padding rows: disabled */
        H[2 * k] = H[2 * k + 1] = vertices[2 * k] = vertices[2 * k + 1] = 0;
        theta[k] = UAVMPC_HUGE, owner[k] = 0;
    }
    return f;
}

uavmpc_real uavmpc_polygon_reach(const uavmpc_real *P, int n, const uavmpc_real self[2]) {
    uavmpc_real r2 = 0;
    for (int k = 0; k < n; ++k) {
        uavmpc_real dx = P[2 * k] - self[0], dy = P[2 * k + 1] - self[1];
        if (dx * dx + dy * dy > r2) r2 = dx * dx + dy * dy;
    }
    return sqrt(r2);
}

int uavmpc_voronoi_cell(const uavmpc_real self[2], int n, const uavmpc_real *sites, const int *pick,
                        const uavmpc_real *dist, const uavmpc_real *W_v, const uavmpc_real *W_H,
                        const uavmpc_real *W_theta, int m_W, uavmpc_real tol, uavmpc_real *H,
                        uavmpc_real *theta, uavmpc_real *vertices, int *owner) {
    uavmpc_real buf[2][2 * CAP];
    int own[2][CAP], cur = 0, count = m_W;
    if (m_W < 3 || m_W > CAP) return -1;
    memcpy(buf[0], W_v, 2 * (size_t)m_W * sizeof(uavmpc_real));
    for (int e = 0; e < m_W; ++e) own[0][e] = -1 - e;
    for (int c = 0; c < n && count > 0; ++c) {
        uavmpc_real h[2], t;
        if (dist != NULL && dist[c] > 2 * uavmpc_polygon_reach(buf[cur], count, self)) break;
        bisector(self, site(sites, pick, c), h, &t);
        count = uavmpc_polygon_clip(buf[cur], own[cur], count, h, t, c, tol, buf[1 - cur],
                                    own[1 - cur], CAP);
        cur = 1 - cur;
        if (count < 0) return CAP + 1;
    }
    return write_cell(self, sites, pick, buf[cur], own[cur], count, W_H, W_theta, tol, H, theta,
                      vertices, owner);
}
