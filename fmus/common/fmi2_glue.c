/*
 * fmi2_glue.c -- FMI 2.0 model exchange and co-simulation entry points for any model.c.
 *
 * Maps the FMI 2.0 calls onto model_core: checks the lifecycle phase of every call, converts
 * FMI 2.0 types (fmi2Boolean is an int), logs model messages through the importer's logger and
 * implements FMU state save/restore as a copy of the ModelCore.
 */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model_core.h"

#define NAME_SIZE 128

typedef struct {
    ModelCore core;
    fmi2Type type;
    char name[NAME_SIZE];
    fmi2CallbackFunctions callbacks;
    bool logging_on;
} Instance;

static fmi2Status to_status(int status)
{
    switch (status) {
    case MODEL_OK: return fmi2OK;
    case MODEL_WARNING: return fmi2Warning;
    case MODEL_DISCARD: return fmi2Discard;
    case MODEL_FATAL: return fmi2Fatal;
    default: return fmi2Error;
    }
}

/* The message goes in as the format string with '%' doubled, so that loggers which format and
 * loggers which do not (e.g. a plain ctypes callback) both show it correctly. */
static void log_message(Instance *inst, fmi2Status status, const char *message)
{
    char escaped[2 * MODEL_MESSAGE_SIZE];
    size_t n = 0;
    if (!inst->callbacks.logger || (!inst->logging_on && status == fmi2OK))
        return;
    for (const char *p = message; *p && n + 2 < sizeof escaped; p++) {
        if (*p == '%')
            escaped[n++] = '%';
        escaped[n++] = *p;
    }
    escaped[n] = '\0';
    inst->callbacks.logger(inst->callbacks.componentEnvironment, inst->name, status,
                           status >= fmi2Error ? "logStatusError" : "logAll", escaped);
}

/* Log and clear the model's message; an error also moves the instance to the error phase. */
static fmi2Status finish(Instance *inst, int model_status)
{
    fmi2Status status = to_status(model_status);
    if (inst->core.m.message[0]) {
        log_message(inst, status, inst->core.m.message);
        inst->core.m.message[0] = '\0';
    }
    if (status >= fmi2Error)
        inst->core.phase = PHASE_ERROR;
    return status;
}

/* Reject a call made in a phase it is not allowed in (or on a NULL instance). */
static bool allowed(Instance *inst, const char *function, int phases)
{
    if (!inst)
        return false;
    if (inst->core.phase & phases)
        return true;
    snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE, "%s must not be called in the current state", function);
    log_message(inst, fmi2Error, inst->core.m.message);
    inst->core.m.message[0] = '\0';
    return false;
}

/* A bad argument: log it, return fmi2Error, but keep the instance usable. */
static fmi2Status reject(Instance *inst)
{
    log_message(inst, fmi2Error, inst->core.m.message);
    inst->core.m.message[0] = '\0';
    return fmi2Error;
}

#define GET_PHASES (PHASE_INITIALIZATION | PHASES_INITIALIZED | PHASE_TERMINATED | PHASE_ERROR)
#define SET_PHASES (PHASE_INSTANTIATED | PHASE_INITIALIZATION | PHASES_INITIALIZED)

/* common ------------------------------------------------------------------------------------- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    Instance *inst = c;
    (void)nCategories;
    (void)categories;
    if (!allowed(inst, "fmi2SetDebugLogging", PHASES_ANY))
        return fmi2Error;
    inst->logging_on = loggingOn != fmi2False;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Instance *inst;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !instanceName || !fmuGUID)
        return NULL;
    if (strcmp(fmuGUID, MODEL_INSTANTIATION_TOKEN) != 0) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                              "GUID %s does not match this binary (%s)", fmuGUID, MODEL_INSTANTIATION_TOKEN);
        return NULL;
    }
    if (fmuType == fmi2ModelExchange && MODEL_HAS_STEP_HOOK) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                              "%s supports co-simulation only", MODEL_IDENTIFIER_STRING);
        return NULL;
    }
    inst = calloc(1, sizeof *inst);
    if (!inst)
        return NULL;
    core_reset(&inst->core);
    inst->type = fmuType;
    snprintf(inst->name, NAME_SIZE, "%s", instanceName);
    inst->callbacks = *functions;
    inst->logging_on = loggingOn != fmi2False;
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    Instance *inst = c;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (!allowed(inst, "fmi2SetupExperiment", PHASE_INSTANTIATED))
        return fmi2Error;
    inst->core.m.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    Instance *inst = c;
    if (!allowed(inst, "fmi2EnterInitializationMode", PHASE_INSTANTIATED))
        return fmi2Error;
    inst->core.phase = PHASE_INITIALIZATION;
    core_touch(&inst->core);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Instance *inst = c;
    if (!allowed(inst, "fmi2ExitInitializationMode", PHASE_INITIALIZATION))
        return fmi2Error;
    return finish(inst, core_exit_initialization(&inst->core,
                                                 inst->type == fmi2CoSimulation ? PHASE_STEP : PHASE_EVENT));
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    Instance *inst = c;
    if (!allowed(inst, "fmi2Terminate", PHASES_INITIALIZED | PHASE_INITIALIZATION))
        return fmi2Error;
    inst->core.phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    Instance *inst = c;
    if (!allowed(inst, "fmi2Reset", PHASES_ANY))
        return fmi2Error;
    core_reset(&inst->core);
    return fmi2OK;
}

/* values ------------------------------------------------------------------------------------- */
static fmi2Status prepare_get(Instance *inst, const char *function, size_t nvr, const void *vr,
                              const void *value)
{
    if (!allowed(inst, function, GET_PHASES))
        return fmi2Error;
    if (nvr > 0 && (!vr || !value)) {
        snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE, "%s: NULL argument", function);
        return reject(inst);
    }
    if (inst->core.phase & (PHASE_TERMINATED | PHASE_ERROR))
        return fmi2OK;
    return finish(inst, core_evaluate(&inst->core));
}

