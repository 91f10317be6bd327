/* Copied from codegen/csrc/agent.c by uavmpc-codegen: edit it there. */
/* uavmpc: one agent's sampling step; see agent.h. The Python agent (uavmpc.agent.controller,
 * uavmpc.agent.neighbourhood) does the same arithmetic, so that both fly the same
 * trajectories. */
#include "agent.h"

#include <string.h>

#include "uavmpc_estimator.h"
#if UAVMPC_ESTIMATOR
#include "estimator.h"
#endif

#define NU UAVMPC_NU
#define NX UAVMPC_NX
#define MAXF UAVMPC_MAX_FACES
#define MAXW UAVMPC_MAX_WORKSPACE_EDGES
#define NSLACK (UAVMPC_NZ - NU * UAVMPC_HORIZON)
/* geometry tolerances of uavmpc.geometry: EDGE_TOL x diam(W), ON_LINE_TOL, and that of
 * Workspace.contains (a working region holds the agent) */
#define EDGE_TOL UAVMPC_EDGE_TOL
#define ON_LINE_TOL UAVMPC_TOL(1e-9, 1e-5)
#define CONTAINS_TOL UAVMPC_TOL(1e-9, 1e-5)

static const uavmpc_real state_bounds[6] = UAVMPC_STATE_BOUNDS;

size_t uavmpc_agent_work_size(void) { return sizeof(uavmpc_agent_work); }

int uavmpc_agent_init(uavmpc_agent_work *work, const uavmpc_agent_config *config) {
    const uavmpc_agent_config *c = config;
    int mode_ok = c->initial_mode == UAVMPC_MODE_DEPLOY || c->initial_mode == UAVMPC_MODE_INCOMING;
    int rules_ok = (c->avoidance == UAVMPC_AVOID_BARYCENTER ||
                    (c->avoidance == UAVMPC_AVOID_REGIONS && c->corridor > 0 &&
                     c->side_margin >= 0 && c->side_margin < UAVMPC_HUGE)) &&
                   (c->joining == UAVMPC_JOIN_DIRECT ||
                    (c->joining == UAVMPC_JOIN_CELLS && c->safety_distance >= 0));
    if (!mode_ok || !rules_ok || !(c->lam >= 0 && c->lam < 1) || !(c->w > 0) || !(c->kappa > 1) ||
        !(c->exit_radius > 0) || c->max_iter < 1)
        return -1;
    memset(work, 0, sizeof(*work));
    work->config = *c;
    work->mode = c->initial_mode;
    for (int j = 0; j < NU; ++j) work->effectiveness[j] = 1;
    work->plan_next = -1;
    uavmpc_qp_init(&work->qp);
    work->qp.settings.max_iter = c->max_iter;
    work->qp.settings.time_budget_s = c->time_budget_s;
    return 0;
}

/* ---- W --------------------------------------------------------------------------------- */

static int contains(const uavmpc_agent_input *in, const uavmpc_real p[2]) {
    return uavmpc_polygon_contains(in->W_H, in->W_theta, in->m_W, p, 0);
}

/* The closest point of W (Workspace.closest_point): p itself inside W, else the nearest
 * point of the nearest edge. */
static void closest_point(const uavmpc_agent_input *in, const uavmpc_real p[2], uavmpc_real q[2]) {
    uavmpc_polygon_closest_point(in->W_H, in->W_theta, in->W_v, in->m_W, p, q);
}

/* A polygon the agent clips its cell from: W, or the joining agents' box. */
typedef struct {
    const uavmpc_real *v, *H, *theta;
    int m;
} polygon_ref;

static polygon_ref workspace_of(const uavmpc_agent_input *in) {
    polygon_ref W = {in->W_v, in->W_H, in->W_theta, in->m_W};
    return W;
}

/* ---- phase 1: own modes and the broadcast ----------------------------------------------- */

