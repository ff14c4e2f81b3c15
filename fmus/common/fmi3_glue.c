/*
 * fmi3_glue.c -- FMI 3.0 model exchange and co-simulation entry points for any model.c.
 *
 * Maps the FMI 3.0 calls onto model_core, like fmi2_glue.c does for FMI 2.0. Supported variable
 * types are Float64, Int32 and Boolean (scalars); the other getters and setters exist because the
 * standard requires every symbol, and fail for any value reference. A model with events (model.toml
 * co_simulation_events) has event mode, early return and intermediate update in co-simulation
 * (core_do_step_events); the others have none. Scheduled execution is not provided.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "model_core.h"

#define NAME_SIZE 128

typedef enum { KIND_MODEL_EXCHANGE, KIND_CO_SIMULATION, KIND_SCHEDULED_EXECUTION } Kind;

typedef struct {
    ModelCore core;
    Kind kind;
    char name[NAME_SIZE];
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log;
    bool logging_on;
    bool event_mode_used;       /* co-simulation: the importer handles events in event mode */
    bool early_return_allowed;  /* co-simulation: fmi3DoStep may stop at an event before its end */
    fmi3IntermediateUpdateCallback intermediate_update;
    double reported[MODEL_N_CLOCKS + 1];   /* the interval fmi3GetIntervalDecimal last said changed, per clock */
    fmi3ClockUpdateCallback clock_update;  /* scheduled execution: an output clock ticked or an interval changed */
} Instance;

static fmi3Status to_status(int status)
{
    switch (status) {
    case MODEL_OK: return fmi3OK;
    case MODEL_WARNING: return fmi3Warning;
    case MODEL_DISCARD: return fmi3Discard;
    case MODEL_FATAL: return fmi3Fatal;
    default: return fmi3Error;
    }
}

static void log_message(Instance *inst, fmi3Status status, const char *message)
{
    if (!inst->log || (!inst->logging_on && status == fmi3OK))
        return;
    inst->log(inst->environment, status, status >= fmi3Error ? "logStatusError" : "logAll", message);
}

/* Log and clear the model's message; an error also moves the instance to the error phase. */
static fmi3Status finish(Instance *inst, int model_status)
{
    fmi3Status status = to_status(model_status);
    if (inst->core.m.message[0]) {
        log_message(inst, status, inst->core.m.message);
        inst->core.m.message[0] = '\0';
    }
    if (status >= fmi3Error)
        inst->core.phase = PHASE_ERROR;
    return status;
}

static bool allowed(Instance *inst, const char *function, int phases)
{
    if (!inst)
        return false;
    if (inst->core.phase & phases)
        return true;
    snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE, "%s must not be called in the current state", function);
    log_message(inst, fmi3Error, inst->core.m.message);
    inst->core.m.message[0] = '\0';
    return false;
}

/* A bad argument: log it, return fmi3Error, keep the instance usable. */
static fmi3Status reject(Instance *inst)
{
    log_message(inst, fmi3Error, inst->core.m.message);
    inst->core.m.message[0] = '\0';
    return fmi3Error;
}

static fmi3Status unsupported(Instance *inst, const char *function)
{
    if (!inst)
        return fmi3Error;
    snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE, "%s is not supported by this FMU", function);
    return reject(inst);
}

#define GET_PHASES (PHASE_INITIALIZATION | PHASES_INITIALIZED | PHASE_TERMINATED | PHASE_ERROR)
#define SET_PHASES (PHASE_INSTANTIATED | PHASE_INITIALIZATION | PHASES_INITIALIZED)

/* common ------------------------------------------------------------------------------------- */
const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    Instance *inst = instance;
    (void)nCategories;
    (void)categories;
    if (!allowed(inst, "fmi3SetDebugLogging", PHASES_ANY))
        return fmi3Error;
    inst->logging_on = loggingOn;
    return fmi3OK;
}

