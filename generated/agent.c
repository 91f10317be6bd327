/* Copied from codegen/csrc/agent.c by uavmpc-codegen: edit it there. */
/* uavmpc: one agent's sampling step; see agent.h. The Python agent (uavmpc.agent.controller,
 * uavmpc.agent.neighbourhood) does the same arithmetic, so that both fly the same
 * trajectories. */
#include "agent.h"

#include <string.h>

#include "agent_cell.h"
#include "uavmpc_estimator.h"
#if UAVMPC_ESTIMATOR
#include "estimator.h"
#endif

#define NU UAVMPC_NU
#define NX UAVMPC_NX
#define NY UAVMPC_PLANT_NX
#define MAXF UAVMPC_MAX_FACES
#define MAXW UAVMPC_MAX_WORKSPACE_EDGES
#define NSLACK (UAVMPC_NZ - NU * UAVMPC_HORIZON)

static const uavmpc_real state_bounds[6] = UAVMPC_STATE_BOUNDS;
static const uavmpc_real input_bounds[NU] = UAVMPC_INPUT_BOUNDS;
/* times within this are equal [s]: sample times are sums of Ts in any float (5.4 - 4.8 >
 * 0.6 in double) */
#define TIME_TOL 1e-6

size_t uavmpc_agent_work_size(void) { return sizeof(uavmpc_agent_work); }

/* The config with the generated defaults in place of its zero fields (agent.h). */
static uavmpc_agent_config with_defaults(const uavmpc_agent_config *config) {
    uavmpc_agent_config c = *config;
    if (c.w == 0) c.w = UAVMPC_DEFAULT_W;
    if (c.kappa == 0) c.kappa = UAVMPC_DEFAULT_KAPPA;
    if (c.exit_radius == 0) c.exit_radius = UAVMPC_DEFAULT_EXIT_RADIUS;
    if (c.corridor == 0) c.corridor = UAVMPC_DEFAULT_CORRIDOR;
    if (c.neighbour_timeout == 0) c.neighbour_timeout = UAVMPC_DEFAULT_NEIGHBOUR_TIMEOUT;
    if (c.prediction_limit == 0) c.prediction_limit = UAVMPC_DEFAULT_PREDICTION_LIMIT;
    if (c.hold_time == 0) c.hold_time = UAVMPC_DEFAULT_HOLD_TIME;
    if (c.gate == 0) c.gate = UAVMPC_DEFAULT_GATE;
    if (c.safety_distance == 0) c.safety_distance = UAVMPC_DEFAULT_SAFETY_DISTANCE;
    return c;
}

/* Whether v is in (0, bound] (false for NaN). */
static int positive(double v, double bound) { return v > 0 && v <= bound; }

static int config_ok(const uavmpc_agent_config *c) {
    const double range = UAVMPC_CHECK_RANGE;
    int mode_ok = c->initial_mode == UAVMPC_MODE_DEPLOY || c->initial_mode == UAVMPC_MODE_INCOMING;
    int rules_ok = (c->avoidance == UAVMPC_AVOID_BARYCENTER ||
                    (c->avoidance == UAVMPC_AVOID_REGIONS && positive(c->corridor, range) &&
                     c->side_margin >= 0 && c->side_margin <= range)) &&
                   (c->joining == UAVMPC_JOIN_DIRECT || c->joining == UAVMPC_JOIN_CELLS) &&
                   positive(c->safety_distance, range);
    return mode_ok && rules_ok && c->id >= 0 && c->id < UAVMPC_MAX_AGENTS && c->lam >= 0 &&
           c->lam < 1 && positive(c->w, 1e6) && c->kappa > 1 && c->kappa <= 1e6 &&
           positive(c->exit_radius, range) && c->max_iter >= 0 && c->time_budget_s < HUGE_VAL &&
           positive(c->neighbour_timeout, 1e6) && positive(c->prediction_limit, 1e6) &&
           positive(c->hold_time, 1e6) && positive(c->gate, 1e12);
}

