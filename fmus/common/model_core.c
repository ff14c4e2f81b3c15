/* model_core.c -- FMI-independent instance logic: see model_core.h. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model_core.h"

static int worst(int a, int b)
{
    return a > b ? a : b;
}

void core_reset(ModelCore *c)
{
    memset(c, 0, sizeof *c);
    model_set_start_values(&c->m);
    c->phase = PHASE_INSTANTIATED;
    c->dirty = true;
}

const ModelVariableInfo *core_find(unsigned int vr)
{
    size_t lo = 0, hi = MODEL_N_VARIABLES;
    while (lo < hi) {
        size_t mid = lo + (hi - lo) / 2;
        if (MODEL_VARIABLES[mid].vr == vr)
            return &MODEL_VARIABLES[mid];
        if (MODEL_VARIABLES[mid].vr < vr)
            lo = mid + 1;
        else
            hi = mid;
    }
    return NULL;
}

static const char *type_name(ModelType type)
{
    switch (type) {
    case MODEL_REAL: return "Real/Float64";
    case MODEL_INTEGER: return "Integer/Int32";
    default: return "Boolean";
    }
}

const ModelVariableInfo *core_lookup(ModelCore *c, unsigned int vr, ModelType type, bool for_write)
{
    const ModelVariableInfo *info = core_find(vr);
    if (!info) {
        snprintf(c->m.message, MODEL_MESSAGE_SIZE, "unknown value reference %u", vr);
        return NULL;
    }
    if (info->type != type) {
        snprintf(c->m.message, MODEL_MESSAGE_SIZE, "variable %s (value reference %u) is %s, not %s",
                 info->name, vr, type_name(info->type), type_name(type));
        return NULL;
    }
    if (for_write) {
        bool before_init = (c->phase & (PHASE_INSTANTIATED | PHASE_INITIALIZATION)) != 0;
        bool allowed = before_init ? (info->causality != MODEL_INDEPENDENT &&
                                      info->causality != MODEL_CALCULATED_PARAMETER)
                                   : info->settable_after_init;
        if (!allowed) {
            snprintf(c->m.message, MODEL_MESSAGE_SIZE, "variable %s cannot be set %s", info->name,
                     before_init ? "(it is calculated)" : "after initialisation (only inputs and tunable parameters)");
            return NULL;
        }
    }
    return info;
}

void *core_value(ModelCore *c, const ModelVariableInfo *info)
{
    return (char *)&c->m + info->offset;
}

static double *field(Model *m, size_t offset)
{
    return (double *)((char *)m + offset);
}

static int evaluate_now(ModelCore *c)
{
    int status = MODEL_OK;
    if (c->phase & (PHASE_INSTANTIATED | PHASE_INITIALIZATION))
        status = model_initialize(&c->m);
    if (status < MODEL_ERROR)
        status = worst(status, model_outputs(&c->m));
    if (status < MODEL_ERROR)
        status = worst(status, model_derivatives(&c->m));
    c->dirty = status >= MODEL_ERROR;
    return status;
}

int core_evaluate(ModelCore *c)
{
    return c->dirty ? evaluate_now(c) : MODEL_OK;
}

int core_exit_initialization(ModelCore *c, int next_phase)
{
    int status;
    c->phase = PHASE_INITIALIZATION;
    status = evaluate_now(c);
    if (status < MODEL_ERROR)
        c->phase = next_phase;
    return status;
}

static void set_inputs_at(ModelCore *c, double dt)
{
    for (int i = 0; i < MODEL_N_REAL_INPUTS; i++)
        *field(&c->m, MODEL_REAL_INPUT_OFFSETS[i]) = c->input_start[i] + c->input_slope[i] * dt;
}

/* Forced inline so that the RK4 stages keep x and k in registers: half the valve's doStep time. */
#if defined(__GNUC__)
#define CORE_INLINE inline __attribute__((always_inline))
#elif defined(_MSC_VER)
#define CORE_INLINE __forceinline
#else
#define CORE_INLINE inline
#endif

