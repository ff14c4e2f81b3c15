/* all_types3: a hand-written FMI 3.0 co-simulation Feedthrough with a parameter, an input and an output
 * of every FMI 3.0 variable type (see modelDescription.xml).
 *
 *   type index t: 1 Float32, 2 Float64, 3 Int8, 4 UInt8, 5 Int16, 6 UInt16, 7 Int32, 8 UInt32, 9 Int64,
 *                 10 UInt64, 11 Boolean, 12 String, 13 Binary, 14 Enumeration (read and set as Int64)
 *   value reference 10 t + 1: <T>_parameter, 10 t + 2: <T>_input, 10 t + 3: <T>_output = <T>_input
 *   value reference 0: time
 *
 * Values of every type live in one slot array: slot[t][0] parameter, slot[t][1] input.
 */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

#define TOKEN "{5b0c5bd2-5d8c-4a36-9c2e-1f3a7d0e6a31}"
#define NT 15

enum { INSTANTIATED, INITIALIZATION, STEP, TERMINATED };
enum { T_F32 = 1, T_F64, T_I8, T_U8, T_I16, T_U16, T_I32, T_U32, T_I64, T_U64, T_BOOL, T_STR, T_BIN, T_ENUM };

typedef struct {
    double f64; float f32; int64_t i64; uint64_t u64; bool b;
    char *s;                    /* String: owned copy */
    uint8_t *bin; size_t nbin;  /* Binary: owned copy */
} Value;

typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    int mode;
    double time;
    Value slot[NT][2];
} Instance;

static void logError(Instance *inst, const char *message)
{
    if (inst->log) inst->log(inst->env, fmi3Error, "logStatusError", message);
}

static fmi3Status unsupported(fmi3Instance instance, const char *function)
{
    Instance *inst = (Instance *)instance;
    if (inst && inst->log) inst->log(inst->env, fmi3Error, "logStatusError", function);
    return fmi3Error;
}

static void set_string(Value *v, const char *s)
{
    free(v->s);
    v->s = malloc(strlen(s) + 1);
    if (v->s) strcpy(v->s, s);
}

static void set_binary(Value *v, const uint8_t *b, size_t n)
{
    free(v->bin);
    v->bin = malloc(n ? n : 1);
    if (v->bin && n) memcpy(v->bin, b, n);
    v->nbin = n;
}

static void start_values(Instance *inst)
{
    static const uint8_t bin_p[] = {0xde, 0xad}, bin_u[] = {0x00, 0x01, 0xff};
    inst->time = 0.0;
    for (int t = 0; t < NT; t++)
        for (int k = 0; k < 2; k++) {
            free(inst->slot[t][k].s);
            free(inst->slot[t][k].bin);
            memset(&inst->slot[t][k], 0, sizeof(Value));
        }
    inst->slot[T_F32][0].f32 = 0.25f;  inst->slot[T_F32][1].f32 = 0.1f;
    inst->slot[T_F64][0].f64 = 0.5;    inst->slot[T_F64][1].f64 = 0.1;
    inst->slot[T_I8][0].i64 = -8;      inst->slot[T_I8][1].i64 = -128;
    inst->slot[T_U8][0].u64 = 8;       inst->slot[T_U8][1].u64 = 255;
    inst->slot[T_I16][0].i64 = -16;    inst->slot[T_I16][1].i64 = -32768;
    inst->slot[T_U16][0].u64 = 16;     inst->slot[T_U16][1].u64 = 65535;
    inst->slot[T_I32][0].i64 = -32;    inst->slot[T_I32][1].i64 = -2147483647 - 1;
    inst->slot[T_U32][0].u64 = 32;     inst->slot[T_U32][1].u64 = 4294967295u;
    inst->slot[T_I64][0].i64 = -64;    inst->slot[T_I64][1].i64 = INT64_MIN;
    inst->slot[T_U64][0].u64 = 64;     inst->slot[T_U64][1].u64 = UINT64_MAX;
    inst->slot[T_BOOL][0].b = true;    inst->slot[T_BOOL][1].b = false;
    set_string(&inst->slot[T_STR][0], "Set me!");
    set_string(&inst->slot[T_STR][1], "a, \"quoted\" text");
    set_binary(&inst->slot[T_BIN][0], bin_p, sizeof bin_p);
    set_binary(&inst->slot[T_BIN][1], bin_u, sizeof bin_u);
    inst->slot[T_ENUM][0].i64 = 2;     inst->slot[T_ENUM][1].i64 = 1;
}

/* The value behind a value reference of type t: NULL for an unknown reference; *settable for
 * parameters and inputs. Outputs are the inputs (feedthrough). */