int uavmpc_agent_init(uavmpc_agent_work *work, const uavmpc_agent_config *config) {
    uavmpc_agent_config c = with_defaults(config);
    if (!config_ok(&c)) return -1;
    memset(work, 0, sizeof(*work));
    work->config = c;
    work->mode = c.initial_mode;
    for (int j = 0; j < 4; ++j) work->effectiveness[j] = 1;
    for (int j = 0; j < NU; ++j) work->input_effectiveness[j] = 1;
    work->plan_next = -1;
    work->x_time = work->x_stamp = -HUGE_VAL;
    work->altitude = (uavmpc_real)NAN;
    uavmpc_neighbours_clear(&work->nb);
    uavmpc_qp_init(&work->qp);
    if (c.max_iter > 0) work->qp.settings.max_iter = c.max_iter;
    work->qp.settings.time_budget_s = c.time_budget_s;
    return 0;
}

/* ---- the sample's own inputs -------------------------------------------------------------- */

static int reject(uavmpc_agent_work *work, int kind) {
    ++work->rejections[kind];
    return UAVMPC_CHECK_BIT(kind);
}

/* How much of each input the vehicle delivers with rotor effectiveness eta
 * (MpcDesign.input_effectiveness): eta itself, or for setpoints 1 on the angles (the
 * vehicle's attitude loop holds them) and the rotors' mean on the thrust. */
static void input_effectiveness(const uavmpc_real eta[4], uavmpc_real e[NU]) {
#if UAVMPC_SETPOINTS
    e[0] = e[1] = 1;
    e[2] = (eta[0] + eta[1] + eta[2] + eta[3]) / 4;
#else
    for (int j = 0; j < NU; ++j) e[j] = eta[j];
#endif
}

/* The perfect diagnosis of a rotor fault: the agent becomes OUTGOING (IV-B). */
static void fail(uavmpc_agent_work *work, const uavmpc_agent_input *in) {
    uavmpc_real e[NU];
    input_effectiveness(in->effectiveness, e);
#if UAVMPC_ESTIMATOR
    if (work->est_started) {
        uavmpc_estimator_input_fault(work->est, work->input_effectiveness, e);
        uavmpc_estimator_attitude_fault(work->est, work->effectiveness, in->effectiveness);
    }
#endif
    memcpy(work->input_effectiveness, e, sizeof(e));
    memcpy(work->effectiveness, in->effectiveness, sizeof(work->effectiveness));
    memcpy(work->exit_target, in->exit_target, sizeof(work->exit_target));
    work->mode = UAVMPC_MODE_OUTGOING;
    work->fault_time = work->t;
    work->plan_next = -1;
}

/* Whether the flight design's estimate rejects the measurement y (model coordinates) as an
 * outlier: a chi-square test of its innovation, while the estimate is recent enough to
 * trust (a measurement accepted within hold_time), and not within hold_time of a diagnosed
 * fault (the model is wrong until the estimate learns it). */
static int outlier(const uavmpc_agent_work *work, const uavmpc_real *y, int recent) {
#if UAVMPC_ESTIMATOR
    int learning = work->mode == UAVMPC_MODE_OUTGOING &&
                   work->t - work->fault_time <= work->config.hold_time + TIME_TOL;
    return recent && work->est_started && !learning &&
           !(uavmpc_estimator_innovation(work->est, y) <= work->config.gate);
#else
    (void)work, (void)y, (void)recent;
    return 0;
#endif
}

/* The own measurement in (its checks, the gate, the estimate's correction) into work->x, the
 * state the agent acts on and broadcasts, stamped work->x_stamp; returns the flags. */
