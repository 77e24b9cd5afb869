/* Generic FMI runtime shared by the FMI 2.0 and FMI 3.0 interfaces: instance life cycle,
 * state machine, variable access with checks, time events and directional derivatives
 * (fmu_core.c), the embedded integrator of Co-Simulation (fmu_integrator.c) and FMU states
 * (fmu_state.c). No globals: all data of an instance hangs off its Instance. Nothing is
 * printed; messages go to the logger. */
#ifndef FMU_CORE_H
#define FMU_CORE_H

#include <stddef.h>
#include "fmu_model.h"

typedef enum { ST_OK = 0, ST_WARNING = 1, ST_DISCARD = 2, ST_ERROR = 3, ST_FATAL = 4 } Status;
typedef enum { FMU_ME = 0, FMU_CS = 1 } FmuType;

/* Modes of the state machine, as bits so that each function names the modes it allows. */
typedef enum {
    M_INSTANTIATED = 1 << 0,
    M_INIT = 1 << 1,
    M_EVENT = 1 << 2,      /* Model Exchange event mode */
    M_CONTINUOUS = 1 << 3, /* Model Exchange continuous-time mode */
    M_STEP = 1 << 4,       /* Co-Simulation: step complete / step mode */
    M_TERMINATED = 1 << 5,
    M_ERROR = 1 << 6,
    M_FATAL = 1 << 7
} Mode;

#define M_ANY (M_INSTANTIATED | M_INIT | M_EVENT | M_CONTINUOUS | M_STEP | M_TERMINATED | M_ERROR)
#define M_RUNNING (M_INIT | M_EVENT | M_CONTINUOUS | M_STEP)
#define M_READABLE (M_INIT | M_EVENT | M_CONTINUOUS | M_STEP | M_TERMINATED | M_ERROR)

struct Instance;
typedef void (*LogSink)(struct Instance *inst, Status status, const char *category,
                        const char *message);

#define DOPRI_STAGES 7

typedef struct Instance {
    const ModelInfo *m;
    FmuType type;
    char *name;
    char *resource_dir; /* decoded file system path of the resources, or NULL */
    LogSink sink;
    void *log_context;  /* owned by the FMI layer (callbacks, environment) */
    int logging_on;
    Mode mode;

    double time, start_time, stop_time, tolerance;
    int stop_time_defined;

    /* one block of doubles holds every segment below (see fmu_model.h); the first n_data
     * are what an FMU state saves, the rest is scratch */
    double *data;
    double *x, *u, *p, *q, *z, *dx, *r, *tau, *d, *mem;
    size_t n_data;
    double *check_ok;  /* results of the parameter checks, then of the state checks */
    double *check_values; /* the values their messages show */
    double *seeds;     /* seeds and results of directional and adjoint derivatives */
    double *p_trial, *tau_trial; /* parameters and event times a setter would give */
    double *p_pending;   /* tunable parameters set in Continuous-Time Mode, for the next event */
    double *r_before;    /* relation values before an event update */
    double *d_trial, *m_trial; /* the result of one event iteration */
    /* fz (fmu_model.h) and its rate; fz_saved, in the saved segments, is (te, 1) while fz is
     * valid and (0, 0) after a change of p, r or d, so a restored state recomputes the same fz */
    double *fz, *fz_saved, fz_rate;
    int derived_valid;    /* dx and z are up to date */
    int parameters_dirty; /* q, tau and the parameter checks must be recomputed */
    int pending;          /* p_pending holds a change not applied yet */
    int announce;         /* ME: request Event Mode at the next completed step (after a state restore) */
    int fired_on_input;   /* ME: a discrete input set in this Event Mode fired a when-equation */

    /* embedded integrator (Dormand-Prince 5(4)) */
    double h;
    int k1_valid;
    double *k[DOPRI_STAGES], *x_stage, *x_new;
    double *x_dense; /* the step's dense output where a state event is sought */
    long n_state_events;
    long n_steps, n_rejected;
    int stiff_steps, nonstiff_steps; /* Hairer's stiffness detection */

    /* CasADi work vectors, sized for the largest function */
    const double **arg;
    double **res;
    casadi_int *iw;
    double *w;
} Instance;

