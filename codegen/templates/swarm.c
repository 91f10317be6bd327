/* uavmpc: batched calls for a whole swarm; see swarm.h. */
#include "swarm.h"

#include <math.h>
#include <string.h>

#include "chebyshev_lp.h"
#include "uavmpc_plant.h"

#define CAP UAVMPC_CLIP_CAPACITY
#define MAXF UAVMPC_MAX_FACES

/* Sutherland-Hodgman cut of the convex CCW polygon (P, own, n) by h . w <= t, into
 * (Q, qown); the new edge gets new_owner. Returns the new count, or -1 past CAP. */
static int clip(const double *P, const int *own, int n, const double h[2], double t,
                int new_owner, double tol, double *Q, int *qown) {
    double s[CAP];
    int outside = 0;
    for (int k = 0; k < n; ++k) {
        s[k] = h[0] * P[2 * k] + h[1] * P[2 * k + 1] - t;
        if (fabs(s[k]) <= tol) s[k] = 0.0; /* on the line: its zero-length edge is dropped */
        outside |= s[k] > 0.0;
    }
    if (!outside) {
        memcpy(Q, P, 2 * n * sizeof(double));
        memcpy(qown, own, n * sizeof(int));
        return n;
    }
    int m = 0;
    for (int k = 0; k < n; ++k) {
        int nk = (k + 1) % n, in_k = s[k] <= 0.0, in_n = s[nk] <= 0.0;
        if (m + 2 > CAP) return -1;
        if (in_k) {
            Q[2 * m] = P[2 * k], Q[2 * m + 1] = P[2 * k + 1], qown[m++] = own[k];
        }
        if (in_k != in_n) { /* leaving starts the new edge, entering continues edge k */
            double a = s[k] / (s[k] - s[nk]);
            Q[2 * m] = P[2 * k] + a * (P[2 * nk] - P[2 * k]);
            Q[2 * m + 1] = P[2 * k + 1] + a * (P[2 * nk + 1] - P[2 * k + 1]);
            qown[m++] = in_k ? new_owner : own[k];
        }
    }
    return m;
}

static void bisector(const double *xi, const double *xj, double h[2], double *t) {
    double dx = xj[0] - xi[0], dy = xj[1] - xi[1], len = sqrt(dx * dx + dy * dy);
    h[0] = dx / len, h[1] = dy / len;
    *t = h[0] * 0.5 * (xi[0] + xj[0]) + h[1] * 0.5 * (xi[1] + xj[1]);
}

/* Keep the edges longer than tol of cell i and write its rows; returns its face count. */
static int write_cell(int i, const double *pos, const double *P, const int *own, int n,
                      const double *W_H, const double *W_theta, double tol, double *H,
                      double *theta, double *vertices, int *owner) {
    int f = 0;
    for (int k = 0; k < n; ++k) {
        int nk = (k + 1) % n;
        if (hypot(P[2 * nk] - P[2 * k], P[2 * nk + 1] - P[2 * k + 1]) <= tol) continue;
        if (f < MAXF) {
            int o = own[k];
            if (o >= 0) {
                bisector(pos + 2 * i, pos + 2 * o, H + 2 * f, theta + f);
            } else {
                H[2 * f] = W_H[2 * (-1 - o)], H[2 * f + 1] = W_H[2 * (-1 - o) + 1];
                theta[f] = W_theta[-1 - o];
            }
            vertices[2 * f] = P[2 * k], vertices[2 * f + 1] = P[2 * k + 1], owner[f] = o;
        }
        ++f;
    }
    for (int k = f; k < MAXF; ++k) { /* padding rows: disabled */
        H[2 * k] = H[2 * k + 1] = vertices[2 * k] = vertices[2 * k + 1] = 0.0;
        theta[k] = INFINITY, owner[k] = 0;
    }
    return f;
}

int uavmpc_voronoi_cells(int n, const double *pos, const double *W_v, const double *W_H,
                         const double *W_theta, int m_W, const int *indptr, const int *nbr,
                         double tol, double *H, double *theta, double *vertices, int *owner,
                         int *nfaces) {
    double buf[2][2 * CAP];
    int own[2][CAP];
    int first_bad = 0;
    for (int i = 0; i < n; ++i) {
        int cur = 0, count = m_W;
        memcpy(buf[0], W_v, 2 * m_W * sizeof(double));
        for (int e = 0; e < m_W; ++e) own[0][e] = -1 - e;
        for (int c = indptr[i]; c < indptr[i + 1] && count > 0; ++c) {
            double h[2], t;
            bisector(pos + 2 * i, pos + 2 * nbr[c], h, &t);
            count = clip(buf[cur], own[cur], count, h, t, nbr[c], tol, buf[1 - cur], own[1 - cur]);
            cur = 1 - cur;
            if (count < 0) break;
        }
        nfaces[i] = count < 0 ? CAP + 1
                              : write_cell(i, pos, buf[cur], own[cur], count, W_H, W_theta, tol,
                                           H + 2 * MAXF * i, theta + MAXF * i,
                                           vertices + 2 * MAXF * i, owner + MAXF * i);
        if (nfaces[i] > MAXF && !first_bad) first_bad = i + 1;
    }
    return first_bad;
}

int uavmpc_chebyshev_batch(int n, const double *H, const double *theta, const int *nfaces,
                           double *center, double *radius, int *status) {
    int failed = 0;
    for (int i = 0; i < n; ++i) {
        status[i] = uavmpc_chebyshev_center(H + 2 * MAXF * i, theta + MAXF * i, nfaces[i],
                                            center + 2 * i, radius + i, NULL);
        failed += status[i] != UAVMPC_LP_OPTIMAL;
    }
    return failed;
}

int uavmpc_qp_solve_batch(int n, uavmpc_qp_work *works, const int *slot, const double *p,
                          double *z, double *y, uavmpc_qp_info *info) {
    int failed = 0;
    for (int i = 0; i < n; ++i) {
        int st = uavmpc_qp_solve(works + slot[i], p + (size_t)i * UAVMPC_NP,
                                 z + (size_t)i * UAVMPC_NZ, y + (size_t)i * UAVMPC_NBASIS, info + i);
        failed += st != UAVMPC_QP_OPTIMAL;
    }
    return failed;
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
            if (q[0] - p[0] >= *best) break;
            double d = hypot(q[0] - p[0], q[1] - p[1]);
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
    double w[UAVMPC_PLANT_SZ_W], next[UAVMPC_PLANT_NX], r_next[UAVMPC_NU];
    for (int i = 0; i < n; ++i) order[i] = i;
    for (int s = 1; s <= substeps; ++s) {
        for (int i = 0; i < n; ++i) {
            double *xi = x + i * UAVMPC_PLANT_NX, *pk = peak + i * UAVMPC_PLANT_NX;
            res[0] = next;
            if (rotor) {
                arg[0] = xi, arg[1] = rotor + i * UAVMPC_NU, arg[2] = u + i * UAVMPC_NU;
                arg[3] = eta + i * UAVMPC_NU, arg[4] = accel + 2 * i, arg[5] = &h, arg[6] = &tau;
                res[1] = r_next;
                uavmpc_plant_rk4_disturbed(arg, res, iw, w, 0);
                for (int k = 0; k < UAVMPC_NU; ++k) {
                    if (!isfinite(r_next[k])) return i + 1;
                }
                memcpy(rotor + i * UAVMPC_NU, r_next, sizeof(r_next));
            } else {
                arg[0] = xi, arg[1] = u + i * UAVMPC_NU, arg[2] = eta + i * UAVMPC_NU, arg[3] = &h;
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
