/* Generic FMI runtime, see fmu_core.h. */
#include "fmu_core.h"

#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>


/* ------------------------------------------------------------------------------------- */
/* logging and errors */

static const char *status_name(Status s) {
    switch (s) {
    case ST_OK: return "OK";
    case ST_WARNING: return "Warning";
    case ST_DISCARD: return "Discard";
    case ST_ERROR: return "Error";
    default: return "Fatal";
    }
}

static void vlog(Instance *inst, Status status, const char *category, const char *fmt, va_list ap) {
    char message[1024];
    if (!inst || !inst->sink) return;
    if (status == ST_OK && !inst->logging_on) return;
    vsnprintf(message, sizeof message, fmt, ap);
    inst->sink(inst, status, category ? category : status_name(status), message);
}

void core_log(Instance *inst, Status status, const char *category, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(inst, status, category, fmt, ap);
    va_end(ap);
}

Status core_fail(Instance *inst, Status status, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(inst, status, status >= ST_ERROR ? "logStatusError" : "logStatusWarning", fmt, ap);
    va_end(ap);
    if (status == ST_FATAL) inst->mode = M_FATAL;
    else if (status == ST_ERROR) inst->mode = M_ERROR;
    return status;
}

static const char *mode_name(Mode mode) {
    switch (mode) {
    case M_INSTANTIATED: return "Instantiated";
    case M_INIT: return "Initialization Mode";
    case M_EVENT: return "Event Mode";
    case M_CONTINUOUS: return "Continuous-Time Mode";
    case M_STEP: return "Step Mode";
    case M_TERMINATED: return "Terminated";
    case M_ERROR: return "Error (reset or free the instance)";
    default: return "Fatal (only free the instance)";
    }
}

int core_refuse(Instance *inst, const char *function, int allowed) {
    if (inst->mode & allowed) return 0;
    if (inst->mode == M_FATAL) {
        core_log(inst, ST_FATAL, "logStatusFatal", "%s: not allowed, the instance had a fatal error", function);
        return 1;
    }
    core_fail(inst, ST_ERROR, "%s: not allowed in %s", function, mode_name(inst->mode));
    return 1;
}

int core_null(Instance *inst, const char *function, const void *pointer, const char *what) {
    if (pointer) return 0;
    core_fail(inst, ST_ERROR, "%s: argument %s is NULL", function, what);
    return 1;
}

/* ------------------------------------------------------------------------------------- */
/* CasADi calls */

int core_call(Instance *inst, const CasadiFunction *f, const double *const *in, int n_in, double *const *out,
              int n_out) {
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    int i;
    f->work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    for (i = 0; i < sz_arg; i++) inst->arg[i] = i < n_in ? in[i] : NULL;
    for (i = 0; i < sz_res; i++) inst->res[i] = i < n_out ? out[i] : NULL;
    return f->eval(inst->arg, inst->res, inst->iw, inst->w, 0);
}

/* fz at te (fmu_model.h): the work of (p, r, d), done once until they change */
static void frozen_at(Instance *inst, double te) {
    const double *in[4] = {&te, inst->p, inst->r, inst->d};
    double *out[2] = {inst->fz, &inst->fz_rate};
    core_call(inst, &inst->m->frozen, in, 4, out, 2);
    inst->fz_saved[0] = te;
    inst->fz_saved[1] = 1.0;
}

/* Before an evaluation at t: fz valid, and the shared exponentials exp(alpha*(t - te)) within
 * exp(+-FOLD_HORIZON) (the rate is max |alpha| / FOLD_HORIZON, fmu_build/frozen.py). */
static void ensure_frozen(Instance *inst, double t) {
    if (inst->fz_saved[1] != 0.0 && !(fabs(t - inst->fz_saved[0]) * inst->fz_rate > 1.0)) return;
    frozen_at(inst, t);
}

void core_frozen_changed(Instance *inst) {
    inst->fz_saved[0] = inst->fz_saved[1] = 0.0;
}

void core_frozen_restored(Instance *inst) {
    if (inst->fz_saved[1] != 0.0) frozen_at(inst, inst->fz_saved[0]);
}

void core_eval_ode(Instance *inst, double t, const double *x, double *dx) {
    const double *in[7] = {&t, x, inst->u, inst->p, inst->r, inst->d, inst->fz};
    double *out[1] = {dx};
    ensure_frozen(inst, t);
    core_call(inst, &inst->m->ode, in, 7, out, 1);
}

static void ensure_derived(Instance *inst) {
    const double *in[7];
    double *out[1];
    if (inst->derived_valid) return;
    core_eval_ode(inst, inst->time, inst->x, inst->dx);
    in[0] = &inst->time; in[1] = inst->x; in[2] = inst->u; in[3] = inst->p; in[4] = inst->r; in[5] = inst->d;
    in[6] = inst->fz;
    out[0] = inst->z;
    core_call(inst, &inst->m->alg, in, 7, out, 1);
    inst->derived_valid = 1;
}

/* A time event counts as reached a few ulps early: importers that sum their output steps
 * (fmusim-rs: 375 * 0.0008 = 0.3) stop at the rounded neighbour of an event time
 * (12 * 0.025 = 0.30000000000000004), enter Event Mode there and refuse a next event time that
 * is not past it by more than rounding. The next event announced is then the one after. */
static double time_rounding(double t) { return 8.0 * DBL_EPSILON * (1.0 + fabs(t)); }

void core_update_relations(Instance *inst) {
    int j;
    for (j = 0; j < inst->m->nr; j++) {
        double r = inst->time >= inst->tau[j] - time_rounding(inst->tau[j]) ? 1.0 : 0.0;
        if (r != inst->r[j]) core_frozen_changed(inst);
        inst->r[j] = r;
    }
    inst->derived_valid = 0;
    inst->k1_valid = 0;
}

#define MAX_EVENT_ITERATIONS 100 /* a when-equation that keeps firing at one instant is a model error */

/* One event iteration after another until the discrete variables and the memory settle
 * (Modelica's event iteration: pre() values follow, edges fire once). */
