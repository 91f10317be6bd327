/* Copied from codegen/csrc/agent_cell.c by uavmpc-codegen: edit it there. */
/* uavmpc: the onboard agent's cell from its neighbour table; see agent_cell.h. The Python
 * agent (uavmpc.agent.neighbourhood, uavmpc.agent.cells) does the same arithmetic, so that
 * both fly the same trajectories. */
#include "agent_cell.h"

#include <string.h>

#include "uavmpc_estimator.h"

#define MAXF UAVMPC_MAX_FACES
/* geometry tolerances of uavmpc.geometry: EDGE_TOL x diam(W), ON_LINE_TOL, and that of
 * Workspace.contains (a working region holds the agent) */
#define EDGE_TOL UAVMPC_EDGE_TOL
#define ON_LINE_TOL UAVMPC_TOL(1e-9, 1e-5)
#define CONTAINS_TOL UAVMPC_TOL(1e-9, 1e-5)

uavmpc_polygon_ref uavmpc_agent_workspace(const uavmpc_agent_work *work) {
    uavmpc_polygon_ref W = {work->W_v, work->W_H, work->W_theta, work->m_W};
    return W;
}

static const uavmpc_agent_message *received(const uavmpc_agent_work *work, int k) {
    return uavmpc_neighbour(&work->nb, k);
}

/* Where the agent takes the sender of m to be, not projected: its position, with the flight
 * design moved on at its velocity for the message's age, at most prediction_limit (a path of
 * the working regions). */
static void message_position(const uavmpc_agent_work *work, const uavmpc_agent_message *m,
                             uavmpc_real p[2]) {
    p[0] = m->position[0], p[1] = m->position[1];
#if UAVMPC_ESTIMATOR
    if (m->stamp != work->t) {
        double age = work->t - m->stamp, limit = work->config.prediction_limit;
        age = age < 0 ? 0 : age > limit ? limit : age;
        p[0] = p[0] + m->velocity[0] * (uavmpc_real)age;
        p[1] = p[1] + m->velocity[1] * (uavmpc_real)age;
    }
#else
    (void)work;
#endif
}

void uavmpc_agent_message_site(const uavmpc_agent_work *work, const uavmpc_agent_message *m,
                               uavmpc_real site[2]) {
    if (m->stamp == work->t) {
        site[0] = m->site[0], site[1] = m->site[1];
        return;
    }
    uavmpc_real p[2];
    message_position(work, m, p);
    uavmpc_polygon_closest_point(work->W_H, work->W_theta, work->W_v, work->m_W, p, site);
}

/* The flags a message needs to give a site of each kind (mask, value): a member, a member
 * not leaving, any agent not LEFT. */
static const int site_mask[3] = {UAVMPC_MSG_MEMBER, UAVMPC_MSG_MEMBER | UAVMPC_MSG_LEAVING,
                                 UAVMPC_MSG_LEFT};
static const int site_flags[3] = {UAVMPC_MSG_MEMBER, UAVMPC_MSG_MEMBER, 0};

/* Where the sender of m is a site (its position for the joining cells, else its broadcast
 * site where the message is of this sample, else buf). */
static const uavmpc_real *site_in(const uavmpc_agent_work *work, const uavmpc_agent_message *m,
                                  int kind, uavmpc_real buf[2]) {
    if (kind == UAVMPC_SITES_JOINING) return m->position;
    if (m->stamp == work->t) return m->site;
    uavmpc_agent_message_site(work, m, buf);
    return buf;
}

/* The virtual site of the ghost of m for the agent at self (neighbours.h): the site whose
 * bisector with self is the keep-out face, safety_distance from the ghost's last known
 * position g and facing self (half way where self is nearer); NULL where self is at g. */
static const uavmpc_real *ghost_site(const uavmpc_agent_work *work, const uavmpc_agent_message *m,
                                     const uavmpc_real self[2], uavmpc_real tol, uavmpc_real v[2]) {
    uavmpc_real g[2];
    uavmpc_agent_message_site(work, m, g);
    uavmpc_real dx = self[0] - g[0], dy = self[1] - g[1], d = sqrt(dx * dx + dy * dy);
    if (d <= tol) return NULL;
    uavmpc_real r = work->config.safety_distance, q = d > r ? r : UAVMPC_R(0.5) * d;
    v[0] = 2 * (g[0] + q * dx / d) - self[0], v[1] = 2 * (g[1] + q * dy / d) - self[1];
    return v;
}