static fmi2Status prepare_set(Instance *inst, const char *function, size_t nvr, const void *vr,
                              const void *value)
{
    if (!allowed(inst, function, SET_PHASES))
        return fmi2Error;
    if (nvr > 0 && (!vr || !value)) {
        snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE, "%s: NULL argument", function);
        return reject(inst);
    }
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    Instance *inst = c;
    fmi2Status status = prepare_get(inst, "fmi2GetReal", nvr, vr, value);
    for (size_t i = 0; i < nvr && status <= fmi2Warning; i++) {
        const ModelVariableInfo *info = core_lookup(&inst->core, vr[i], MODEL_REAL, false);
        if (!info)
            return reject(inst);
        value[i] = *(double *)core_value(&inst->core, info);
    }
    return status;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    Instance *inst = c;
    fmi2Status status = prepare_get(inst, "fmi2GetInteger", nvr, vr, value);
    for (size_t i = 0; i < nvr && status <= fmi2Warning; i++) {
        const ModelVariableInfo *info = core_lookup(&inst->core, vr[i], MODEL_INTEGER, false);
        if (!info)
            return reject(inst);
        value[i] = *(int *)core_value(&inst->core, info);
    }
    return status;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    Instance *inst = c;
    fmi2Status status = prepare_get(inst, "fmi2GetBoolean", nvr, vr, value);
    for (size_t i = 0; i < nvr && status <= fmi2Warning; i++) {
        const ModelVariableInfo *info = core_lookup(&inst->core, vr[i], MODEL_BOOLEAN, false);
        if (!info)
            return reject(inst);
        value[i] = *(bool *)core_value(&inst->core, info) ? fmi2True : fmi2False;
    }
    return status;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    Instance *inst = c;
    fmi2Status status = prepare_get(inst, "fmi2GetString", nvr, vr, value);
    if (status > fmi2Warning || nvr == 0)
        return status;
    snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE, "the model has no String variables");
    return reject(inst);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    Instance *inst = c;
    fmi2Status status = prepare_set(inst, "fmi2SetReal", nvr, vr, value);
    for (size_t i = 0; i < nvr && status == fmi2OK; i++) {
        const ModelVariableInfo *info = core_lookup(&inst->core, vr[i], MODEL_REAL, true);
        if (!info)
            return reject(inst);
        *(double *)core_value(&inst->core, info) = value[i];
    }
    core_touch(&inst->core);
    return status;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    Instance *inst = c;
    fmi2Status status = prepare_set(inst, "fmi2SetInteger", nvr, vr, value);
    for (size_t i = 0; i < nvr && status == fmi2OK; i++) {
        const ModelVariableInfo *info = core_lookup(&inst->core, vr[i], MODEL_INTEGER, true);
        if (!info)
            return reject(inst);
        *(int *)core_value(&inst->core, info) = value[i];
    }
    core_touch(&inst->core);
    return status;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    Instance *inst = c;
    fmi2Status status = prepare_set(inst, "fmi2SetBoolean", nvr, vr, value);
    for (size_t i = 0; i < nvr && status == fmi2OK; i++) {
        const ModelVariableInfo *info = core_lookup(&inst->core, vr[i], MODEL_BOOLEAN, true);
        if (!info)
            return reject(inst);
        *(bool *)core_value(&inst->core, info) = value[i] != fmi2False;
    }
    core_touch(&inst->core);
    return status;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    Instance *inst = c;
    fmi2Status status = prepare_set(inst, "fmi2SetString", nvr, vr, value);
    if (status != fmi2OK || nvr == 0)
        return status;
    snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE, "the model has no String variables");
    return reject(inst);
}

