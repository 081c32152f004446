/* The FMI 3.0 Co-Simulation API of a system FMU: the same system FMU as mgcore_fmi2.c's, with
 * FMI 3.0's calling sequence over what both layers share (mgcore_sysfmu.c).
 *
 * The FMU has no Event Mode, no Intermediate Update of its own, no clocks, no structural
 * parameters and no FMU state; its variables are Float64, Int32 and Boolean scalars, and the
 * independent variable time.  States: Instantiated -> (fmi3EnterInitializationMode, which
 * takes the start and stop time) Initialization Mode -> (fmi3ExitInitializationMode) Step Mode
 * -> (fmi3Terminate) Terminated; fmi3Reset from any state back to Instantiated.  A call out of
 * order, or any call that fails, returns fmi3Error with a logged message and puts the
 * instance in its error state, where only the getters, fmi3Reset and fmi3FreeInstance are
 * allowed; after a unit's fmi3Fatal (or fmi2Fatal) only fmi3FreeInstance. */
#define _POSIX_C_SOURCE 200809L

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "mgcore_impl.h"

/* what the FMU keeps of its importer */
typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} Importer3;

static void importer_log(const mgc_system *s, int st, const char *cat, const char *msg) {
    const Importer3 *imp = s->importer;
    if (imp && imp->log) imp->log(imp->env, (fmi3Status)st, cat, msg);
}

static const char *const STATE_NAMES[] = {
    [F_INSTANTIATED] = "Instantiated", [F_INIT] = "Initialization Mode",
    [F_STEPPING] = "Step Mode",        [F_TERMINATED] = "Terminated",
    [F_ERROR] = "the error state"};

#define S_INST (1u << F_INSTANTIATED)
#define S_INIT (1u << F_INIT)
#define S_STEP (1u << F_STEPPING)
#define S_TERM (1u << F_TERMINATED)
#define S_ERR (1u << F_ERROR)
#define S_ANY (S_INST | S_INIT | S_STEP | S_TERM | S_ERR)
#define S_GET (S_INIT | S_STEP | S_TERM | S_ERR)

/* a live instance in one of the states of mask, else the call is refused naming the state */
static int allowed(mgc_system *s, const char *fname, unsigned mask, int *st) {
    if (!s) {
        *st = fmi3Error;
        return 0;
    }
    if (s->state == F_FATAL) {
        *st = core_fmu_dead(s, fname);
        return 0;
    }
    if (s->state < 0 || s->state > F_ERROR || !(mask & (1u << s->state))) {
        *st = core_fmu_refuse(s, "%s is not allowed in %s", fname,
                              s->state >= 0 && s->state <= F_ERROR && STATE_NAMES[s->state]
                                  ? STATE_NAMES[s->state]
                                  : "this state");
        return 0;
    }
    return 1;
}

#define ALLOW(c, fname, mask)                                                                  \
    do {                                                                                       \
        int st_;                                                                               \
        if (!allowed((mgc_system *)(c), (fname), (mask), &st_)) return (fmi3Status)st_;        \
    } while (0)

#define refuse(s, ...) ((fmi3Status)core_fmu_refuse((mgc_system *)(s), __VA_ARGS__))

/* a call of a feature the FMU does not have (its capability flag named) */
#define NOT_PROVIDED(c, fname, why)                                                            \
    do {                                                                                       \
        ALLOW(c, fname, S_ANY);                                                                \
        return refuse(c, "%s: %s", fname, why);                                                \
    } while (0)

/* ------------------------------------------------------------ instantiation */

static void log_plain(fmi3InstanceEnvironment env, fmi3LogMessageCallback log, const char *msg) {
    if (log) log(env, fmi3Error, "logStatusError", msg);
}