/* Where entry k is a site of a cell of this kind for the agent at self (site_in; a ghost,
 * for the members' cells: its virtual site), or NULL if it is none. */
static const uavmpc_real *site_of(const uavmpc_agent_work *work, int k, int kind,
                                  const uavmpc_real self[2], uavmpc_real tol, uavmpc_real buf[2]) {
    const uavmpc_agent_message *m = received(work, k);
    if ((m->flags & site_mask[kind]) != site_flags[kind]) return NULL;
    if (k < work->nb.n) return site_in(work, m, kind, buf);
    return kind == UAVMPC_SITES_JOINING ? NULL : ghost_site(work, m, self, tol, buf);
}

/* Of two outgoing agents' messages (best NULL: none yet), the one that failed first (then
 * the lower id). */
static const uavmpc_agent_message *first_failed(const uavmpc_agent_message *best,
                                                const uavmpc_agent_message *m) {
    if (best == NULL || m->fault_time < best->fault_time ||
        (m->fault_time == best->fault_time && m->id < best->id))
        return m;
    return best;
}

const uavmpc_agent_message *uavmpc_agent_leaving(const uavmpc_agent_work *work) {
    const uavmpc_agent_message *best = NULL;
    for (int k = 0; k < work->nb.n; ++k) {
        const uavmpc_agent_message *m = received(work, k);
        if (m->flags & UAVMPC_MSG_LEAVING) best = first_failed(best, m);
    }
    return best;
}

/* Copy entry from of the kept sites (work->dist, site_msg, sites) onto entry to. */
static void move_entry(uavmpc_agent_work *work, int to, int from) {
    work->dist[to] = work->dist[from], work->site_msg[to] = work->site_msg[from];
    work->sites[2 * to] = work->sites[2 * from];
    work->sites[2 * to + 1] = work->sites[2 * from + 1];
}

static void set_entry(uavmpc_agent_work *work, int k, uavmpc_real d, int msg,
                      const uavmpc_real site[2]) {
    work->dist[k] = d, work->site_msg[k] = msg;
    work->sites[2 * k] = site[0], work->sites[2 * k + 1] = site[1];
}

/* Whether site entry (da, ma) of the scan is farther than (db, mb): by squared distance,
 * then sender id, so that the sites kept and their order do not depend on the order of the
 * table. */
static int farther(const uavmpc_agent_work *work, uavmpc_real da, int ma, uavmpc_real db, int mb) {
    if (da != db) return da > db;
    return received(work, ma)->id > received(work, mb)->id;
}

/* Keep the UAVMPC_AGENT_MAX_RECEIVED nearest sites in a max-heap on squared distance (entry
 * 0 the farthest kept); returns that of a site left out, or of the one it evicted. */
static uavmpc_real keep_nearest(uavmpc_agent_work *work, int *n, uavmpc_real d, int msg,
                                const uavmpc_real site[2]) {
    const uavmpc_real *dist = work->dist;
    const int *of = work->site_msg;
    int k;
    if (*n == UAVMPC_AGENT_MAX_RECEIVED) {
        if (!farther(work, dist[0], of[0], d, msg)) return d;
        uavmpc_real out = dist[0];
        for (k = 0;;) { /* sift the new entry down from the root */
            int c = 2 * k + 1;
            if (c >= *n) break;
            if (c + 1 < *n && farther(work, dist[c + 1], of[c + 1], dist[c], of[c])) ++c;
            if (!farther(work, dist[c], of[c], d, msg)) break;
            move_entry(work, k, c), k = c;
        }
        set_entry(work, k, d, msg, site);
        return out;
    }
    for (k = (*n)++; k > 0; k = (k - 1) / 2) { /* sift it up from the new leaf */
        int up = (k - 1) / 2;
        if (!farther(work, d, msg, dist[up], of[up])) break;
        move_entry(work, k, up);
    }
    set_entry(work, k, d, msg, site);
    return UAVMPC_HUGE;
}

/* The kept sites nearest first (insertion sort: n is small and the heap half ordered), for
 * the clipping, with their distances. */
static void sort_nearest(uavmpc_agent_work *work, int n) {
    for (int a = 1; a < n; ++a) {
        uavmpc_real d = work->dist[a], site[2] = {work->sites[2 * a], work->sites[2 * a + 1]};
        int m = work->site_msg[a], b = a;
        for (; b > 0 && farther(work, work->dist[b - 1], work->site_msg[b - 1], d, m); --b)
            move_entry(work, b, b - 1);
        set_entry(work, b, d, m, site);
    }
    for (int c = 0; c < n; ++c) work->dist[c] = sqrt(work->dist[c]);
}