int core_discrete_update(Instance *inst, int initial) {
    const ModelInfo *m = inst->m;
    const double flag = initial ? 1.0 : 0.0;
    const double *in[8] = {&inst->time, inst->x, inst->u, inst->p, inst->r, inst->d, inst->mem, &flag};
    double *out[2] = {inst->d_trial, inst->m_trial};
    const size_t nd = sizeof(double) * (size_t)m->nd, nm = sizeof(double) * (size_t)m->nm;
    int k, changed = 0;
    if (m->nd == 0) return 0;
    for (k = 0; k < MAX_EVENT_ITERATIONS; k++) {
        int d_changed, m_changed;
        core_call(inst, &m->discrete, in, 8, out, 2);
        d_changed = memcmp(inst->d_trial, inst->d, nd) != 0;
        m_changed = memcmp(inst->m_trial, inst->mem, nm) != 0;
        memcpy(inst->d, inst->d_trial, nd);
        memcpy(inst->mem, inst->m_trial, nm);
        changed |= d_changed;
        if (!d_changed && !m_changed) break;
    }
    if (k == MAX_EVENT_ITERATIONS)
        core_log(inst, ST_WARNING, "logStatusWarning", "t = %.16g: the when-equations did not settle after %d event "
                 "iterations", inst->time, MAX_EVENT_ITERATIONS);
    if (changed) {
        inst->derived_valid = 0;
        inst->k1_valid = 0;
        core_frozen_changed(inst);
        core_log(inst, ST_OK, "logEvents", "t = %.16g: a when-equation fired", inst->time);
    }
    return changed;
}

/* The memory of the event iteration at initialization (pre() values = start values). */
static void discrete_start(Instance *inst) {
    const double *in[6] = {&inst->time, inst->x, inst->u, inst->p, inst->r, inst->d};
    double *out[1] = {inst->mem};
    if (inst->m->nd == 0) return;
    core_call(inst, &inst->m->discrete_start, in, 6, out, 1);
}

/* Initialization: the discrete variables from their start values, with the inputs of now and
 * initial() true. Repeated whenever Initialization Mode is read, so that a master that hands
 * outputs to inputs there (a controller's first amplitude to the muscle) sees consistent values. */
static void initial_discrete(Instance *inst) {
    const ModelInfo *m = inst->m;
    int i;
    if (m->nd == 0) return;
    for (i = 0; i < m->nvars; i++)
        if (m->vars[i].kind == VK_DISCRETE) inst->d[m->vars[i].index] = m->vars[i].start;
    discrete_start(inst);
    core_discrete_update(inst, 1);
    inst->derived_valid = 0;
    core_frozen_changed(inst);
}

/* Would an event iteration now change something (an input or a time event moved a condition)? */
static int discrete_due(Instance *inst) {
    const ModelInfo *m = inst->m;
    const double flag = 0.0;
    const double *in[8] = {&inst->time, inst->x, inst->u, inst->p, inst->r, inst->d, inst->mem, &flag};
    double *out[2] = {inst->d_trial, inst->m_trial};
    if (m->nd == 0) return 0;
    core_call(inst, &m->discrete, in, 8, out, 2);
    /* the pre() values of continuous variables move all the time; only d and the conditions count */
    return memcmp(inst->d_trial, inst->d, sizeof(double) * (size_t)m->nd) != 0 ||
           memcmp(inst->m_trial + m->n_pre, inst->mem + m->n_pre, sizeof(double) * (size_t)(m->nm - m->n_pre)) != 0;
}

int core_relations_changed(Instance *inst, double t, const double *x) {
    const ModelInfo *m = inst->m;
    const double flag = 0.0;
    const double *in[8] = {&t, x, inst->u, inst->p, inst->r, inst->d, inst->mem, &flag};
    double *out[2] = {inst->d_trial, inst->m_trial};
    if (m->ni == 0) return 0;
    core_call(inst, &m->discrete, in, 8, out, 2);
    return memcmp(inst->d_trial + m->nd - m->ni, inst->d + m->nd - m->ni, sizeof(double) * (size_t)m->ni) != 0;
}

double core_next_event_after(const Instance *inst, double t) {
    double next = HUGE_VAL;
    int j;
    for (j = 0; j < inst->m->nr; j++)
        if (inst->tau[j] > t && inst->tau[j] < next) next = inst->tau[j];
    return next;
}

static Status check_bounds(Instance *inst, const VariableInfo *v, double value) {
    if (value < v->min)
        return core_fail(inst, ST_ERROR, "%s = %.16g is below its minimum %.16g", v->name, value, v->min);
    if (value > v->max)
        return core_fail(inst, ST_ERROR, "%s = %.16g is above its maximum %.16g", v->name, value, v->max);
    return ST_OK;
}

/* The message of failed check `k` (global index) with its values, as the assert writes it. */
static const char *check_message(const Instance *inst, int k, char *buffer, size_t size) {
    const ModelInfo *m = inst->m;
    const char *c = m->check_messages[k];
    int first = k == 0 || k == m->n_parameter_checks;
    int begin = first ? 0 : m->check_value_end[k - 1], v = begin;
    int global = k < m->n_parameter_checks || m->n_parameter_checks == 0 ? 0 : m->check_value_end[m->n_parameter_checks - 1];
    size_t used = 0;
    for (; *c && used + 1 < size; c++) {
        int written;
        if (*c != '\x1f') {
            buffer[used++] = *c;
            continue;
        }
        if (v >= m->check_value_end[k]) break;
        written = m->check_value_integer[global + v] ? snprintf(buffer + used, size - used, "%.0f", inst->check_values[v])
                                                     : snprintf(buffer + used, size - used, "%.16g", inst->check_values[v]);
        v++;
        if (written < 0) break;
        used += (size_t)written < size - used ? (size_t)written : size - used - 1;
    }
    buffer[used] = '\0';
    return buffer;
}

