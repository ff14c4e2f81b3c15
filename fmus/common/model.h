/*
 * model.h -- the C model API shared by every FMU in this project.
 *
 * A model is one folder (fmus/<name>/ for built-in models) with two files:
 *
 *   model.toml   what the model exposes (reference below; example: tests/fmus/first_order_lag).
 *   model.c      the physics, written against this header only.  No FMI types, no globals,
 *                no allocation: everything lives in the `Model` struct the glue hands you.
 *                Every other .c file in the folder is compiled and linked too, and .h files
 *                are shipped, so helpers may live next to model.c.
 *
 * model.toml reference
 *
 *   [model]       name         modelIdentifier, a C identifier (default: the folder name)
 *                 description  free text
 *                 n_substeps   default of the Integer parameter n_substeps (>= 1, default 1)
 *                 max_substep  default of the Real parameter max_substep in s (0 = no limit)
 *                 step_hook    true: model.c also defines model_step_end (co-simulation only)
 *                 events       true: model.c also defines model_event (model exchange only: the FMU
 *                              gets no co-simulation interface, unless:)
 *                 co_simulation_events  true (with events): FMI 3.0 co-simulation too, with event mode,
 *                              early return and intermediate update (hasEventMode and
 *                              providesIntermediateUpdate); FMI 2.0 stays model exchange only
 *                 directional_derivatives  true: model.c also defines model_directional; the FMU then
 *                              provides directional derivatives (fmi2GetDirectionalDerivative /
 *                              fmi3GetDirectionalDerivative), which an importer uses for the Jacobian
 *   [experiment]  start, stop, step     DefaultExperiment
 *   [[variables]] one table per scalar variable, in the order they appear in the XML:
 *                 name           FMI name; "der(x)" and "a.b" are fine (structured naming)
 *                 valueReference optional; numbered from 1 in order when absent (0 is `time`)
 *                 causality      parameter | calculatedParameter | input | output | local
 *                 variability    default: fixed for parameters, continuous for Real, discrete else
 *                 type           Real (Float64) | Integer (Int32) | Boolean, default Real
 *                 start          required for parameters and inputs; an output/local with a start
 *                                is initial="exact", without one initial="calculated"
 *                 initial        override the rule above
 *                 unit, description, min, max
 *                 derivative_of  on a local Real: this is the derivative of the named variable,
 *                                which becomes a continuous state (declare states as output/local)
 *                 depends_on     on an output: the inputs (and states) it depends on directly;
 *                                [] = no direct feedthrough; omitted = depends on everything.
 *                                This is what the master uses to find algebraic loops.
 *                 c_name         the struct field name, if the default below does not suit
 *                 event_indicator true on a continuous Real output/local that model_outputs computes:
 *                                a state event where it crosses zero (needs events = true)
 *                 clocks         on a discrete variable: the clocks it belongs to (names)
 *   a Clock (type = "Clock", FMI 3.0 with co_simulation_events): causality input or output,
 *                 interval_variability constant | fixed | calculated | tunable | changing | countdown |
 *                                triggered; interval, shift (s) and priority as the XML's intervalDecimal,
 *                                shiftDecimal and priority.  Its bool field is true while it ticks: an input
 *                                clock during the fmi3UpdateDiscreteStates (model_event) after fmi3SetClock; an
 *                                output clock model_event sets reads true once through fmi3GetClock (or until
 *                                fmi3EnterStepMode).  The double field <name>_interval is what
 *                                fmi3GetIntervalDecimal reports ("changed" once per new value; a countdown clock
 *                                ticks once per interval >= 0 model_event sets there, 0: at that instant; it
 *                                reads CLOCK_UNSET, negative, while none is set)
 *
 * The builder (fmus/build.py) generates `model_variables.h` from model.toml.  It defines
 *
 *   typedef struct Model {
 *       double time;                 current time (the stage time inside an RK4 step)
 *       double <name>;               one field per Real variable     (Float64 in FMI 3)
 *       int    <name>;               one field per Integer variable  (Int32 in FMI 3)
 *       bool   <name>;               one field per Boolean variable
 *       int    n_substeps;           co-simulation: minimum RK4 sub-steps per communication step
 *       double max_substep;          co-simulation: largest RK4 sub-step (0 = no limit)
 *       char   message[...];         filled by model_fail()/model_warn(), logged by the glue
 *       bool   terminate;            set it (in model_outputs or model_step_end) to end the simulation:
 *                                    co-simulation completes the step and asks the importer to stop
 *                                    (FMI 2.0: fmi2DoStep returns fmi2Discard, fmi2Terminated is true;
 *                                    FMI 3.0: terminateSimulation); model exchange reports it from
 *                                    completedIntegratorStep and the discrete-state update
 *       double next_event_time;      model exchange with events: the next time event, set by
 *                                    model_event (a value <= time: none)
 *       bool   step_event;           model exchange with events: set in model_outputs to ask for event
 *                                    mode at the next completed integrator step (cleared after model_event)
 *   } Model;
 *
 * Field names are the variable names with every run of characters that are not letters, digits
 * or underscores replaced by one '_', trailing '_' dropped ("der(x)" -> der_x, "piston.x" ->
 * piston_x), or `c_name` if model.toml gives one.  Fields start at the model.toml start values
 * (zero when there is none).  Variables named `time`, `n_substeps`, `max_substep`, `message`,
 * `terminate` are reserved.
 *
 * model.c implements three functions.  Each returns MODEL_OK, or the result of model_warn()
 * (simulation continues, the message is logged) or model_fail() (the FMI call returns an error):
 *
 *   int model_initialize(Model *m);
 *       Called in initialisation mode (at the latest by fmi2ExitInitializationMode /
 *       fmi3ExitInitializationMode), after the importer set parameters, inputs and start values.
 *       Check parameters, compute calculated parameters and set the initial states from
 *       parameters (e.g. m->y = m->y0).  It may run more than once (whenever the importer reads
 *       values during initialisation), so it must be idempotent: assign, never accumulate.
 *
 *   int model_outputs(Model *m);
 *       Compute outputs and local (algebraic) variables from m->time, states, inputs and parameters.
 *
 *   int model_derivatives(Model *m);
 *       Compute every state derivative field.  The glue always calls model_outputs() first at the
 *       same time/state/input, so locals computed there may be used here.
 *
 * A model whose model.toml sets `step_hook = true` in [model] also implements
 *
 *   int model_step_end(Model *m);
 *       Called at the end of every co-simulation communication step, after outputs are updated;
 *       for discrete-time logic (counters, sampled controllers).  Such a model is co-simulation
 *       only (no model-exchange interface is generated).
 *
 * A model whose model.toml sets `events = true` in [model] also implements
 *
 *   int model_event(Model *m);
 *       Called in event mode (fmi2NewDiscreteStates / fmi3UpdateDiscreteStates, also once right after
 *       initialisation), at a zero crossing of an event indicator or at next_event_time: update discrete
 *       variables, re-initialise states (a bounce), set next_event_time.  The glue reports the continuous
 *       states as changed after every call.
 *
 * In FMI 3.0 co-simulation (co_simulation_events) each RK4 sub-step ends at next_event_time, and where an
 * event indicator crosses zero the glue bisects the crossing to the last bit of time (RK4 from the sub-step's
 * start, so a polynomial motion of degree <= 4 gives its exact root). There model_event runs inside the step
 * (eventModeUsed = false), or fmi3DoStep stops: at any event with earlyReturnAllowed (early return,
 * eventHandlingNeeded), else at an event at the step's end only; the importer then calls
 * fmi3EnterEventMode / fmi3UpdateDiscreteStates (model_event) / fmi3EnterStepMode.
 *
 * A model whose model.toml sets `directional_derivatives = true` in [model] also implements
 *
 *   int model_directional(const Model *m, Model *d);
 *       The linearisation at the point m (evaluated: outputs, locals and derivatives are current).  d holds
 *       a seed on the continuous states and Real inputs (every other field zero); set every derivative
 *       field and every output field of d to its directional derivative, e.g. for x' = mu (1 - x^2) v - x:
 *       d->der_v = mu * (1 - m->x * m->x) * d->v - (2 * mu * m->x * m->v + 1) * d->x.  An output that is a
 *       state needs nothing: its field already holds its seed.  Give the derivatives and outputs
 *       `depends_on` in model.toml, so that the ModelStructure states the sparsity an importer may use.
 *
 * What the glue does for you: FMI 2.0 and 3.0 entry points, value references, the state machine,
 * state save/restore (a struct copy, so keep everything in the struct), logging, and in
 * co-simulation a fixed-step classical RK4 with n = max(n_substeps, ceil(h / max_substep)) equal
 * sub-steps per communication step of size h (n_substeps = 1 and max_substep = 0 make a step exactly
 * one RK4 step).  Real inputs are held constant over a step unless the importer set input
 * derivatives (FMI 2.0 fmi2SetRealInputDerivatives, first order), in which case
 * u(t) = u0 + du * (t - t_step_start) at every stage; the derivatives apply to the next step only,
 * after which the input holds its extrapolated end value u0 + du * h.  FMI 3.0 has no input
 * derivatives in co-simulation (the standard removed fmi3SetInputDerivatives), so there inputs are
 * always held.
 */
