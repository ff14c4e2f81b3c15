/* odd_strings2: a hand-written FMI 2.0 co-simulation model whose String output is a different awkward text at
 * every step: CSV separators and quotes, line breaks, non-ASCII, empty, white space at either end (Python's and
 * Unicode's), and byte strings that are not UTF-8; fmi2GetString can be made to give a null pointer or fail.
 *
 *   vr 0  time     independent
 *   vr 1  text     String output: TEXTS[(steps taken / hold) % N_TEXTS]
 *   vr 2  count    Integer output: the steps taken
 *   vr 3  hold     Integer parameter (1): steps each text is held
 *   vr 4  null_at  Integer parameter (-1): after that many steps fmi2GetString gives a null pointer for text
 *   vr 5  fail_at  Integer parameter (-1): after that many steps fmi2GetString returns fmi2Error
 */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define GUID "{5b1e7d0c-93a4-4c2e-8f61-0d7a2c94be13}"

static const char *const TEXTS[] = {
    "plain", "a,b", "say \"hi\"", "two\nlines", "cr\rhere", "caf\xc3\xa9 \xe2\x82\xac", "", " lead", "trail ",
    "\xe3\x80\x80ideographic space", "nbsp\xc2\xa0", "\x1f unit separator", "bad \xff byte", "cut \xc3",
    "surrogate \xed\xa0\x80", "overlong \xc0\xaf", "plain", "\"", ",", "emoji \xf0\x9f\x98\x80",
};
#define N_TEXTS ((int)(sizeof TEXTS / sizeof TEXTS[0]))

enum { INSTANTIATED, INITIALIZATION, STEP, TERMINATED };

typedef struct {
    fmi2CallbackFunctions cb;
    fmi2String name;
    int mode;
    double time;
    int steps, hold, null_at, fail_at;
} Instance;

static void logError(Instance *inst, const char *message)
{
    if (inst->cb.logger) inst->cb.logger(inst->cb.componentEnvironment, inst->name, fmi2Error, "logStatusError",
                                         "%s", message);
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
    inst->hold = 1;
    inst->null_at = inst->fail_at = -1;
    return inst;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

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
    inst->mode = INSTANTIATED;
    inst->steps = 0;
    inst->hold = 1;
    inst->null_at = inst->fail_at = -1;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    Instance *inst = (Instance *)c;
    if (!inst) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != 0) { logError(inst, "fmi2GetReal: unknown value reference"); return fmi2Error; }
        value[i] = inst->time;
    }
    return fmi2OK;
}

static int *integer(Instance *inst, fmi2ValueReference vr)
{
    switch (vr) {
    case 2: return &inst->steps;
    case 3: return &inst->hold;
    case 4: return &inst->null_at;
    case 5: return &inst->fail_at;
    default: return NULL;
    }
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    Instance *inst = (Instance *)c;
    if (!inst) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        int *v = integer(inst, vr[i]);
        if (!v) { logError(inst, "fmi2GetInteger: unknown value reference"); return fmi2Error; }
        value[i] = *v;
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    Instance *inst = (Instance *)c;
    if (!inst) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        int *v = integer(inst, vr[i]);
        if (!v || vr[i] == 2 || (vr[i] == 3 && value[i] < 1)) {
            logError(inst, "fmi2SetInteger: not a settable variable or value");
            return fmi2Error;
        }
        *v = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    Instance *inst = (Instance *)c;
    if (!inst) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != 1) { logError(inst, "fmi2GetString: unknown value reference"); return fmi2Error; }
        if (inst->steps == inst->fail_at) { logError(inst, "fmi2GetString: failing as asked"); return fmi2Error; }
        value[i] = inst->steps == inst->null_at ? NULL : TEXTS[(inst->steps / inst->hold) % N_TEXTS];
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
    inst->steps++;
    return fmi2OK;
}

/* Everything else is not supported. */
#define STUB(name, ...) fmi2Status name(__VA_ARGS__) {                                                       \
    Instance *inst = (Instance *)c;                                                                          \
    if (inst) logError(inst, #name " is not supported");                                                     \
    return fmi2Error;                                                                                        \
}

STUB(fmi2GetBoolean, fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
STUB(fmi2SetBoolean, fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
STUB(fmi2SetReal, fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
STUB(fmi2SetString, fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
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
