/* all_types2: a hand-written FMI 2.0 co-simulation Feedthrough with a parameter, an input and an output
 * of every FMI 2.0 variable type (see modelDescription.xml).
 *
 *   type index t: 1 Real, 2 Integer, 3 Boolean, 4 String, 5 Enumeration (read and set as Integer)
 *   value reference 10 t + 1: <T>_parameter, 10 t + 2: <T>_input, 10 t + 3: <T>_output = <T>_input
 *   value reference 0: time
 */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define GUID "{1f0e0c2a-7c2b-4d55-8d1e-3a9b2f6c4e70}"
#define NT 6

enum { INSTANTIATED, INITIALIZATION, STEP, TERMINATED };
enum { T_REAL = 1, T_INT, T_BOOL, T_STR, T_ENUM };

typedef struct { double r; int i; char *s; } Value;

typedef struct {
    fmi2CallbackFunctions cb;
    fmi2String name;
    int mode;
    double time;
    Value slot[NT][2];
} Instance;

static void logError(Instance *inst, const char *message)
{
    if (inst->cb.logger) inst->cb.logger(inst->cb.componentEnvironment, inst->name, fmi2Error, "logStatusError",
                                         "%s", message);
}

static void set_string(Value *v, const char *s)
{
    free(v->s);
    v->s = malloc(strlen(s) + 1);
    if (v->s) strcpy(v->s, s);
}

static void start_values(Instance *inst)
{
    inst->time = 0.0;
    for (int t = 0; t < NT; t++)
        for (int k = 0; k < 2; k++) {
            free(inst->slot[t][k].s);
            memset(&inst->slot[t][k], 0, sizeof(Value));
        }
    inst->slot[T_REAL][0].r = 0.5;  inst->slot[T_REAL][1].r = 0.1;
    inst->slot[T_INT][0].i = -32;   inst->slot[T_INT][1].i = -2147483647 - 1;
    inst->slot[T_BOOL][0].i = 1;    inst->slot[T_BOOL][1].i = 0;
    set_string(&inst->slot[T_STR][0], "Set me!");
    set_string(&inst->slot[T_STR][1], "a, \"quoted\" text");
    inst->slot[T_ENUM][0].i = 2;    inst->slot[T_ENUM][1].i = 1;
}

static Value *value_of(Instance *inst, fmi2ValueReference vr, int t, int *settable)
{
    unsigned k = vr % 10;
    if ((int)(vr / 10) != t || k < 1 || k > 3) return NULL;
    *settable = k < 3 && inst->mode != TERMINATED;
    return &inst->slot[t][k == 1 ? 0 : 1];
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    (void)loggingOn; (void)nCategories; (void)categories;
    return c ? fmi2OK : fmi2Error;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    (void)fmuResourceLocation; (void)visible; (void)loggingOn;
    if (!functions || fmuType != fmi2CoSimulation || !fmuGUID || strcmp(fmuGUID, GUID) != 0) return NULL;
    Instance *inst = calloc(1, sizeof *inst);
    if (!inst) return NULL;
    inst->cb = *functions;
    inst->name = instanceName;
    inst->mode = INSTANTIATED;
    start_values(inst);
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (!inst) return;
    for (int t = 0; t < NT; t++)
        for (int k = 0; k < 2; k++) free(inst->slot[t][k].s);
    free(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    Instance *inst = (Instance *)c;
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!inst || inst->mode != INSTANTIATED) return fmi2Error;
    inst->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (!inst || inst->mode != INSTANTIATED) return fmi2Error;
    inst->mode = INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (!inst || inst->mode != INITIALIZATION) return fmi2Error;
    inst->mode = STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (!inst) return fmi2Error;
    inst->mode = TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (!inst) return fmi2Error;
    start_values(inst);
    inst->mode = INSTANTIATED;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    Instance *inst = (Instance *)c;
    int settable;
    if (!inst) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == 0) { value[i] = inst->time; continue; }
        Value *v = value_of(inst, vr[i], T_REAL, &settable);
        if (!v) { logError(inst, "fmi2GetReal: unknown value reference"); return fmi2Error; }
        value[i] = v->r;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    Instance *inst = (Instance *)c;
    int settable;
    if (!inst) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        Value *v = value_of(inst, vr[i], T_REAL, &settable);
        if (!v || !settable) { logError(inst, "fmi2SetReal: not a settable variable"); return fmi2Error; }
        v->r = value[i];
    }
    return fmi2OK;
}