/* FMU state ---------------------------------------------------------------------------------- */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    Instance *inst = c;
    if (!allowed(inst, "fmi2GetFMUstate", PHASES_ANY & ~PHASE_ERROR))
        return fmi2Error;
    return core_state_save(&inst->core, "fmi2GetFMUstate", FMUstate) == MODEL_OK ? fmi2OK : reject(inst);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    Instance *inst = c;
    if (!allowed(inst, "fmi2SetFMUstate", PHASES_ANY))
        return fmi2Error;
    return core_state_restore(&inst->core, "fmi2SetFMUstate", FMUstate) == MODEL_OK ? fmi2OK : reject(inst);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    Instance *inst = c;
    if (!allowed(inst, "fmi2FreeFMUstate", PHASES_ANY))
        return fmi2Error;
    core_state_free(FMUstate);
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    Instance *inst = c;
    (void)FMUstate;
    if (!allowed(inst, "fmi2SerializedFMUstateSize", PHASES_ANY))
        return fmi2Error;
    if (size)
        *size = core_state_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    Instance *inst = c;
    if (!allowed(inst, "fmi2SerializeFMUstate", PHASES_ANY))
        return fmi2Error;
    return core_state_serialize(&inst->core, "fmi2SerializeFMUstate", FMUstate, (unsigned char *)serializedState, size) == MODEL_OK
               ? fmi2OK : reject(inst);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size, fmi2FMUstate *FMUstate)
{
    Instance *inst = c;
    if (!allowed(inst, "fmi2DeSerializeFMUstate", PHASES_ANY))
        return fmi2Error;
    return core_state_deserialize(&inst->core, "fmi2DeSerializeFMUstate", (const unsigned char *)serializedState, size, FMUstate)
               == MODEL_OK ? fmi2OK : reject(inst);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    Instance *inst = c;
    if (!allowed(inst, "fmi2GetDirectionalDerivative", GET_PHASES & ~(PHASE_TERMINATED | PHASE_ERROR)))
        return fmi2Error;
    int status = core_directional(&inst->core, "fmi2GetDirectionalDerivative", vUnknown_ref, nUnknown, vKnown_ref,
                                  nKnown, dvKnown, dvUnknown);
    return status == CORE_REJECTED ? reject(inst) : finish(inst, status);
}

/* model exchange ----------------------------------------------------------------------------- */
fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    Instance *inst = c;
    if (!allowed(inst, "fmi2EnterEventMode", PHASE_EVENT | PHASE_CONTINUOUS))
        return fmi2Error;
    inst->core.phase = PHASE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo)
{
    Instance *inst = c;
    if (!allowed(inst, "fmi2NewDiscreteStates", PHASE_EVENT))
        return fmi2Error;
    bool changed;
    double next;
    fmi2Status status = finish(inst, core_event(&inst->core, &changed, &next));
    if (eventInfo) {
        eventInfo->newDiscreteStatesNeeded = fmi2False;
        eventInfo->terminateSimulation = inst->core.m.terminate ? fmi2True : fmi2False;
        eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
        eventInfo->valuesOfContinuousStatesChanged = changed ? fmi2True : fmi2False;
        eventInfo->nextEventTimeDefined = next > inst->core.m.time ? fmi2True : fmi2False;
        eventInfo->nextEventTime = next > inst->core.m.time ? next : 0.0;
    }
    return status;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    Instance *inst = c;
    if (!allowed(inst, "fmi2EnterContinuousTimeMode", PHASE_EVENT))
        return fmi2Error;
    inst->core.phase = PHASE_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    Instance *inst = c;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!allowed(inst, "fmi2CompletedIntegratorStep", PHASE_CONTINUOUS))
        return fmi2Error;
    fmi2Status status = finish(inst, core_evaluate(&inst->core));   /* the model may ask to terminate */
    if (enterEventMode)
        *enterEventMode = inst->core.m.step_event ? fmi2True : fmi2False;
    if (terminateSimulation)
        *terminateSimulation = inst->core.m.terminate ? fmi2True : fmi2False;
    return status;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    Instance *inst = c;
    if (!allowed(inst, "fmi2SetTime", PHASE_EVENT | PHASE_CONTINUOUS))
        return fmi2Error;
    inst->core.m.time = time;
    core_touch(&inst->core);
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    Instance *inst = c;
    if (!allowed(inst, "fmi2SetContinuousStates", PHASE_CONTINUOUS | PHASE_EVENT))
        return fmi2Error;
    if (nx != MODEL_N_STATES || (nx > 0 && !x)) {
        snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE, "fmi2SetContinuousStates: expected %d states, got %zu",
                 MODEL_N_STATES, nx);
        return reject(inst);
    }
    core_set_states(&inst->core, x);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    Instance *inst = c;
    if (!allowed(inst, "fmi2GetDerivatives", GET_PHASES))
        return fmi2Error;
    if (nx != MODEL_N_STATES || (nx > 0 && !derivatives)) {
        snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE, "fmi2GetDerivatives: expected %d states, got %zu",
                 MODEL_N_STATES, nx);
        return reject(inst);
    }
    return finish(inst, core_get_derivatives(&inst->core, derivatives));
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    Instance *inst = c;
    if (!allowed(inst, "fmi2GetEventIndicators", GET_PHASES))
        return fmi2Error;
    if (ni != MODEL_N_EVENT_INDICATORS || (ni > 0 && !eventIndicators)) {
        snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE, "fmi2GetEventIndicators: expected %d event indicators, "
                 "got %zu", MODEL_N_EVENT_INDICATORS, ni);
        return reject(inst);
    }
    return finish(inst, core_get_event_indicators(&inst->core, eventIndicators));
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    Instance *inst = c;
    if (!allowed(inst, "fmi2GetContinuousStates", GET_PHASES))
        return fmi2Error;
    if (nx != MODEL_N_STATES || (nx > 0 && !x)) {
        snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE, "fmi2GetContinuousStates: expected %d states, got %zu",
                 MODEL_N_STATES, nx);
        return reject(inst);
    }
    core_get_states(&inst->core, x);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    Instance *inst = c;
    if (!allowed(inst, "fmi2GetNominalsOfContinuousStates", PHASES_ANY))
        return fmi2Error;
    for (size_t i = 0; x_nominal && i < nx; i++)
        x_nominal[i] = 1.0;
    return fmi2OK;
}