#ifndef COSIM_MODEL_H
#define COSIM_MODEL_H

#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>

#define MODEL_MESSAGE_SIZE 512

#define MODEL_OK 0
#define MODEL_WARNING 1
#define MODEL_DISCARD 2   /* the step could not be completed; the instance stays usable */
#define MODEL_ERROR 3
#define MODEL_FATAL 4     /* every instance of the model is unusable */

#include "model_variables.h"

int model_initialize(Model *m);
int model_outputs(Model *m);
int model_derivatives(Model *m);
#if MODEL_HAS_STEP_HOOK
int model_step_end(Model *m);
#endif
#if MODEL_HAS_EVENTS
int model_event(Model *m);
#endif
#if MODEL_HAS_DIRECTIONAL
int model_directional(const Model *m, Model *d);
#endif

/* Record a printf-style message and return MODEL_ERROR:  return model_fail(m, "T = %g must be > 0", m->T); */
static inline int model_fail(Model *m, const char *format, ...)
{
    va_list args;
    va_start(args, format);
    vsnprintf(m->message, MODEL_MESSAGE_SIZE, format, args);
    va_end(args);
    return MODEL_ERROR;
}

/* Record a printf-style message and return MODEL_WARNING (the call succeeds with a warning). */
static inline int model_warn(Model *m, const char *format, ...)
{
    va_list args;
    va_start(args, format);
    vsnprintf(m->message, MODEL_MESSAGE_SIZE, format, args);
    va_end(args);
    return MODEL_WARNING;
}

#endif