/* life cycle */
Instance *core_instantiate(const ModelInfo *m, FmuType type, const char *name,
                           const char *resource_uri, LogSink sink, void *log_context,
                           int logging_on);
void core_free(Instance *inst);
void core_reset_values(Instance *inst);

/* logging: formats and forwards to the sink when allowed */
void core_log(Instance *inst, Status status, const char *category, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;
/* Refuses a call made in a mode not in `allowed`: logs and moves the instance to Error. */
int core_refuse(Instance *inst, const char *function, int allowed);
/* An error puts the instance in Error mode; a fatal error in Fatal mode. */
Status core_fail(Instance *inst, Status status, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

/* experiment and initialization */
Status core_setup(Instance *inst, int tolerance_defined, double tolerance, double start_time,
                  int stop_time_defined, double stop_time);
Status core_enter_initialization(Instance *inst);
Status core_exit_initialization(Instance *inst);

/* variables */
Status core_get_real(Instance *inst, const unsigned *vr, size_t n, double *value);
Status core_set_real(Instance *inst, const unsigned *vr, size_t n, const double *value);
Status core_get_integer(Instance *inst, const unsigned *vr, size_t n, int *value);
Status core_set_integer(Instance *inst, const unsigned *vr, size_t n, const int *value);
Status core_get_boolean(Instance *inst, const unsigned *vr, size_t n, int *value);
Status core_set_boolean(Instance *inst, const unsigned *vr, size_t n, const int *value);
Status core_no_variables(Instance *inst, const char *type, const unsigned *vr, size_t n);

/* Model Exchange */
Status core_set_time(Instance *inst, double time);
Status core_set_states(Instance *inst, const double *x, size_t nx);
Status core_get_states(Instance *inst, double *x, size_t nx);
Status core_get_derivatives(Instance *inst, double *dx, size_t nx);
Status core_get_nominals(Instance *inst, double *nominals, size_t nx);
Status core_get_event_indicators(Instance *inst, double *indicators, size_t ni);
Status core_update_discrete(Instance *inst, int *rhs_changed, int *next_event_defined, double *next_event_time);
Status core_completed_step(Instance *inst, int *enter_event_mode);

/* Co-Simulation */
Status core_do_step(Instance *inst, double current_time, double step_size);

/* partial derivatives */
Status core_directional_derivative(Instance *inst, const unsigned *unknowns, size_t n_unknown,
                                   const unsigned *knowns, size_t n_known, const double *seed,
                                   double *sensitivity);
Status core_adjoint_derivative(Instance *inst, const unsigned *unknowns, size_t n_unknown,
                               const unsigned *knowns, size_t n_known, const double *seed,
                               double *sensitivity);

/* FMU states: an opaque copy of everything that evolves */
typedef struct FmuState FmuState;
Status core_get_state(Instance *inst, FmuState **state);
Status core_set_state(Instance *inst, const FmuState *state);
Status core_free_state(Instance *inst, FmuState **state);
size_t core_serialized_size(Instance *inst, const FmuState *state);
Status core_serialize(Instance *inst, const FmuState *state, char *buffer, size_t size);
Status core_deserialize(Instance *inst, const char *buffer, size_t size, FmuState **state);

/* checks shared by the interfaces */
int core_null(Instance *inst, const char *function, const void *pointer, const char *what);

/* shared by the runtime's own files (fmu_core.c, fmu_integrator.c, fmu_state.c) */
int core_call(Instance *inst, const CasadiFunction *f, const double *const *in, int n_in, double *const *out,
              int n_out);
void core_eval_ode(Instance *inst, double t, const double *x, double *dx);
void core_update_relations(Instance *inst);
/* p, r or d changed: fz is recomputed at the next evaluation; after a state restore, at its te */
void core_frozen_changed(Instance *inst);
void core_frozen_restored(Instance *inst);
/* The event iteration of the when-equations at the current time; returns 1 if a discrete
 * variable changed (the right-hand side may then have changed). */
int core_discrete_update(Instance *inst, int initial);
double core_next_event_after(const Instance *inst, double t);
/* Would a state relation change at (t, x)? (the relations evaluated afresh against their values) */
int core_relations_changed(Instance *inst, double t, const double *x);
Status core_ensure_parameters(Instance *inst);
Status core_check_states(Instance *inst);

#endif