/* Recompute what depends on parameters only: calculated parameters, event times, checks. */
static Status refresh_parameters(Instance *inst) {
    const ModelInfo *m = inst->m;
    const double *in[1] = {inst->p};
    double *out[1];
    int i, nc = m->n_parameter_checks;
    double *ok = inst->check_ok;
    if (!inst->parameters_dirty) return ST_OK;
    out[0] = inst->q;
    core_call(inst, &m->calc, in, 1, out, 1);
    out[0] = inst->tau;
    core_call(inst, &m->events, in, 1, out, 1);
    for (i = 0; i < m->nr; i++)
        if (!isfinite(inst->tau[i]))
            return core_fail(inst, ST_ERROR, "event time %d is not finite", i + 1);
    for (i = 0; i < m->nvars; i++) {
        const VariableInfo *v = &m->vars[i];
        if (v->kind != VK_CALCULATED) continue;
        if (!isfinite(inst->q[v->index]))
            return core_fail(inst, ST_ERROR, "the calculated parameter %s = %g is not finite", v->name, inst->q[v->index]);
        if (check_bounds(inst, v, inst->q[v->index]) != ST_OK) return ST_ERROR;
    }
    if (nc > 0) {
        double *outs[2] = {ok, inst->check_values};
        char message[512];
        core_call(inst, &m->parameter_checks, in, 1, outs, 2);
        for (i = 0; i < nc; i++)
            if (ok[i] == 0.0)
                return core_fail(inst, ST_ERROR, "assertion failed: %s (%s)", check_message(inst, i, message, sizeof message),
                                 m->check_names[i]);
    }
    inst->parameters_dirty = 0;
    inst->derived_valid = 0;
    inst->k1_valid = 0;
    core_frozen_changed(inst);
    return ST_OK;
}

Status core_check_states(Instance *inst) {
    const ModelInfo *m = inst->m;
    const double *in[7] = {&inst->time, inst->x, inst->u, inst->p, inst->r, inst->d, inst->fz};
    double *ok = inst->check_ok + m->n_parameter_checks;
    double *out[2] = {ok, inst->check_values};
    char message[512];
    int i;
    if (m->n_state_checks == 0) return ST_OK;
    ensure_frozen(inst, inst->time);
    core_call(inst, &m->state_checks, in, 7, out, 2);
    for (i = 0; i < m->n_state_checks; i++)
        if (ok[i] == 0.0)
            return core_fail(inst, ST_ERROR, "assertion failed at t = %.16g: %s (%s)", inst->time,
                             check_message(inst, m->n_parameter_checks + i, message, sizeof message),
                             m->check_names[m->n_parameter_checks + i]);
    return ST_OK;
}

/* Start values of the states that are calculated from parameters. */
static void calculated_starts(Instance *inst) {
    const ModelInfo *m = inst->m;
    const double *in[1] = {inst->p};
    double *x0 = inst->x_new;
    double *out[1] = {x0};
    int i;
    core_call(inst, &m->x0, in, 1, out, 1);
    for (i = 0; i < m->nx; i++)
        if (!m->x0_exact[i]) inst->x[i] = x0[i];
}

/* ------------------------------------------------------------------------------------- */
/* life cycle */

static void max_work(const ModelInfo *m, casadi_int *arg, casadi_int *res, casadi_int *iw, casadi_int *w) {
    const CasadiFunction *fs[] = {&m->ode, &m->alg, &m->jvp, &m->vjp, &m->events, &m->calc,
                                  &m->x0, &m->parameter_checks, &m->state_checks, &m->discrete,
                                  &m->discrete_start, &m->frozen};
    size_t i;
    *arg = *res = *iw = *w = 0;
    for (i = 0; i < sizeof fs / sizeof fs[0]; i++) {
        casadi_int a, r, i_w, r_w;
        fs[i]->work(&a, &r, &i_w, &r_w);
        if (a > *arg) *arg = a;
        if (r > *res) *res = r;
        if (i_w > *iw) *iw = i_w;
        if (r_w > *w) *w = r_w;
    }
}

static char *copy_string(const char *s) {
    char *c;
    size_t n;
    if (!s) return NULL;
    n = strlen(s) + 1;
    c = (char *)malloc(n);
    if (c) memcpy(c, s, n);
    return c;
}

void core_reset_values(Instance *inst) {
    const ModelInfo *m = inst->m;
    int i;
    for (i = 0; i < m->nvars; i++) {
        const VariableInfo *v = &m->vars[i];
        switch (v->kind) {
        case VK_PARAMETER: inst->p[v->index] = v->start; break;
        case VK_INPUT: inst->u[v->index] = v->start; break;
        case VK_STATE: inst->x[v->index] = v->start; break;
        default: break;
        }
    }
    memset(inst->d, 0, sizeof(double) * (size_t)m->nd); /* the state relations have no variable */
    for (i = 0; i < m->nvars; i++)
        if (m->vars[i].kind == VK_DISCRETE) inst->d[m->vars[i].index] = m->vars[i].start;
    memset(inst->q, 0, sizeof(double) * (size_t)m->nq);
    memset(inst->z, 0, sizeof(double) * (size_t)m->nz);
    memset(inst->dx, 0, sizeof(double) * (size_t)m->nx);
    memset(inst->r, 0, sizeof(double) * (size_t)m->nr);
    memset(inst->mem, 0, sizeof(double) * (size_t)m->nm);
    core_frozen_changed(inst);
    inst->time = inst->start_time = 0.0;
    inst->stop_time = 0.0;
    inst->stop_time_defined = 0;
    inst->tolerance = m->default_tolerance;
    inst->mode = M_INSTANTIATED;
    inst->derived_valid = 0;
    inst->parameters_dirty = 1;
    inst->pending = inst->announce = inst->fired_on_input = 0;
    inst->h = 0.0;
    inst->k1_valid = 0;
    inst->n_steps = inst->n_rejected = inst->n_state_events = 0;
    inst->stiff_steps = inst->nonstiff_steps = 0;
}