static Instance *instantiate(Kind kind, fmi3String instanceName, fmi3String token, fmi3Boolean loggingOn,
                             fmi3InstanceEnvironment environment, fmi3LogMessageCallback log)
{
    Instance *inst;
    if (!instanceName || !token)
        return NULL;
    if (strcmp(token, MODEL_INSTANTIATION_TOKEN) != 0) {
        if (log)
            log(environment, fmi3Error, "logStatusError", "instantiation token does not match this binary");
        return NULL;
    }
    if (kind == KIND_MODEL_EXCHANGE && MODEL_HAS_STEP_HOOK) {
        if (log)
            log(environment, fmi3Error, "logStatusError", "this model supports co-simulation only");
        return NULL;
    }
    inst = calloc(1, sizeof *inst);
    if (!inst)
        return NULL;
    core_reset(&inst->core);
    inst->kind = kind;
    snprintf(inst->name, NAME_SIZE, "%s", instanceName);
    inst->environment = environment;
    inst->log = log;
    inst->logging_on = loggingOn;
    return inst;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)resourcePath;
    (void)visible;
    return instantiate(KIND_MODEL_EXCHANGE, instanceName, instantiationToken, loggingOn, instanceEnvironment,
                       logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    Instance *inst;
    (void)resourcePath; (void)visible; (void)requiredIntermediateVariables; (void)nRequiredIntermediateVariables;
    inst = instantiate(KIND_CO_SIMULATION, instanceName, instantiationToken, loggingOn, instanceEnvironment,
                       logMessage);
    if (inst && MODEL_HAS_EVENTS) {
        inst->event_mode_used = eventModeUsed;
        inst->early_return_allowed = earlyReturnAllowed;
        inst->intermediate_update = intermediateUpdate;
    }
    return inst;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    Instance *inst;
    (void)resourcePath; (void)visible; (void)lockPreemption; (void)unlockPreemption;
    if (MODEL_N_CLOCKS == 0) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError", "scheduled execution needs clocks");
        return NULL;
    }
    inst = instantiate(KIND_SCHEDULED_EXECUTION, instanceName, instantiationToken, loggingOn, instanceEnvironment,
                       logMessage);
    if (inst)
        inst->clock_update = clockUpdate;
    return inst;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    free(instance);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    Instance *inst = instance;
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!allowed(inst, "fmi3EnterInitializationMode", PHASE_INSTANTIATED))
        return fmi3Error;
    inst->core.m.time = startTime;
    inst->core.phase = PHASE_INITIALIZATION;
    core_touch(&inst->core);
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    Instance *inst = instance;
    fmi3Status status;
    bool changed;
    double next;
    if (!allowed(inst, "fmi3ExitInitializationMode", PHASE_INITIALIZATION))
        return fmi3Error;
    /* co-simulation goes to step mode, or to event mode where the importer handles the events */
    /* scheduled execution: PHASE_STEP stands for clock activation mode */
    status = finish(inst, core_exit_initialization(&inst->core, inst->kind == KIND_SCHEDULED_EXECUTION ||
                                                   (inst->kind == KIND_CO_SIMULATION && !inst->event_mode_used)
                                                   ? PHASE_STEP : PHASE_EVENT));
    if (MODEL_HAS_EVENTS && inst->kind == KIND_CO_SIMULATION && !inst->event_mode_used && status <= fmi3Warning) {
        fmi3Status initial = finish(inst, core_event(&inst->core, &changed, &next));   /* the initial event */
        status = initial > status ? initial : status;
    }
    return status;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    Instance *inst = instance;
    if (!allowed(inst, "fmi3EnterEventMode", inst && inst->kind == KIND_CO_SIMULATION ?
                 (inst->event_mode_used ? PHASE_STEP | PHASE_EVENT : 0) : PHASE_EVENT | PHASE_CONTINUOUS))
        return fmi3Error;
    inst->core.phase = PHASE_EVENT;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    Instance *inst = instance;
    if (!allowed(inst, "fmi3Terminate", PHASES_INITIALIZED | PHASE_INITIALIZATION))
        return fmi3Error;
    inst->core.phase = PHASE_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    Instance *inst = instance;
    if (!allowed(inst, "fmi3Reset", PHASES_ANY))
        return fmi3Error;
    core_reset(&inst->core);
    return fmi3OK;
}