/* Integer variables and Enumerations (which FMI 2.0 reads and sets as Integer). */
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    Instance *inst = (Instance *)c;
    int settable;
    if (!inst) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        Value *v = value_of(inst, vr[i], vr[i] / 10 == T_ENUM ? T_ENUM : T_INT, &settable);
        if (!v) { logError(inst, "fmi2GetInteger: unknown value reference"); return fmi2Error; }
        value[i] = v->i;
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    Instance *inst = (Instance *)c;
    int settable;
    if (!inst) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        Value *v = value_of(inst, vr[i], vr[i] / 10 == T_ENUM ? T_ENUM : T_INT, &settable);
        if (!v || !settable) { logError(inst, "fmi2SetInteger: not a settable variable"); return fmi2Error; }
        if (vr[i] / 10 == T_ENUM && (value[i] < 1 || value[i] > 3)) {
            logError(inst, "fmi2SetInteger: Enumeration value outside 1..3");
            return fmi2Error;
        }
        v->i = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    Instance *inst = (Instance *)c;
    int settable;
    if (!inst) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        Value *v = value_of(inst, vr[i], T_BOOL, &settable);
        if (!v) { logError(inst, "fmi2GetBoolean: unknown value reference"); return fmi2Error; }
        value[i] = v->i;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    Instance *inst = (Instance *)c;
    int settable;
    if (!inst) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        Value *v = value_of(inst, vr[i], T_BOOL, &settable);
        if (!v || !settable) { logError(inst, "fmi2SetBoolean: not a settable variable"); return fmi2Error; }
        v->i = value[i] ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    Instance *inst = (Instance *)c;
    int settable;
    if (!inst) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        Value *v = value_of(inst, vr[i], T_STR, &settable);
        if (!v) { logError(inst, "fmi2GetString: unknown value reference"); return fmi2Error; }
        value[i] = v->s;
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    Instance *inst = (Instance *)c;
    int settable;
    if (!inst) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        Value *v = value_of(inst, vr[i], T_STR, &settable);
        if (!v || !settable || !value[i]) { logError(inst, "fmi2SetString: not a settable variable"); return fmi2Error; }
        set_string(v, value[i]);
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    Instance *inst = (Instance *)c;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!inst || inst->mode != STEP) return fmi2Error;
    inst->time = currentCommunicationPoint + communicationStepSize;
    return fmi2OK;
}

/* Everything else is not supported. */
#define STUB(name, ...) fmi2Status name(__VA_ARGS__) {                                                       \
    Instance *inst = (Instance *)c;                                                                          \
    if (inst) logError(inst, #name " is not supported");                                                     \
    return fmi2Error;                                                                                        \
}

STUB(fmi2GetFMUstate, fmi2Component c, fmi2FMUstate *s)
STUB(fmi2SetFMUstate, fmi2Component c, fmi2FMUstate s)
STUB(fmi2FreeFMUstate, fmi2Component c, fmi2FMUstate *s)
STUB(fmi2SerializedFMUstateSize, fmi2Component c, fmi2FMUstate s, size_t *size)
STUB(fmi2SerializeFMUstate, fmi2Component c, fmi2FMUstate s, fmi2Byte state[], size_t size)
STUB(fmi2DeSerializeFMUstate, fmi2Component c, const fmi2Byte state[], size_t size, fmi2FMUstate *s)
STUB(fmi2GetDirectionalDerivative, fmi2Component c, const fmi2ValueReference u[], size_t nu,
     const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[])
STUB(fmi2EnterEventMode, fmi2Component c)
STUB(fmi2NewDiscreteStates, fmi2Component c, fmi2EventInfo *info)
STUB(fmi2EnterContinuousTimeMode, fmi2Component c)
STUB(fmi2CompletedIntegratorStep, fmi2Component c, fmi2Boolean noSet, fmi2Boolean *enter, fmi2Boolean *term)
STUB(fmi2SetTime, fmi2Component c, fmi2Real time)
STUB(fmi2SetContinuousStates, fmi2Component c, const fmi2Real x[], size_t nx)
STUB(fmi2GetDerivatives, fmi2Component c, fmi2Real dx[], size_t nx)
STUB(fmi2GetEventIndicators, fmi2Component c, fmi2Real z[], size_t nz)
STUB(fmi2GetContinuousStates, fmi2Component c, fmi2Real x[], size_t nx)
STUB(fmi2GetNominalsOfContinuousStates, fmi2Component c, fmi2Real x[], size_t nx)
STUB(fmi2SetRealInputDerivatives, fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
     const fmi2Integer order[], const fmi2Real value[])
STUB(fmi2GetRealOutputDerivatives, fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
     const fmi2Integer order[], fmi2Real value[])
STUB(fmi2CancelStep, fmi2Component c)
STUB(fmi2GetStatus, fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
STUB(fmi2GetRealStatus, fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
STUB(fmi2GetIntegerStatus, fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
STUB(fmi2GetBooleanStatus, fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
STUB(fmi2GetStringStatus, fmi2Component c, const fmi2StatusKind s, fmi2String *value)
