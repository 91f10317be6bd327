/* Copied from codegen/csrc/chebyshev_lp.c by uavmpc-codegen: edit it there. */
/* uavmpc: exact Chebyshev center of a 2-D polygon, eq. (21) of Chevet et al. (ICUAS 2018).
 *
 * Method
 * ------
 * Rows are normalised (u_j = h_j / |h_j|, t_j = theta_j / |h_j|), so the LP reads
 *     max r  s.t.  u_j' c + r <= t_j,
 * with r left free: it is then always feasible, and the polygon is empty iff r* < 0.
 * Its dual, min sum_j y_j t_j  s.t.  sum_j y_j u_j = 0, sum_j y_j = 1, y >= 0, asks for the
 * lowest point above the origin of the convex hull of the lifted normals (u_j, t_j).
 * A basis is a triangle of three normals holding the origin: its primal point (c, r) is
 * the plane r + c'u through the three lifted points, and its dual weights y are the
 * barycentric coordinates of the origin in the triangle. The dual simplex enters the
 * most violated row (the rows are unit, so this is the farthest face) and keeps the
 * origin in the triangle by a ratio test on barycentric coordinates (Harris' two-pass
 * rule: the largest pivot among near-ties). Each pivot lowers r or, when the origin is on
 * an edge, turns the plane monotonically about that edge, so the method ends on an exact
 * vertex like any simplex, typically after 0 to 8 pivots for m <= 16. Each pivot costs
 * O(m); the 3x3 inverse is rebuilt in closed form, so rounding does not accumulate.
 *
 * Phase 1 (O(m), no LP): with a = u_0, the normals farthest counter-clockwise (L) and
 * clockwise (R) from a are found through their dot product with a. If the triangle
 * {a, L, R} misses the origin the normals lie in an open half-plane, so the polygon is
 * nonempty and unbounded (status 2, nothing to solve). A normal antiparallel to a gives
 * the basis {a, anti, the normal farthest from their line}; without such a normal every
 * normal lies on one line (a strip or a half-plane), which is decided directly.
 *
 * The simplex runs with the origin moved to the first basis point, so the tolerances
 * scale with the polygon rather than with its distance to the origin.
 *
 * Non-unique centers: when the optimal set is a segment, every optimal dual basis has a
 * zero weight and its other two normals are antiparallel (two parallel faces 2 r* apart).
 * The segment is {c + s d}, d along these faces; its ends come from the other rows with
 * r = r* fixed, and its midpoint is returned. An infinite end means the polygon is
 * unbounded (a strip or a half-strip): status 2. The result depends only on the optimal
 * set, not on the pivot path. If the optimal point is unique the same computation gives a
 * zero-length segment, so it is applied whenever the basis has an antiparallel pair.
 *
 * Tolerances (rows are unit, dual weights sum to 1)
 * -------------------------------------------------
 * TOL_FEAS    a row is violated if its slack < -(TOL_FEAS (|c| + |r|) + noise), with c in
 *             the shifted frame and noise = 32 eps |shift| the rounding of the shift;
 *             r* below minus that is infeasible, r* between it and 0 gives radius 0.
 * TOL_ANG     |sin| below which phase 1 treats two normals as (anti)parallel; a polygon
 *             whose normals all lie within it of one line is a strip: unbounded or empty.
 * TOL_PAR     |sin| below which two faces count as parallel: an antiparallel pair within
 *             it gives the midpoint rule (for faces less than 1e-9 rad from parallel,
 *             whose exact center is unique but ill-posed), and rows within it of the
 *             segment do not bound it, so they may be violated by TOL_PAR x its length.
 * TOL_WEIGHT  ratio-test slack on the dual weights, and the smallest admissible pivot.
 * MAX_PIVOTS  guard against cycling by rounding (not reached in the tests); reaching it
 *             returns UAVMPC_LP_INVALID.
 * Do not compile with -ffast-math: NaN and inf handling relies on IEEE semantics.
 */
#include "chebyshev_lp.h"

#if UAVMPC_MAX_FACES < 1
#error "UAVMPC_MAX_FACES must be at least 1"
#endif

/* float: about 1e4 x the machine epsilon, as in double */
#define TOL_FEAS UAVMPC_TOL(1e-12, 1e-5)
#define TOL_ANG UAVMPC_TOL(1e-12, 1e-5)
#define TOL_PAR UAVMPC_TOL(1e-9, 1e-4)
#define TOL_WEIGHT UAVMPC_TOL(1e-12, 1e-5)
#define MAX_PIVOTS (4 * UAVMPC_MAX_FACES + 16)
#define NOT_DONE (-1) /* internal: no status decided yet */

typedef struct {
    int m;
    uavmpc_real u[UAVMPC_MAX_FACES][2]; /* unit normals */
    uavmpc_real t[UAVMPC_MAX_FACES];    /* offsets, in the shifted frame once solving */
    uavmpc_real shift[2];               /* origin of the shifted frame */
    uavmpc_real noise;                  /* rounding of the shifted offsets */
} faces;