/* Derivatives k at time t0 + dt for the states x: the right-hand side seen by RK4. */
static CORE_INLINE int stage(ModelCore *c, double t0, double dt, const double x[], double k[])
{
    int status;
    c->m.time = t0 + dt;
    set_inputs_at(c, dt);
    for (int i = 0; i < MODEL_N_STATES; i++)
        *field(&c->m, MODEL_STATE_OFFSETS[i]) = x[i];
#if MODEL_DERIVATIVES_USE_OUTPUTS
    status = model_outputs(&c->m);
    if (status < MODEL_ERROR)
        status = worst(status, model_derivatives(&c->m));
#else   /* the outputs feed no derivative: computed once, at the end of the step (evaluate_now) */
    status = model_derivatives(&c->m);
#endif
    if (status >= MODEL_ERROR)
        return status;
    for (int i = 0; i < MODEL_N_STATES; i++) {
        k[i] = *field(&c->m, MODEL_DERIVATIVE_OFFSETS[i]);
        if (!isfinite(k[i])) {
            snprintf(c->m.message, MODEL_MESSAGE_SIZE, "state derivative %d is %g at t = %.17g", i, k[i],
                     c->m.time);
            return MODEL_ERROR;
        }
    }
    return status;
}

static int substep_count(const ModelCore *c, double h)
{
    int n = c->m.n_substeps > 0 ? c->m.n_substeps : 1;
    if (c->m.max_substep > 0.0) {
        double needed = ceil(h / c->m.max_substep - 1e-12);
        if (needed > n)
            n = needed < 1e9 ? (int)needed : 1000000000;
    }
    return n;
}

int core_do_step(ModelCore *c, double t, double h)
{
    int status = MODEL_OK;
    int n = substep_count(c, h);
    double x[MODEL_N_STATES + 1], xs[MODEL_N_STATES + 1], k[4][MODEL_N_STATES + 1] = {{0.0}};   /* zeroed: the error path reads k before it returns */

    for (int i = 0; i < MODEL_N_REAL_INPUTS; i++)
        c->input_start[i] = *field(&c->m, MODEL_REAL_INPUT_OFFSETS[i]);
    core_get_states(c, x);

    for (int s = 0; s < n && MODEL_N_STATES > 0; s++) {
        double a = h * s / n, b = h * (s + 1) / n, hs = b - a;
        status = worst(status, stage(c, t, a, x, k[0]));
        for (int i = 0; i < MODEL_N_STATES; i++) xs[i] = x[i] + 0.5 * hs * k[0][i];
        if (status < MODEL_ERROR) status = worst(status, stage(c, t, a + 0.5 * hs, xs, k[1]));
        for (int i = 0; i < MODEL_N_STATES; i++) xs[i] = x[i] + 0.5 * hs * k[1][i];
        if (status < MODEL_ERROR) status = worst(status, stage(c, t, a + 0.5 * hs, xs, k[2]));
        for (int i = 0; i < MODEL_N_STATES; i++) xs[i] = x[i] + hs * k[2][i];
        if (status < MODEL_ERROR) status = worst(status, stage(c, t, b, xs, k[3]));
        if (status >= MODEL_ERROR)
            return status;
        for (int i = 0; i < MODEL_N_STATES; i++)
            x[i] += hs / 6.0 * (k[0][i] + 2.0 * k[1][i] + 2.0 * k[2][i] + k[3][i]);
    }

    c->m.time = t + h;
    set_inputs_at(c, h);
    core_set_states(c, x);
    status = worst(status, evaluate_now(c));
#if MODEL_HAS_STEP_HOOK
    if (status < MODEL_ERROR) {
        status = worst(status, model_step_end(&c->m));
        if (status < MODEL_ERROR)
            status = worst(status, evaluate_now(c));
    }
#endif
    for (int i = 0; i < MODEL_N_REAL_INPUTS; i++)
        c->input_slope[i] = 0.0;
    return status;
}

#if MODEL_HAS_EVENTS
/* One RK4 step of size hs from the states x at step offset a (the step began at t) into xn. */
static int rk4(ModelCore *c, double t, double a, double hs, const double x[], double xn[])
{
    double xs[MODEL_N_STATES + 1], k[4][MODEL_N_STATES + 1] = {{0.0}};
    int status = stage(c, t, a, x, k[0]);
    for (int i = 0; i < MODEL_N_STATES; i++) xs[i] = x[i] + 0.5 * hs * k[0][i];
    if (status < MODEL_ERROR) status = worst(status, stage(c, t, a + 0.5 * hs, xs, k[1]));
    for (int i = 0; i < MODEL_N_STATES; i++) xs[i] = x[i] + 0.5 * hs * k[1][i];
    if (status < MODEL_ERROR) status = worst(status, stage(c, t, a + 0.5 * hs, xs, k[2]));
    for (int i = 0; i < MODEL_N_STATES; i++) xs[i] = x[i] + hs * k[2][i];
    if (status < MODEL_ERROR) status = worst(status, stage(c, t, a + hs, xs, k[3]));
    for (int i = 0; i < MODEL_N_STATES; i++)
        xn[i] = x[i] + hs / 6.0 * (k[0][i] + 2.0 * k[1][i] + 2.0 * k[2][i] + k[3][i]);
    return status;
}