FMI3_Export fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    const char *fname = "fmi3InstantiateCoSimulation";
    char dir[4096], msg[3 * MGC_MSG];
    size_t k;
    Importer3 *imp;
    mgc_system *s;
    const char *name = instanceName ? instanceName : "";
    (void)visible;
    (void)earlyReturnAllowed; /* the FMU never returns early */
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate; /* it has no intermediateUpdate variables: never called */
    if (eventModeUsed) {
        log_plain(instanceEnvironment, logMessage,
                  "fmi3InstantiateCoSimulation: eventModeUsed = true, but the system FMU has no "
                  "Event Mode (hasEventMode = false)");
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0) {
        log_plain(instanceEnvironment, logMessage,
                  "fmi3InstantiateCoSimulation: requiredIntermediateVariables is not empty, but "
                  "the system FMU has no intermediateUpdate variables");
        return NULL;
    }
    if (!resourcePath || !resourcePath[0]) {
        log_plain(instanceEnvironment, logMessage,
                  "fmi3InstantiateCoSimulation: resourcePath is empty (the system FMU reads "
                  "resources/system.txt)");
        return NULL;
    }
    snprintf(dir, sizeof dir, "%s", resourcePath);
    for (k = strlen(dir); k > 1 && dir[k - 1] == '/'; k--) dir[k - 1] = 0;
    imp = malloc(sizeof *imp);
    if (!imp) {
        log_plain(instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation: out of memory");
        return NULL;
    }
    imp->env = instanceEnvironment;
    imp->log = logMessage;
    s = core_fmu_instantiate(3, fname, dir, instantiationToken, name, loggingOn, importer_log,
                             imp, msg, sizeof msg);
    if (!s) {
        if (msg[0]) log_plain(instanceEnvironment, logMessage, msg);
        free(imp);
    }
    return s;
}

FMI3_Export fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName,
                                                      fmi3String instantiationToken,
                                                      fmi3String resourcePath,
                                                      fmi3Boolean visible, fmi3Boolean loggingOn,
                                                      fmi3InstanceEnvironment instanceEnvironment,
                                                      fmi3LogMessageCallback logMessage) {
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    log_plain(instanceEnvironment, logMessage,
              "fmi3InstantiateModelExchange: the system FMU is Co-Simulation only");
    return NULL;
}

FMI3_Export fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    log_plain(instanceEnvironment, logMessage,
              "fmi3InstantiateScheduledExecution: the system FMU is Co-Simulation only");
    return NULL;
}

FMI3_Export void fmi3FreeInstance(fmi3Instance instance) {
    mgc_system *s = instance;
    void *imp;
    if (!s) return;
    imp = s->importer;
    core_fmu_free(s);
    free(imp);
}

FMI3_Export const char *fmi3GetVersion(void) { return fmi3Version; }

FMI3_Export fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn,
                                           size_t nCategories, const fmi3String categories[]) {
    (void)nCategories;
    (void)categories;
    ALLOW(instance, "fmi3SetDebugLogging", S_ANY);
    ((mgc_system *)instance)->logging = loggingOn != 0;
    return fmi3OK;
}

/* ------------------------------------------------------------------ the run */

FMI3_Export fmi3Status fmi3EnterInitializationMode(fmi3Instance instance,
                                                   fmi3Boolean toleranceDefined,
                                                   fmi3Float64 tolerance, fmi3Float64 startTime,
                                                   fmi3Boolean stopTimeDefined,
                                                   fmi3Float64 stopTime) {
    const char *fname = "fmi3EnterInitializationMode";
    mgc_system *s = instance;
    int st;
    (void)toleranceDefined;
    (void)tolerance;
    ALLOW(s, fname, S_INST);
    st = core_fmu_setup(s, fname, startTime, stopTimeDefined != 0, stopTime);
    if (st != fmi3OK) return (fmi3Status)st;
    return (fmi3Status)core_fmu_enter_init(s, fname);
}

FMI3_Export fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    ALLOW(instance, "fmi3ExitInitializationMode", S_INIT);
    return (fmi3Status)core_fmu_exit_init(instance, "fmi3ExitInitializationMode");
}

FMI3_Export fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    NOT_PROVIDED(instance, "fmi3EnterEventMode", "the system FMU has no Event Mode "
                 "(hasEventMode = false)");
}

FMI3_Export fmi3Status fmi3Terminate(fmi3Instance instance) {
    ALLOW(instance, "fmi3Terminate", S_STEP);
    return (fmi3Status)core_fmu_terminate(instance, "fmi3Terminate");
}

FMI3_Export fmi3Status fmi3Reset(fmi3Instance instance) {
    ALLOW(instance, "fmi3Reset", S_ANY);
    return (fmi3Status)core_fmu_reset(instance, "fmi3Reset");
}