/* values ------------------------------------------------------------------------------------- */
static fmi3Status prepare(Instance *inst, const char *function, bool for_write, size_t nvr, const void *vr,
                          const void *values, size_t nValues)
{
    if (!allowed(inst, function, for_write ? SET_PHASES : GET_PHASES))
        return fmi3Error;
    if (nvr > 0 && (!vr || !values)) {
        snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE, "%s: NULL argument", function);
        return reject(inst);
    }
    if (nValues != nvr) {
        snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE, "%s: %zu values for %zu scalar variables", function,
                 nValues, nvr);
        return reject(inst);
    }
    if (for_write || (inst->core.phase & (PHASE_TERMINATED | PHASE_ERROR)))
        return fmi3OK;
    return finish(inst, core_evaluate(&inst->core));
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues)
{
    Instance *inst = instance;
    fmi3Status status = prepare(inst, "fmi3GetFloat64", false, nvr, vr, values, nValues);
    for (size_t i = 0; i < nvr && status <= fmi3Warning; i++) {
        const ModelVariableInfo *info = core_lookup(&inst->core, vr[i], MODEL_REAL, false);
        if (!info)
            return reject(inst);
        values[i] = *(double *)core_value(&inst->core, info);
    }
    return status;
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 values[],
                        size_t nValues)
{
    Instance *inst = instance;
    fmi3Status status = prepare(inst, "fmi3GetInt32", false, nvr, vr, values, nValues);
    for (size_t i = 0; i < nvr && status <= fmi3Warning; i++) {
        const ModelVariableInfo *info = core_lookup(&inst->core, vr[i], MODEL_INTEGER, false);
        if (!info)
            return reject(inst);
        values[i] = *(int *)core_value(&inst->core, info);
    }
    return status;
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean values[],
                          size_t nValues)
{
    Instance *inst = instance;
    fmi3Status status = prepare(inst, "fmi3GetBoolean", false, nvr, vr, values, nValues);
    for (size_t i = 0; i < nvr && status <= fmi3Warning; i++) {
        const ModelVariableInfo *info = core_lookup(&inst->core, vr[i], MODEL_BOOLEAN, false);
        if (!info)
            return reject(inst);
        values[i] = *(bool *)core_value(&inst->core, info);
    }
    return status;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues)
{
    Instance *inst = instance;
    fmi3Status status = prepare(inst, "fmi3SetFloat64", true, nvr, vr, values, nValues);
    for (size_t i = 0; i < nvr && status == fmi3OK; i++) {
        const ModelVariableInfo *info = core_lookup(&inst->core, vr[i], MODEL_REAL, true);
        if (!info)
            return reject(inst);
        *(double *)core_value(&inst->core, info) = values[i];
    }
    core_touch(&inst->core);
    return status;
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int32 values[], size_t nValues)
{
    Instance *inst = instance;
    fmi3Status status = prepare(inst, "fmi3SetInt32", true, nvr, vr, values, nValues);
    for (size_t i = 0; i < nvr && status == fmi3OK; i++) {
        const ModelVariableInfo *info = core_lookup(&inst->core, vr[i], MODEL_INTEGER, true);
        if (!info)
            return reject(inst);
        *(int *)core_value(&inst->core, info) = values[i];
    }
    core_touch(&inst->core);
    return status;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues)
{
    Instance *inst = instance;
    fmi3Status status = prepare(inst, "fmi3SetBoolean", true, nvr, vr, values, nValues);
    for (size_t i = 0; i < nvr && status == fmi3OK; i++) {
        const ModelVariableInfo *info = core_lookup(&inst->core, vr[i], MODEL_BOOLEAN, true);
        if (!info)
            return reject(inst);
        *(bool *)core_value(&inst->core, info) = values[i];
    }
    core_touch(&inst->core);
    return status;
}

/* Types this glue has no variables of: fine for zero value references, an error otherwise. */
static fmi3Status no_such_type(Instance *inst, const char *function, size_t nvr)
{
    if (!inst)
        return fmi3Error;
    if (nvr == 0)
        return fmi3OK;
    snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE, "%s: the model has no variables of this type", function);
    return reject(inst);
}

