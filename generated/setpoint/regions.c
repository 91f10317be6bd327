/* Copied from codegen/csrc/regions.c by uavmpc-codegen: edit it there. */
/* uavmpc: the working regions of several outgoing agents; see regions.h. The Python agent
 * (uavmpc.agent.regions) does the same arithmetic, so that both fly the same trajectories. */
#include "regions.h"

#include <string.h>

#define CAP UAVMPC_REGION_CAPACITY
#define MAXF UAVMPC_MAX_FACES
#define MAXO UAVMPC_AGENT_MAX_OUTGOING
/* uavmpc.geometry.ON_LINE_TOL: an outgoing agent this close to its exit target has no path */
#define ON_LINE_TOL UAVMPC_TOL(1e-9, 1e-5)

void uavmpc_corridors_init(uavmpc_corridors *c, uavmpc_real d, uavmpc_real margin) {
    memset(c, 0, sizeof(*c));
    c->d = d, c->margin = margin;
}

int uavmpc_corridors_add(uavmpc_corridors *c, int id, const uavmpc_real p[2],
                         const uavmpc_real target[2]) {
    if (c->n >= MAXO) return -1;
    uavmpc_real ux = target[0] - p[0], uy = target[1] - p[1], len = sqrt(ux * ux + uy * uy);
    if (len <= ON_LINE_TOL) return -2;
    c->id[c->n] = id;
    c->start[2 * c->n] = p[0], c->start[2 * c->n + 1] = p[1];
    c->dir[2 * c->n] = ux / len, c->dir[2 * c->n + 1] = uy / len;
    ++c->n;
    return 0;
}

void uavmpc_safety_forget(uavmpc_safety *s) { s->kept = 0; }

/* The side of every path that x lies deepest in (Corridors.sides): the largest of the depths
 * s - d, -s - d and -t - d, the first on a tie; but the side kept of that path's agent at the
 * previous sample unless the deepest is deeper by more than the margin. Then they are the
 * sides kept. */
static void sides_of(const uavmpc_corridors *c, const uavmpc_real x[2], uavmpc_safety *sf) {
    int *sides = sf->sides;
    for (int j = 0; j < c->n; ++j) {
        const uavmpc_real *p = c->start + 2 * j, *u = c->dir + 2 * j;
        uavmpc_real r0 = x[0] - p[0], r1 = x[1] - p[1];
        uavmpc_real s = r0 * -u[1] + r1 * u[0], t = r0 * u[0] + r1 * u[1], d = c->d;
        uavmpc_real depth[3] = {s - d, -s - d, -t - d};
        int best = UAVMPC_SIDE_LEFT, kept = -1;
        if (depth[UAVMPC_SIDE_RIGHT] > depth[best]) best = UAVMPC_SIDE_RIGHT;
        if (depth[UAVMPC_SIDE_BEHIND] > depth[best]) best = UAVMPC_SIDE_BEHIND;
        for (int k = 0; k < sf->kept; ++k)
            if (sf->kept_id[k] == c->id[j]) kept = sf->kept_side[k];
        sides[j] = kept >= 0 && depth[best] - depth[kept] <= c->margin ? kept : best;
    }
    for (int j = 0; j < c->n; ++j) sf->kept_id[j] = c->id[j], sf->kept_side[j] = sides[j];
    sf->kept = c->n;
}

/* Row j of the given sides, margin from path j (Corridors.half_planes): left -n_j, right n_j,
 * behind u_j. */
static void half_plane(const uavmpc_corridors *c, const int *sides, int j, uavmpc_real margin,
                       uavmpc_real h[2], uavmpc_real *t) {
    const uavmpc_real *p = c->start + 2 * j, *u = c->dir + 2 * j;
    if (sides[j] == UAVMPC_SIDE_LEFT) {
        h[0] = u[1], h[1] = -u[0];
    } else if (sides[j] == UAVMPC_SIDE_RIGHT) {
        h[0] = -u[1], h[1] = u[0];
    } else {
        h[0] = u[0], h[1] = u[1];
    }
    *t = h[0] * p[0] + h[1] * p[1] - margin;
}

/* W (of diameter diam) on the sides, margin from every path (Corridors.region): r->m = 0 if
 * it has no interior (edges not above UAVMPC_EDGE_TOL diam, area not above that times diam). */
static void region(const uavmpc_corridors *c, const int *sides, uavmpc_real margin,
                   const uavmpc_real *W_v, const uavmpc_real *W_H, const uavmpc_real *W_theta,
                   int m_W, uavmpc_real diam, uavmpc_region *r) {
    uavmpc_real tol = UAVMPC_EDGE_TOL * diam;
    uavmpc_real buf[2][2 * CAP], rows_H[2 * MAXO], rows_t[MAXO];
    int own[2][CAP], cur = 0, n = m_W;
    r->m = 0;
    if (m_W < 3 || m_W > UAVMPC_MAX_WORKSPACE_EDGES) return;
    memcpy(buf[0], W_v, 2 * (size_t)m_W * sizeof(uavmpc_real));
    for (int e = 0; e < m_W; ++e) own[0][e] = e;
    for (int j = 0; j < c->n && n > 0; ++j) {
        half_plane(c, sides, j, margin, rows_H + 2 * j, rows_t + j);
        n = uavmpc_polygon_clip(buf[cur], own[cur], n, rows_H + 2 * j, rows_t[j], m_W + j, 0,
                                buf[1 - cur], own[1 - cur], CAP);
        cur = 1 - cur;
    }
    if (n <= 0) return;
    n = uavmpc_polygon_long_edges(buf[cur], own[cur], n, tol);
    if (n < 3 || n > UAVMPC_REGION_EDGES || uavmpc_polygon_area(buf[cur], n) <= tol * diam) return;
    for (int k = 0; k < n; ++k) {
        int o = own[cur][k]; /* edge o of W, or m_W + j: path j */
        const uavmpc_real *h = o < m_W ? W_H + 2 * o : rows_H + 2 * (o - m_W);
        r->H[2 * k] = h[0], r->H[2 * k + 1] = h[1];
        r->theta[k] = o < m_W ? W_theta[o] : rows_t[o - m_W];
        r->V[2 * k] = buf[cur][2 * k], r->V[2 * k + 1] = buf[cur][2 * k + 1];
    }
    r->m = n;
}