static int kept(const uavmpc_agent_work *work, int n, int k) {
    for (int c = 0; c < n; ++c)
        if (work->site_msg[c] == k) return 1;
    return 0;
}

/* Whether the bisector with site s cuts the cell: a vertex is nearer s than self. */
static int cuts(const uavmpc_agent_output *out, int f, const uavmpc_real self[2],
                const uavmpc_real s[2], uavmpc_real tol) {
    for (int j = 0; j < f; ++j) {
        const uavmpc_real *v = out->cell_vertices + 2 * j;
        uavmpc_real as = (v[0] - s[0]) * (v[0] - s[0]) + (v[1] - s[1]) * (v[1] - s[1]);
        uavmpc_real am = (v[0] - self[0]) * (v[0] - self[0]) + (v[1] - self[1]) * (v[1] - self[1]);
        if (as < am - tol * tol) return 1;
    }
    return 0;
}

/* The members the nearest-first clipping left out, where one may still cut the cell (a
 * large cell, many members): each that does cuts it now, the cell standing in for W.
 * Returns the new face count. */
static int clip_left_out(uavmpc_agent_work *work, const uavmpc_real self[2], int kind, int n,
                         uavmpc_real tol, uavmpc_agent_output *out, int f) {
    for (int k = 0; k < work->nb.n + work->nb.ghosts && f >= 3 && f <= MAXF; ++k) {
        uavmpc_real buf[2];
        const uavmpc_real *site;
        if (kept(work, n, k) || (site = site_of(work, k, kind, self, tol, buf)) == NULL) continue;
        if (!cuts(out, f, self, site, tol)) continue;
        uavmpc_real H[2 * MAXF], theta[MAXF], V[2 * MAXF];
        int owner[MAXF], prev[MAXF];
        memcpy(H, out->cell_H, sizeof(H)), memcpy(theta, out->cell_theta, sizeof(theta));
        memcpy(V, out->cell_vertices, sizeof(V)), memcpy(prev, out->cell_owner, sizeof(prev));
        f = uavmpc_voronoi_cell(self, 1, site, NULL, NULL, V, H, theta, f, tol, out->cell_H,
                                out->cell_theta, out->cell_vertices, owner);
        for (int j = 0; j < f && j < MAXF; ++j) /* -(e+1): face e of the previous cell */
            out->cell_owner[j] = owner[j] >= 0 ? k : prev[-1 - owner[j]];
    }
    return f;
}

/* The state of a scan pass (locals: the stores into the heap may alias the table) */
typedef struct {
    uavmpc_real x0, y0, tol2, keep2, left_out;
    int mask, flags, n, coincident;
    const uavmpc_agent_message *lv;
} site_pass;

/* Entry k of the table in the pass s (the body of uavmpc_agent_scan_sites) */
static void scan_message(uavmpc_agent_work *work, int kind, site_pass *s, int k) {
    const uavmpc_agent_message *m = received(work, k);
    if (m->flags & UAVMPC_MSG_LEAVING) s->lv = first_failed(s->lv, m);
    if ((m->flags & s->mask) != s->flags) return; /* site_of */
    uavmpc_real buf[2];
    const uavmpc_real *site = site_in(work, m, kind, buf);
    uavmpc_real dx = site[0] - s->x0, dy = site[1] - s->y0;
    uavmpc_real d2 = dx * dx + dy * dy; /* squared: no root for the many far ones */
    if (d2 <= s->tol2) {                /* no bisector: skipped */
        s->coincident = 1;
        return;
    }
    if (d2 <= s->keep2) d2 = keep_nearest(work, &s->n, d2, k, site);
    if (d2 < s->left_out) s->left_out = d2;
}

/* Ghost k (a virtual site) in the pass s: kept or left out as a site is. */
static void scan_ghost(uavmpc_agent_work *work, int kind, const uavmpc_real self[2],
                       uavmpc_real tol, site_pass *s, int k) {
    uavmpc_real buf[2];
    const uavmpc_real *site = site_of(work, k, kind, self, tol, buf);
    if (site == NULL) return;
    uavmpc_real dx = site[0] - s->x0, dy = site[1] - s->y0, d2 = dx * dx + dy * dy;
    if (d2 <= s->keep2) d2 = keep_nearest(work, &s->n, d2, k, site);
    if (d2 < s->left_out) s->left_out = d2;
}

