/* FMU states: an opaque copy of everything that evolves, and its serialized form; see
 * fmu_core.h. A serialized state comes from outside, so it is checked before use: size,
 * version, model, checksum, and the range of every field. */
#include "fmu_core.h"

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define STATE_MAGIC 0x4D465354u /* "MFST" */
#define STATE_VERSION 3u

/* No padding: every byte is written, so the checksum covers only defined bytes. */
struct FmuState {
    uint32_t magic;
    uint32_t version;
    uint64_t model_hash;
    uint64_t n_values;
    uint64_t checksum; /* FNV-1a of every other byte */
    int32_t mode, parameters_dirty, k1_valid, stop_time_defined;
    double time, start_time, stop_time, tolerance, h;
    double values[]; /* the data block, then the first stage of the integrator */
};

static uint64_t fnv1a(uint64_t h, const unsigned char *bytes, size_t n) {
    size_t i;
    for (i = 0; i < n; i++) h = (h ^ bytes[i]) * 1099511628211ull;
    return h;
}

static uint64_t model_hash(const ModelInfo *m) {
    return fnv1a(1469598103934665603ull, (const unsigned char *)m->token, strlen(m->token));
}

static size_t state_size(const Instance *inst) {
    return sizeof(FmuState) + (inst->n_data + (size_t)inst->m->nx) * sizeof(double);
}

static uint64_t checksum(const FmuState *st, size_t size) {
    const unsigned char *bytes = (const unsigned char *)st;
    const size_t at = offsetof(FmuState, checksum), after = at + sizeof st->checksum;
    return fnv1a(fnv1a(1469598103934665603ull, bytes, at), bytes + after, size - after);
}

Status core_get_state(Instance *inst, FmuState **state) {
    FmuState *st;
    if (core_null(inst, "GetFMUState", state, "FMUState")) return ST_ERROR;
    st = *state;
    if (st && (st->magic != STATE_MAGIC || st->n_values != inst->n_data + (size_t)inst->m->nx))
        return core_fail(inst, ST_ERROR, "GetFMUState: the given FMU state does not belong to this model");
    if (!st) st = (FmuState *)malloc(state_size(inst));
    if (!st) return core_fail(inst, ST_ERROR, "GetFMUState: out of memory");
    if (inst->pending)
        core_log(inst, ST_WARNING, "logStatusWarning", "GetFMUState: the state holds the parameters in effect; those "
                 "set in Continuous-Time Mode act only from the next event and are not part of it");
    st->magic = STATE_MAGIC;
    st->version = STATE_VERSION;
    st->model_hash = model_hash(inst->m);
    st->n_values = inst->n_data + (size_t)inst->m->nx;
    st->mode = (int32_t)inst->mode;
    st->parameters_dirty = inst->parameters_dirty;
    st->k1_valid = inst->k1_valid;
    st->stop_time_defined = inst->stop_time_defined;
    st->time = inst->time;
    st->start_time = inst->start_time;
    st->stop_time = inst->stop_time;
    st->tolerance = inst->tolerance;
    st->h = inst->h;
    memcpy(st->values, inst->data, inst->n_data * sizeof(double));
    memcpy(st->values + inst->n_data, inst->k[0], (size_t)inst->m->nx * sizeof(double));
    st->checksum = checksum(st, state_size(inst));
    *state = st;
    return ST_OK;
}

static int is_flag(int32_t v) {
    return v == 0 || v == 1;
}

/* The modes an FMU state can be taken in, for this instance's interface type. */
static int valid_mode(const Instance *inst, int32_t mode) {
    int allowed = M_INSTANTIATED | M_INIT | M_TERMINATED | (inst->type == FMU_ME ? M_EVENT | M_CONTINUOUS : M_STEP);
    return mode > 0 && (mode & (mode - 1)) == 0 && (mode & allowed) != 0;
}