Instance *core_instantiate(const ModelInfo *m, FmuType type, const char *name,
                           const char *resource_dir, LogSink sink, void *log_context, int logging_on) {
    Instance *inst = (Instance *)calloc(1, sizeof(Instance));
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    size_t n, nx = (size_t)m->nx, n_checks = (size_t)(m->n_parameter_checks + m->n_state_checks);
    size_t n_seeds = 2 * (nx + (size_t)m->nu + nx + (size_t)m->nz);
    int i;
    if (!inst) return NULL;
    inst->m = m;
    inst->type = type;
    inst->sink = sink;
    inst->log_context = log_context;
    inst->logging_on = logging_on;
    inst->name = copy_string(name ? name : "");
    inst->resource_dir = copy_string(resource_dir);
    /* the segments, then the scratch areas */
    n = 1 + nx + (size_t)m->nu + (size_t)m->np + (size_t)m->nq + (size_t)m->nz + nx + 2 * (size_t)m->nr +
        (size_t)m->nd + (size_t)m->nm + 2;
    inst->n_data = n;
    n += n_checks + (size_t)m->max_check_values + n_seeds + 2 * ((size_t)m->np + (size_t)m->nr) +
         (DOPRI_STAGES + 3) * nx + (size_t)m->nd + (size_t)m->nm + (size_t)m->nf;
    inst->data = (double *)calloc(n + 1, sizeof(double));
    max_work(m, &sz_arg, &sz_res, &sz_iw, &sz_w);
    inst->arg = (const double **)calloc((size_t)sz_arg + 1, sizeof(double *));
    inst->res = (double **)calloc((size_t)sz_res + 1, sizeof(double *));
    inst->iw = (casadi_int *)calloc((size_t)sz_iw + 1, sizeof(casadi_int));
    inst->w = (double *)calloc((size_t)sz_w + 1, sizeof(double));
    if (!inst->name || (resource_dir && !inst->resource_dir) || !inst->data || !inst->arg || !inst->res ||
        !inst->iw || !inst->w) {
        core_free(inst);
        return NULL;
    }
    inst->x = inst->data + 1;
    inst->u = inst->x + nx;
    inst->p = inst->u + m->nu;
    inst->q = inst->p + m->np;
    inst->z = inst->q + m->nq;
    inst->dx = inst->z + m->nz;
    inst->r = inst->dx + nx;
    inst->tau = inst->r + m->nr;
    inst->d = inst->tau + m->nr;
    inst->mem = inst->d + m->nd;
    inst->fz_saved = inst->mem + m->nm;
    inst->check_ok = inst->fz_saved + 2;
    inst->check_values = inst->check_ok + n_checks;
    inst->seeds = inst->check_values + m->max_check_values;
    inst->p_trial = inst->seeds + n_seeds;
    inst->tau_trial = inst->p_trial + m->np;
    inst->p_pending = inst->tau_trial + m->nr;
    inst->r_before = inst->p_pending + m->np;
    inst->k[0] = inst->r_before + m->nr;
    for (i = 1; i < DOPRI_STAGES; i++) inst->k[i] = inst->k[i - 1] + nx;
    inst->x_stage = inst->k[DOPRI_STAGES - 1] + nx;
    inst->x_new = inst->x_stage + nx;
    inst->d_trial = inst->x_new + nx;
    inst->m_trial = inst->d_trial + m->nd;
    inst->x_dense = inst->m_trial + m->nm;
    inst->fz = inst->x_dense + nx;
    core_reset_values(inst);
    return inst;
}

void core_free(Instance *inst) {
    if (!inst) return;
    free(inst->name);
    free(inst->resource_dir);
    free(inst->data);
    free((void *)inst->arg);
    free(inst->res);
    free(inst->iw);
    free(inst->w);
    free(inst);
}

/* ------------------------------------------------------------------------------------- */
/* experiment and initialization */

Status core_setup(Instance *inst, int tolerance_defined, double tolerance, double start_time,
                  int stop_time_defined, double stop_time) {
    if (!isfinite(start_time))
        return core_fail(inst, ST_ERROR, "start time %g is not finite", start_time);
    if (stop_time_defined && !(isfinite(stop_time) && stop_time >= start_time))
        return core_fail(inst, ST_ERROR, "stop time %g must be finite and not before the start time %g",
                         stop_time, start_time);
    if (tolerance_defined) {
        if (!(isfinite(tolerance) && tolerance > 0.0 && tolerance < 1.0))
            return core_fail(inst, ST_ERROR, "tolerance %g must be in (0, 1)", tolerance);
        inst->tolerance = tolerance < 1e-14 ? 1e-14 : tolerance;
    }
    inst->start_time = inst->time = start_time;
    inst->stop_time_defined = stop_time_defined;
    inst->stop_time = stop_time;
    return ST_OK;
}

/* In Initialization Mode the calculated starts follow the parameters. */
Status core_ensure_parameters(Instance *inst) {
    Status s;
    int was_dirty = inst->parameters_dirty;
    if (!was_dirty) return ST_OK;
    s = refresh_parameters(inst);
    if (s != ST_OK) return s;
    if (inst->mode == M_INIT) calculated_starts(inst);
    if (inst->mode != M_CONTINUOUS) core_update_relations(inst);
    return ST_OK;
}

Status core_enter_initialization(Instance *inst) {
    inst->mode = M_INIT;
    inst->time = inst->start_time;
    inst->parameters_dirty = 1;
    return core_ensure_parameters(inst);
}

Status core_exit_initialization(Instance *inst) {
    Status s = core_ensure_parameters(inst);
    int i;
    if (s != ST_OK) return s;
    for (i = 0; i < inst->m->nx; i++)
        if (!isfinite(inst->x[i]))
            return core_fail(inst, ST_ERROR, "start value of %s is not finite", inst->m->vars[inst->m->x_vr[i]].name);
    core_update_relations(inst);
    initial_discrete(inst);
    s = core_check_states(inst);
    if (s != ST_OK) return s;
    inst->h = 0.0;
    inst->mode = inst->type == FMU_ME ? M_EVENT : M_STEP;
    return ST_OK;
}

/* ------------------------------------------------------------------------------------- */
/* variables */

static const char *type_article(int type) {
    return type == VT_BOOLEAN ? "a Boolean" : type == VT_INTEGER ? "an Integer" : "a Real";
}