/* The model at step offset a with states x, outputs evaluated; its event indicators into z. */
static int indicators_at(ModelCore *c, double t, double a, const double x[], double z[])
{
    int status;
    c->m.time = t + a;
    set_inputs_at(c, a);
    core_set_states(c, x);
    status = model_outputs(&c->m);
    for (int i = 0; i < MODEL_N_EVENT_INDICATORS; i++)
        z[i] = *field(&c->m, MODEL_EVENT_INDICATOR_OFFSETS[i]);
    return status;
}

/* An event indicator left its sign (zero counts as crossed, a start at zero as no sign yet). */
static bool crossed(const double z0[], const double z1[])
{
    for (int i = 0; i < MODEL_N_EVENT_INDICATORS; i++)
        if ((z0[i] > 0.0 && z1[i] <= 0.0) || (z0[i] < 0.0 && z1[i] >= 0.0))
            return true;
    return false;
}

/* The offset of sub-step grid point s (1..n) in a step of size h: h exactly for the last. */
static double grid(double h, int s, int n)
{
    return s < n ? h * s / n : h;
}

/* Where the first indicator crossing in (a, b] is, to the last bit of time: xn and z1 are the model there. */
static int bisect(ModelCore *c, double t, double a, double *b, const double x[], const double z0[], double xn[],
                  double z1[])
{
    int status = MODEL_OK;
    double lo = a, hi = *b;
    for (int k = 0; k < 200 && status < MODEL_ERROR; k++) {
        double mid = 0.5 * (lo + hi);
        if (mid <= lo || mid >= hi)
            break;
        status = worst(status, rk4(c, t, a, mid - a, x, xn));
        if (status < MODEL_ERROR)
            status = worst(status, indicators_at(c, t, mid, xn, z1));
        if (crossed(z0, z1))
            hi = mid;
        else
            lo = mid;
    }
    *b = hi;
    if (status < MODEL_ERROR)
        status = worst(status, rk4(c, t, a, hi - a, x, xn));
    if (status < MODEL_ERROR)
        status = worst(status, indicators_at(c, t, hi, xn, z1));
    return status;
}