static int measure(uavmpc_agent_work *work, const uavmpc_real *x) {
    int recent = work->t - work->x_time <= work->config.hold_time + TIME_TOL, flags = 0;
    uavmpc_real y[NY];
    int ok = x != NULL && uavmpc_check_state(x);
    if (ok) {
        memcpy(y, x, sizeof(y));
        y[2] -= UAVMPC_Z_BAR;
        if (outlier(work, y, recent)) flags |= reject(work, UAVMPC_CHECK_OUTLIER), ok = 0;
    } else {
        flags |= reject(work, UAVMPC_CHECK_STATE);
    }
    if (ok) {
#if UAVMPC_ESTIMATOR
        if (!recent && work->est_started) { /* none for hold_time: it starts anew from y */
            uavmpc_estimator_restart(work->est, y);
            work->has_objective = 0; /* and so does the governor: no step in the error */
        } else {
            uavmpc_estimator_correct(work->est, &work->est_started, y);
        }
#endif
        memcpy(work->measured, x, sizeof(work->measured));
        memcpy(work->x, x, sizeof(work->x));
        work->x_time = work->x_stamp = work->t;
        return flags;
    }
    if (!recent) { /* hover (step) on the last measurement known */
        memcpy(work->x, work->measured, sizeof(work->x));
        work->x_stamp = work->x_time;
        return flags | UAVMPC_AGENT_NO_MEASUREMENT;
    }
#if UAVMPC_ESTIMATOR /* the estimate predicted through the rejected measurement */
    memcpy(work->x, work->est, sizeof(work->x));
    work->x[2] += UAVMPC_Z_BAR;
    work->x_stamp = work->t;
#else /* the last accepted measurement, held */
    memcpy(work->x, work->measured, sizeof(work->x));
    work->x_stamp = work->x_time;
#endif
    return flags | UAVMPC_AGENT_HELD;
}

/* This sample's own inputs checked into the workspace (agent.h says what replaces a
 * rejected one); the fault command applied. */
static void check_sample(uavmpc_agent_work *work, const uavmpc_agent_input *in) {
    int flags = 0;
    double t = in->t;
    if (!(fabs(t) <= UAVMPC_CHECK_TIME_RANGE) || (work->started && t < work->t)) {
        flags |= reject(work, UAVMPC_CHECK_TIME);
        t = work->started ? work->t + UAVMPC_TS : 0;
    }
    work->t = t, work->started = 1;
    if (uavmpc_check_workspace(in->W_v, in->W_H, in->W_theta, in->m_W)) {
        int m = in->m_W;
        memcpy(work->W_v, in->W_v, 2 * m * sizeof(uavmpc_real));
        memcpy(work->W_H, in->W_H, 2 * m * sizeof(uavmpc_real));
        memcpy(work->W_theta, in->W_theta, m * sizeof(uavmpc_real));
        work->m_W = m, work->has_W = 1;
    } else {
        flags |= reject(work, UAVMPC_CHECK_WORKSPACE);
    }
    if (uavmpc_check_altitude(in->altitude))
        work->altitude = in->altitude;
    else
        flags |= reject(work, UAVMPC_CHECK_ALTITUDE);
    if (!uavmpc_check_fault(in->fault, in->effectiveness, in->exit_target))
        flags |= reject(work, UAVMPC_CHECK_FAULT);
    else if (in->fault)
        fail(work, in);
    flags |= measure(work, in->x);
    work->sample_flags = flags, work->checked = 1;
}

/* ---- phase 1: own modes and the broadcast ----------------------------------------------- */

static int contains(const uavmpc_agent_work *work, const uavmpc_real p[2]) {
    return work->has_W &&
           uavmpc_polygon_contains(work->W_H, work->W_theta, work->m_W, p, UAVMPC_ENTER_TOL);
}

/* The closest point of W to p (Workspace.closest_point); p itself without a W yet. */
static void closest_point(const uavmpc_agent_work *work, const uavmpc_real p[2], uavmpc_real q[2]) {
    if (work->has_W)
        uavmpc_polygon_closest_point(work->W_H, work->W_theta, work->W_v, work->m_W, p, q);
    else
        q[0] = p[0], q[1] = p[1];
}