typedef struct {
    int row[3];
    uavmpc_real g[3][3]; /* barycentric coordinate i of v: g[i][0] v0 + g[i][1] v1 + g[i][2] */
    uavmpc_real c[2], r; /* primal point of the basis */
} basis;

static uavmpc_real cross(const uavmpc_real *a, const uavmpc_real *b) {
    return a[0] * b[1] - a[1] * b[0];
}

static uavmpc_real dot(const uavmpc_real *a, const uavmpc_real *b) {
    return a[0] * b[0] + a[1] * b[1];
}

static uavmpc_real slack(const faces *F, const basis *B, int j) {
    return F->t[j] - B->r - dot(F->u[j], B->c);
}

static uavmpc_real tolerance(const faces *F, const basis *B) {
    return TOL_FEAS * (fabs(B->c[0]) + fabs(B->c[1]) + fabs(B->r)) + F->noise;
}

/* Validates and normalises the rows; returns NOT_DONE or a final status. A NaN anywhere
 * makes the input invalid, even after a row that already makes the polygon empty. */
static int load_faces(const uavmpc_real *H, const uavmpc_real *theta, int m, faces *F) {
    int j, status = NOT_DONE;
    F->m = 0;
    for (j = 0; j < m; ++j) {
        uavmpc_real h0 = H[2 * j], h1 = H[2 * j + 1], th = theta[j], s, k, t;
        if (!isfinite(h0) || !isfinite(h1) || isnan(th) || (isinf(th) && th < 0))
            return UAVMPC_LP_INVALID;
        if (isinf(th) || status != NOT_DONE) continue;
        s = fmax(fabs(h0), fabs(h1));
        if (!(s > 0)) {
            if (th < 0) status = UAVMPC_LP_INFEASIBLE;
            continue;
        }
        h0 /= s; /* scaled first, so that |h| neither under- nor overflows */
        h1 /= s;
        k = 1 / sqrt(h0 * h0 + h1 * h1);
        t = th / s * k;
        if (isinf(t)) { /* overflow: +inf is a redundant row, -inf an empty polygon */
            if (t < 0) status = UAVMPC_LP_INFEASIBLE;
        } else {
            F->u[F->m][0] = h0 * k;
            F->u[F->m][1] = h1 * k;
            F->t[F->m] = t;
            ++F->m;
        }
    }
    return status;
}

/* All normals lie within TOL_ANG of the line of u_0: a strip, a half-plane or nothing. */
static int strip_status(const faces *F) {
    uavmpc_real tp = UAVMPC_HUGE, tn = UAVMPC_HUGE;
    int j;
    for (j = 0; j < F->m; ++j) {
        if (dot(F->u[0], F->u[j]) > 0)
            tp = fmin(tp, F->t[j]);
        else
            tn = fmin(tn, F->t[j]);
    }
    return tp + tn < -TOL_FEAS * (fabs(tp) + fabs(tn)) ? UAVMPC_LP_INFEASIBLE : UAVMPC_LP_UNBOUNDED;
}

/* Phase 1: a triangle of normals holding the origin (see the top comment). */
static int initial_basis(const faces *F, int row[3]) {
    const uavmpc_real *a = F->u[0];
    uavmpc_real dot_l = 2, dot_r = 2, far_cross = TOL_ANG;
    int j, left = -1, right = -1, anti = -1, far = -1;
    for (j = 1; j < F->m; ++j) {
        uavmpc_real cr = cross(a, F->u[j]), dt = dot(a, F->u[j]);
        if (fabs(cr) > far_cross) {
            far_cross = fabs(cr);
            far = j;
        }
        if (fabs(cr) <= TOL_ANG) {
            if (dt < 0) anti = j;
        } else if (cr > 0) {
            if (dt < dot_l) dot_l = dt, left = j;
        } else if (dt < dot_r) {
            dot_r = dt, right = j;
        }
    }
    row[0] = 0;
    if (anti >= 0) {
        if (far < 0) return strip_status(F);
        row[1] = anti, row[2] = far;
        return NOT_DONE;
    }
    if (left < 0 || right < 0 || cross(F->u[left], F->u[right]) < -TOL_ANG)
        return UAVMPC_LP_UNBOUNDED;
    row[1] = left, row[2] = right;
    return NOT_DONE;
}

/* Barycentric coordinate functions of the basis triangle, and its primal point. */
static void factor(const faces *F, basis *B) {
    const uavmpc_real *p[3] = {F->u[B->row[0]], F->u[B->row[1]], F->u[B->row[2]]};
    uavmpc_real cr[3], inv;
    int i;
    for (i = 0; i < 3; ++i) cr[i] = cross(p[(i + 1) % 3], p[(i + 2) % 3]);
    inv = 1 / (cr[0] + cr[1] + cr[2]); /* twice the signed area of the triangle */
    B->c[0] = B->c[1] = B->r = 0.0;
    for (i = 0; i < 3; ++i) {
        const uavmpc_real *a = p[(i + 1) % 3], *b = p[(i + 2) % 3], t = F->t[B->row[i]];
        B->g[i][0] = (a[1] - b[1]) * inv;
        B->g[i][1] = (b[0] - a[0]) * inv;
        B->g[i][2] = cr[i] * inv;
        B->c[0] += t * B->g[i][0];
        B->c[1] += t * B->g[i][1];
        B->r += t * B->g[i][2];
    }
}