FMI3_Export fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                                  fmi3Float64 communicationStepSize,
                                  fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                  fmi3Boolean *eventHandlingNeeded,
                                  fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                                  fmi3Float64 *lastSuccessfulTime) {
    mgc_system *s = instance;
    int st;
    (void)noSetFMUStatePriorToCurrentPoint;
    ALLOW(s, "fmi3DoStep", S_STEP);
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return refuse(s, "fmi3DoStep: an output argument is NULL");
    st = core_fmu_do_step(s, "fmi3DoStep", currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = s->t;
    return (fmi3Status)st;
}

FMI3_Export fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    NOT_PROVIDED(instance, "fmi3EnterStepMode", "the system FMU has no Event Mode (hasEventMode "
                 "= false): it is in Step Mode after fmi3ExitInitializationMode");
}

FMI3_Export fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance,
                                                fmi3Boolean *discreteStatesNeedUpdate,
                                                fmi3Boolean *terminateSimulation,
                                                fmi3Boolean *nominalsOfContinuousStatesChanged,
                                                fmi3Boolean *valuesOfContinuousStatesChanged,
                                                fmi3Boolean *nextEventTimeDefined,
                                                fmi3Float64 *nextEventTime) {
    (void)discreteStatesNeedUpdate;
    (void)terminateSimulation;
    (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged;
    (void)nextEventTimeDefined;
    (void)nextEventTime;
    NOT_PROVIDED(instance, "fmi3UpdateDiscreteStates", "the system FMU has no Event Mode "
                 "(hasEventMode = false)");
}

FMI3_Export fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    NOT_PROVIDED(instance, "fmi3EvaluateDiscreteStates", "the system FMU has no clocks");
}

FMI3_Export fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance,
                                                const fmi3ValueReference valueReferences[],
                                                size_t nValueReferences, const fmi3Int32 orders[],
                                                fmi3Float64 values[], size_t nValues) {
    (void)valueReferences;
    (void)orders;
    (void)values;
    (void)nValues;
    ALLOW(instance, "fmi3GetOutputDerivatives", S_STEP | S_TERM | S_ERR);
    if (!nValueReferences) return fmi3OK;
    return refuse(instance, "fmi3GetOutputDerivatives: maxOutputDerivativeOrder is 0");
}

FMI3_Export fmi3Status fmi3ActivateModelPartition(fmi3Instance instance,
                                                  fmi3ValueReference clockReference,
                                                  fmi3Float64 activationTime) {
    (void)clockReference;
    (void)activationTime;
    NOT_PROVIDED(instance, "fmi3ActivateModelPartition", "the system FMU is Co-Simulation only");
}

/* -------------------------------------------------------------- variables */

/* Float64, Int32 and Boolean scalars: nValues is the number of value references */
static fmi3Status get(fmi3Instance c, const char *fname, int type, const fmi3ValueReference vr[],
                      size_t nvr, double *real, int *integer, fmi3Boolean *boolean,
                      size_t nValues) {
    ALLOW(c, fname, S_GET);
    if (nValues != nvr)
        return refuse(c, "%s: nValues = %lu, but the %lu variables are scalars", fname,
                      (unsigned long)nValues, (unsigned long)nvr);
    return (fmi3Status)core_fmu_get(c, fname, type, vr, nvr, real, integer, boolean);
}

static fmi3Status set(fmi3Instance c, const char *fname, int type, const fmi3ValueReference vr[],
                      size_t nvr, const double *real, const int *integer,
                      const fmi3Boolean *boolean, size_t nValues) {
    ALLOW(c, fname, S_INST | S_INIT | S_STEP);
    if (nValues != nvr)
        return refuse(c, "%s: nValues = %lu, but the %lu variables are scalars", fname,
                      (unsigned long)nValues, (unsigned long)nvr);
    return (fmi3Status)core_fmu_set(c, fname, type, vr, nvr, real, integer, boolean);
}

FMI3_Export fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[],
                                      size_t nvr, fmi3Float64 values[], size_t nValues) {
    return get(instance, "fmi3GetFloat64", T_REAL, vr, nvr, values, NULL, NULL, nValues);
}

FMI3_Export fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[],
                                    size_t nvr, fmi3Int32 values[], size_t nValues) {
    return get(instance, "fmi3GetInt32", T_INTEGER, vr, nvr, NULL, values, NULL, nValues);
}