void uavmpc_agent_broadcast(uavmpc_agent_work *work, const uavmpc_agent_input *in,
                            uavmpc_agent_message *msg) {
    if (in->fault) { /* perfect diagnosis: become OUTGOING (IV-B) */
#if UAVMPC_ESTIMATOR
        if (work->est_started)
            uavmpc_estimator_rotor_fault(work->est, work->effectiveness, in->effectiveness);
#endif
        memcpy(work->effectiveness, in->effectiveness, sizeof(work->effectiveness));
        memcpy(work->exit_target, in->exit_target, sizeof(work->exit_target));
        work->mode = UAVMPC_MODE_OUTGOING;
        work->fault_time = in->t;
        work->plan_next = -1;
    }
    const uavmpc_real *x = in->x;
    work->inside = contains(in, x);
    if (work->mode == UAVMPC_MODE_INCOMING && work->inside) {
        work->mode = UAVMPC_MODE_DEPLOY;
    } else if (work->mode == UAVMPC_MODE_OUTGOING && !work->inside) {
        uavmpc_real dx = x[0] - work->exit_target[0], dy = x[1] - work->exit_target[1];
        if (sqrt(dx * dx + dy * dy) <= work->config.exit_radius) work->mode = UAVMPC_MODE_LEFT;
    }
    int cell_mode = work->mode == UAVMPC_MODE_DEPLOY || work->mode == UAVMPC_MODE_AVOID;
    int leaving = work->mode == UAVMPC_MODE_OUTGOING && work->inside;
    msg->id = work->config.id;
    msg->flags = (cell_mode || leaving ? UAVMPC_MSG_MEMBER : 0) |
                 (leaving ? UAVMPC_MSG_LEAVING : 0) |
                 (work->mode == UAVMPC_MODE_INCOMING ? UAVMPC_MSG_JOINING : 0) |
                 (work->mode == UAVMPC_MODE_LEFT ? UAVMPC_MSG_LEFT : 0);
    msg->stamp = in->t;
    msg->position[0] = x[0], msg->position[1] = x[1];
    closest_point(in, x, msg->site);
    msg->velocity[0] = x[6], msg->velocity[1] = x[7];
    msg->exit_target[0] = work->exit_target[0], msg->exit_target[1] = work->exit_target[1];
    msg->fault_time = work->fault_time;
}

/* The order of a sorted inbox: the outgoing agents first (every agent reads them), then by
 * site x (each agent reads the band near it) */
static uavmpc_real order_key(const uavmpc_agent_message *m) {
    return m->flags & UAVMPC_MSG_LEAVING ? -UAVMPC_HUGE : m->site[0];
}

int uavmpc_agent_sort_inbox(const uavmpc_agent_message *msgs, int n, int *order,
                            uavmpc_agent_message *sorted) {
    for (int k = 0; k < n; ++k)
        if (msgs[k].stamp != msgs[0].stamp || isnan(order_key(msgs + k))) return -1;
    for (int a = 1; a < n; ++a) {
        int m = order[a], b = a;
        uavmpc_real key = order_key(msgs + m);
        for (; b > 0 && order_key(msgs + order[b - 1]) > key; --b) order[b] = order[b - 1];
        order[b] = m;
    }
    for (int k = 0; k < n; ++k) sorted[k] = msgs[order[k]];
    return 0;
}

/* ---- phase 2: cell, center, objective -------------------------------------------------- */

static const uavmpc_agent_message *received(const uavmpc_agent_input *in, int k) {
    return in->inbox + k;
}

/* Where the agent takes the sender of m to be, in W: the sender's own site if m is of this
 * sample, else its position (with the flight design moved on at its velocity for the
 * message's age) projected onto W now. */
static void message_site(const uavmpc_agent_input *in, const uavmpc_agent_message *m,
                         uavmpc_real site[2]) {
    if (m->stamp == in->t) {
        site[0] = m->site[0], site[1] = m->site[1];
        return;
    }
    uavmpc_real p[2] = {m->position[0], m->position[1]};
#if UAVMPC_ESTIMATOR
    uavmpc_real age = (uavmpc_real)(in->t - m->stamp);
    p[0] = p[0] + m->velocity[0] * age, p[1] = p[1] + m->velocity[1] * age;
#endif
    closest_point(in, p, site);
}

/* Where the agent takes the sender of m to be, not projected: its position, with the flight
 * design moved on at its velocity for the message's age (a path of the working regions). */
static void message_position(const uavmpc_agent_input *in, const uavmpc_agent_message *m,
                             uavmpc_real p[2]) {
    p[0] = m->position[0], p[1] = m->position[1];
#if UAVMPC_ESTIMATOR
    if (m->stamp != in->t) {
        uavmpc_real age = (uavmpc_real)(in->t - m->stamp);
        p[0] = p[0] + m->velocity[0] * age, p[1] = p[1] + m->velocity[1] * age;
    }
#else
    (void)in;
#endif
}

/* Whose sites a cell is clipped with: the members (IV-A/B), the members but the outgoing
 * agents (the working regions: they are in no tessellation), every agent not LEFT (the
 * joining cells: where they are, not projected onto W). */
enum { SITES_MEMBERS, SITES_COOPERATING, SITES_JOINING };

/* The flags a message needs to give a site of each kind (mask, value): a member, a member
 * not leaving, any agent not LEFT. */
static const int site_mask[3] = {UAVMPC_MSG_MEMBER, UAVMPC_MSG_MEMBER | UAVMPC_MSG_LEAVING,
                                 UAVMPC_MSG_LEFT};
static const int site_flags[3] = {UAVMPC_MSG_MEMBER, UAVMPC_MSG_MEMBER, 0};