#define ABSENT_TYPE(T)                                                                                    \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3##T values[], \
                          size_t nValues)                                                                 \
    {                                                                                                     \
        (void)vr; (void)values; (void)nValues;                                                            \
        return no_such_type(instance, "fmi3Get" #T, nvr);                                                 \
    }                                                                                                     \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,               \
                          const fmi3##T values[], size_t nValues)                                         \
    {                                                                                                     \
        (void)vr; (void)values; (void)nValues;                                                            \
        return no_such_type(instance, "fmi3Set" #T, nvr);                                                 \
    }

ABSENT_TYPE(Float32)
ABSENT_TYPE(Int8)
ABSENT_TYPE(UInt8)
ABSENT_TYPE(Int16)
ABSENT_TYPE(UInt16)
ABSENT_TYPE(UInt32)
ABSENT_TYPE(Int64)
ABSENT_TYPE(UInt64)
ABSENT_TYPE(String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues)
{
    (void)vr; (void)valueSizes; (void)values; (void)nValues;
    return no_such_type(instance, "fmi3GetBinary", nvr);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
{
    (void)vr; (void)valueSizes; (void)values; (void)nValues;
    return no_such_type(instance, "fmi3SetBinary", nvr);
}

/* clocks --------------------------------------------------------------------------------------- */
static const ModelClockInfo *find_clock(Instance *inst, const char *function, fmi3ValueReference vr)
{
    for (int i = 0; i < MODEL_N_CLOCKS; i++)
        if (MODEL_CLOCKS[i].vr == vr)
            return &MODEL_CLOCKS[i];
    snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE, "%s: value reference %u is not a clock", function, vr);
    return NULL;
}

static bool *clock_flag(Instance *inst, const ModelClockInfo *clock)
{
    return (bool *)((char *)&inst->core.m + clock->active);
}

/* Clocks are active at one instant only: all off when the FMU leaves event mode. */
static void deactivate_clocks(Instance *inst, bool inputs_only)
{
    for (int i = 0; i < MODEL_N_CLOCKS; i++)
        if (MODEL_CLOCKS[i].input || !inputs_only)
            *clock_flag(inst, &MODEL_CLOCKS[i]) = false;
}

/* An output clock reads as active once (fmi3GetClock deactivates it). */
fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[])
{
    Instance *inst = instance;
    if (!allowed(inst, "fmi3GetClock", GET_PHASES))
        return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        const ModelClockInfo *clock = find_clock(inst, "fmi3GetClock", vr[i]);
        if (!clock)
            return reject(inst);
        values[i] = *clock_flag(inst, clock);
        if (!clock->input)
            *clock_flag(inst, clock) = false;
    }
    return fmi3OK;
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[])
{
    Instance *inst = instance;
    if (!allowed(inst, "fmi3SetClock", PHASE_EVENT))
        return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        const ModelClockInfo *clock = find_clock(inst, "fmi3SetClock", vr[i]);
        if (!clock)
            return reject(inst);
        if (!clock->input) {
            snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE, "fmi3SetClock: clock %u is an output clock", vr[i]);
            return reject(inst);
        }
        *clock_flag(inst, clock) = values[i];
    }
    core_touch(&inst->core);
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    (void)valueReference; (void)nDependencies;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies)
{
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies");
}

/* FMU state ---------------------------------------------------------------------------------- */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUstate)
{
    Instance *inst = instance;
    if (!allowed(inst, "fmi3GetFMUState", PHASES_ANY & ~PHASE_ERROR))
        return fmi3Error;
    return core_state_save(&inst->core, "fmi3GetFMUState", FMUstate) == MODEL_OK ? fmi3OK : reject(inst);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUstate)
{
    Instance *inst = instance;
    if (!allowed(inst, "fmi3SetFMUState", PHASES_ANY))
        return fmi3Error;
    return core_state_restore(&inst->core, "fmi3SetFMUState", FMUstate) == MODEL_OK ? fmi3OK : reject(inst);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUstate)
{
    Instance *inst = instance;
    if (!allowed(inst, "fmi3FreeFMUState", PHASES_ANY))
        return fmi3Error;
    core_state_free(FMUstate);
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUstate, size_t *size)
{
    Instance *inst = instance;
    (void)FMUstate;
    if (!allowed(inst, "fmi3SerializedFMUStateSize", PHASES_ANY))
        return fmi3Error;
    if (size)
        *size = core_state_size();
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUstate, fmi3Byte serializedState[], size_t size)
{
    Instance *inst = instance;
    if (!allowed(inst, "fmi3SerializeFMUState", PHASES_ANY))
        return fmi3Error;
    return core_state_serialize(&inst->core, "fmi3SerializeFMUState", FMUstate, (unsigned char *)serializedState, size) == MODEL_OK
               ? fmi3OK : reject(inst);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size, fmi3FMUState *FMUstate)
{
    Instance *inst = instance;
    if (!allowed(inst, "fmi3DeserializeFMUState", PHASES_ANY))
        return fmi3Error;
    return core_state_deserialize(&inst->core, "fmi3DeserializeFMUState", (const unsigned char *)serializedState, size, FMUstate)
               == MODEL_OK ? fmi3OK : reject(inst);
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
{
    Instance *inst = instance;
    if (!allowed(inst, "fmi3GetDirectionalDerivative", GET_PHASES & ~(PHASE_TERMINATED | PHASE_ERROR)))
        return fmi3Error;
    if (nSeed != nKnowns || nSensitivity != nUnknowns) {   /* every variable is a scalar */
        snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE, "fmi3GetDirectionalDerivative: %zu seeds for %zu knowns "
                 "and %zu sensitivities for %zu unknowns (all scalars)", nSeed, nKnowns, nSensitivity, nUnknowns);
        return reject(inst);
    }
    int status = core_directional(&inst->core, "fmi3GetDirectionalDerivative", unknowns, nUnknowns, knowns, nKnowns,
                                  seed, sensitivity);
    return status == CORE_REJECTED ? reject(inst) : finish(inst, status);
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "fmi3GetAdjointDerivative");
}