static const VariableInfo *lookup(Instance *inst, unsigned vr, const char *function, int want_type) {
    const VariableInfo *v;
    if (vr >= (unsigned)inst->m->nvars) {
        core_fail(inst, ST_ERROR, "%s: unknown value reference %u", function, vr);
        return NULL;
    }
    v = &inst->m->vars[vr];
    if (v->type != want_type) {
        core_fail(inst, ST_ERROR, "%s: %s (value reference %u) is %s variable", function, v->name, vr,
                  type_article(v->type));
        return NULL;
    }
    return v;
}

/* A value the model computes from the states (derivatives and algebraic variables): it is
 * evaluated only when one is read, so that a master reading the states alone (the optimizer's
 * sweeps, at every collocation node) does not pay for every algebraic variable. */
static double read_value(Instance *inst, const VariableInfo *v) {
    if ((v->kind == VK_DERIVATIVE || v->kind == VK_ALGEBRAIC) && inst->mode != M_ERROR) ensure_derived(inst);
    switch (v->kind) {
    case VK_TIME: return inst->time;
    case VK_PARAMETER: return (inst->pending ? inst->p_pending : inst->p)[v->index];
    case VK_CONSTANT: return v->start;
    case VK_CALCULATED: return inst->q[v->index];
    case VK_INPUT: return inst->u[v->index];
    case VK_STATE: return inst->x[v->index];
    case VK_DERIVATIVE: return inst->dx[v->index];
    case VK_DISCRETE: return inst->d[v->index];
    default: return inst->z[v->index];
    }
}

/* What every read needs first: the parameters in effect and, in Initialization Mode, the
 * discrete start values; `derived`: the derivatives and algebraic variables too. */
static Status prepare_read(Instance *inst, int derived) {
    Status s = core_ensure_parameters(inst);
    if (s != ST_OK) return s;
    if (inst->mode == M_INIT) initial_discrete(inst);
    if (derived) ensure_derived(inst);
    return ST_OK;
}

static const char *kind_name(VariableKind kind) {
    switch (kind) {
    case VK_STATE: return "the state";
    case VK_DERIVATIVE: return "the state derivative";
    case VK_CALCULATED: return "the calculated parameter";
    default: return "the variable";
    }
}

Status core_get_real(Instance *inst, const unsigned *vr, size_t n, double *value) {
    size_t i;
    Status s;
    if (n == 0) return ST_OK;
    if (core_null(inst, "GetReal", vr, "vr") || core_null(inst, "GetReal", value, "value")) return ST_ERROR;
    if (inst->mode != M_ERROR && (s = prepare_read(inst, 0)) != ST_OK) return s;
    for (i = 0; i < n; i++) {
        const VariableInfo *v = lookup(inst, vr[i], "GetReal", 0);
        if (!v) return ST_ERROR;
        value[i] = read_value(inst, v);
        /* parameters and inputs are finite by the setters: a NaN or inf here is computed */
        if (!isfinite(value[i]))
            return core_fail(inst, ST_ERROR, "GetReal: %s %s = %g is not finite at t = %.16g (the model is not "
                             "defined for these values)", kind_name(v->kind), v->name, value[i], inst->time);
    }
    return ST_OK;
}

static Status get_whole(Instance *inst, const unsigned *vr, size_t n, int *value, int type, const char *function) {
    size_t i;
    Status s;
    if (n == 0) return ST_OK;
    if (core_null(inst, function, vr, "vr") || core_null(inst, function, value, "value")) return ST_ERROR;
    if (inst->mode != M_ERROR && (s = prepare_read(inst, 0)) != ST_OK) return s;
    for (i = 0; i < n; i++) {
        const VariableInfo *v = lookup(inst, vr[i], function, type);
        if (!v) return ST_ERROR;
        value[i] = type == VT_BOOLEAN ? read_value(inst, v) != 0.0 : (int)read_value(inst, v);
    }
    return ST_OK;
}

Status core_get_integer(Instance *inst, const unsigned *vr, size_t n, int *value) {
    return get_whole(inst, vr, n, value, VT_INTEGER, "GetInteger");
}

Status core_get_boolean(Instance *inst, const unsigned *vr, size_t n, int *value) {
    return get_whole(inst, vr, n, value, VT_BOOLEAN, "GetBoolean");
}

/* May `v` be set now? Logs and returns nonzero if not. */
static int refuse_set(Instance *inst, const VariableInfo *v) {
    Mode mode = inst->mode;
    switch (v->kind) {
    case VK_PARAMETER:
        if (mode & (M_INSTANTIATED | M_INIT)) return 0;
        /* In Continuous-Time Mode FMI allows no parameter change, but importers (OMSimulator) make
         * them: set_values keeps it for the next event instead of refusing the run. */
        if (v->tunable && (mode & (M_EVENT | M_CONTINUOUS | M_STEP))) return 0;
        if (!v->tunable && (mode & (M_EVENT | M_CONTINUOUS | M_STEP))) {
            core_fail(inst, ST_ERROR, "%s is a fixed parameter: it cannot be changed after initialization", v->name);
            return 1;
        }
        break;
    case VK_INPUT:
        if (mode & (M_INSTANTIATED | M_INIT | M_EVENT | M_CONTINUOUS | M_STEP)) return 0;
        break;
    case VK_STATE:
        if (inst->m->x0_exact[v->index] && (mode & (M_INSTANTIATED | M_INIT))) return 0;
        if (mode & (M_INSTANTIATED | M_INIT)) {
            core_fail(inst, ST_ERROR, "the start value of %s is calculated from parameters and cannot be set", v->name);
            return 1;
        }
        break;
    default:
        core_fail(inst, ST_ERROR, "%s is a %s and cannot be set", v->name,
                  v->kind == VK_CONSTANT ? "constant" : v->kind == VK_CALCULATED ? "calculated parameter" : "computed variable");
        return 1;
    }
    core_fail(inst, ST_ERROR, "%s cannot be set in %s", v->name, mode_name(mode));
    return 1;
}

/* The trajectory up to the current time is fixed once it has been computed. A time event
 * before now (a pulse that fired) is part of it, and so is every parameter the state
 * equations use only after such an event (its amplitude): refuse parameters `p_new` that would
 * move a past event, place an event before now, or change such a parameter. A tunable
 * parameter the equations use from the start acts from now on, as FMI defines. At the start
 * time nothing has happened yet, and an event exactly at the current time has not acted yet. */