/* Whether no entry whose site is dx2 or more away along x can change the pass s (its
 * squared distance is at least dx2; the test is monotone in dx2 and along the pass). */
static int out_of_reach(const uavmpc_agent_work *work, const site_pass *s, uavmpc_real dx2) {
    return dx2 > s->tol2 && dx2 >= s->left_out &&
           (dx2 > s->keep2 || (s->n == UAVMPC_AGENT_MAX_RECEIVED && dx2 > work->dist[0]));
}

/* The pass over a table of this sample's messages only, sorted (uavmpc_neighbours_sort):
 * the outgoing agents first, then the others outwards from the agent along x until
 * out_of_reach. */
static void sweep_table(uavmpc_agent_work *work, int kind, site_pass *s) {
    const int n = work->nb.n;
    int first = 0;
    for (; first < n && (received(work, first)->flags & UAVMPC_MSG_LEAVING); ++first)
        scan_message(work, kind, s, first);
    int l = first, r = n; /* r: the first entry at or past x0 */
    while (l < r) {
        int mid = l + (r - l) / 2;
        if (received(work, mid)->site[0] - s->x0 < 0)
            l = mid + 1;
        else
            r = mid;
    }
    for (l = r - 1; l >= first || r < n;) {
        uavmpc_real dl = l >= first ? received(work, l)->site[0] - s->x0 : -UAVMPC_HUGE;
        uavmpc_real dr = r < n ? received(work, r)->site[0] - s->x0 : UAVMPC_HUGE;
        int left = dl * dl < dr * dr;
        uavmpc_real dx = left ? dl : dr;
        if (out_of_reach(work, s, dx * dx)) break;
        scan_message(work, kind, s, left ? l-- : r++);
    }
}

/* Sites beyond three times the last cell's reach are only left out, not kept (one
 * comparison each for the far members of a large swarm); a table of this sample's messages
 * only is read only near the agent (the sites kept are the same). */
const uavmpc_agent_message *uavmpc_agent_scan_sites(uavmpc_agent_work *work,
                                                    const uavmpc_real self[2], int kind,
                                                    const uavmpc_polygon_ref *P,
                                                    uavmpc_agent_output *out,
                                                    uavmpc_site_scan *scan) {
    uavmpc_real tol = EDGE_TOL * uavmpc_polygon_diameter(P->v, P->m);
    site_pass s = {self[0],         self[1],          tol * tol, UAVMPC_HUGE, UAVMPC_HUGE,
                   site_mask[kind], site_flags[kind], 0,         0,           NULL};
    if (work->reach > 0) s.keep2 = 9 * work->reach * work->reach;
    if (work->nb.fresh == work->nb.n && kind != UAVMPC_SITES_JOINING) {
        sweep_table(work, kind, &s);
    } else {
        for (int k = 0; k < work->nb.n; ++k) scan_message(work, kind, &s, k);
    }
    for (int k = work->nb.n; k < work->nb.n + work->nb.ghosts && kind != UAVMPC_SITES_JOINING; ++k)
        scan_ghost(work, kind, self, tol, &s, k);
    if (s.coincident) out->flags |= UAVMPC_AGENT_COINCIDENT;
    sort_nearest(work, s.n);
    scan->n = s.n, scan->tol = tol, scan->left_out = s.left_out;
    return s.lv;
}

/* Clipped nearest first until no farther site can cut it; it stays exact, as clip_left_out
 * takes every left-out site that can cut it (one can only when the cell grew by half
 * since). */
int uavmpc_agent_clip_cell(uavmpc_agent_work *work, const uavmpc_real self[2], int kind,
                           const uavmpc_polygon_ref *P, const uavmpc_site_scan *s,
                           uavmpc_agent_output *out) {
    int f = uavmpc_voronoi_cell(self, s->n, work->sites, NULL, work->dist, P->v, P->H, P->theta,
                                P->m, s->tol, out->cell_H, out->cell_theta, out->cell_vertices,
                                out->cell_owner);
    work->reach = 0;
    if (f < 3 || f > MAXF) {
        out->flags |= UAVMPC_AGENT_TOO_MANY_FACES;
        out->nfaces = f;
        return 0;
    }
    for (int j = 0; j < f; ++j) /* owners: from sites to entries */
        if (out->cell_owner[j] >= 0) out->cell_owner[j] = work->site_msg[out->cell_owner[j]];
    if (sqrt(s->left_out) <= 2 * uavmpc_polygon_reach(out->cell_vertices, f, self))
        f = clip_left_out(work, self, kind, s->n, s->tol, out, f);
    out->nfaces = f;
    if (f < 3 || f > MAXF) {
        out->flags |= UAVMPC_AGENT_TOO_MANY_FACES;
        return 0;
    }
    work->reach = uavmpc_polygon_reach(out->cell_vertices, f, self);
    return f;
}