int core_do_step_events(ModelCore *c, double t, double h, int stop_at, CoreIntermediate intermediate,
                        void *context, bool *event, bool *early, double *reached)
{
    int n = substep_count(c, h), s = 1, status;
    double x[MODEL_N_STATES + 1], xn[MODEL_N_STATES + 1];
    double z0[MODEL_N_EVENT_INDICATORS + 1], z1[MODEL_N_EVENT_INDICATORS + 1];
    double a = 0.0, tol = 1e-13 * (fabs(t) + fabs(h) + 1.0), event_time = 0.0;
    double lim = h;   /* an intermediate update may ask to end the step earlier, at t + lim */

    *event = false;
    for (int i = 0; i < MODEL_N_REAL_INPUTS; i++)
        c->input_start[i] = *field(&c->m, MODEL_REAL_INPUT_OFFSETS[i]);
    core_get_states(c, x);
    status = indicators_at(c, t, 0.0, x, z0);
    while (a < lim && status < MODEL_ERROR) {
        double b = fmin(grid(h, s, n), lim), next = c->m.next_event_time;
        bool timed = next > t + a + tol && next <= t + b + tol, hit;
        if (timed && next < t + b - tol)
            b = next - t;
        status = worst(status, rk4(c, t, a, b - a, x, xn));
        if (status < MODEL_ERROR)
            status = worst(status, indicators_at(c, t, b, xn, z1));
        hit = status < MODEL_ERROR && crossed(z0, z1);
        if (hit) {
            status = worst(status, bisect(c, t, a, &b, x, z0, xn, z1));
            timed = false;
        }
        if (status >= MODEL_ERROR)
            return status;
        event_time = timed ? next : t + b;
        if (b >= grid(h, s, n))
            s++;
        a = b;
        memcpy(x, xn, sizeof x);
        if (hit || timed) {
            if (stop_at == CORE_EVENTS_STOP || (stop_at == CORE_EVENTS_AT_END && a >= h)
                || (intermediate && intermediate(context, event_time, true) <= event_time + tol)) {
                *event = true;
                break;
            }
            c->m.time = event_time;
            status = worst(status, evaluate_now(c));
            if (status < MODEL_ERROR) {
                bool changed;
                double next_time;
                status = worst(status, core_event(c, &changed, &next_time));
            }
            core_get_states(c, x);
            if (status < MODEL_ERROR)
                status = worst(status, indicators_at(c, t, a, x, z0));
        } else {
            memcpy(z0, z1, sizeof z0);
            if (a < lim && intermediate) {
                double stop = intermediate(context, t + a, false);
                if (stop <= t + a + tol) {
                    event_time = t + a;
                    break;
                }
                if (stop < t + lim)
                    lim = stop - t;
            }
        }
    }
    if (status >= MODEL_ERROR)
        return status;
    set_inputs_at(c, a);
    core_set_states(c, x);
    c->m.time = a < lim ? event_time : lim < h ? t + lim : (*event && event_time < t + h ? event_time : t + h);
    status = worst(status, evaluate_now(c));
    for (int i = 0; i < MODEL_N_REAL_INPUTS; i++)
        c->input_slope[i] = 0.0;
    *reached = c->m.time;
    *early = a < h;
    return status;
}
#endif

int core_set_input_slope(ModelCore *c, unsigned int vr, double slope)
{
    for (int i = 0; i < MODEL_N_REAL_INPUTS; i++) {
        if (MODEL_REAL_INPUT_VRS[i] == vr) {
            c->input_slope[i] = slope;
            return MODEL_OK;
        }
    }
    snprintf(c->m.message, MODEL_MESSAGE_SIZE, "value reference %u is not a Real input", vr);
    return MODEL_ERROR;
}

void core_get_states(const ModelCore *c, double x[])
{
    for (int i = 0; i < MODEL_N_STATES; i++)
        x[i] = *(const double *)((const char *)&c->m + MODEL_STATE_OFFSETS[i]);
}

void core_set_states(ModelCore *c, const double x[])
{
    for (int i = 0; i < MODEL_N_STATES; i++)
        *field(&c->m, MODEL_STATE_OFFSETS[i]) = x[i];
    c->dirty = true;
}

int core_get_derivatives(ModelCore *c, double dx[])
{
    int status = core_evaluate(c);
    for (int i = 0; i < MODEL_N_STATES; i++)
        dx[i] = *field(&c->m, MODEL_DERIVATIVE_OFFSETS[i]);
    return status;
}

#if MODEL_HAS_DIRECTIONAL
/* The role of a variable in a directional derivative: a known is a continuous state or a Real input, an unknown
 * a state derivative or an output.  `offsets`: MODEL_STATE_OFFSETS or MODEL_DERIVATIVE_OFFSETS. */
static bool among(const size_t offsets[], const ModelVariableInfo *info)
{
    for (int i = 0; i < MODEL_N_STATES; i++)
        if (offsets[i] == info->offset)
            return true;
    return false;
}
#endif