/* configuration mode and clocks: no structural parameters, no clocks -------------------------- */
fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) { return unsupported(instance, "fmi3EnterConfigurationMode"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) { return unsupported(instance, "fmi3ExitConfigurationMode"); }

/* A triggered clock's interval is not known; another's is "changed" the first time it is read (a countdown clock's
 * each time the model set one, 0 included: then it ticks once, that interval after now), "unchanged" after. */
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
{
    Instance *inst = instance;
    if (!allowed(inst, "fmi3GetIntervalDecimal", GET_PHASES))
        return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        const ModelClockInfo *clock = find_clock(inst, "fmi3GetIntervalDecimal", vr[i]);
        double *interval;
        size_t k;
        if (!clock)
            return reject(inst);
        k = (size_t)(clock - MODEL_CLOCKS);
        interval = (double *)((char *)&inst->core.m + clock->interval);
        intervals[i] = *interval;
        if (clock->kind == CLOCK_COUNTDOWN) {       /* one tick per interval set (>= 0), then unset again */
            qualifiers[i] = *interval >= 0.0 ? fmi3IntervalChanged : fmi3IntervalUnchanged;
            intervals[i] = *interval >= 0.0 ? *interval : 0.0;
            *interval = CLOCK_UNSET;
        } else if (clock->kind == CLOCK_TRIGGERED || !(*interval > 0.0)) {
            qualifiers[i] = clock->kind == CLOCK_TRIGGERED ? fmi3IntervalNotYetKnown : fmi3IntervalUnchanged;
        } else if (*interval != inst->reported[k]) {
            qualifiers[i] = fmi3IntervalChanged;
            inst->reported[k] = *interval;
        } else {
            qualifiers[i] = fmi3IntervalUnchanged;
        }
    }
    return fmi3OK;
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
{
    (void)vr; (void)counters; (void)resolutions; (void)qualifiers;
    return no_such_type(instance, "fmi3GetIntervalFraction", nvr);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 shifts[])
{
    Instance *inst = instance;
    if (!allowed(inst, "fmi3GetShiftDecimal", GET_PHASES))
        return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        const ModelClockInfo *clock = find_clock(inst, "fmi3GetShiftDecimal", vr[i]);
        if (!clock)
            return reject(inst);
        shifts[i] = clock->shift;
    }
    return fmi3OK;
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{
    (void)vr; (void)counters; (void)resolutions;
    return no_such_type(instance, "fmi3GetShiftFraction", nvr);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[])
{
    (void)vr; (void)intervals;
    return no_such_type(instance, "fmi3SetIntervalDecimal", nvr);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)vr; (void)counters; (void)resolutions;
    return no_such_type(instance, "fmi3SetIntervalFraction", nvr);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[])
{
    (void)vr; (void)shifts;
    return no_such_type(instance, "fmi3SetShiftDecimal", nvr);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)vr; (void)counters; (void)resolutions;
    return no_such_type(instance, "fmi3SetShiftFraction", nvr);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    Instance *inst = instance;
    if (!allowed(inst, "fmi3EvaluateDiscreteStates", PHASES_INITIALIZED))
        return fmi3Error;
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    Instance *inst = instance;
    if (!allowed(inst, "fmi3UpdateDiscreteStates", PHASE_EVENT))
        return fmi3Error;
    core_touch(&inst->core);   /* inputs set in event mode are seen by model_event */
    bool changed;
    double next;
    fmi3Status status = finish(inst, core_event(&inst->core, &changed, &next));
    deactivate_clocks(inst, true);   /* the input clocks' instant is handled; output clocks wait to be read */
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = fmi3False;
    if (terminateSimulation) *terminateSimulation = inst->core.m.terminate ? fmi3True : fmi3False;
    if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = fmi3False;
    if (valuesOfContinuousStatesChanged) *valuesOfContinuousStatesChanged = changed ? fmi3True : fmi3False;
    if (nextEventTimeDefined) *nextEventTimeDefined = next > inst->core.m.time ? fmi3True : fmi3False;
    if (nextEventTime) *nextEventTime = next > inst->core.m.time ? next : 0.0;
    return status;
}