FMI3_Export fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[],
                                      size_t nvr, fmi3Boolean values[], size_t nValues) {
    return get(instance, "fmi3GetBoolean", T_BOOLEAN, vr, nvr, NULL, NULL, values, nValues);
}

FMI3_Export fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[],
                                      size_t nvr, const fmi3Float64 values[], size_t nValues) {
    return set(instance, "fmi3SetFloat64", T_REAL, vr, nvr, values, NULL, NULL, nValues);
}

FMI3_Export fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[],
                                    size_t nvr, const fmi3Int32 values[], size_t nValues) {
    return set(instance, "fmi3SetInt32", T_INTEGER, vr, nvr, NULL, values, NULL, nValues);
}

FMI3_Export fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[],
                                      size_t nvr, const fmi3Boolean values[], size_t nValues) {
    return set(instance, "fmi3SetBoolean", T_BOOLEAN, vr, nvr, NULL, NULL, values, nValues);
}

/* the types the FMU has no variables of: an empty call is fine, any other is refused */
static fmi3Status none_of(fmi3Instance c, const char *fname, const char *type, size_t nvr,
                          unsigned mask) {
    ALLOW(c, fname, mask);
    if (!nvr) return fmi3OK;
    return refuse(c, "%s: the system FMU has no %s variables", fname, type);
}

#define NO_GETTER(T, CT)                                                                       \
    FMI3_Export fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference vr[],    \
                                      size_t nvr, CT values[], size_t nValues) {               \
        (void)vr;                                                                              \
        (void)values;                                                                          \
        (void)nValues;                                                                         \
        return none_of(instance, "fmi3Get" #T, #T, nvr, S_GET);                                \
    }
#define NO_SETTER(T, CT)                                                                       \
    FMI3_Export fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference vr[],    \
                                      size_t nvr, const CT values[], size_t nValues) {         \
        (void)vr;                                                                              \
        (void)values;                                                                          \
        (void)nValues;                                                                         \
        return none_of(instance, "fmi3Set" #T, #T, nvr, S_INST | S_INIT | S_STEP);             \
    }

NO_GETTER(Float32, fmi3Float32)
NO_GETTER(Int8, fmi3Int8)
NO_GETTER(UInt8, fmi3UInt8)
NO_GETTER(Int16, fmi3Int16)
NO_GETTER(UInt16, fmi3UInt16)
NO_GETTER(UInt32, fmi3UInt32)
NO_GETTER(Int64, fmi3Int64)
NO_GETTER(UInt64, fmi3UInt64)
NO_GETTER(String, fmi3String)
NO_SETTER(Float32, fmi3Float32)
NO_SETTER(Int8, fmi3Int8)
NO_SETTER(UInt8, fmi3UInt8)
NO_SETTER(Int16, fmi3Int16)
NO_SETTER(UInt16, fmi3UInt16)
NO_SETTER(UInt32, fmi3UInt32)
NO_SETTER(Int64, fmi3Int64)
NO_SETTER(UInt64, fmi3UInt64)
NO_SETTER(String, fmi3String)

FMI3_Export fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[],
                                     size_t nvr, size_t valueSizes[], fmi3Binary values[],
                                     size_t nValues) {
    (void)vr;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return none_of(instance, "fmi3GetBinary", "Binary", nvr, S_GET);
}

FMI3_Export fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[],
                                     size_t nvr, const size_t valueSizes[],
                                     const fmi3Binary values[], size_t nValues) {
    (void)vr;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return none_of(instance, "fmi3SetBinary", "Binary", nvr, S_INST | S_INIT | S_STEP);
}

FMI3_Export fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[],
                                    size_t nvr, fmi3Clock values[]) {
    (void)vr;
    (void)values;
    return none_of(instance, "fmi3GetClock", "Clock", nvr, S_GET);
}

FMI3_Export fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[],
                                    size_t nvr, const fmi3Clock values[]) {
    (void)vr;
    (void)values;
    return none_of(instance, "fmi3SetClock", "Clock", nvr, S_INST | S_INIT | S_STEP);
}

/* ------------------------------------------------ not provided (capability flags) */

FMI3_Export fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                                           fmi3ValueReference valueReference,
                                                           size_t *nDependencies) {
    (void)valueReference;
    (void)nDependencies;
    NOT_PROVIDED(instance, "fmi3GetNumberOfVariableDependencies",
                 "the dependencies are those of modelDescription.xml "
                 "(providesPerElementDependencies = false)");
}

