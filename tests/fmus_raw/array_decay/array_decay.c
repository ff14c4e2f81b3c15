/* array_decay: a hand-written FMI 3.0 model (model exchange and co-simulation) whose state vector size is
 * the structural parameter n (see modelDescription.xml).
 *
 *   vr 0  time    independent
 *   vr 1  n       structural parameter (UInt64, fixed, 1..8), set in configuration mode
 *   vr 2  x[n]    states, x[i](0) = x0
 *   vr 3  der(x)  x[i]' = -(i + 1) x[i]
 *   vr 4  x0      parameter
 *   vr 5  sum     x[0] + ... + x[n-1]
 *   vr 6  t_end   co-simulation: a step that passes t_end stops there, returns early and asks to terminate
 *   vr 7  t_early co-simulation: a step that passes t_early stops there and returns early, without terminating
 *
 * Co-simulation steps are exact: x[i] *= exp(-(i + 1) h). The early returns ignore earlyReturnAllowed on
 * purpose: they are how an FMU that breaks the standard looks to the importer.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

#define N_MAX 8
#define TOKEN "{3b1f6f0e-8a51-4c43-9c55-2f7e1d9a4c21}"

enum { VR_TIME, VR_N, VR_X, VR_DX, VR_X0, VR_SUM, VR_T_END, VR_T_EARLY };
enum { INSTANTIATED, CONFIGURATION, INITIALIZATION, STEP, EVENT, CONTINUOUS, TERMINATED };

typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    int mode, cs;
    size_t n;
    double time, x0, x[N_MAX], dx[N_MAX], sum, t_end, t_early;
} Instance;

static void logError(Instance *inst, const char *message)
{
    if (inst && inst->log) inst->log(inst->env, fmi3Error, "logStatusError", message);
}

static fmi3Status unsupported(fmi3Instance instance, const char *function)
{
    logError((Instance *)instance, function);
    return fmi3Error;
}

static void start_values(Instance *inst)
{
    inst->time = 0.0;
    inst->n = 2;
    inst->x0 = 1.0;
    inst->t_end = 1e300;
    inst->t_early = 1e300;
    memset(inst->x, 0, sizeof inst->x);
}

static void calculate(Instance *inst)
{
    inst->sum = 0.0;
    for (size_t i = 0; i < inst->n; i++) {
        inst->dx[i] = -(double)(i + 1) * inst->x[i];
        inst->sum += inst->x[i];
    }
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    (void)loggingOn; (void)nCategories; (void)categories;
    return instance ? fmi3OK : fmi3Error;
}

static Instance *instantiate(fmi3String token, fmi3InstanceEnvironment env, fmi3LogMessageCallback log, int cs)
{
    if (!token || strcmp(token, TOKEN) != 0) {
        if (log) log(env, fmi3Error, "logStatusError", "wrong instantiation token");
        return NULL;
    }
    Instance *inst = calloc(1, sizeof *inst);
    if (!inst) return NULL;
    inst->env = env;
    inst->log = log;
    inst->cs = cs;
    inst->mode = INSTANTIATED;
    start_values(inst);
    return inst;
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
    (void)instanceName; (void)resourcePath; (void)visible; (void)loggingOn; (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables; (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    if (eventModeUsed) {
        if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", "no event mode");
        return NULL;
    }
    return instantiate(instantiationToken, instanceEnvironment, logMessage, 1);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instanceName; (void)resourcePath; (void)visible; (void)loggingOn;
    return instantiate(instantiationToken, instanceEnvironment, logMessage, 0);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", "no scheduled execution");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    Instance *inst = (Instance *)instance;
    if (!inst || inst->mode != INSTANTIATED) { logError(inst, "fmi3EnterConfigurationMode: not instantiated"); return fmi3Error; }
    inst->mode = CONFIGURATION;
    return fmi3OK;
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    Instance *inst = (Instance *)instance;
    if (!inst || inst->mode != CONFIGURATION) { logError(inst, "fmi3ExitConfigurationMode: not configuring"); return fmi3Error; }
    inst->mode = INSTANTIATED;
    return fmi3OK;
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    Instance *inst = (Instance *)instance;
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!inst || inst->mode != INSTANTIATED) return fmi3Error;
    inst->time = startTime;
    inst->mode = INITIALIZATION;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    Instance *inst = (Instance *)instance;
    if (!inst || inst->mode != INITIALIZATION) return fmi3Error;
    for (size_t i = 0; i < inst->n; i++) inst->x[i] = inst->x0;
    calculate(inst);
    inst->mode = inst->cs ? STEP : EVENT;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    Instance *inst = (Instance *)instance;
    if (!inst) return fmi3Error;
    inst->mode = TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    Instance *inst = (Instance *)instance;
    if (!inst) return fmi3Error;
    start_values(inst);
    inst->mode = INSTANTIATED;
    return fmi3OK;
}

fmi3Status fmi3GetUInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, fmi3UInt64 values[], size_t nValues)
{
    Instance *inst = (Instance *)instance;
    if (!inst || nValueReferences != nValues) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++) {
        if (valueReferences[i] != VR_N) { logError(inst, "fmi3GetUInt64: unknown value reference"); return fmi3Error; }
        values[i] = inst->n;
    }
    return fmi3OK;
}

fmi3Status fmi3SetUInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const fmi3UInt64 values[], size_t nValues)
{
    Instance *inst = (Instance *)instance;
    if (!inst || nValueReferences != nValues) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++) {
        if (valueReferences[i] != VR_N) { logError(inst, "fmi3SetUInt64: unknown value reference"); return fmi3Error; }
        if (inst->mode != CONFIGURATION) { logError(inst, "fmi3SetUInt64: n can only be set in configuration mode"); return fmi3Error; }
        if (values[i] < 1 || values[i] > N_MAX) { logError(inst, "fmi3SetUInt64: n must be in 1..8"); return fmi3Error; }
        inst->n = (size_t)values[i];
    }
    return fmi3OK;
}

static double *values_of(Instance *inst, fmi3ValueReference vr, size_t *size)
{
    *size = inst->n;
    switch (vr) {
    case VR_TIME: *size = 1; return &inst->time;
    case VR_X: return inst->x;
    case VR_DX: return inst->dx;
    case VR_X0: *size = 1; return &inst->x0;
    case VR_T_END: *size = 1; return &inst->t_end;
    case VR_T_EARLY: *size = 1; return &inst->t_early;
    case VR_SUM: *size = 1; return &inst->sum;
    default: return NULL;
    }
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues)
{
    Instance *inst = (Instance *)instance;
    size_t k = 0, size;
    if (!inst) return fmi3Error;
    if (inst->mode == INSTANTIATED || inst->mode == CONFIGURATION) { logError(inst, "fmi3GetFloat64 before initialization"); return fmi3Error; }
    calculate(inst);
    for (size_t i = 0; i < nValueReferences; i++) {
        const double *v = values_of(inst, valueReferences[i], &size);
        if (!v) { logError(inst, "fmi3GetFloat64: unknown value reference"); return fmi3Error; }
        if (k + size > nValues) { logError(inst, "fmi3GetFloat64: nValues is too small for n"); return fmi3Error; }
        memcpy(values + k, v, size * sizeof *v);
        k += size;
    }
    if (k != nValues) { logError(inst, "fmi3GetFloat64: nValues does not match the variables"); return fmi3Error; }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues)
{
    Instance *inst = (Instance *)instance;
    if (!inst || nValueReferences != nValues) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++) {
        size_t size;
        fmi3ValueReference vr = valueReferences[i];
        if ((vr != VR_X0 && vr != VR_T_END && vr != VR_T_EARLY) || (inst->mode != INSTANTIATED && inst->mode != INITIALIZATION)) {
            logError(inst, "fmi3SetFloat64: only x0, t_end and t_early can be set, before initialisation ends");
            return fmi3Error;
        }
        *values_of(inst, vr, &size) = values[i];
    }
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime)
{
    Instance *inst = (Instance *)instance;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!inst || inst->mode != STEP) return fmi3Error;
    double end = currentCommunicationPoint + communicationStepSize, stop = end;
    if (inst->t_end < stop) stop = inst->t_end;
    if (inst->t_early < stop) stop = inst->t_early;
    for (size_t i = 0; i < inst->n; i++) inst->x[i] *= exp(-(double)(i + 1) * (stop - currentCommunicationPoint));
    inst->time = stop;
    calculate(inst);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = stop == inst->t_end ? fmi3True : fmi3False;
    *earlyReturn = stop < end ? fmi3True : fmi3False;
    *lastSuccessfulTime = inst->time;
    return fmi3OK;
}

/* model exchange ----------------------------------------------------------------------------- */
fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    Instance *inst = (Instance *)instance;
    if (!inst || inst->cs) return fmi3Error;
    inst->mode = EVENT;
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    if (!instance) return fmi3Error;
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = fmi3False;
    *nextEventTime = 0.0;
    return fmi3OK;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    Instance *inst = (Instance *)instance;
    if (!inst || inst->mode != EVENT) return fmi3Error;
    inst->mode = CONTINUOUS;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!instance) return fmi3Error;
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    Instance *inst = (Instance *)instance;
    if (!inst) return fmi3Error;
    inst->time = time;
    return fmi3OK;
}