/* co-simulation ------------------------------------------------------------------------------ */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    Instance *inst = c;
    if (!allowed(inst, "fmi2SetRealInputDerivatives", PHASE_INSTANTIATED | PHASE_INITIALIZATION | PHASE_STEP))
        return fmi2Error;
    if (nvr > 0 && (!vr || !order || !value)) {
        snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE, "fmi2SetRealInputDerivatives: NULL argument");
        return reject(inst);
    }
    for (size_t i = 0; i < nvr; i++) {
        if (order[i] != 1) {
            snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE,
                     "fmi2SetRealInputDerivatives: only first derivatives are supported (order %d)", order[i]);
            return reject(inst);
        }
        if (core_set_input_slope(&inst->core, vr[i], value[i]) != MODEL_OK)
            return reject(inst);
    }
    return fmi2OK;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    Instance *inst = c;
    (void)vr; (void)order; (void)value;
    if (!allowed(inst, "fmi2GetRealOutputDerivatives", GET_PHASES))
        return fmi2Error;
    if (nvr == 0)
        return fmi2OK;
    snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE, "output derivatives are not provided (maxOutputDerivativeOrder=0)");
    return reject(inst);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentCommunicationPoint)
{
    Instance *inst = c;
    (void)noSetFMUStatePriorToCurrentCommunicationPoint;
    if (!allowed(inst, "fmi2DoStep", PHASE_STEP))
        return fmi2Error;
    if (!(communicationStepSize >= 0.0)) {
        snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE, "fmi2DoStep: communication step size %g is negative",
                 communicationStepSize);
        return reject(inst);
    }
    fmi2Status status = finish(inst, core_do_step(&inst->core, currentCommunicationPoint, communicationStepSize));
    if (status < fmi2Discard && inst->core.m.terminate)
        return fmi2Discard;   /* the model ends the simulation: fmi2Terminated tells the importer */
    return status;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    Instance *inst = c;
    if (!inst)
        return fmi2Error;
    snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE, "fmi2CancelStep: steps complete synchronously");
    return reject(inst);
}

static fmi2Status no_status(Instance *inst, const char *function)
{
    if (!inst)
        return fmi2Error;
    snprintf(inst->core.m.message, MODEL_MESSAGE_SIZE, "%s: steps complete synchronously, no status to ask", function);
    log_message(inst, fmi2Discard, inst->core.m.message);
    inst->core.m.message[0] = '\0';
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s; (void)value;
    return no_status(c, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    Instance *inst = c;
    if (inst && s == fmi2LastSuccessfulTime && value) {
        *value = inst->core.m.time;
        return fmi2OK;
    }
    return no_status(inst, "fmi2GetRealStatus");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s; (void)value;
    return no_status(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    Instance *inst = c;
    if (inst && s == fmi2Terminated && value) {
        *value = inst->core.m.terminate ? fmi2True : fmi2False;
        return fmi2OK;
    }
    return no_status(inst, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s; (void)value;
    return no_status(c, "fmi2GetStringStatus");
}