FMI3_Export fmi3Status fmi3GetVariableDependencies(fmi3Instance instance,
                                                   fmi3ValueReference dependent,
                                                   size_t elementIndicesOfDependent[],
                                                   fmi3ValueReference independents[],
                                                   size_t elementIndicesOfIndependents[],
                                                   fmi3DependencyKind dependencyKinds[],
                                                   size_t nDependencies) {
    (void)dependent;
    (void)elementIndicesOfDependent;
    (void)independents;
    (void)elementIndicesOfIndependents;
    (void)dependencyKinds;
    (void)nDependencies;
    NOT_PROVIDED(instance, "fmi3GetVariableDependencies",
                 "the dependencies are those of modelDescription.xml "
                 "(providesPerElementDependencies = false)");
}

FMI3_Export fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    (void)FMUState;
    NOT_PROVIDED(instance, "fmi3GetFMUState", "canGetAndSetFMUState is false");
}

FMI3_Export fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    (void)FMUState;
    NOT_PROVIDED(instance, "fmi3SetFMUState", "canGetAndSetFMUState is false");
}

FMI3_Export fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    (void)FMUState;
    NOT_PROVIDED(instance, "fmi3FreeFMUState", "canGetAndSetFMUState is false");
}

FMI3_Export fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                                  size_t *size) {
    (void)FMUState;
    (void)size;
    NOT_PROVIDED(instance, "fmi3SerializedFMUStateSize", "canSerializeFMUState is false");
}

FMI3_Export fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                             fmi3Byte serializedState[], size_t size) {
    (void)FMUState;
    (void)serializedState;
    (void)size;
    NOT_PROVIDED(instance, "fmi3SerializeFMUState", "canSerializeFMUState is false");
}

FMI3_Export fmi3Status fmi3DeserializeFMUState(fmi3Instance instance,
                                               const fmi3Byte serializedState[], size_t size,
                                               fmi3FMUState *FMUState) {
    (void)serializedState;
    (void)size;
    (void)FMUState;
    NOT_PROVIDED(instance, "fmi3DeserializeFMUState", "canSerializeFMUState is false");
}

FMI3_Export fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance,
                                                    const fmi3ValueReference unknowns[],
                                                    size_t nUnknowns,
                                                    const fmi3ValueReference knowns[],
                                                    size_t nKnowns, const fmi3Float64 seed[],
                                                    size_t nSeed, fmi3Float64 sensitivity[],
                                                    size_t nSensitivity) {
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    NOT_PROVIDED(instance, "fmi3GetDirectionalDerivative",
                 "providesDirectionalDerivatives is false");
}

FMI3_Export fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance,
                                                const fmi3ValueReference unknowns[],
                                                size_t nUnknowns,
                                                const fmi3ValueReference knowns[], size_t nKnowns,
                                                const fmi3Float64 seed[], size_t nSeed,
                                                fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    NOT_PROVIDED(instance, "fmi3GetAdjointDerivative", "providesAdjointDerivatives is false");
}

FMI3_Export fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    NOT_PROVIDED(instance, "fmi3EnterConfigurationMode",
                 "the system FMU has no structural parameters");
}

FMI3_Export fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    NOT_PROVIDED(instance, "fmi3ExitConfigurationMode",
                 "the system FMU has no structural parameters");
}

FMI3_Export fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance,
                                              const fmi3ValueReference vr[], size_t nvr,
                                              fmi3Float64 intervals[],
                                              fmi3IntervalQualifier qualifiers[]) {
    (void)vr;
    (void)nvr;
    (void)intervals;
    (void)qualifiers;
    NOT_PROVIDED(instance, "fmi3GetIntervalDecimal", "the system FMU has no clocks");
}

FMI3_Export fmi3Status fmi3GetIntervalFraction(fmi3Instance instance,
                                               const fmi3ValueReference vr[], size_t nvr,
                                               fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                               fmi3IntervalQualifier qualifiers[]) {
    (void)vr;
    (void)nvr;
    (void)counters;
    (void)resolutions;
    (void)qualifiers;
    NOT_PROVIDED(instance, "fmi3GetIntervalFraction", "the system FMU has no clocks");
}