/* model exchange ----------------------------------------------------------------------------- */
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    Instance *inst = instance;
    if (!allowed(inst, "fmi3EnterContinuousTimeMode", inst && inst->kind == KIND_MODEL_EXCHANGE ? PHASE_EVENT : 0))
        return fmi3Error;
    inst->core.phase = PHASE_CONTINUOUS;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    Instance *inst = instance;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!allowed(inst, "fmi3CompletedIntegratorStep", PHASE_CONTINUOUS))
        return fmi3Error;
    fmi3Status status = finish(inst, core_evaluate(&inst->core));   /* the model may ask to terminate */
    if (enterEventMode) *enterEventMode = inst->core.m.step_event ? fmi3True : fmi3False;
    if (terminateSimulation) *terminateSimulation = inst->core.m.terminate ? fmi3True : fmi3False;
    return status;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    Instance *inst = instance;
    if (!allowed(inst, "fmi3SetTime", PHASE_EVENT | PHASE_CONTINUOUS))
        return fmi3Error;
    inst->core.m.time = time;
    core_touch(&inst->core);
    return fmi3OK;
}

static bool check_states(Instance *inst, const char *function, const void *array, size_t n)
{
    if (n == MODEL_N_STATES && (n == 0 || array))
        return true;
    snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE, "%s: expected %d states, got %zu", function, MODEL_N_STATES, n);
    reject(inst);
    return false;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    Instance *inst = instance;
    if (!allowed(inst, "fmi3SetContinuousStates", PHASE_CONTINUOUS | PHASE_EVENT))
        return fmi3Error;
    if (!check_states(inst, "fmi3SetContinuousStates", continuousStates, nContinuousStates))
        return fmi3Error;
    core_set_states(&inst->core, continuousStates);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates)
{
    Instance *inst = instance;
    if (!allowed(inst, "fmi3GetContinuousStateDerivatives", GET_PHASES))
        return fmi3Error;
    if (!check_states(inst, "fmi3GetContinuousStateDerivatives", derivatives, nContinuousStates))
        return fmi3Error;
    return finish(inst, core_get_derivatives(&inst->core, derivatives));
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators)
{
    Instance *inst = instance;
    if (!allowed(inst, "fmi3GetEventIndicators", GET_PHASES))
        return fmi3Error;
    if (nEventIndicators != MODEL_N_EVENT_INDICATORS || (nEventIndicators > 0 && !eventIndicators)) {
        snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE, "fmi3GetEventIndicators: expected %d event indicators, "
                 "got %zu", MODEL_N_EVENT_INDICATORS, nEventIndicators);
        return reject(inst);
    }
    return finish(inst, core_get_event_indicators(&inst->core, eventIndicators));
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates)
{
    Instance *inst = instance;
    if (!allowed(inst, "fmi3GetContinuousStates", GET_PHASES))
        return fmi3Error;
    if (!check_states(inst, "fmi3GetContinuousStates", continuousStates, nContinuousStates))
        return fmi3Error;
    core_get_states(&inst->core, continuousStates);
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates)
{
    Instance *inst = instance;
    if (!allowed(inst, "fmi3GetNominalsOfContinuousStates", PHASES_ANY))
        return fmi3Error;
    for (size_t i = 0; nominals && i < nContinuousStates; i++)
        nominals[i] = 1.0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    Instance *inst = instance;
    if (!allowed(inst, "fmi3GetNumberOfEventIndicators", PHASES_ANY))
        return fmi3Error;
    if (nEventIndicators)
        *nEventIndicators = MODEL_N_EVENT_INDICATORS;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    Instance *inst = instance;
    if (!allowed(inst, "fmi3GetNumberOfContinuousStates", PHASES_ANY))
        return fmi3Error;
    if (nContinuousStates)
        *nContinuousStates = MODEL_N_STATES;
    return fmi3OK;
}