void uavmpc_agent_center_of(uavmpc_agent_output *out) {
    int f = out->nfaces;
    out->has_cell = 1;
    double t0 = uavmpc_clock_s();
    out->lp_status =
        uavmpc_chebyshev_center(out->cell_H, out->cell_theta, f, out->center, &out->radius, NULL);
    out->lp_time_s = uavmpc_clock_s() - t0;
    if (out->lp_status != UAVMPC_LP_OPTIMAL) { /* the mean of the cell's vertices */
        out->flags |= UAVMPC_AGENT_LP_FALLBACK;
        out->center[0] = out->center[1] = 0;
        for (int j = 0; j < f; ++j) {
            out->center[0] += out->cell_vertices[2 * j];
            out->center[1] += out->cell_vertices[2 * j + 1];
        }
        out->center[0] /= f, out->center[1] /= f;
    }
}

/* The next outgoing agent to keep clear of after (time, id) (fault time, then id), or NULL. */
static const uavmpc_agent_message *next_leaving(const uavmpc_agent_work *work, double time,
                                                int id) {
    const uavmpc_agent_message *best = NULL;
    for (int k = 0; k < work->nb.n; ++k) {
        const uavmpc_agent_message *m = received(work, k);
        if (!(m->flags & UAVMPC_MSG_LEAVING)) continue;
        if (m->fault_time < time || (m->fault_time == time && m->id <= id)) continue;
        best = first_failed(best, m);
    }
    return best;
}

/* The agent's cell among the cooperating agents, cut by its working region into its safety
 * region (regions.h). */
void uavmpc_agent_safety_region(uavmpc_agent_work *work, const uavmpc_real self[2],
                                const uavmpc_site_scan *scan, uavmpc_agent_output *out,
                                const uavmpc_region **ws) {
    uavmpc_polygon_ref W = uavmpc_agent_workspace(work);
    int f = uavmpc_agent_clip_cell(work, self, UAVMPC_SITES_COOPERATING, &W, scan, out);
    *ws = NULL;
    if (f == 0) { /* no sides this sample */
        uavmpc_safety_forget(&work->safety);
        return;
    }
    uavmpc_corridors *c = &work->corridors;
    uavmpc_corridors_init(c, work->config.corridor, work->config.side_margin);
    double time = -UAVMPC_HUGE;
    int id = -1;
    for (const uavmpc_agent_message *m; (m = next_leaving(work, time, id)) != NULL;) {
        uavmpc_real p[2];
        message_position(work, m, p);
        if (uavmpc_corridors_add(c, m->id, p, m->exit_target) == -1) {
            out->flags |= UAVMPC_AGENT_TOO_MANY_OUTGOING;
            break;
        }
        time = m->fault_time, id = m->id;
    }
    uavmpc_real diam = uavmpc_polygon_diameter(W.v, W.m);
    if (uavmpc_safety_region(c, self, W.v, W.H, W.theta, W.m, diam, out->cell_H, out->cell_theta,
                             out->cell_vertices, out->cell_owner, &f,
                             &work->safety) != 0) { /* hold the position in the cell and W */
        out->flags |= UAVMPC_AGENT_NO_REGION;
        uavmpc_agent_center_of(out);
        out->target[0] = self[0], out->target[1] = self[1];
        return;
    }
    out->nfaces = f;
    if (f > MAXF) {
        out->flags |= UAVMPC_AGENT_TOO_MANY_FACES;
        return;
    }
    if (work->safety.blocked) out->flags |= UAVMPC_AGENT_BLOCKED;
    uavmpc_agent_center_of(out);
    uavmpc_safety_target(&work->safety, out->cell_H, out->cell_theta, out->cell_vertices, f,
                         out->center, work->config.lam, self, out->target);
    *ws = uavmpc_safety_workspace(&work->safety, self, CONTAINS_TOL);
}

/* The agent's cell among every agent not LEFT, in the box around them and W, its shared
 * faces buffered (joining.h), and its center. */