FMI3_Export fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                           size_t nvr, fmi3Float64 shifts[]) {
    (void)vr;
    (void)nvr;
    (void)shifts;
    NOT_PROVIDED(instance, "fmi3GetShiftDecimal", "the system FMU has no clocks");
}

FMI3_Export fmi3Status fmi3GetShiftFraction(fmi3Instance instance,
                                            const fmi3ValueReference vr[], size_t nvr,
                                            fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)vr;
    (void)nvr;
    (void)counters;
    (void)resolutions;
    NOT_PROVIDED(instance, "fmi3GetShiftFraction", "the system FMU has no clocks");
}

FMI3_Export fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance,
                                              const fmi3ValueReference vr[], size_t nvr,
                                              const fmi3Float64 intervals[]) {
    (void)vr;
    (void)nvr;
    (void)intervals;
    NOT_PROVIDED(instance, "fmi3SetIntervalDecimal", "the system FMU has no clocks");
}

FMI3_Export fmi3Status fmi3SetIntervalFraction(fmi3Instance instance,
                                               const fmi3ValueReference vr[], size_t nvr,
                                               const fmi3UInt64 counters[],
                                               const fmi3UInt64 resolutions[]) {
    (void)vr;
    (void)nvr;
    (void)counters;
    (void)resolutions;
    NOT_PROVIDED(instance, "fmi3SetIntervalFraction", "the system FMU has no clocks");
}

FMI3_Export fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                           size_t nvr, const fmi3Float64 shifts[]) {
    (void)vr;
    (void)nvr;
    (void)shifts;
    NOT_PROVIDED(instance, "fmi3SetShiftDecimal", "the system FMU has no clocks");
}

FMI3_Export fmi3Status fmi3SetShiftFraction(fmi3Instance instance,
                                            const fmi3ValueReference vr[], size_t nvr,
                                            const fmi3UInt64 counters[],
                                            const fmi3UInt64 resolutions[]) {
    (void)vr;
    (void)nvr;
    (void)counters;
    (void)resolutions;
    NOT_PROVIDED(instance, "fmi3SetShiftFraction", "the system FMU has no clocks");
}

/* ---------------------------------------------------- Model Exchange: not provided */

#define ME_ONLY(call) NOT_PROVIDED(instance, call, "the system FMU is Co-Simulation only")

FMI3_Export fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    ME_ONLY("fmi3EnterContinuousTimeMode");
}

FMI3_Export fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                                   fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                                   fmi3Boolean *enterEventMode,
                                                   fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    (void)enterEventMode;
    (void)terminateSimulation;
    ME_ONLY("fmi3CompletedIntegratorStep");
}

FMI3_Export fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    (void)time;
    ME_ONLY("fmi3SetTime");
}

FMI3_Export fmi3Status fmi3SetContinuousStates(fmi3Instance instance,
                                               const fmi3Float64 continuousStates[],
                                               size_t nContinuousStates) {
    (void)continuousStates;
    (void)nContinuousStates;
    ME_ONLY("fmi3SetContinuousStates");
}

FMI3_Export fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance,
                                                         fmi3Float64 derivatives[],
                                                         size_t nContinuousStates) {
    (void)derivatives;
    (void)nContinuousStates;
    ME_ONLY("fmi3GetContinuousStateDerivatives");
}

FMI3_Export fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                              size_t nEventIndicators) {
    (void)eventIndicators;
    (void)nEventIndicators;
    ME_ONLY("fmi3GetEventIndicators");
}

FMI3_Export fmi3Status fmi3GetContinuousStates(fmi3Instance instance,
                                               fmi3Float64 continuousStates[],
                                               size_t nContinuousStates) {
    (void)continuousStates;
    (void)nContinuousStates;
    ME_ONLY("fmi3GetContinuousStates");
}

FMI3_Export fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance,
                                                         fmi3Float64 nominals[],
                                                         size_t nContinuousStates) {
    (void)nominals;
    (void)nContinuousStates;
    ME_ONLY("fmi3GetNominalsOfContinuousStates");
}

FMI3_Export fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance,
                                                      size_t *nEventIndicators) {
    (void)nEventIndicators;
    ME_ONLY("fmi3GetNumberOfEventIndicators");
}

FMI3_Export fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance,
                                                       size_t *nContinuousStates) {
    (void)nContinuousStates;
    ME_ONLY("fmi3GetNumberOfContinuousStates");
}
