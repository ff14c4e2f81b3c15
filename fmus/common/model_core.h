/*
 * model_core.h -- the FMI-independent half of the glue, shared by fmi2_glue.c and fmi3_glue.c:
 * the data of one instance (a Model plus integrator scratch space), the lifecycle phase, value
 * lookup by value reference, lazy evaluation of the model and the fixed-step RK4 of do_step.
 *
 * Everything an instance owns lives in ModelCore, so an FMU state is a plain copy of it.
 */
#ifndef COSIM_MODEL_CORE_H
#define COSIM_MODEL_CORE_H

#define MODEL_GLUE
#include "model.h"

/* Lifecycle phases as bit flags so that each FMI call can list the phases it is allowed in. */
typedef enum {
    PHASE_INSTANTIATED   = 1 << 0,
    PHASE_INITIALIZATION = 1 << 1,
    PHASE_STEP           = 1 << 2,   /* co-simulation step mode */
    PHASE_EVENT          = 1 << 3,   /* model exchange event mode */
    PHASE_CONTINUOUS     = 1 << 4,   /* model exchange continuous-time mode */
    PHASE_TERMINATED     = 1 << 5,
    PHASE_ERROR          = 1 << 6
} Phase;

#define PHASES_INITIALIZED (PHASE_STEP | PHASE_EVENT | PHASE_CONTINUOUS)
#define PHASES_ANY 0x7f

typedef struct {
    Model m;
    int phase;
    bool dirty;                                  /* values changed since the last evaluation */
    double input_slope[MODEL_N_REAL_INPUTS + 1]; /* du/dt set by the importer for the next step */
    double input_start[MODEL_N_REAL_INPUTS + 1];
} ModelCore;

/* Put the instance in its just-instantiated state: start values, no input derivatives. */
void core_reset(ModelCore *c);

/* The variable with value reference `vr`, or NULL. */
const ModelVariableInfo *core_find(unsigned int vr);

/* Look a variable up for reading/writing with the expected type; NULL and a message in c->m.message
 * when the reference is unknown, the type is wrong or (for writing) the phase forbids setting it. */
const ModelVariableInfo *core_lookup(ModelCore *c, unsigned int vr, ModelType type, bool for_write);

/* Address of a variable's value inside the Model struct. */
void *core_value(ModelCore *c, const ModelVariableInfo *info);

/* Bring outputs, locals and derivatives up to date (calls model_initialize during initialisation). */
int core_evaluate(ModelCore *c);

/* End initialisation: evaluate with model_initialize once more and switch to `next_phase`. */
int core_exit_initialization(ModelCore *c, int next_phase);

/* Co-simulation: advance from t to t + h with RK4 sub-steps, honouring input slopes. */
int core_do_step(ModelCore *c, double t, double h);

#if MODEL_HAS_EVENTS
/* Called by core_do_step_events at each sub-step's end and at each event (at_event), the importer's intermediate
 * update at `time`: where it asks the step to end, time itself to end it now, a later
 * time to integrate up to that one and end there, INFINITY (or any time past the step) to go on. */
typedef double (*CoreIntermediate)(void *context, double time, bool at_event);

/* Where core_do_step_events stops at an event: never (model_event handles it inside the step), only at the step's
 * end, or at every event (early return). */
enum { CORE_EVENTS_INSIDE, CORE_EVENTS_AT_END, CORE_EVENTS_STOP };

/* Co-simulation of a model with events: RK4 sub-steps as core_do_step, each ended at a time event
 * (next_event_time) and, where an event indicator crosses zero, at the crossing bisected to the last bit of time.
 * An event stops the step there as `stop_at` says (or where `intermediate` asks for it): *event is true and the
 * model is at the event, before model_event; else model_event handles it and the step goes on. *reached is the
 * time the step ended at, *early whether that is before t + h. */
int core_do_step_events(ModelCore *c, double t, double h, int stop_at, CoreIntermediate intermediate,
                        void *context, bool *event, bool *early, double *reached);
#endif

/* Set the slope of the real input `vr` for the next step; MODEL_ERROR if `vr` is not a real input. */
int core_set_input_slope(ModelCore *c, unsigned int vr, double slope);

/* Model exchange helpers. */
void core_get_states(const ModelCore *c, double x[]);
void core_set_states(ModelCore *c, const double x[]);
int core_get_derivatives(ModelCore *c, double dx[]);

/* Returned where a call's arguments are wrong (the message says which): the glue rejects the call and the
 * instance stays usable. */
#define CORE_REJECTED (-1)

/* Directional derivatives (model.toml: directional_derivatives = true, model_directional in model.c): the
 * sensitivities of `unknowns` (state derivatives, outputs) to the seed on `knowns` (states, Real inputs) at the
 * current point; CORE_REJECTED naming the variable for anything else, or where the model provides none. */
int core_directional(ModelCore *c, const char *fn, const unsigned int unknowns[], size_t n_unknowns,
                     const unsigned int knowns[], size_t n_knowns, const double seed[], double sensitivity[]);

/* Model exchange events: the event indicators (the variables model.toml marks event_indicator), and the
 * event-mode update (model_event when the model has events).  *next_time is the next time event, or a value
 * <= the current time when there is none. */
int core_get_event_indicators(ModelCore *c, double z[]);
int core_event(ModelCore *c, bool *states_changed, double *next_time);

/* FMU state snapshots: a snapshot is a copy of the whole core.  Each returns MODEL_OK, or MODEL_ERROR
 * with a message naming `fn` in c->m.message.  `*state` NULL: a new snapshot is allocated. */
int core_state_save(ModelCore *c, const char *fn, void **state);
int core_state_restore(ModelCore *c, const char *fn, const void *state);
void core_state_free(void **state);
size_t core_state_size(void);
int core_state_serialize(ModelCore *c, const char *fn, const void *state, unsigned char *buf, size_t size);
int core_state_deserialize(ModelCore *c, const char *fn, const unsigned char *buf, size_t size, void **state);

/* Mark that a value changed so the next read re-evaluates the model. */
static inline void core_touch(ModelCore *c) { c->dirty = true; }

#endif