/* co-simulation ------------------------------------------------------------------------------ */
fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    Instance *inst = instance;
    if (!inst || !inst->event_mode_used)
        return unsupported(instance, "fmi3EnterStepMode (the instance has no event mode: eventModeUsed = false)");
    if (!allowed(inst, "fmi3EnterStepMode", PHASE_EVENT))
        return fmi3Error;
    deactivate_clocks(inst, false);
    inst->core.phase = PHASE_STEP;
    return fmi3OK;
}

#if MODEL_HAS_EVENTS
/* core_do_step_events' hook: the importer's intermediateUpdate at each sub-step's end and event; where it asks the
 * step to end (earlyReturnTime, now if that has passed), INFINITY when it does not. */
static double intermediate(void *context, double time, bool at_event)
{
    Instance *inst = context;
    fmi3Boolean requested = fmi3False;
    fmi3Float64 when = time;
    inst->intermediate_update(inst->environment, time, fmi3False, fmi3False, !at_event, inst->early_return_allowed,
                              &requested, &when);
    if (!(inst->early_return_allowed && requested))
        return INFINITY;
    return when > time ? when : time;
}
#endif

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues)
{
    (void)vr; (void)orders; (void)values; (void)nValues;
    if (nvr == 0)
        return instance ? fmi3OK : fmi3Error;
    return unsupported(instance, "fmi3GetOutputDerivatives (maxOutputDerivativeOrder=0)");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime)
{
    Instance *inst = instance;
    fmi3Status status;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!allowed(inst, "fmi3DoStep", inst && inst->kind == KIND_CO_SIMULATION ? PHASE_STEP : 0))
        return fmi3Error;
    if (!(communicationStepSize >= 0.0)) {
        snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE, "fmi3DoStep: communication step size %g is negative",
                 communicationStepSize);
        return reject(inst);
    }
#if MODEL_HAS_EVENTS
    {
        /* events: the importer's in event mode (at any event with early return, else at the step's end) */
        bool event = false, early = false;
        double reached = currentCommunicationPoint;
        int stop = !inst->event_mode_used ? CORE_EVENTS_INSIDE : inst->early_return_allowed ? CORE_EVENTS_STOP
                                                                                             : CORE_EVENTS_AT_END;
        status = finish(inst, core_do_step_events(&inst->core, currentCommunicationPoint, communicationStepSize, stop,
                                                  inst->intermediate_update ? intermediate : NULL, inst, &event,
                                                  &early, &reached));
        if (eventHandlingNeeded) *eventHandlingNeeded = event ? fmi3True : fmi3False;
        if (earlyReturn) *earlyReturn = early && inst->early_return_allowed ? fmi3True : fmi3False;
    }
#else
    status = finish(inst, core_do_step(&inst->core, currentCommunicationPoint, communicationStepSize));
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
#endif
    if (terminateSimulation) *terminateSimulation = inst->core.m.terminate ? fmi3True : fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = inst->core.m.time;
    return status;
}

/* scheduled execution ------------------------------------------------------------------------ */
/* The partition of an input clock: model_event with that clock ticking at activationTime. The importer hears
 * through clockUpdate when an output clock ticked or a clock's interval changed there. */
fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    Instance *inst = instance;
    const ModelClockInfo *clock;
    bool changed, update = false;
    double next;
    fmi3Status status;
    if (!allowed(inst, "fmi3ActivateModelPartition",
                 inst && inst->kind == KIND_SCHEDULED_EXECUTION ? PHASE_STEP : 0))
        return fmi3Error;
    clock = find_clock(inst, "fmi3ActivateModelPartition", clockReference);
    if (!clock || !clock->input) {
        if (clock)
            snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE, "fmi3ActivateModelPartition: clock %u is an output "
                     "clock", clockReference);
        return reject(inst);
    }
    inst->core.m.time = activationTime;
    *clock_flag(inst, clock) = true;
    core_touch(&inst->core);
    status = finish(inst, core_event(&inst->core, &changed, &next));
    deactivate_clocks(inst, true);
    for (int i = 0; i < MODEL_N_CLOCKS; i++) {
        const ModelClockInfo *c = &MODEL_CLOCKS[i];
        double interval = *(double *)((char *)&inst->core.m + c->interval);
        if ((!c->input && *clock_flag(inst, c)) || (c->kind == CLOCK_COUNTDOWN && interval >= 0.0))
            update = true;
    }
    if (update && inst->clock_update)
        inst->clock_update(inst->environment);
    return status;
}