static fmi3Status check_states(Instance *inst, const char *function, size_t nx)
{
    if (!inst) return fmi3Error;
    if (nx != inst->n) {
        char message[128];
        snprintf(message, sizeof message, "%s: expected nx = %zu, got %zu", function, inst->n, nx);
        logError(inst, message);
        return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    Instance *inst = (Instance *)instance;
    if (check_states(inst, "fmi3SetContinuousStates", nContinuousStates) != fmi3OK) return fmi3Error;
    memcpy(inst->x, continuousStates, inst->n * sizeof *inst->x);
    calculate(inst);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates)
{
    Instance *inst = (Instance *)instance;
    if (check_states(inst, "fmi3GetContinuousStates", nContinuousStates) != fmi3OK) return fmi3Error;
    memcpy(continuousStates, inst->x, inst->n * sizeof *inst->x);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates)
{
    Instance *inst = (Instance *)instance;
    if (check_states(inst, "fmi3GetContinuousStateDerivatives", nContinuousStates) != fmi3OK) return fmi3Error;
    calculate(inst);
    memcpy(derivatives, inst->dx, inst->n * sizeof *inst->dx);
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates)
{
    Instance *inst = (Instance *)instance;
    if (check_states(inst, "fmi3GetNominalsOfContinuousStates", nContinuousStates) != fmi3OK) return fmi3Error;
    for (size_t i = 0; i < inst->n; i++) nominals[i] = 1.0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    Instance *inst = (Instance *)instance;
    if (!inst) return fmi3Error;
    *nContinuousStates = inst->n;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    if (!instance) return fmi3Error;
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators)
{
    (void)eventIndicators;
    return instance && nEventIndicators == 0 ? fmi3OK : fmi3Error;
}

/* Everything else is not supported. */
#define STUB(name, ...) fmi3Status name(__VA_ARGS__) { return unsupported(instance, #name); }

STUB(fmi3GetFloat32, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
     nValueReferences, fmi3Float32 values[], size_t nValues)
STUB(fmi3GetInt8, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
     fmi3Int8 values[], size_t nValues)
STUB(fmi3GetUInt8, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
     fmi3UInt8 values[], size_t nValues)
STUB(fmi3GetInt16, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
     fmi3Int16 values[], size_t nValues)
STUB(fmi3GetUInt16, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
     nValueReferences, fmi3UInt16 values[], size_t nValues)
STUB(fmi3GetInt32, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
     fmi3Int32 values[], size_t nValues)
STUB(fmi3GetUInt32, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
     nValueReferences, fmi3UInt32 values[], size_t nValues)
STUB(fmi3GetInt64, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
     fmi3Int64 values[], size_t nValues)
STUB(fmi3GetBoolean, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
     nValueReferences, fmi3Boolean values[], size_t nValues)
STUB(fmi3GetString, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
     nValueReferences, fmi3String values[], size_t nValues)
STUB(fmi3GetBinary, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
     nValueReferences, size_t valueSizes[], fmi3Binary values[], size_t nValues)
STUB(fmi3GetClock, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
     fmi3Clock values[])
STUB(fmi3SetFloat32, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
     nValueReferences, const fmi3Float32 values[], size_t nValues)
STUB(fmi3SetInt8, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
     const fmi3Int8 values[], size_t nValues)
STUB(fmi3SetUInt8, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
     const fmi3UInt8 values[], size_t nValues)
STUB(fmi3SetInt16, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
     const fmi3Int16 values[], size_t nValues)
STUB(fmi3SetUInt16, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
     nValueReferences, const fmi3UInt16 values[], size_t nValues)
STUB(fmi3SetInt32, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
     const fmi3Int32 values[], size_t nValues)
STUB(fmi3SetUInt32, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
     nValueReferences, const fmi3UInt32 values[], size_t nValues)
STUB(fmi3SetInt64, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
     const fmi3Int64 values[], size_t nValues)
STUB(fmi3SetBoolean, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
     nValueReferences, const fmi3Boolean values[], size_t nValues)
STUB(fmi3SetString, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
     nValueReferences, const fmi3String values[], size_t nValues)
STUB(fmi3SetBinary, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
     nValueReferences, const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
STUB(fmi3SetClock, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
     const fmi3Clock values[])
STUB(fmi3GetNumberOfVariableDependencies, fmi3Instance instance, fmi3ValueReference valueReference, size_t*
     nDependencies)
STUB(fmi3GetVariableDependencies, fmi3Instance instance, fmi3ValueReference dependent, size_t
     elementIndicesOfDependent[], fmi3ValueReference independents[], size_t elementIndicesOfIndependents[],
     fmi3DependencyKind dependencyKinds[], size_t nDependencies)
STUB(fmi3GetFMUState, fmi3Instance instance, fmi3FMUState* FMUState)
STUB(fmi3SetFMUState, fmi3Instance instance, fmi3FMUState FMUState)
STUB(fmi3FreeFMUState, fmi3Instance instance, fmi3FMUState* FMUState)
STUB(fmi3SerializedFMUStateSize, fmi3Instance instance, fmi3FMUState FMUState, size_t* size)
STUB(fmi3SerializeFMUState, fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t
     size)
STUB(fmi3DeserializeFMUState, fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
     fmi3FMUState* FMUState)
STUB(fmi3GetDirectionalDerivative, fmi3Instance instance, const fmi3ValueReference unknowns[], size_t
     nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
     fmi3Float64 sensitivity[], size_t nSensitivity)
STUB(fmi3GetAdjointDerivative, fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
     const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed, fmi3Float64
     sensitivity[], size_t nSensitivity)
STUB(fmi3GetIntervalDecimal, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
     nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
STUB(fmi3GetIntervalFraction, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
     nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
STUB(fmi3GetShiftDecimal, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
     nValueReferences, fmi3Float64 shifts[])
STUB(fmi3GetShiftFraction, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
     nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[])
STUB(fmi3SetIntervalDecimal, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
     nValueReferences, const fmi3Float64 intervals[])
STUB(fmi3SetIntervalFraction, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
     nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
STUB(fmi3SetShiftDecimal, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
     nValueReferences, const fmi3Float64 shifts[])
STUB(fmi3SetShiftFraction, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
     nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
STUB(fmi3EvaluateDiscreteStates, fmi3Instance instance)
STUB(fmi3EnterStepMode, fmi3Instance instance)
STUB(fmi3GetOutputDerivatives, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
     nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues)
STUB(fmi3ActivateModelPartition, fmi3Instance instance, fmi3ValueReference clockReference, fmi3Float64
     activationTime)