int core_directional(ModelCore *c, const char *fn, const unsigned int unknowns[], size_t n_unknowns,
                     const unsigned int knowns[], size_t n_knowns, const double seed[], double sensitivity[])
{
#if MODEL_HAS_DIRECTIONAL
    Model d;
    int status;
    if ((n_unknowns && (!unknowns || !sensitivity)) || (n_knowns && (!knowns || !seed))) {
        snprintf(c->m.message, MODEL_MESSAGE_SIZE, "%s: NULL argument", fn);
        return CORE_REJECTED;
    }
    memset(&d, 0, sizeof d);
    for (size_t i = 0; i < n_knowns; i++) {
        const ModelVariableInfo *info = core_find(knowns[i]);
        if (!info || info->type != MODEL_REAL
            || !(among(MODEL_STATE_OFFSETS, info) || info->causality == MODEL_INPUT)) {
            snprintf(c->m.message, MODEL_MESSAGE_SIZE, "%s: known value reference %u (%s) is not a continuous "
                     "state or a Real input", fn, knowns[i], info ? info->name : "unknown");
            return CORE_REJECTED;
        }
        *field(&d, info->offset) += seed[i];
    }
    for (size_t i = 0; i < n_unknowns; i++) {
        const ModelVariableInfo *info = core_find(unknowns[i]);
        if (!info || info->type != MODEL_REAL
            || !(among(MODEL_DERIVATIVE_OFFSETS, info) || info->causality == MODEL_OUTPUT)) {
            snprintf(c->m.message, MODEL_MESSAGE_SIZE, "%s: unknown value reference %u (%s) is not a state "
                     "derivative or a Real output", fn, unknowns[i], info ? info->name : "unknown");
            return CORE_REJECTED;
        }
    }
    status = core_evaluate(c);   /* the point: outputs and locals up to date */
    if (status < MODEL_ERROR)
        status = worst(status, model_directional(&c->m, &d));
    for (size_t i = 0; i < n_unknowns && status < MODEL_ERROR; i++)
        sensitivity[i] = *field(&d, core_find(unknowns[i])->offset);
    return status;
#else
    (void)unknowns; (void)n_unknowns; (void)knowns; (void)n_knowns; (void)seed; (void)sensitivity;
    snprintf(c->m.message, MODEL_MESSAGE_SIZE, "%s: directional derivatives are not provided by this FMU", fn);
    return CORE_REJECTED;
#endif
}

int core_get_event_indicators(ModelCore *c, double z[])
{
    int status = core_evaluate(c);
    for (int i = 0; i < MODEL_N_EVENT_INDICATORS; i++)
        z[i] = *field(&c->m, MODEL_EVENT_INDICATOR_OFFSETS[i]);
    return status;
}

int core_event(ModelCore *c, bool *states_changed, double *next_time)
{
    int status = core_evaluate(c);
    *states_changed = false;
#if MODEL_HAS_EVENTS
    if (status < MODEL_ERROR) {
        status = worst(status, model_event(&c->m));
        c->m.step_event = false;
        *states_changed = true;   /* model_event may re-initialise states (a bounce): say so, always */
        c->dirty = true;
        if (status < MODEL_ERROR)
            status = worst(status, core_evaluate(c));
    }
#endif
    *next_time = c->m.next_event_time;
    return status;
}

/* FMU state snapshots ------------------------------------------------------------------------ */
static int state_error(ModelCore *c, const char *fn, const char *what)
{
    snprintf(c->m.message, MODEL_MESSAGE_SIZE, "%s: %s", fn, what);
    return MODEL_ERROR;
}

static int state_alloc(ModelCore *c, const char *fn, void **state)
{
    if (!*state && !(*state = malloc(sizeof(ModelCore))))
        return state_error(c, fn, "out of memory");
    return MODEL_OK;
}

int core_state_save(ModelCore *c, const char *fn, void **state)
{
    if (!state)
        return state_error(c, fn, "NULL argument");
    if (state_alloc(c, fn, state) != MODEL_OK)
        return MODEL_ERROR;
    memcpy(*state, c, sizeof(ModelCore));
    return MODEL_OK;
}

int core_state_restore(ModelCore *c, const char *fn, const void *state)
{
    if (!state)
        return state_error(c, fn, "NULL state");
    memcpy(c, state, sizeof(ModelCore));
    return MODEL_OK;
}

void core_state_free(void **state)
{
    if (state) {
        free(*state);
        *state = NULL;
    }
}

size_t core_state_size(void) { return sizeof(ModelCore); }

int core_state_serialize(ModelCore *c, const char *fn, const void *state, unsigned char *buf, size_t size)
{
    if (!state || !buf || size < sizeof(ModelCore))
        return state_error(c, fn, "bad arguments");
    memcpy(buf, state, sizeof(ModelCore));
    return MODEL_OK;
}

int core_state_deserialize(ModelCore *c, const char *fn, const unsigned char *buf, size_t size, void **state)
{
    if (!state || !buf || size != sizeof(ModelCore))
        return state_error(c, fn, "bad arguments");
    if (state_alloc(c, fn, state) != MODEL_OK)
        return MODEL_ERROR;
    memcpy(*state, buf, sizeof(ModelCore));
    return MODEL_OK;
}