int uavmpc_safety_region(const uavmpc_corridors *c, const uavmpc_real self[2],
                         const uavmpc_real *W_v, const uavmpc_real *W_H, const uavmpc_real *W_theta,
                         int m_W, uavmpc_real diam, uavmpc_real *H, uavmpc_real *theta,
                         uavmpc_real *V, int *owner, int *f, uavmpc_safety *s) {
    uavmpc_real tol = UAVMPC_EDGE_TOL * diam;
    sides_of(c, self, s);
    region(c, s->sides, 0, W_v, W_H, W_theta, m_W, diam, &s->clear);
    s->blocked = 0;
    if (s->clear.m == 0) return -1;
    region(c, s->sides, c->d, W_v, W_H, W_theta, m_W, diam, &s->working);
    uavmpc_real margin = s->working.m == 0 ? 0 : c->d;
    if (s->working.m == 0) s->working = s->clear;
    /* the cell cut by every path's row (owners: cell slot k, or CAP + j for path j) */
    uavmpc_real buf[2][2 * CAP], rows_H[2 * MAXO], rows_t[MAXO];
    int own[2][CAP], cur = 0, n = *f;
    memcpy(buf[0], V, 2 * (size_t)n * sizeof(uavmpc_real));
    for (int k = 0; k < n; ++k) own[0][k] = k;
    for (int j = 0; j < c->n && n > 0; ++j) {
        half_plane(c, s->sides, j, margin, rows_H + 2 * j, rows_t + j);
        n = uavmpc_polygon_clip(buf[cur], own[cur], n, rows_H + 2 * j, rows_t[j], CAP + j, 0,
                                buf[1 - cur], own[1 - cur], CAP);
        cur = 1 - cur;
    }
    if (n > 0) n = uavmpc_polygon_long_edges(buf[cur], own[cur], n, tol);
    if (n < 3) { /* blocked: no part of the cell in the region, keep it whole */
        s->blocked = 1;
        return 0;
    }
    uavmpc_real cH[2 * MAXF], ct[MAXF];
    int cown[MAXF];
    memcpy(cH, H, sizeof(cH)), memcpy(ct, theta, sizeof(ct)), memcpy(cown, owner, sizeof(cown));
    for (int k = 0; k < n && k < MAXF; ++k) {
        int o = own[cur][k];
        const uavmpc_real *h = o < CAP ? cH + 2 * o : rows_H + 2 * (o - CAP);
        H[2 * k] = h[0], H[2 * k + 1] = h[1];
        theta[k] = o < CAP ? ct[o] : rows_t[o - CAP];
        owner[k] = o < CAP ? cown[o] : -(m_W + 1 + (o - CAP));
        V[2 * k] = buf[cur][2 * k], V[2 * k + 1] = buf[cur][2 * k + 1];
    }
    for (int k = n; k < MAXF; ++k) { /* padding rows: disabled */
        H[2 * k] = H[2 * k + 1] = V[2 * k] = V[2 * k + 1] = 0;
        theta[k] = UAVMPC_HUGE, owner[k] = 0;
    }
    *f = n;
    return 0;
}

void uavmpc_safety_target(const uavmpc_safety *s, const uavmpc_real *H, const uavmpc_real *theta,
                          const uavmpc_real *V, int f, const uavmpc_real center[2], uavmpc_real lam,
                          const uavmpc_real self[2], uavmpc_real target[2]) {
    if (s->blocked) {
        const uavmpc_region *r = &s->working;
        uavmpc_polygon_closest_point(r->H, r->theta, r->V, r->m, self, target);
        return;
    }
    uavmpc_real t_lam[MAXF], V_lam[2 * MAXF]; /* contract_cell, about the center */
    for (int k = 0; k < f; ++k) {
        uavmpc_real hc = H[2 * k] * center[0] + H[2 * k + 1] * center[1];
        t_lam[k] = lam * theta[k] + (1 - lam) * hc;
        V_lam[2 * k] = center[0] + lam * (V[2 * k] - center[0]);
        V_lam[2 * k + 1] = center[1] + lam * (V[2 * k + 1] - center[1]);
    }
    uavmpc_polygon_closest_point(H, t_lam, V_lam, f, self, target);
}

const uavmpc_region *uavmpc_safety_workspace(const uavmpc_safety *s, const uavmpc_real self[2],
                                             uavmpc_real tol) {
    const uavmpc_region *w = &s->working;
    const uavmpc_region *r =
        uavmpc_polygon_contains(w->H, w->theta, w->m, self, tol) ? w : &s->clear;
    return r->m <= UAVMPC_MAX_WORKSPACE_EDGES ? r : NULL;
}