int uavmpc_agent_broadcast(uavmpc_agent_work *work, const uavmpc_agent_input *in,
                           uavmpc_agent_message *msg) {
    check_sample(work, in);
    const uavmpc_real *x = work->x;
    work->inside = contains(work, x);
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
    msg->stamp = work->x_stamp; /* -inf: no measurement yet, every receiver rejects it */
    msg->position[0] = x[0], msg->position[1] = x[1];
    closest_point(work, x, msg->site);
    msg->velocity[0] = x[6], msg->velocity[1] = x[7];
    msg->exit_target[0] = work->exit_target[0], msg->exit_target[1] = work->exit_target[1];
    msg->fault_time = work->fault_time;
    return work->x_stamp > -HUGE_VAL;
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

/* The effective input deviations that hold the equilibrium under the estimated disturbance
 * d (MpcDesign.objective_input): u_obj = Ud d; 0 without one. */
static void objective_input(const uavmpc_agent_work *work, uavmpc_real u_obj[NU]) {
    memset(u_obj, 0, NU * sizeof(uavmpc_real));
#if UAVMPC_DISTURBANCE
    const uavmpc_real *d = work->est + UAVMPC_DISTURBANCE_START;
    if (work->est_started)
        for (int j = 0; j < NU; ++j)
            for (int k = 0; k < UAVMPC_ND; ++k) u_obj[j] += uavmpc_est_Ud[UAVMPC_ND * j + k] * d[k];
#endif
    (void)work;
}

/* The objective x_obj (23b) at the target: a hover state at the altitude, with a disturbance
 * model the steady state that cancels the estimated disturbance d, x_obj += Xd d: the tilt
 * (g theta = -ax, g phi = ay), the lagging inputs at objective_input, d itself
 * (MpcDesign.objective). */
static void objective(const uavmpc_agent_work *work, const uavmpc_real target[2],
                      uavmpc_real *x_obj) {
    memset(x_obj, 0, NX * sizeof(uavmpc_real));
    x_obj[0] = target[0], x_obj[1] = target[1];
    if (work->altitude == work->altitude) x_obj[2] = work->altitude - UAVMPC_Z_BAR;
#if UAVMPC_DISTURBANCE
    const uavmpc_real *d = work->est + UAVMPC_DISTURBANCE_START;
    if (work->est_started)
        for (int j = 3; j < NX; ++j)
            for (int k = 0; k < UAVMPC_ND; ++k) x_obj[j] += uavmpc_est_Xd[UAVMPC_ND * j + k] * d[k];
#endif
}

#if UAVMPC_ESTIMATOR
/* The flight design's reference governor (after Bemporad 1998): the objective moves towards
 * the target at UAVMPC_OBJECTIVE_SPEED at most, a faulty agent's on its way out at
 * UAVMPC_EXIT_SPEED. */
static void govern(uavmpc_agent_work *work, const uavmpc_real pos[2], uavmpc_real target[2]) {
    const uavmpc_real *start = work->has_objective ? work->objective : pos;
    uavmpc_real sx = target[0] - start[0], sy = target[1] - start[1];
    uavmpc_real speed =
        work->mode == UAVMPC_MODE_OUTGOING ? UAVMPC_EXIT_SPEED : UAVMPC_OBJECTIVE_SPEED;
    uavmpc_real n = sqrt(sx * sx + sy * sy), reach = speed * UAVMPC_TS;
    if (n > reach) {
        target[0] = start[0] + sx * (reach / n);
        target[1] = start[1] + sy * (reach / n);
    }
    work->objective[0] = target[0], work->objective[1] = target[1], work->has_objective = 1;
}
#endif

/* Input j's range [lo, hi] narrowed by the estimated setpoint offsets d: the setpoint
 * design's roll and pitch setpoints also within -+tilt - d, so that the angle the vehicle's
 * loop makes of them stays within the tilt bound (MpcDesign.input_range). */
static void input_range(const uavmpc_agent_work *work, int j, uavmpc_real *lo, uavmpc_real *hi) {
#if UAVMPC_SETPOINTS && UAVMPC_DISTURBANCE
    if (j < 2 && work->est_started) {
        uavmpc_real d = work->est[UAVMPC_DISTURBANCE_START + 3 + j];
        *lo = fmax(*lo, -state_bounds[j] - d), *hi = fmin(*hi, state_bounds[j] - d);
    }
#else
    (void)work, (void)j, (void)lo, (void)hi;
#endif
}

/* The parameters of (23) (MpcSolver.fill): model coordinates, effective inputs. */
static void fill_qp(uavmpc_agent_work *work, const uavmpc_polygon_ref *ws,
                    const uavmpc_agent_output *out, const uavmpc_real *x0, const uavmpc_real *x_obj,
                    int terminal) {
    uavmpc_real *p = work->p, u_obj[NU];
    const uavmpc_real *eta = work->input_effectiveness;
    for (int j = 0; j < NX; ++j) p[UAVMPC_P_X0 + j] = x0[j], p[UAVMPC_P_X_OBJ + j] = x_obj[j];
    objective_input(work, u_obj);
    for (int j = 0; j < NU; ++j) {
        uavmpc_real lo = -input_bounds[j], hi = input_bounds[j];
        input_range(work, j, &lo, &hi);
        p[UAVMPC_P_U_PREV + j] = eta[j] * work->u_prev[j];
        p[UAVMPC_P_U_OBJ + j] = u_obj[j];
        p[UAVMPC_P_U_MIN + j] = eta[j] * (lo / eta[j]);
        p[UAVMPC_P_U_MAX + j] = eta[j] * (hi / eta[j]);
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

/* Input j's value at hover with input effectiveness e (MpcDesign.hover_input): m g / (4 K
 * e_j) per rotor (Section V-B); level setpoints and the thrust m g / e_thrust. */
static uavmpc_real hover_input(const uavmpc_real *e, int j) {
#if UAVMPC_SETPOINTS
    return j == 2 ? UAVMPC_MASS * UAVMPC_GRAVITY / e[j] : 0;
#else
    return UAVMPC_MASS * UAVMPC_GRAVITY / (UAVMPC_R(4.0) * UAVMPC_THRUST_K * e[j]);
#endif
}

/* The setpoint record (agent.h): the inputs, the heading held (0) and the yaw rate that turns
 * the yaw back to it with the yaw loop's time constant; NaN in the rotor-level designs. */
static void command(const uavmpc_agent_work *work, uavmpc_agent_output *out) {
    uavmpc_setpoint *sp = &out->setpoint;
#if UAVMPC_SETPOINTS
    sp->roll = out->u[0], sp->pitch = out->u[1], sp->thrust = out->u[2], sp->yaw = 0;
    sp->yaw_rate = -(work->x[5] - sp->yaw) / UAVMPC_YAW_TIME_CONSTANT;
#else
    (void)work;
    sp->roll = sp->pitch = sp->yaw = sp->yaw_rate = sp->thrust = (uavmpc_real)NAN;
#endif
}

/* Whether the sample's QP is not solved: no measurement for hold_time (hover), or, in a
 * design without an estimate, one held (the agent goes on with the plan it made from the
 * last accepted one rather than plan anew from a stale state). */
static int skips(int flags) {
    return (flags & UAVMPC_AGENT_NO_MEASUREMENT) ||
           (!UAVMPC_ESTIMATOR && (flags & UAVMPC_AGENT_HELD));
}

/* The QP's answer applied (status OPTIMAL), else the rest of the last plan, else hover
 * (without a measurement: hover at once, the plan dropped). */
static void apply(uavmpc_agent_work *work, int status, uavmpc_agent_output *out) {
    const uavmpc_real *eta = work->input_effectiveness;
    out->fallback = UAVMPC_FALLBACK_NONE;
    if (status == UAVMPC_QP_OPTIMAL) {
        for (int l = 0; l < UAVMPC_HORIZON; ++l)
            for (int j = 0; j < NU; ++j) work->plan[l][j] = work->z[NU * l + j] / eta[j];
        work->plan_next = 1;
        memcpy(out->u_tilde, work->plan[0], sizeof(out->u_tilde));
        for (int g = 0; g < NSLACK; ++g) out->slacks[g] = work->z[NU * UAVMPC_HORIZON + g];
    } else {
        if (!(out->flags & UAVMPC_AGENT_NO_MEASUREMENT) && work->plan_next >= 1 &&
            work->plan_next < UAVMPC_HORIZON) {
            out->fallback = UAVMPC_FALLBACK_SHIFTED_PLAN;
            memcpy(out->u_tilde, work->plan[work->plan_next++], sizeof(out->u_tilde));
        } else {
            out->fallback = UAVMPC_FALLBACK_HOVER;
            memset(out->u_tilde, 0, sizeof(out->u_tilde));
            work->plan_next = -1;
        }
        for (int g = 0; g < NSLACK; ++g) out->slacks[g] = (uavmpc_real)NAN;
    }
    memcpy(work->u_prev, out->u_tilde, sizeof(work->u_prev));
    for (int j = 0; j < NU; ++j) out->u[j] = hover_input(eta, j) + out->u_tilde[j];
    command(work, out);
}

/* The messages that arrived merged into the table, the silent senders dropped. */
static void hear(uavmpc_agent_work *work, const uavmpc_agent_input *in, uavmpc_agent_output *out) {
    const uavmpc_agent_config *c = &work->config;
    int n = in->inbox != NULL && in->n > 0 ? in->n : 0;
    out->flags |= uavmpc_neighbours_merge(&work->nb, c->id, work->t, c->neighbour_timeout,
                                          in->inbox, n, work->rejections);
    if (uavmpc_neighbours_expire(&work->nb, work->t, c->neighbour_timeout) > 0)
        out->flags |= UAVMPC_AGENT_NEIGHBOUR_LOST;
    uavmpc_neighbours_sort(&work->nb);
    out->neighbours = work->nb.n;
}

/* The cell, its center and the target of this sample's mode (out), and the polygon of (23d)
 * (*ws; m = 0: none); returns whether the QP takes the terminal set (23f). */
static int plan_target(uavmpc_agent_work *work, const uavmpc_real *x0, uavmpc_agent_output *out,
                       uavmpc_polygon_ref *ws) {
    const uavmpc_agent_config *c = &work->config;
    uavmpc_real self[2], box[4];
    /* The cell modes (the switch below keeps them) and the outgoing agent inside W with the
     * barycenter rule clip a cell; the kind of its sites is known before the switch, as the
     * cooperating agents (the working regions) are the members while none is leaving. */
    int cell_mode = work->mode == UAVMPC_MODE_DEPLOY || work->mode == UAVMPC_MODE_AVOID;
    int clips = work->has_W && (cell_mode || (work->mode == UAVMPC_MODE_OUTGOING && work->inside &&
                                              c->avoidance == UAVMPC_AVOID_BARYCENTER));
    int kind = cell_mode && c->avoidance == UAVMPC_AVOID_REGIONS ? UAVMPC_SITES_COOPERATING
                                                                 : UAVMPC_SITES_MEMBERS;
    uavmpc_polygon_ref W = uavmpc_agent_workspace(work);
    uavmpc_site_scan scan;
    closest_point(work, work->x, self);
    const uavmpc_agent_message *lv = clips
                                         ? uavmpc_agent_scan_sites(work, self, kind, &W, out, &scan)
                                         : uavmpc_agent_leaving(work);
    if (cell_mode) work->mode = lv != NULL ? UAVMPC_MODE_AVOID : UAVMPC_MODE_DEPLOY;
    out->mode = work->mode;
    int regions = clips && work->mode == UAVMPC_MODE_AVOID && c->avoidance == UAVMPC_AVOID_REGIONS;
    int joining =
        work->has_W && work->mode == UAVMPC_MODE_INCOMING && c->joining == UAVMPC_JOIN_CELLS;
    ws->m = 0;
    if (cell_mode && work->has_W) *ws = W;
    if (!regions) uavmpc_safety_forget(&work->safety); /* no paths, no sides kept of them */
    if (regions) {
        const uavmpc_region *r;
        uavmpc_agent_safety_region(work, self, &scan, out, &r);
        if (r != NULL) ws->H = r->H, ws->theta = r->theta, ws->m = r->m;
    } else if (clips) {
        if (uavmpc_agent_clip_cell(work, self, kind, &W, &scan, out) > 0)
            uavmpc_agent_center_of(out);
    } else if (joining) {
        uavmpc_agent_joining_cell(work, work->x, out, box);
    }
    int alone = work->nb.heard && work->nb.n == 0;
    if (!alone) work->holding = 0;
    if (cell_mode && (alone || !out->has_cell)) { /* hold the position: no one, or no cell */
        if (alone) out->flags |= UAVMPC_AGENT_ALONE;
        if (!alone || !work->holding) work->hold[0] = self[0], work->hold[1] = self[1];
        work->holding = alone;
        out->target[0] = work->hold[0], out->target[1] = work->hold[1];
    } else if (work->mode == UAVMPC_MODE_DEPLOY) {
        out->target[0] = out->center[0], out->target[1] = out->center[1];
    } else if (regions) { /* the safety region's objective, set above */
    } else if (work->mode == UAVMPC_MODE_AVOID) {
        uavmpc_real lv_pos[2];
        uavmpc_agent_message_site(work, lv, lv_pos);
        uavmpc_agent_barycenter(work, out, self, lv, lv_pos, out->target);
    } else if (joining && out->has_cell) {
        if (uavmpc_joining_target(out->cell_H, out->cell_theta, out->nfaces, out->center, c->lam,
                                  work->W_v, work->W_H, work->W_theta, work->m_W, box, x0,
                                  out->target) != 0)
            out->flags |= UAVMPC_AGENT_NO_JOINING_TARGET;
    } else if (work->mode == UAVMPC_MODE_INCOMING) {
        closest_point(work, x0, out->target);
    } else {
        out->target[0] = work->exit_target[0], out->target[1] = work->exit_target[1];
    }
    return (cell_mode || joining) && out->has_cell && !work->holding;
}

int uavmpc_agent_step(uavmpc_agent_work *work, const uavmpc_agent_input *in,
                      uavmpc_agent_output *out) {
    return uavmpc_agent_step_in(work, NULL, in, out);
}

int uavmpc_agent_step_in(uavmpc_agent_work *work, uavmpc_qp_scratch *scratch,
                         const uavmpc_agent_input *in, uavmpc_agent_output *out) {
    memset(out, 0, sizeof(*out));
    if (!work->checked) check_sample(work, in);
    work->checked = 0;
    out->flags = work->sample_flags;
    hear(work, in, out);
    uavmpc_real x0[NX], x_obj[NX]; /* the model's state: measured, or estimated */
    memset(x0, 0, sizeof(x0));
    memcpy(x0, work->x, NY * sizeof(uavmpc_real));
    x0[2] -= UAVMPC_Z_BAR;
#if UAVMPC_ESTIMATOR
    if (work->est_started) memcpy(x0, work->est, sizeof(x0));
#endif
    uavmpc_polygon_ref ws = {NULL, NULL, NULL, 0};
    int terminal = plan_target(work, x0, out, &ws);
#if UAVMPC_ESTIMATOR
    govern(work, x0, out->target);
#endif
    objective(work, out->target, x_obj);
    fill_qp(work, &ws, out, x0, x_obj, terminal);
    int status = UAVMPC_AGENT_QP_SKIPPED;
    if (!skips(out->flags))
        status = uavmpc_qp_solve_in(&work->qp, scratch, work->p, work->z, NULL, &out->qp_info);
    out->qp_status = status;
    apply(work, status, out);
#if UAVMPC_ESTIMATOR
    uavmpc_real v[NU];
    for (int j = 0; j < NU; ++j) v[j] = work->input_effectiveness[j] * out->u_tilde[j];
    if (work->est_started) uavmpc_estimator_predict(work->est, v);
#endif
    for (int j = 0; j < out->nfaces && j < MAXF && out->has_cell; ++j)
        if (out->cell_owner[j] >= 0)
            out->cell_owner[j] = uavmpc_neighbour(&work->nb, out->cell_owner[j])->id;
    memcpy(out->rejections, work->rejections, sizeof(out->rejections));
    return status;
}

const uavmpc_real *uavmpc_agent_qp_params(const uavmpc_agent_work *work) { return work->p; }