static Status refuse_past_change(Instance *inst, const double *p_new, const char *function) {
    const ModelInfo *m = inst->m;
    const double t = inst->time;
    double *tau_new = inst->tau_trial;
    const double *in[1] = {p_new};
    double *out[1] = {tau_new};
    int j, k, i;
    if (!(t > inst->start_time) || m->nr == 0 || memcmp(p_new, inst->p, sizeof(double) * (size_t)m->np) == 0)
        return ST_OK;
    core_call(inst, &m->events, in, 1, out, 1);
    for (i = 0; i < m->nvars; i++) {
        const VariableInfo *v = &m->vars[i];
        if (v->kind != VK_PARAMETER || p_new[v->index] == inst->p[v->index]) continue;
        for (k = m->event_use_start[v->index]; k < m->event_use_start[v->index + 1]; k++) {
            j = m->event_use[k];
            if (inst->tau[j] < t)
                return core_fail(inst, ST_ERROR, "%s: %s cannot change at t = %.16g: it belongs to the time event at "
                                 "t = %.16g, which has already happened (only coming pulses can change)", function,
                                 v->name, t, inst->tau[j]);
        }
    }
    for (j = 0; j < m->nr; j++)
        if (tau_new[j] != inst->tau[j] && (inst->tau[j] < t || tau_new[j] < t))
            return core_fail(inst, ST_ERROR, "%s: the values would move a time event from t = %.16g to t = %.16g, "
                             "but the current time is %.16g: an event before now cannot move, and none can be "
                             "placed there", function, inst->tau[j], tau_new[j], t);
    return ST_OK;
}

static Status set_values(Instance *inst, const unsigned *vr, size_t n, const double *value,
                         const int *ivalue, int type, const char *function) {
    const ModelInfo *m = inst->m;
    double *p_new = inst->p_trial;
    Status status = ST_OK;
    size_t i;
    int integer = ivalue != NULL, parameters = 0;
#define WHOLE(i) (type == VT_BOOLEAN ? (double)(ivalue[i] != 0) : (double)ivalue[i])
    if (n == 0) return ST_OK;
    if (core_null(inst, function, vr, "vr") || core_null(inst, function, integer ? (const void *)ivalue : (const void *)value, "value"))
        return ST_ERROR;
    for (i = 0; i < n; i++) { /* check all before changing any */
        const VariableInfo *v = lookup(inst, vr[i], function, type);
        double x = integer ? WHOLE(i) : value[i];
        if (!v || refuse_set(inst, v)) return ST_ERROR;
        if (!isfinite(x)) return core_fail(inst, ST_ERROR, "%s: value %g for %s is not finite", function, x, v->name);
        if (check_bounds(inst, v, x) != ST_OK) return ST_ERROR;
    }
    /* the parameters after this call, with any change still waiting for the next event */
    memcpy(p_new, inst->pending ? inst->p_pending : inst->p, sizeof(double) * (size_t)m->np);
    for (i = 0; i < n; i++) {
        const VariableInfo *v = &m->vars[vr[i]];
        if (v->kind == VK_PARAMETER) {
            p_new[v->index] = integer ? WHOLE(i) : value[i];
            parameters = 1;
        }
    }
    if (parameters && refuse_past_change(inst, p_new, function) != ST_OK) return ST_ERROR;
    for (i = 0; i < n; i++) {
        const VariableInfo *v = &m->vars[vr[i]];
        double x = integer ? WHOLE(i) : value[i];
        if (v->kind == VK_INPUT) inst->u[v->index] = x;
        else if (v->kind == VK_STATE) inst->x[v->index] = x;
    }
    /* A discrete input set in Event Mode acts at this event: masters that hand a time event's
     * outputs over after calling fmi2NewDiscreteStates on this FMU (OMSimulator) do not call it
     * again, and the pulse would fire one integrator step late. */
    if (inst->mode == M_EVENT && integer && !parameters && core_discrete_update(inst, 0)) inst->fired_on_input = 1;
    if (parameters && inst->mode == M_CONTINUOUS) {
        /* The right-hand side must not change inside an integrator step: the change acts from the
         * next event, which fmi2CompletedIntegratorStep / fmi3CompletedIntegratorStep request. */
        memcpy(inst->p_pending, p_new, sizeof(double) * (size_t)m->np);
        inst->pending = 1;
        status = core_fail(inst, ST_WARNING, "%s: parameters set in Continuous-Time Mode at t = %.16g (FMI allows "
                           "it only in Event Mode); the change acts from the next event, which the FMU requests",
                           function, inst->time);
    } else if (parameters) {
        memcpy(inst->p, p_new, sizeof(double) * (size_t)m->np);
        inst->pending = 0;
        inst->parameters_dirty = 1;
        core_frozen_changed(inst);
    }
    inst->derived_valid = 0;
    inst->k1_valid = 0;
    return status;
#undef WHOLE
}

Status core_set_real(Instance *inst, const unsigned *vr, size_t n, const double *value) {
    return set_values(inst, vr, n, value, NULL, VT_REAL, "SetReal");
}

Status core_set_integer(Instance *inst, const unsigned *vr, size_t n, const int *value) {
    return set_values(inst, vr, n, NULL, value, VT_INTEGER, "SetInteger");
}

Status core_set_boolean(Instance *inst, const unsigned *vr, size_t n, const int *value) {
    return set_values(inst, vr, n, NULL, value, VT_BOOLEAN, "SetBoolean");
}

Status core_no_variables(Instance *inst, const char *type, const unsigned *vr, size_t n) {
    if (n == 0) return ST_OK;
    if (core_null(inst, type, vr, "vr")) return ST_ERROR;
    return core_fail(inst, ST_ERROR, "%s: the model has no variable of this type (value reference %u)", type, vr[0]);
}

/* ------------------------------------------------------------------------------------- */
/* Model Exchange */