/* Where the sender of m is a site (its position for the joining cells, else its broadcast
 * site where the message is of this sample, else buf). */
static const uavmpc_real *site_in(const uavmpc_agent_input *in, const uavmpc_agent_message *m,
                                  int kind, uavmpc_real buf[2]) {
    if (kind == SITES_JOINING) return m->position;
    if (m->stamp == in->t) return m->site;
    message_site(in, m, buf);
    return buf;
}

/* Where the sender of m is a site of a cell of this kind (site_in), or NULL if it is none. */
static const uavmpc_real *site_of(const uavmpc_agent_work *work, const uavmpc_agent_input *in,
                                  const uavmpc_agent_message *m, int kind, uavmpc_real buf[2]) {
    if ((m->flags & site_mask[kind]) != site_flags[kind] || m->id == work->config.id) return NULL;
    return site_in(in, m, kind, buf);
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

/* The faulty agent inside W to avoid: the one that failed first (then the lower id). */
static const uavmpc_agent_message *leaving_agent(const uavmpc_agent_input *in) {
    const uavmpc_agent_message *best = NULL;
    for (int k = 0; k < in->n; ++k) {
        const uavmpc_agent_message *m = received(in, k);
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
 * then sender id (then message index), so that the sites kept and their order do not
 * depend on the order of the inbox (uavmpc_agent_input.sorted). */
static int farther(const uavmpc_agent_input *in, uavmpc_real da, int ma, uavmpc_real db, int mb) {
    if (da != db) return da > db;
    int ia = in->inbox[ma].id, ib = in->inbox[mb].id;
    return ia > ib || (ia == ib && ma > mb);
}

/* Keep the UAVMPC_AGENT_MAX_RECEIVED nearest sites in a max-heap on squared distance (entry
 * 0 the farthest kept); returns that of a site left out, or of the one it evicted. */
static uavmpc_real keep_nearest(uavmpc_agent_work *work, const uavmpc_agent_input *in, int *n,
                                uavmpc_real d, int msg, const uavmpc_real site[2]) {
    const uavmpc_real *dist = work->dist;
    const int *of = work->site_msg;
    int k;
    if (*n == UAVMPC_AGENT_MAX_RECEIVED) {
        if (!farther(in, dist[0], of[0], d, msg)) return d;
        uavmpc_real out = dist[0];
        for (k = 0;;) { /* sift the new entry down from the root */
            int c = 2 * k + 1;
            if (c >= *n) break;
            if (c + 1 < *n && farther(in, dist[c + 1], of[c + 1], dist[c], of[c])) ++c;
            if (!farther(in, dist[c], of[c], d, msg)) break;
            move_entry(work, k, c), k = c;
        }
        set_entry(work, k, d, msg, site);
        return out;
    }
    for (k = (*n)++; k > 0; k = (k - 1) / 2) { /* sift it up from the new leaf */
        int up = (k - 1) / 2;
        if (!farther(in, d, msg, dist[up], of[up])) break;
        move_entry(work, k, up);
    }
    set_entry(work, k, d, msg, site);
    return UAVMPC_HUGE;
}

/* The kept sites nearest first (insertion sort: n is small and the heap half ordered), for
 * the clipping, with their distances. */
static void sort_nearest(uavmpc_agent_work *work, const uavmpc_agent_input *in, int n) {
    for (int a = 1; a < n; ++a) {
        uavmpc_real d = work->dist[a], site[2] = {work->sites[2 * a], work->sites[2 * a + 1]};
        int m = work->site_msg[a], b = a;
        for (; b > 0 && farther(in, work->dist[b - 1], work->site_msg[b - 1], d, m); --b)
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
static int clip_left_out(uavmpc_agent_work *work, const uavmpc_agent_input *in,
                         const uavmpc_real self[2], int kind, int n, uavmpc_real tol,
                         uavmpc_agent_output *out, int f) {
    for (int k = 0; k < in->n && f >= 3 && f <= MAXF; ++k) {
        uavmpc_real buf[2];
        const uavmpc_real *site;
        if (kept(work, n, k) || (site = site_of(work, in, received(in, k), kind, buf)) == NULL)
            continue;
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

/* A scan of the inbox for a cell (scan_sites): the sites kept in work (n of them), the
 * tolerance and the squared distance of the nearest site left out. */
typedef struct {
    int n;
    uavmpc_real tol, left_out;
} site_scan;

/* The state of a scan_sites pass (locals: the stores into the heap may alias in and work) */
typedef struct {
    uavmpc_real x0, y0, tol2, keep2, left_out;
    int mask, flags, id, n, coincident;
    const uavmpc_agent_message *lv;
} site_pass;

/* Message k of the inbox in the pass s (the body of scan_sites) */
static void scan_message(uavmpc_agent_work *work, const uavmpc_agent_input *in, int kind,
                         site_pass *s, int k) {
    const uavmpc_agent_message *m = received(in, k);
    if (m->flags & UAVMPC_MSG_LEAVING) s->lv = first_failed(s->lv, m);
    if ((m->flags & s->mask) != s->flags || m->id == s->id) return; /* site_of */
    uavmpc_real buf[2];
    const uavmpc_real *site = site_in(in, m, kind, buf);
    uavmpc_real dx = site[0] - s->x0, dy = site[1] - s->y0;
    uavmpc_real d2 = dx * dx + dy * dy; /* squared: no root for the many far ones */
    if (d2 <= s->tol2) {                /* no bisector: skipped */
        s->coincident = 1;
        return;
    }
    if (d2 <= s->keep2) d2 = keep_nearest(work, in, &s->n, d2, k, site);
    if (d2 < s->left_out) s->left_out = d2;
}

/* Whether no message whose site is dx2 or more away along x can change the pass s (its
 * squared distance is at least dx2; the test is monotone in dx2 and along the pass). */
static int out_of_reach(const uavmpc_agent_work *work, const site_pass *s, uavmpc_real dx2) {
    return dx2 > s->tol2 && dx2 >= s->left_out &&
           (dx2 > s->keep2 || (s->n == UAVMPC_AGENT_MAX_RECEIVED && dx2 > work->dist[0]));
}

/* The pass over a sorted inbox (uavmpc_agent_sort_inbox): the outgoing agents first, then
 * the others outwards from the agent along x until out_of_reach. */
static void sweep_inbox(uavmpc_agent_work *work, const uavmpc_agent_input *in, int kind,
                        site_pass *s) {
    const uavmpc_agent_message *inbox = in->inbox;
    const int n = in->n;
    int first = 0;
    for (; first < n && (inbox[first].flags & UAVMPC_MSG_LEAVING); ++first)
        scan_message(work, in, kind, s, first);
    int l = first, r = n; /* r: the first message at or past x0 */
    while (l < r) {
        int mid = l + (r - l) / 2;
        if (inbox[mid].site[0] - s->x0 < 0)
            l = mid + 1;
        else
            r = mid;
    }
    for (l = r - 1; l >= first || r < n;) {
        uavmpc_real dl = l >= first ? inbox[l].site[0] - s->x0 : -UAVMPC_HUGE;
        uavmpc_real dr = r < n ? inbox[r].site[0] - s->x0 : UAVMPC_HUGE;
        int left = dl * dl < dr * dr;
        uavmpc_real dx = left ? dl : dr;
        if (out_of_reach(work, s, dx * dx)) break;
        scan_message(work, in, kind, s, left ? l-- : r++);
    }
}

/* The sites of this kind the agent at self received in the polygon P (the members'
 * broadcast sites: their positions projected onto W, as the agent's own), the nearest kept
 * in work by increasing distance; sites beyond three times the last cell's reach are only
 * left out, not kept (one comparison each for the far members of a large swarm). In the
 * same pass (a large swarm's inbox is read from memory once per pass), the outgoing agent
 * to keep clear of (leaving_agent), returned. A sorted inbox is read only near the agent
 * (the sites kept are the same). */
static const uavmpc_agent_message *scan_sites(uavmpc_agent_work *work, const uavmpc_agent_input *in,
                                              const uavmpc_real self[2], int kind,
                                              const polygon_ref *P, uavmpc_agent_output *out,
                                              site_scan *scan) {
    uavmpc_real tol = EDGE_TOL * uavmpc_polygon_diameter(P->v, P->m);
    site_pass s = {
        self[0],          self[1],         tol * tol, UAVMPC_HUGE, UAVMPC_HUGE, site_mask[kind],
        site_flags[kind], work->config.id, 0,         0,           NULL};
    if (work->reach > 0) s.keep2 = 9 * work->reach * work->reach;
    if (in->sorted && kind != SITES_JOINING) {
        sweep_inbox(work, in, kind, &s);
    } else {
        for (int k = 0; k < in->n; ++k) scan_message(work, in, kind, &s, k);
    }
    if (s.coincident) out->flags |= UAVMPC_AGENT_COINCIDENT;
    sort_nearest(work, in, s.n);
    scan->n = s.n, scan->tol = tol, scan->left_out = s.left_out;
    return s.lv;
}

/* The cell (19) of the agent at self in P from the scan s, clipped nearest first until no
 * farther site can cut it; it stays exact, as clip_left_out takes every left-out site that
 * can cut it (one can only when the cell grew by half since). Returns its face count, 0 if
 * it has none this step (flagged). */
static int clip_cell(uavmpc_agent_work *work, const uavmpc_agent_input *in,
                     const uavmpc_real self[2], int kind, const polygon_ref *P, const site_scan *s,
                     uavmpc_agent_output *out) {
    int f = uavmpc_voronoi_cell(self, s->n, work->sites, NULL, work->dist, P->v, P->H, P->theta,
                                P->m, s->tol, out->cell_H, out->cell_theta, out->cell_vertices,
                                out->cell_owner);
    work->reach = 0;
    if (f < 3 || f > MAXF) {
        out->flags |= f < 0 ? UAVMPC_AGENT_BAD_WORKSPACE : UAVMPC_AGENT_TOO_MANY_FACES;
        out->nfaces = f;
        return 0;
    }
    for (int j = 0; j < f; ++j) /* owners: from sites to messages */
        if (out->cell_owner[j] >= 0) out->cell_owner[j] = work->site_msg[out->cell_owner[j]];
    if (sqrt(s->left_out) <= 2 * uavmpc_polygon_reach(out->cell_vertices, f, self))
        f = clip_left_out(work, in, self, kind, s->n, s->tol, out, f);
    out->nfaces = f;
    if (f < 3 || f > MAXF) {
        out->flags |= UAVMPC_AGENT_TOO_MANY_FACES;
        return 0;
    }
    work->reach = uavmpc_polygon_reach(out->cell_vertices, f, self);
    return f;
}

/* The Chebyshev center (21) of the cell in out; if the LP fails, the mean of its vertices. */
static void center_of(uavmpc_agent_output *out) {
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
static const uavmpc_agent_message *next_leaving(const uavmpc_agent_input *in, double time, int id) {
    const uavmpc_agent_message *best = NULL;
    for (int k = 0; k < in->n; ++k) {
        const uavmpc_agent_message *m = received(in, k);
        if (!(m->flags & UAVMPC_MSG_LEAVING)) continue;
        if (m->fault_time < time || (m->fault_time == time && m->id <= id)) continue;
        best = first_failed(best, m);
    }
    return best;
}

/* The "regions" avoidance (regions.h): the agent's cell among the cooperating agents, cut by
 * its working region into its safety region, with its center, its objective (out->target) and
 * the polygon of (23d) (*ws, NULL: W). */
static void safety_region(uavmpc_agent_work *work, const uavmpc_agent_input *in,
                          const uavmpc_real self[2], const site_scan *scan,
                          uavmpc_agent_output *out, const uavmpc_region **ws) {
    polygon_ref W = workspace_of(in);
    int f = clip_cell(work, in, self, SITES_COOPERATING, &W, scan, out);
    *ws = NULL;
    if (f == 0) { /* no sides this sample */
        uavmpc_safety_forget(&work->safety);
        return;
    }
    uavmpc_corridors *c = &work->corridors;
    uavmpc_corridors_init(c, work->config.corridor, work->config.side_margin);
    double time = -UAVMPC_HUGE;
    int id = -1;
    for (const uavmpc_agent_message *m; (m = next_leaving(in, time, id)) != NULL;) {
        uavmpc_real p[2];
        message_position(in, m, p);
        if (uavmpc_corridors_add(c, m->id, p, m->exit_target) == -1) {
            out->flags |= UAVMPC_AGENT_TOO_MANY_OUTGOING;
            break;
        }
        time = m->fault_time, id = m->id;
    }
    uavmpc_real diam = uavmpc_polygon_diameter(in->W_v, in->m_W);
    if (uavmpc_safety_region(c, self, in->W_v, in->W_H, in->W_theta, in->m_W, diam, out->cell_H,
                             out->cell_theta, out->cell_vertices, out->cell_owner, &f,
                             &work->safety) != 0) { /* hold the position in the cell and W */
        out->flags |= UAVMPC_AGENT_NO_REGION;
        center_of(out);
        out->target[0] = self[0], out->target[1] = self[1];
        return;
    }
    out->nfaces = f;
    if (f > MAXF) {
        out->flags |= UAVMPC_AGENT_TOO_MANY_FACES;
        return;
    }
    if (work->safety.blocked) out->flags |= UAVMPC_AGENT_BLOCKED;
    center_of(out);
    uavmpc_safety_target(&work->safety, out->cell_H, out->cell_theta, out->cell_vertices, f,
                         out->center, work->config.lam, self, out->target);
    *ws = uavmpc_safety_workspace(&work->safety, self, CONTAINS_TOL);
}

/* The joining cells (joining.h): the agent's cell among every agent not LEFT, in the box
 * around them and W (box), its shared faces buffered, and its center. */
static void joining_cell(uavmpc_agent_work *work, const uavmpc_agent_input *in,
                         const uavmpc_real self[2], uavmpc_agent_output *out, uavmpc_real box[4]) {
    uavmpc_real lo[2] = {self[0], self[1]}, hi[2] = {self[0], self[1]}, buf[2];
    for (int k = 0; k < in->n + in->m_W; ++k) {
        const uavmpc_real *p = k >= in->n ? in->W_v + 2 * (k - in->n)
                                          : site_of(work, in, received(in, k), SITES_JOINING, buf);
        if (p == NULL) continue;
        for (int a = 0; a < 2; ++a) {
            if (p[a] < lo[a]) lo[a] = p[a];
            if (p[a] > hi[a]) hi[a] = p[a];
        }
    }
    uavmpc_real v[8], H[8], theta[4];
    uavmpc_joining_box(lo, hi, v, H, theta, box);
    polygon_ref B = {v, H, theta, 4};
    site_scan scan;
    scan_sites(work, in, self, SITES_JOINING, &B, out, &scan);
    int f = clip_cell(work, in, self, SITES_JOINING, &B, &scan, out);
    if (f == 0) return;
    uavmpc_joining_buffer(out->cell_theta, out->cell_owner, f,
                          UAVMPC_R(0.5) * work->config.safety_distance);
    center_of(out);
}

/* Section IV-B: the weighted barycenter of the neighbour points of Definition 1 (the
 * contiguous agents but the leaving one, by increasing id, then the cell's vertices on the
 * border of W); a point on the same side of the line H as the agent and farther from it
 * weighs kappa w, the others w (geometry.barycenter_target). */
static void barycenter_target(const uavmpc_agent_work *work, const uavmpc_agent_input *in,
                              const uavmpc_agent_output *out, const uavmpc_real self[2],
                              const uavmpc_agent_message *lv, const uavmpc_real lv_pos[2],
                              uavmpc_real target[2]) {
    uavmpc_real dx = lv->exit_target[0] - lv_pos[0], dy = lv->exit_target[1] - lv_pos[1];
    uavmpc_real len = sqrt(dx * dx + dy * dy), nx = -dy / len, ny = dx / len;
    uavmpc_real tol = ON_LINE_TOL, w = work->config.w, kw = work->config.kappa * w;
    int f = out->nfaces, order[MAXF], n = 0; /* order: messages, by the agents' ids */
    for (int j = 0; j < f; ++j) {
        int k = out->cell_owner[j], c = n;
        if (k < 0 || received(in, k)->id == lv->id) continue;
        while (c > 0 && received(in, order[c - 1])->id > received(in, k)->id)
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
            message_site(in, received(in, order[k]), q);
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

/* ---- phase 2: the QP (23) and its fallback ----------------------------------------------- */

static void fill_polygon(uavmpc_real *H, uavmpc_real *theta, int rows, const uavmpc_real *src_H,
                         const uavmpc_real *src_theta, int k) {
    for (int j = 0; j < rows; ++j) {
        int on = j < k;
        H[2 * j] = on ? src_H[2 * j] : 0;
        H[2 * j + 1] = on ? src_H[2 * j + 1] : 0;
        theta[j] = on ? src_theta[j] : UAVMPC_HUGE; /* disabled rows */
    }
}

/* The objective x_obj (23b) at the target: a hover state at the altitude, with the flight
 * design the tilt that cancels the estimated disturbance (g theta = -ax, g phi = ay) and the
 * rotors at their hover deviation 0 (MpcDesign.objective). */
static void objective(const uavmpc_agent_work *work, const uavmpc_agent_input *in,
                      const uavmpc_real target[2], uavmpc_real *x_obj) {
    memset(x_obj, 0, NX * sizeof(uavmpc_real));
    x_obj[0] = target[0], x_obj[1] = target[1];
    if (in->altitude == in->altitude) x_obj[2] = in->altitude - UAVMPC_Z_BAR;
#if UAVMPC_DISTURBANCE
    const uavmpc_real *d = work->est + UAVMPC_PLANT_NX + NU * UAVMPC_ROTOR_LAG;
    if (work->est_started) {
        x_obj[3] = d[1] / UAVMPC_GRAVITY, x_obj[4] = -d[0] / UAVMPC_GRAVITY;
        x_obj[NX - 2] = d[0], x_obj[NX - 1] = d[1];
    }
#else
    (void)work;
#endif
}

#if UAVMPC_ESTIMATOR
/* The flight design's reference governor (after Bemporad 1998): the objective moves towards
 * the target at UAVMPC_OBJECTIVE_SPEED at most, but for a faulty agent on its way out. */
static void govern(uavmpc_agent_work *work, const uavmpc_real pos[2], uavmpc_real target[2]) {
    const uavmpc_real *start = work->has_objective ? work->objective : pos;
    uavmpc_real sx = target[0] - start[0], sy = target[1] - start[1];
    uavmpc_real n = sqrt(sx * sx + sy * sy), reach = UAVMPC_OBJECTIVE_SPEED * UAVMPC_TS;
    if (work->mode != UAVMPC_MODE_OUTGOING && n > reach) {
        target[0] = start[0] + sx * (reach / n);
        target[1] = start[1] + sy * (reach / n);
    }
    work->objective[0] = target[0], work->objective[1] = target[1], work->has_objective = 1;
}
#endif

/* The parameters of (23) (MpcSolver.fill): model coordinates, effective inputs. */
static void fill_qp(uavmpc_agent_work *work, const polygon_ref *ws, const uavmpc_agent_output *out,
                    const uavmpc_real *x0, const uavmpc_real *x_obj, int terminal) {
    uavmpc_real *p = work->p;
    const uavmpc_real *eta = work->effectiveness;
    for (int j = 0; j < NX; ++j) p[UAVMPC_P_X0 + j] = x0[j], p[UAVMPC_P_X_OBJ + j] = x_obj[j];
    for (int j = 0; j < NU; ++j) {
        uavmpc_real bound = UAVMPC_INPUT_BOUND / eta[j];
        p[UAVMPC_P_U_PREV + j] = eta[j] * work->u_prev[j];
        p[UAVMPC_P_U_OBJ + j] = 0;
        p[UAVMPC_P_U_MIN + j] = eta[j] * -bound;
        p[UAVMPC_P_U_MAX + j] = eta[j] * bound;
    }
    for (int j = 0; j < 6; ++j)
        p[UAVMPC_P_X_MIN + j] = -state_bounds[j], p[UAVMPC_P_X_MAX + j] = state_bounds[j];
    fill_polygon(p + UAVMPC_P_WORKSPACE_H, p + UAVMPC_P_WORKSPACE_THETA, MAXW, ws->H, ws->theta,
                 ws->m);
    fill_polygon(p + UAVMPC_P_CELL_H, p + UAVMPC_P_CELL_THETA, MAXF, out->cell_H, out->cell_theta,
                 terminal ? MAXF : 0);
    p[UAVMPC_P_CELL_CENTER] = terminal ? out->center[0] : 0;
    p[UAVMPC_P_CELL_CENTER + 1] = terminal ? out->center[1] : 0;
    p[UAVMPC_P_LAM] = work->config.lam;
    for (int j = 0; j < NSLACK; ++j) p[UAVMPC_P_SLACK_MAX + j] = UAVMPC_HUGE;
}

static void apply(uavmpc_agent_work *work, int status, uavmpc_agent_output *out) {
    const uavmpc_real *eta = work->effectiveness;
    out->fallback = UAVMPC_FALLBACK_NONE;
    if (status == UAVMPC_QP_OPTIMAL) {
        for (int l = 0; l < UAVMPC_HORIZON; ++l)
            for (int j = 0; j < NU; ++j) work->plan[l][j] = work->z[NU * l + j] / eta[j];
        work->plan_next = 1;
        memcpy(out->u_tilde, work->plan[0], sizeof(out->u_tilde));
        for (int g = 0; g < NSLACK; ++g) out->slacks[g] = work->z[NU * UAVMPC_HORIZON + g];
    } else {
        if (work->plan_next >= 1 && work->plan_next < UAVMPC_HORIZON) {
            out->fallback = UAVMPC_FALLBACK_SHIFTED_PLAN;
            memcpy(out->u_tilde, work->plan[work->plan_next++], sizeof(out->u_tilde));
        } else {
            out->fallback = UAVMPC_FALLBACK_HOVER;
            memset(out->u_tilde, 0, sizeof(out->u_tilde));
        }
        for (int g = 0; g < NSLACK; ++g) out->slacks[g] = (uavmpc_real)NAN;
    }
    memcpy(work->u_prev, out->u_tilde, sizeof(work->u_prev));
    for (int j = 0; j < NU; ++j) { /* hover m g / (4 K eta), Section V-B */
        uavmpc_real hover =
            UAVMPC_MASS * UAVMPC_GRAVITY / (UAVMPC_R(4.0) * UAVMPC_THRUST_K * eta[j]);
        out->u[j] = hover + out->u_tilde[j];
    }
}

int uavmpc_agent_step(uavmpc_agent_work *work, const uavmpc_agent_input *in,
                      uavmpc_agent_output *out) {
    return uavmpc_agent_step_in(work, NULL, in, out);
}

int uavmpc_agent_step_in(uavmpc_agent_work *work, uavmpc_qp_scratch *scratch,
                         const uavmpc_agent_input *in, uavmpc_agent_output *out) {
    const uavmpc_agent_config *c = &work->config;
    uavmpc_real self[2], box[4];
    memset(out, 0, sizeof(*out));
    /* The cell modes (the switch below keeps them) and the outgoing agent inside W with the
     * barycenter rule clip a cell; the kind of its sites is known before the switch, as the
     * cooperating agents (the working regions) are the members while none is leaving. */
    int cell_mode = work->mode == UAVMPC_MODE_DEPLOY || work->mode == UAVMPC_MODE_AVOID;
    int clips = cell_mode || (work->mode == UAVMPC_MODE_OUTGOING && work->inside &&
                              c->avoidance == UAVMPC_AVOID_BARYCENTER);
    int kind =
        cell_mode && c->avoidance == UAVMPC_AVOID_REGIONS ? SITES_COOPERATING : SITES_MEMBERS;
    polygon_ref W = workspace_of(in), ws = {NULL, NULL, NULL, 0}; /* (23d): none */
    site_scan scan;
    closest_point(in, in->x, self);
    const uavmpc_agent_message *lv =
        clips ? scan_sites(work, in, self, kind, &W, out, &scan) : leaving_agent(in);
    if (cell_mode) work->mode = lv != NULL ? UAVMPC_MODE_AVOID : UAVMPC_MODE_DEPLOY;
    out->mode = work->mode;
    int regions = work->mode == UAVMPC_MODE_AVOID && c->avoidance == UAVMPC_AVOID_REGIONS;
    int joining = work->mode == UAVMPC_MODE_INCOMING && c->joining == UAVMPC_JOIN_CELLS;
    if (cell_mode) ws = W;
    if (!regions) uavmpc_safety_forget(&work->safety); /* no paths, no sides kept of them */
    if (regions) {
        const uavmpc_region *r;
        safety_region(work, in, self, &scan, out, &r);
        if (r != NULL) ws.H = r->H, ws.theta = r->theta, ws.m = r->m;
    } else if (clips) {
        if (clip_cell(work, in, self, kind, &W, &scan, out) > 0) center_of(out);
    } else if (joining) {
        joining_cell(work, in, in->x, out, box);
    }
    int terminal = (cell_mode || joining) && out->has_cell;
    uavmpc_real x0[NX], x_obj[NX]; /* the model's state: measured, or estimated */
    memset(x0, 0, sizeof(x0));
    memcpy(x0, in->x, UAVMPC_PLANT_NX * sizeof(uavmpc_real));
    x0[2] -= UAVMPC_Z_BAR;
#if UAVMPC_ESTIMATOR
    uavmpc_estimator_correct(work->est, &work->est_started, x0);
    memcpy(x0, work->est, sizeof(x0));
#endif
    if (work->mode == UAVMPC_MODE_DEPLOY && out->has_cell) {
        out->target[0] = out->center[0], out->target[1] = out->center[1];
    } else if (regions && out->has_cell) { /* the safety region's objective, set above */
    } else if (work->mode == UAVMPC_MODE_AVOID && out->has_cell) {
        uavmpc_real lv_pos[2];
        message_site(in, lv, lv_pos);
        barycenter_target(work, in, out, self, lv, lv_pos, out->target);
    } else if (cell_mode) { /* no cell this step: hold the position */
        out->target[0] = self[0], out->target[1] = self[1];
    } else if (joining && out->has_cell) {
        if (uavmpc_joining_target(out->cell_H, out->cell_theta, out->nfaces, out->center, c->lam,
                                  in->W_v, in->W_H, in->W_theta, in->m_W, box, x0,
                                  out->target) != 0)
            out->flags |= UAVMPC_AGENT_NO_JOINING_TARGET;
    } else if (work->mode == UAVMPC_MODE_INCOMING) {
        closest_point(in, x0, out->target);
    } else {
        out->target[0] = work->exit_target[0], out->target[1] = work->exit_target[1];
    }
#if UAVMPC_ESTIMATOR
    govern(work, x0, out->target);
#endif
    objective(work, in, out->target, x_obj);
    fill_qp(work, &ws, out, x0, x_obj, terminal);
    int status = uavmpc_qp_solve_in(&work->qp, scratch, work->p, work->z, NULL, &out->qp_info);
    out->qp_status = status;
    apply(work, status, out);
#if UAVMPC_ESTIMATOR
    uavmpc_real v[NU];
    for (int j = 0; j < NU; ++j) v[j] = work->effectiveness[j] * out->u_tilde[j];
    uavmpc_estimator_predict(work->est, v);
#endif
    for (int j = 0; j < out->nfaces && j < MAXF && out->has_cell; ++j)
        if (out->cell_owner[j] >= 0) out->cell_owner[j] = received(in, out->cell_owner[j])->id;
    return status;
}

const uavmpc_real *uavmpc_agent_qp_params(const uavmpc_agent_work *work) { return work->p; }
