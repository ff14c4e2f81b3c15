/* early_decay: a hand-written FMI 3.0 co-simulation model with scalar variables only, x' = -x, stepped exactly,
 * whose steps can stop early: the FMU the native kernel drives in C through fmi3DoStep's flags.
 *
 *   vr 0  time     independent
 *   vr 1  x        output, x(0) = x0
 *   vr 2  x0       parameter
 *   vr 3  t_end    a step that passes t_end stops there, returns early and asks to terminate
 *   vr 4  t_early  a step that passes t_early stops there and returns early, without terminating
 *
 * Steps are exact: x *= exp(-(stop - t)). The early returns ignore earlyReturnAllowed on purpose: they are how
 * an FMU that breaks the standard looks to the importer.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

#define TOKEN "{8d0c5b6a-2f4e-4a57-b1c3-6e9f0a7d2b44}"

enum { VR_TIME, VR_X, VR_X0, VR_T_END, VR_T_EARLY, N_VR };
enum { INSTANTIATED, INITIALIZATION, STEP, TERMINATED };

typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    int mode;
    double v[N_VR];     /* indexed by value reference */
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
    inst->v[VR_TIME] = 0.0;
    inst->v[VR_X] = 1.0;
    inst->v[VR_X0] = 1.0;
    inst->v[VR_T_END] = 1e300;
    inst->v[VR_T_EARLY] = 1e300;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    (void)loggingOn; (void)nCategories; (void)categories;
    return instance ? fmi3OK : fmi3Error;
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
    if (eventModeUsed || !instantiationToken || strcmp(instantiationToken, TOKEN) != 0) {
        if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                                   eventModeUsed ? "no event mode" : "wrong instantiation token");
        return NULL;
    }
    Instance *inst = calloc(1, sizeof *inst);
    if (!inst) return NULL;
    inst->env = instanceEnvironment;
    inst->log = logMessage;
    inst->mode = INSTANTIATED;
    start_values(inst);
    return inst;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", "no model exchange");
    return NULL;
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

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    Instance *inst = (Instance *)instance;
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!inst || inst->mode != INSTANTIATED) return fmi3Error;
    inst->v[VR_TIME] = startTime;
    inst->mode = INITIALIZATION;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    Instance *inst = (Instance *)instance;
    if (!inst || inst->mode != INITIALIZATION) return fmi3Error;
    inst->v[VR_X] = inst->v[VR_X0];
    inst->mode = STEP;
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

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues)
{
    Instance *inst = (Instance *)instance;
    if (!inst || nValueReferences != nValues) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++) {
        if (valueReferences[i] >= N_VR) { logError(inst, "fmi3GetFloat64: unknown value reference"); return fmi3Error; }
        values[i] = inst->v[valueReferences[i]];
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues)
{
    Instance *inst = (Instance *)instance;
    if (!inst || nValueReferences != nValues) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++) {
        fmi3ValueReference vr = valueReferences[i];
        if ((vr != VR_X0 && vr != VR_T_END && vr != VR_T_EARLY) || (inst->mode != INSTANTIATED && inst->mode != INITIALIZATION)) {
            logError(inst, "fmi3SetFloat64: only x0, t_end and t_early can be set, before initialisation ends");
            return fmi3Error;
        }
        inst->v[vr] = values[i];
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
    if (!inst || inst->mode != STEP) { logError(inst, "fmi3DoStep: not in step mode"); return fmi3Error; }
    double end = currentCommunicationPoint + communicationStepSize, stop = end;
    if (inst->v[VR_T_END] < stop) stop = inst->v[VR_T_END];
    if (inst->v[VR_T_EARLY] < stop) stop = inst->v[VR_T_EARLY];
    inst->v[VR_X] *= exp(-(stop - currentCommunicationPoint));
    inst->v[VR_TIME] = stop;
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = stop == inst->v[VR_T_END] ? fmi3True : fmi3False;
    *earlyReturn = stop < end ? fmi3True : fmi3False;
    *lastSuccessfulTime = stop;
    return fmi3OK;
}

/* Everything else is not supported. */
#define STUB(name, ...) fmi3Status name(__VA_ARGS__) { return unsupported(instance, #name); }

STUB(fmi3EnterConfigurationMode, fmi3Instance instance)
STUB(fmi3ExitConfigurationMode, fmi3Instance instance)
STUB(fmi3EnterEventMode, fmi3Instance instance)
STUB(fmi3UpdateDiscreteStates, fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate, fmi3Boolean
     *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged, fmi3Boolean
     *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime)
STUB(fmi3GetUInt64, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
     nValueReferences, fmi3UInt64 values[], size_t nValues)
STUB(fmi3SetUInt64, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
     nValueReferences, const fmi3UInt64 values[], size_t nValues)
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
/* model exchange: not offered (fmpy loads these symbols anyway) */
STUB(fmi3EnterContinuousTimeMode, fmi3Instance instance)
STUB(fmi3CompletedIntegratorStep, fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean
     *enterEventMode, fmi3Boolean *terminateSimulation)
STUB(fmi3SetTime, fmi3Instance instance, fmi3Float64 time)
STUB(fmi3SetContinuousStates, fmi3Instance instance, const fmi3Float64 continuousStates[], size_t
     nContinuousStates)
STUB(fmi3GetContinuousStateDerivatives, fmi3Instance instance, fmi3Float64 derivatives[], size_t
     nContinuousStates)
STUB(fmi3GetEventIndicators, fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators)
STUB(fmi3GetContinuousStates, fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates)
STUB(fmi3GetNominalsOfContinuousStates, fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates)
STUB(fmi3GetNumberOfEventIndicators, fmi3Instance instance, size_t *nEventIndicators)
STUB(fmi3GetNumberOfContinuousStates, fmi3Instance instance, size_t *nContinuousStates)