static Value *value_of(Instance *inst, fmi3ValueReference vr, int t, int *settable)
{
    unsigned k = vr % 10;
    if ((int)(vr / 10) != t || k < 1 || k > 3) return NULL;
    *settable = k < 3 && inst->mode != TERMINATED;
    return &inst->slot[t][k == 1 ? 0 : 1];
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
    if (!instantiationToken || strcmp(instantiationToken, TOKEN) != 0 || eventModeUsed) {
        if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                                   "wrong instantiation token or event mode requested");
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
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", "co-simulation only");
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
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", "co-simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    Instance *inst = (Instance *)instance;
    if (!inst) return;
    for (int t = 0; t < NT; t++)
        for (int k = 0; k < 2; k++) {
            free(inst->slot[t][k].s);
            free(inst->slot[t][k].bin);
        }
    free(inst);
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

/* Get and set of one numeric type: `field` is the member of Value that holds it. */
#define NUMERIC(T, ctype, t, field)                                                                            \
fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, ctype values[],      \
                      size_t nValues)                                                                          \
{                                                                                                              \
    Instance *inst = (Instance *)instance;                                                                     \
    int settable;                                                                                              \
    if (!inst || nvr != nValues) return fmi3Error;                                                             \
    for (size_t i = 0; i < nvr; i++) {                                                                         \
        Value *v = value_of(inst, vr[i], t, &settable);                                                        \
        if (!v) { logError(inst, "fmi3Get" #T ": unknown value reference"); return fmi3Error; }                \
        values[i] = (ctype)v->field;                                                                           \
    }                                                                                                          \
    return fmi3OK;                                                                                             \
}                                                                                                              \
fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const ctype values[], \
                      size_t nValues)                                                                          \
{                                                                                                              \
    Instance *inst = (Instance *)instance;                                                                     \
    int settable;                                                                                              \
    if (!inst || nvr != nValues) return fmi3Error;                                                             \
    for (size_t i = 0; i < nvr; i++) {                                                                         \
        Value *v = value_of(inst, vr[i], t, &settable);                                                        \
        if (!v || !settable) { logError(inst, "fmi3Set" #T ": not a settable variable"); return fmi3Error; }   \
        v->field = values[i];                                                                                  \
    }                                                                                                          \
    return fmi3OK;                                                                                             \
}

NUMERIC(Float32, fmi3Float32, T_F32, f32)
NUMERIC(Int8, fmi3Int8, T_I8, i64)
NUMERIC(UInt8, fmi3UInt8, T_U8, u64)
NUMERIC(Int16, fmi3Int16, T_I16, i64)
NUMERIC(UInt16, fmi3UInt16, T_U16, u64)
NUMERIC(Int32, fmi3Int32, T_I32, i64)
NUMERIC(UInt32, fmi3UInt32, T_U32, u64)
NUMERIC(UInt64, fmi3UInt64, T_U64, u64)
NUMERIC(Boolean, fmi3Boolean, T_BOOL, b)

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues)
{
    Instance *inst = (Instance *)instance;
    int settable;
    if (!inst || nvr != nValues) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == 0) { values[i] = inst->time; continue; }
        Value *v = value_of(inst, vr[i], T_F64, &settable);
        if (!v) { logError(inst, "fmi3GetFloat64: unknown value reference"); return fmi3Error; }
        values[i] = v->f64;
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues)
{
    Instance *inst = (Instance *)instance;
    int settable;
    if (!inst || nvr != nValues) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        Value *v = value_of(inst, vr[i], T_F64, &settable);
        if (!v || !settable) { logError(inst, "fmi3SetFloat64: not a settable variable"); return fmi3Error; }
        v->f64 = values[i];
    }
    return fmi3OK;
}