Status core_set_time(Instance *inst, double time) {
    if (!isfinite(time)) return core_fail(inst, ST_ERROR, "SetTime: time %g is not finite", time);
    inst->time = time;
    inst->derived_valid = 0;
    return ST_OK;
}

static Status check_nx(Instance *inst, const char *function, size_t nx) {
    if (nx != (size_t)inst->m->nx)
        return core_fail(inst, ST_ERROR, "%s: %zu states given, the model has %d", function, nx, inst->m->nx);
    return ST_OK;
}

Status core_set_states(Instance *inst, const double *x, size_t nx) {
    size_t i;
    if (check_nx(inst, "SetContinuousStates", nx) != ST_OK) return ST_ERROR;
    if (nx && core_null(inst, "SetContinuousStates", x, "x")) return ST_ERROR;
    for (i = 0; i < nx; i++)
        if (!isfinite(x[i]))
            return core_fail(inst, ST_ERROR, "SetContinuousStates: value %g of %s is not finite", x[i],
                             inst->m->vars[inst->m->x_vr[i]].name);
    if (nx) memcpy(inst->x, x, nx * sizeof(double));
    inst->derived_valid = 0;
    return ST_OK;
}

Status core_get_states(Instance *inst, double *x, size_t nx) {
    if (check_nx(inst, "GetContinuousStates", nx) != ST_OK) return ST_ERROR;
    if (nx && core_null(inst, "GetContinuousStates", x, "x")) return ST_ERROR;
    if (nx) memcpy(x, inst->x, nx * sizeof(double));
    return ST_OK;
}

Status core_get_derivatives(Instance *inst, double *dx, size_t nx) {
    size_t i;
    Status s;
    if (check_nx(inst, "GetDerivatives", nx) != ST_OK) return ST_ERROR;
    if (nx && core_null(inst, "GetDerivatives", dx, "derivatives")) return ST_ERROR;
    if ((s = prepare_read(inst, 1)) != ST_OK) return s;
    for (i = 0; i < nx; i++) {
        if (!isfinite(inst->dx[i]))
            return core_fail(inst, ST_ERROR, "the derivative of %s is not finite at t = %.16g",
                             inst->m->vars[inst->m->x_vr[i]].name, inst->time);
        dx[i] = inst->dx[i];
    }
    return ST_OK;
}

Status core_get_nominals(Instance *inst, double *nominals, size_t nx) {
    size_t i;
    if (check_nx(inst, "GetNominalsOfContinuousStates", nx) != ST_OK) return ST_ERROR;
    if (nx && core_null(inst, "GetNominalsOfContinuousStates", nominals, "nominals")) return ST_ERROR;
    for (i = 0; i < nx; i++) nominals[i] = inst->m->vars[inst->m->x_vr[i]].nominal;
    return ST_OK;
}

Status core_get_event_indicators(Instance *inst, double *indicators, size_t ni) {
    const ModelInfo *m = inst->m;
    size_t i;
    Status s;
    if (ni != (size_t)m->ni)
        return core_fail(inst, ST_ERROR, "GetEventIndicators: %zu indicators asked, the model has %d", ni, m->ni);
    if (ni && core_null(inst, "GetEventIndicators", indicators, "eventIndicators")) return ST_ERROR;
    if ((s = prepare_read(inst, 1)) != ST_OK) return s;
    for (i = 0; i < ni; i++) {
        indicators[i] = inst->z[(size_t)(m->nz - m->ni) + i];
        if (!isfinite(indicators[i]))
            return core_fail(inst, ST_ERROR, "event indicator %zu is not finite at t = %.16g", i + 1, inst->time);
    }
    return ST_OK;
}

/* An event: a change of parameters made in Continuous-Time Mode takes effect, then the
 * relations follow the time. `rhs_changed` tells whether the right-hand side changed. */
Status core_update_discrete(Instance *inst, int *rhs_changed, int *next_event_defined, double *next_event_time) {
    const ModelInfo *m = inst->m;
    Status s;
    double next;
    /* a pulse fired already when its input was set in this Event Mode: the right-hand side
     * changed all the same (without it fmusim's CVODE carries on past the pulse, see
     * tests/test_importers.py) */
    *rhs_changed = inst->fired_on_input;
    inst->announce = inst->fired_on_input = 0;
    if (inst->pending) {
        if (refuse_past_change(inst, inst->p_pending, "the event applying parameters set in Continuous-Time Mode")
            != ST_OK) return ST_ERROR;
        if (memcmp(inst->p_pending, inst->p, sizeof(double) * (size_t)m->np) != 0) {
            memcpy(inst->p, inst->p_pending, sizeof(double) * (size_t)m->np);
            inst->parameters_dirty = 1;
            core_frozen_changed(inst);
            *rhs_changed = 1;
        }
        inst->pending = 0;
        core_log(inst, ST_OK, "logEvents", "t = %.16g: parameters set in Continuous-Time Mode now act", inst->time);
    }
    memcpy(inst->r_before, inst->r, sizeof(double) * (size_t)m->nr);
    if ((s = core_ensure_parameters(inst)) != ST_OK) return s;
    core_update_relations(inst);
    if (memcmp(inst->r_before, inst->r, sizeof(double) * (size_t)m->nr) != 0) *rhs_changed = 1;
    if (core_discrete_update(inst, 0)) *rhs_changed = 1;
    next = core_next_event_after(inst, inst->time + time_rounding(inst->time)); /* those reached are past */
    *next_event_defined = isfinite(next) ? 1 : 0;
    *next_event_time = isfinite(next) ? next : 0.0;
    return ST_OK;
}

/* Event Mode is needed when a time event is due that the importer has not stopped at (after
 * restoring an FMU state it may not know the next event time; asking once makes it call
 * fmi2NewDiscreteStates / fmi3UpdateDiscreteStates, which announce it again), or when
 * parameters set in Continuous-Time Mode wait for an event. */
Status core_completed_step(Instance *inst, int *enter_event_mode) {
    int j, due = inst->pending || inst->announce;
    Status s = core_ensure_parameters(inst); /* the event times of the parameters in effect */
    *enter_event_mode = 0;
    if (s != ST_OK) return s;
    for (j = 0; j < inst->m->nr && !due; j++)
        if ((inst->time >= inst->tau[j]) != (inst->r[j] != 0.0)) due = 1;
    if (!due) due = discrete_due(inst);
    *enter_event_mode = due;
    return core_check_states(inst);
}