/* Every field in its range: what a state taken from this model can hold. */
static Status check_contents(Instance *inst, const FmuState *st, const char *function) {
    const ModelInfo *m = inst->m;
    const double *v = st->values, *x = v + 1, *u = x + m->nx, *p = u + m->nu, *r = p + m->np + m->nq + m->nz + m->nx;
    const double *tau = r + m->nr, *in[1] = {p};
    double *out[1] = {inst->tau_trial};
    size_t i;
    int j;
#define BAD(...) return core_fail(inst, ST_ERROR, __VA_ARGS__)
    if (!valid_mode(inst, st->mode)) BAD("%s: the FMU state has an invalid mode %d", function, (int)st->mode);
    if (!is_flag(st->parameters_dirty) || !is_flag(st->k1_valid) || !is_flag(st->stop_time_defined))
        BAD("%s: the FMU state has an invalid flag", function);
    if (!(isfinite(st->tolerance) && st->tolerance > 0.0 && st->tolerance < 1.0))
        BAD("%s: the FMU state has tolerance %g, not in (0, 1)", function, st->tolerance);
    if (!(isfinite(st->start_time) && isfinite(st->time) && st->time >= st->start_time))
        BAD("%s: the FMU state has invalid times (start %g, now %g)", function, st->start_time, st->time);
    if (st->stop_time_defined && !(isfinite(st->stop_time) && st->stop_time >= st->start_time))
        BAD("%s: the FMU state has an invalid stop time %g", function, st->stop_time);
    if (!(isfinite(st->h) && st->h >= 0.0)) BAD("%s: the FMU state has an invalid step size %g", function, st->h);
    for (i = 0; i < st->n_values; i++)
        if (!isfinite(v[i])) BAD("%s: the FMU state holds a value that is not finite", function);
    for (j = 0; j < m->nvars; j++) {
        const VariableInfo *var = &m->vars[j];
        double value = var->kind == VK_PARAMETER ? p[var->index] : var->kind == VK_INPUT ? u[var->index] : 0.0;
        if (var->kind != VK_PARAMETER && var->kind != VK_INPUT) continue;
        if (value < var->min || value > var->max || (var->type != VT_REAL && value != floor(value)))
            BAD("%s: the FMU state holds %s = %g, outside its range", function, var->name, value);
    }
    for (j = 0; j < m->nr; j++)
        if (r[j] != 0.0 && r[j] != 1.0) BAD("%s: the FMU state holds a relation value %g (0 or 1)", function, r[j]);
    if (v[inst->n_data - 1] != 0.0 && v[inst->n_data - 1] != 1.0) /* whether fz was valid */
        BAD("%s: the FMU state has an invalid flag", function);
    if (!st->parameters_dirty && m->nr > 0) { /* the event times follow from the parameters */
        core_call(inst, &m->events, in, 1, out, 1);
        for (j = 0; j < m->nr; j++)
            if (tau[j] != inst->tau_trial[j])
                BAD("%s: the FMU state holds event time %g where its parameters give %g", function, tau[j],
                    inst->tau_trial[j]);
    }
#undef BAD
    return ST_OK;
}

static Status valid_state(Instance *inst, const FmuState *st, size_t size, const char *function) {
    if (!st) return core_fail(inst, ST_ERROR, "%s: the FMU state is NULL", function);
    if (st->magic != STATE_MAGIC || st->model_hash != model_hash(inst->m) ||
        st->n_values != inst->n_data + (size_t)inst->m->nx)
        return core_fail(inst, ST_ERROR, "%s: the FMU state does not belong to this model", function);
    if (st->version != STATE_VERSION)
        return core_fail(inst, ST_ERROR, "%s: the FMU state has version %u, this FMU reads version %u", function,
                         (unsigned)st->version, STATE_VERSION);
    if (st->checksum != checksum(st, size))
        return core_fail(inst, ST_ERROR, "%s: the FMU state is corrupt (its checksum does not match)", function);
    return check_contents(inst, st, function);
}

Status core_set_state(Instance *inst, const FmuState *st) {
    if (valid_state(inst, st, state_size(inst), "SetFMUState") != ST_OK) return ST_ERROR;
    inst->mode = (Mode)st->mode;
    inst->parameters_dirty = st->parameters_dirty;
    inst->k1_valid = st->k1_valid;
    inst->stop_time_defined = st->stop_time_defined;
    inst->time = st->time;
    inst->start_time = st->start_time;
    inst->stop_time = st->stop_time;
    inst->tolerance = st->tolerance;
    inst->h = st->h;
    memcpy(inst->data, st->values, inst->n_data * sizeof(double));
    memcpy(inst->k[0], st->values + inst->n_data, (size_t)inst->m->nx * sizeof(double));
    inst->derived_valid = 0;
    inst->pending = 0;
    core_frozen_restored(inst);
    /* An importer that restores a state in Model Exchange may not re-enter Event Mode and so
     * never learns the next event time: the next completed integrator step asks for an event. */
    inst->announce = inst->type == FMU_ME;
    return ST_OK;
}

Status core_free_state(Instance *inst, FmuState **state) {
    (void)inst;
    if (state && *state) {
        free(*state);
        *state = NULL;
    }
    return ST_OK;
}

size_t core_serialized_size(Instance *inst, const FmuState *state) {
    (void)state;
    return state_size(inst);
}

Status core_serialize(Instance *inst, const FmuState *state, char *buffer, size_t size) {
    if (valid_state(inst, state, state_size(inst), "SerializeFMUState") != ST_OK) return ST_ERROR;
    if (core_null(inst, "SerializeFMUState", buffer, "serializedState")) return ST_ERROR;
    if (size < state_size(inst))
        return core_fail(inst, ST_ERROR, "SerializeFMUState: buffer of %zu bytes, %zu needed", size, state_size(inst));
    memcpy(buffer, state, state_size(inst));
    return ST_OK;
}

Status core_deserialize(Instance *inst, const char *buffer, size_t size, FmuState **state) {
    FmuState *st;
    if (core_null(inst, "DeserializeFMUState", buffer, "serializedState") ||
        core_null(inst, "DeserializeFMUState", state, "FMUState"))
        return ST_ERROR;
    if (size != state_size(inst))
        return core_fail(inst, ST_ERROR, "DeserializeFMUState: %zu bytes given, a state of this model has %zu", size,
                         state_size(inst));
    /* checked in an aligned copy: the buffer may be at any address */
    st = (FmuState *)malloc(size);
    if (!st) return core_fail(inst, ST_ERROR, "DeserializeFMUState: out of memory");
    memcpy(st, buffer, size);
    if (valid_state(inst, st, size, "DeserializeFMUState") != ST_OK) {
        free(st);
        return ST_ERROR;
    }
    if (*state) {
        memcpy(*state, st, size);
        free(st);
    } else {
        *state = st;
    }
    return ST_OK;
}