/* Int64 variables and Enumerations (which FMI 3.0 reads and sets as Int64). */
fmi3Status fmi3GetInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Int64 values[],
                        size_t nValues)
{
    Instance *inst = (Instance *)instance;
    int settable;
    if (!inst || nvr != nValues) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        Value *v = value_of(inst, vr[i], vr[i] / 10 == T_ENUM ? T_ENUM : T_I64, &settable);
        if (!v) { logError(inst, "fmi3GetInt64: unknown value reference"); return fmi3Error; }
        values[i] = v->i64;
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Int64 values[],
                        size_t nValues)
{
    Instance *inst = (Instance *)instance;
    int settable;
    if (!inst || nvr != nValues) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        Value *v = value_of(inst, vr[i], vr[i] / 10 == T_ENUM ? T_ENUM : T_I64, &settable);
        if (!v || !settable) { logError(inst, "fmi3SetInt64: not a settable variable"); return fmi3Error; }
        if (vr[i] / 10 == T_ENUM && (values[i] < 1 || values[i] > 3)) {
            logError(inst, "fmi3SetInt64: Enumeration value outside 1..3");
            return fmi3Error;
        }
        v->i64 = values[i];
    }
    return fmi3OK;
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3String values[],
                         size_t nValues)
{
    Instance *inst = (Instance *)instance;
    int settable;
    if (!inst || nvr != nValues) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        Value *v = value_of(inst, vr[i], T_STR, &settable);
        if (!v) { logError(inst, "fmi3GetString: unknown value reference"); return fmi3Error; }
        values[i] = v->s;
    }
    return fmi3OK;
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const fmi3String values[], size_t nValues)
{
    Instance *inst = (Instance *)instance;
    int settable;
    if (!inst || nvr != nValues) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        Value *v = value_of(inst, vr[i], T_STR, &settable);
        if (!v || !settable || !values[i]) { logError(inst, "fmi3SetString: not a settable variable"); return fmi3Error; }
        set_string(v, values[i]);
    }
    return fmi3OK;
}

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues)
{
    Instance *inst = (Instance *)instance;
    int settable;
    if (!inst || nvr != nValues) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        Value *v = value_of(inst, vr[i], T_BIN, &settable);
        if (!v) { logError(inst, "fmi3GetBinary: unknown value reference"); return fmi3Error; }
        values[i] = v->bin;
        valueSizes[i] = v->nbin;
    }
    return fmi3OK;
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues)
{
    Instance *inst = (Instance *)instance;
    int settable;
    if (!inst || nvr != nValues) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        Value *v = value_of(inst, vr[i], T_BIN, &settable);
        if (!v || !settable) { logError(inst, "fmi3SetBinary: not a settable variable"); return fmi3Error; }
        set_binary(v, values[i], valueSizes[i]);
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
    inst->time = currentCommunicationPoint + communicationStepSize;
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = inst->time;
    return fmi3OK;
}

/* Everything else is not supported. */
#define STUB(name, ...) fmi3Status name(__VA_ARGS__) { return unsupported(instance, #name); }

STUB(fmi3EnterEventMode, fmi3Instance instance)
STUB(fmi3GetClock, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
     fmi3Clock values[])
STUB(fmi3SetClock, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
     const fmi3Clock values[])
STUB(fmi3GetNumberOfVariableDependencies, fmi3Instance instance, fmi3ValueReference valueReference, size_t*
     nDependencies)
STUB(fmi3GetVariableDependencies, fmi3Instance instance, fmi3ValueReference dependent, size_t
     elementIndicesOfDependent[], fmi3ValueReference independents[], size_t elementIndicesOfIndependents[],
     fmi3DependencyKind dependencyKinds[], size_t nDependencies)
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
STUB(fmi3EnterConfigurationMode, fmi3Instance instance)
STUB(fmi3ExitConfigurationMode, fmi3Instance instance)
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
STUB(fmi3UpdateDiscreteStates, fmi3Instance instance, fmi3Boolean* discreteStatesNeedUpdate, fmi3Boolean*
     terminateSimulation, fmi3Boolean* nominalsOfContinuousStatesChanged, fmi3Boolean*
     valuesOfContinuousStatesChanged, fmi3Boolean* nextEventTimeDefined, fmi3Float64* nextEventTime)
STUB(fmi3EnterContinuousTimeMode, fmi3Instance instance)
STUB(fmi3CompletedIntegratorStep, fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
     fmi3Boolean* enterEventMode, fmi3Boolean* terminateSimulation)
STUB(fmi3SetTime, fmi3Instance instance, fmi3Float64 time)
STUB(fmi3SetContinuousStates, fmi3Instance instance, const fmi3Float64 continuousStates[], size_t
     nContinuousStates)
STUB(fmi3GetContinuousStateDerivatives, fmi3Instance instance, fmi3Float64 derivatives[], size_t
     nContinuousStates)
STUB(fmi3GetEventIndicators, fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators)
STUB(fmi3GetContinuousStates, fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates)
STUB(fmi3GetNominalsOfContinuousStates, fmi3Instance instance, fmi3Float64 nominals[], size_t
     nContinuousStates)
STUB(fmi3GetNumberOfEventIndicators, fmi3Instance instance, size_t* nEventIndicators)
STUB(fmi3GetNumberOfContinuousStates, fmi3Instance instance, size_t* nContinuousStates)
STUB(fmi3EnterStepMode, fmi3Instance instance)
STUB(fmi3GetOutputDerivatives, fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
     nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues)
STUB(fmi3ActivateModelPartition, fmi3Instance instance, fmi3ValueReference clockReference, fmi3Float64
     activationTime)
STUB(fmi3GetFMUState, fmi3Instance instance, fmi3FMUState* FMUState)
STUB(fmi3SetFMUState, fmi3Instance instance, fmi3FMUState FMUState)
STUB(fmi3FreeFMUState, fmi3Instance instance, fmi3FMUState* FMUState)