void uavmpc_agent_joining_cell(uavmpc_agent_work *work, const uavmpc_real self[2],
                               uavmpc_agent_output *out, uavmpc_real box[4]) {
    uavmpc_real lo[2] = {self[0], self[1]}, hi[2] = {self[0], self[1]}, buf[2];
    uavmpc_real W_lo[2] = {work->W_v[0], work->W_v[1]}, W_hi[2] = {work->W_v[0], work->W_v[1]};
    const int n = work->nb.n;
    for (int k = 0; k < n + work->m_W; ++k) {
        const uavmpc_real *p =
            k >= n ? work->W_v + 2 * (k - n) : site_of(work, k, UAVMPC_SITES_JOINING, self, 0, buf);
        if (p == NULL) continue;
        for (int a = 0; a < 2; ++a) {
            if (p[a] < lo[a]) lo[a] = p[a];
            if (p[a] > hi[a]) hi[a] = p[a];
            if (k >= n && p[a] < W_lo[a]) W_lo[a] = p[a];
            if (k >= n && p[a] > W_hi[a]) W_hi[a] = p[a];
        }
    }
    const uavmpc_real extent =
        W_hi[0] - W_lo[0] > W_hi[1] - W_lo[1] ? W_hi[0] - W_lo[0] : W_hi[1] - W_lo[1];
    uavmpc_real v[8], H[8], theta[4];
    uavmpc_joining_box(lo, hi, UAVMPC_R(UAVMPC_JOINING_BOX_SHARE) * extent, v, H, theta, box);
    uavmpc_polygon_ref B = {v, H, theta, 4};
    uavmpc_site_scan scan;
    uavmpc_agent_scan_sites(work, self, UAVMPC_SITES_JOINING, &B, out, &scan);
    int f = uavmpc_agent_clip_cell(work, self, UAVMPC_SITES_JOINING, &B, &scan, out);
    if (f == 0) return;
    uavmpc_joining_buffer(out->cell_theta, out->cell_owner, f,
                          UAVMPC_R(0.5) * work->config.safety_distance);
    uavmpc_agent_center_of(out);
}

/* The neighbour points of Definition 1 (the contiguous agents but the leaving one, by
 * increasing id, then the cell's vertices on the border of W); a point on the same side of
 * the line H as the agent and farther from it weighs kappa w, the others w
 * (geometry.barycenter_target). */
void uavmpc_agent_barycenter(const uavmpc_agent_work *work, const uavmpc_agent_output *out,
                             const uavmpc_real self[2], const uavmpc_agent_message *lv,
                             const uavmpc_real lv_pos[2], uavmpc_real target[2]) {
    uavmpc_real dx = lv->exit_target[0] - lv_pos[0], dy = lv->exit_target[1] - lv_pos[1];
    uavmpc_real len = sqrt(dx * dx + dy * dy), nx = -dy / len, ny = dx / len;
    uavmpc_real tol = ON_LINE_TOL, w = work->config.w, kw = work->config.kappa * w;
    int f = out->nfaces, order[MAXF], n = 0; /* order: entries, by the agents' ids */
    for (int j = 0; j < f; ++j) {
        int k = out->cell_owner[j], c = n;
        if (k < 0 || received(work, k)->id == lv->id) continue;
        while (c > 0 && received(work, order[c - 1])->id > received(work, k)->id)
            order[c] = order[c - 1], --c;
        order[c] = k, ++n;
    }
    uavmpc_real s_i = (self[0] - lv_pos[0]) * nx + (self[1] - lv_pos[1]) * ny;
    if (fabs(s_i) <= tol) s_i = 0;
    uavmpc_real sw = 0, sx = 0, sy = 0;
    for (int k = 0; k < n + f; ++k) {
        const uavmpc_real *p;
        uavmpc_real q[2];
        if (k < n) {
            uavmpc_agent_message_site(work, received(work, order[k]), q);
            p = q;
        } else { /* vertex j is on W's border if edge j or edge j - 1 is */
            int j = k - n;
            if (out->cell_owner[j] >= 0 && out->cell_owner[(j + f - 1) % f] >= 0) continue;
            p = out->cell_vertices + 2 * j;
        }
        uavmpc_real s = (p[0] - lv_pos[0]) * nx + (p[1] - lv_pos[1]) * ny;
        if (fabs(s) <= tol) s = 0;
        int beyond = s_i != 0 && ((s > 0) == (s_i > 0)) && s != 0 && fabs(s) > fabs(s_i);
        uavmpc_real wk = beyond ? kw : w;
        sw += wk, sx += wk * p[0], sy += wk * p[1];
    }
    target[0] = sx / sw, target[1] = sy / sw;
}