/* ------------------------------------------------------------------------------------- */
/* partial derivatives: knowns are states and inputs */

static int classify_known(Instance *inst, unsigned vr, const char *function) {
    const VariableInfo *v = lookup(inst, vr, function, 0);
    if (!v) return -1;
    if (v->kind == VK_STATE) return 0;
    if (v->kind == VK_INPUT) return 1;
    core_fail(inst, ST_ERROR, "%s: %s is not a known (only states and inputs)", function, v->name);
    return -1;
}

static int classify_unknown(Instance *inst, unsigned vr, const char *function) {
    const VariableInfo *v = lookup(inst, vr, function, 0);
    if (!v) return -1;
    if (v->kind == VK_DERIVATIVE || v->kind == VK_ALGEBRAIC || v->kind == VK_STATE || v->kind == VK_INPUT) return 0;
    core_fail(inst, ST_ERROR, "%s: %s is not an unknown (derivatives, outputs and local variables)", function, v->name);
    return -1;
}

Status core_directional_derivative(Instance *inst, const unsigned *unknowns, size_t n_unknown,
                                   const unsigned *knowns, size_t n_known, const double *seed,
                                   double *sensitivity) {
    const ModelInfo *m = inst->m;
    double *sx = inst->seeds, *su = sx + m->nx, *ddx = su + m->nu, *dz = ddx + m->nx;
    const double *in[9];
    double *out[2];
    size_t i;
    Status s;
    if ((n_unknown && (core_null(inst, "GetDirectionalDerivative", unknowns, "unknowns") ||
                       core_null(inst, "GetDirectionalDerivative", sensitivity, "sensitivity"))) ||
        (n_known && (core_null(inst, "GetDirectionalDerivative", knowns, "knowns") ||
                     core_null(inst, "GetDirectionalDerivative", seed, "seed"))))
        return ST_ERROR;
    if ((s = core_ensure_parameters(inst)) != ST_OK) return s;
    memset(sx, 0, sizeof(double) * (size_t)(2 * m->nx + m->nu + m->nz));
    for (i = 0; i < n_known; i++) {
        int kind = classify_known(inst, knowns[i], "GetDirectionalDerivative");
        if (kind < 0) return ST_ERROR;
        (kind == 0 ? sx : su)[m->vars[knowns[i]].index] += seed[i];
    }
    for (i = 0; i < n_unknown; i++)
        if (classify_unknown(inst, unknowns[i], "GetDirectionalDerivative") < 0) return ST_ERROR;
    in[0] = &inst->time; in[1] = inst->x; in[2] = inst->u; in[3] = inst->p; in[4] = inst->r; in[5] = inst->d;
    in[6] = sx; in[7] = su; in[8] = inst->fz;
    out[0] = ddx; out[1] = dz;
    ensure_frozen(inst, inst->time);
    core_call(inst, &m->jvp, in, 9, out, 2);
    for (i = 0; i < n_unknown; i++) {
        const VariableInfo *v = &m->vars[unknowns[i]];
        switch (v->kind) {
        case VK_DERIVATIVE: sensitivity[i] = ddx[v->index]; break;
        case VK_ALGEBRAIC: sensitivity[i] = dz[v->index]; break;
        case VK_STATE: sensitivity[i] = sx[v->index]; break;
        default: sensitivity[i] = su[v->index]; break;
        }
    }
    return ST_OK;
}

Status core_adjoint_derivative(Instance *inst, const unsigned *unknowns, size_t n_unknown,
                               const unsigned *knowns, size_t n_known, const double *seed,
                               double *sensitivity) {
    const ModelInfo *m = inst->m;
    double *bdx = inst->seeds, *bz = bdx + m->nx, *bx = bz + m->nz, *bu = bx + m->nx;
    double *direct_x = bu + m->nu, *direct_u = direct_x + m->nx;
    const double *in[9];
    double *out[2];
    size_t i;
    Status s;
    if ((n_unknown && (core_null(inst, "GetAdjointDerivative", unknowns, "unknowns") ||
                       core_null(inst, "GetAdjointDerivative", seed, "seed"))) ||
        (n_known && (core_null(inst, "GetAdjointDerivative", knowns, "knowns") ||
                     core_null(inst, "GetAdjointDerivative", sensitivity, "sensitivity"))))
        return ST_ERROR;
    if ((s = core_ensure_parameters(inst)) != ST_OK) return s;
    memset(bdx, 0, sizeof(double) * (size_t)(4 * m->nx + 2 * m->nu + m->nz));
    for (i = 0; i < n_unknown; i++) {
        const VariableInfo *v;
        if (classify_unknown(inst, unknowns[i], "GetAdjointDerivative") < 0) return ST_ERROR;
        v = &m->vars[unknowns[i]];
        switch (v->kind) {
        case VK_DERIVATIVE: bdx[v->index] += seed[i]; break;
        case VK_ALGEBRAIC: bz[v->index] += seed[i]; break;
        case VK_STATE: direct_x[v->index] += seed[i]; break;
        default: direct_u[v->index] += seed[i]; break;
        }
    }
    for (i = 0; i < n_known; i++)
        if (classify_known(inst, knowns[i], "GetAdjointDerivative") < 0) return ST_ERROR;
    in[0] = &inst->time; in[1] = inst->x; in[2] = inst->u; in[3] = inst->p; in[4] = inst->r; in[5] = inst->d;
    in[6] = bdx; in[7] = bz; in[8] = inst->fz;
    out[0] = bx; out[1] = bu;
    ensure_frozen(inst, inst->time);
    core_call(inst, &m->vjp, in, 9, out, 2);
    for (i = 0; i < n_known; i++) {
        const VariableInfo *v = &m->vars[knowns[i]];
        sensitivity[i] = v->kind == VK_STATE ? bx[v->index] + direct_x[v->index] : bu[v->index] + direct_u[v->index];
    }
    return ST_OK;
}