/* Moves the origin to the basis point, so that tolerances follow the polygon's size. */
static void shift_frame(faces *F, basis *B) {
    int j;
    for (j = 0; j < F->m; ++j) F->t[j] -= dot(F->u[j], B->c);
    F->shift[0] = B->c[0];
    F->shift[1] = B->c[1];
    F->noise = 32 * UAVMPC_EPS * (fabs(B->c[0]) + fabs(B->c[1]));
    B->c[0] = B->c[1] = 0.0;
}

static int most_violated(const faces *F, const basis *B) {
    uavmpc_real worst = -tolerance(F, B);
    int j, k = -1;
    for (j = 0; j < F->m; ++j) {
        uavmpc_real s;
        if (j == B->row[0] || j == B->row[1] || j == B->row[2]) continue;
        s = slack(F, B, j);
        if (s < worst) worst = s, k = j;
    }
    return k;
}

/* Ratio test for entering normal v: the basis row whose weight first reaches zero. */
static int leaving(const basis *B, const uavmpc_real *v) {
    uavmpc_real z[3], y[3], step = UAVMPC_HUGE;
    int i, out = -1;
    for (i = 0; i < 3; ++i) {
        z[i] = B->g[i][0] * v[0] + B->g[i][1] * v[1] + B->g[i][2];
        y[i] = fmax(B->g[i][2], (uavmpc_real)0);
        if (z[i] > TOL_WEIGHT) step = fmin(step, (y[i] + TOL_WEIGHT) / z[i]);
    }
    for (i = 0; i < 3; ++i)
        if (z[i] > TOL_WEIGHT && y[i] <= step * z[i] && (out < 0 || z[i] > z[out])) out = i;
    return out; /* the z sum to 1, so some z > 1/3 */
}

static int simplex(faces *F, basis *B, int *pivots) {
    int k;
    factor(F, B);
    shift_frame(F, B);
    while ((k = most_violated(F, B)) >= 0) {
        if (*pivots >= MAX_PIVOTS) return UAVMPC_LP_INVALID;
        B->row[leaving(B, F->u[k])] = k;
        ++*pivots;
        factor(F, B);
    }
    return NOT_DONE;
}

/* Moves c to the midpoint of the segment of centers; returns 0 if that is unbounded. */
static int centre_segment(const faces *F, basis *B) {
    const uavmpc_real *a, *b;
    uavmpc_real d[2], nd, lo = -UAVMPC_HUGE, hi = UAVMPC_HUGE;
    int i = 0, j;
    for (j = 1; j < 3; ++j)
        if (B->g[j][2] < B->g[i][2]) i = j;
    a = F->u[B->row[(i + 1) % 3]];
    b = F->u[B->row[(i + 2) % 3]];
    if (dot(a, b) >= 0 || fabs(cross(a, b)) > TOL_PAR) return 1; /* unique center */
    d[0] = b[1] - a[1];
    d[1] = a[0] - b[0];
    nd = 1 / sqrt(dot(d, d));
    d[0] *= nd;
    d[1] *= nd;
    for (j = 0; j < F->m; ++j) {
        uavmpc_real gd = dot(F->u[j], d), s;
        if (fabs(gd) <= TOL_PAR) continue;
        s = fmax(slack(F, B, j), (uavmpc_real)0) / gd;
        if (gd > 0)
            hi = fmin(hi, s);
        else
            lo = fmax(lo, s);
    }
    if (isinf(lo) || isinf(hi)) return 0;
    B->c[0] += UAVMPC_R(0.5) * (lo + hi) * d[0];
    B->c[1] += UAVMPC_R(0.5) * (lo + hi) * d[1];
    return 1;
}

static int finish(const faces *F, basis *B, uavmpc_real center[2], uavmpc_real *radius) {
    if (B->r < -tolerance(F, B)) return UAVMPC_LP_INFEASIBLE;
    B->r = fmax(B->r, (uavmpc_real)0);
    if (!centre_segment(F, B)) return UAVMPC_LP_UNBOUNDED;
    center[0] = F->shift[0] + B->c[0];
    center[1] = F->shift[1] + B->c[1];
    *radius = B->r;
    return UAVMPC_LP_OPTIMAL;
}

int uavmpc_chebyshev_center(const uavmpc_real *H, const uavmpc_real *theta, int m,
                            uavmpc_real center[2], uavmpc_real *radius, int *iterations) {
    faces F;
    basis B;
    int pivots = 0, status = UAVMPC_LP_INVALID;
    center[0] = center[1] = *radius = NAN;
    if (m >= 0 && m <= UAVMPC_MAX_FACES) status = load_faces(H, theta, m, &F);
    if (status == NOT_DONE) status = F.m == 0 ? UAVMPC_LP_UNBOUNDED : initial_basis(&F, B.row);
    if (status == NOT_DONE) status = simplex(&F, &B, &pivots);
    if (status == NOT_DONE) status = finish(&F, &B, center, radius);
    if (iterations) *iterations = pivots;
    return status;
}
