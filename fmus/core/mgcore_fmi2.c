/* The FMI 2.0 Co-Simulation API of a system FMU: the core steps the unit FMUs in
 * resources/ as resources/system.txt describes (time signals in resources/signals.bin).  A
 * thin layer over what both API layers share (mgcore_sysfmu.c, where the FMU's time, step and
 * variables are defined); this file holds the FMI 2.0 calling sequence. */
#define _POSIX_C_SOURCE 200809L

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mgcore_impl.h"

/* an FMI 2.0 logger takes a printf format: a '%' of the message is doubled */
static void escaped(const fmi2CallbackFunctions *fn, const char *name, int st, const char *cat,
                    const char *msg) {
    char safe[4 * MGC_MSG];
    size_t i, n = 0;
    for (i = 0; msg[i] && n + 2 < sizeof safe; i++) {
        if (msg[i] == '%') safe[n++] = '%';
        safe[n++] = msg[i];
    }
    safe[n] = 0;
    fn->logger(fn->componentEnvironment, name, (fmi2Status)st, cat, safe);
}

static void importer_log(const mgc_system *s, int st, const char *cat, const char *msg) {
    const fmi2CallbackFunctions *fn = s->importer;
    if (fn && fn->logger) escaped(fn, s->instance_name, st, cat, msg);
}

/* every call on an instance but fmi2FreeInstance: none on a dead one */
#define LIVE(c, fname)                                                                         \
    do {                                                                                       \
        if (!(c)) return fmi2Error;                                                            \
        if (((mgc_system *)(c))->state == F_FATAL)                                             \
            return (fmi2Status)core_fmu_dead((mgc_system *)(c), (fname));                      \
    } while (0)

#define refuse(s, ...) ((fmi2Status)core_fmu_refuse((s), __VA_ARGS__))

/* ------------------------------------------------------------ instantiation */

static int hexval(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* a file URI (file:///p, file:/p, file://localhost/p) to a path, percent-decoded */
static int uri_to_path(const char *uri, char *out, size_t n) {
    const char *p = uri;
    size_t k = 0;
    if (!uri) return -1;
    if (!strncmp(p, "file://localhost/", 17)) p += 16;
    else if (!strncmp(p, "file:///", 8)) p += 7;
    else if (!strncmp(p, "file:/", 6)) p += 5;
    else if (strncmp(p, "file:", 5) == 0) return -1;
    while (*p && k + 1 < n) {
        if (*p == '%' && hexval(p[1]) >= 0 && hexval(p[2]) >= 0) {
            out[k++] = (char)(hexval(p[1]) * 16 + hexval(p[2]));
            p += 3;
        } else {
            out[k++] = *p++;
        }
    }
    out[k] = 0;
    while (k > 1 && out[k - 1] == '/') out[--k] = 0;
    return *p ? -1 : 0;
}

FMI2_Export fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                                          fmi2String fmuGUID, fmi2String fmuResourceLocation,
                                          const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn) {
    char dir[4096], msg[3 * MGC_MSG];
    fmi2CallbackFunctions *importer;
    mgc_system *s;
    const char *name = instanceName ? instanceName : "";
    (void)visible;
    if (!functions || !functions->logger) return NULL;
    if (fmuType != fmi2CoSimulation) {
        escaped(functions, name, fmi2Error, "logStatusError",
                "fmi2Instantiate: the system FMU is Co-Simulation only");
        return NULL;
    }
    if (uri_to_path(fmuResourceLocation, dir, sizeof dir)) {
        snprintf(msg, sizeof msg, "fmi2Instantiate: fmuResourceLocation '%.900s' is not a file URI",
                 fmuResourceLocation ? fmuResourceLocation : "(null)");
        escaped(functions, name, fmi2Error, "logStatusError", msg);
        return NULL;
    }
    importer = malloc(sizeof *importer);
    if (!importer) {
        escaped(functions, name, fmi2Error, "logStatusError", "fmi2Instantiate: out of memory");
        return NULL;
    }
    memcpy(importer, functions, sizeof *importer);
    s = core_fmu_instantiate(2, "fmi2Instantiate", dir, fmuGUID, name, loggingOn != 0,
                             importer_log, importer, msg, sizeof msg);
    if (!s) {
        if (msg[0]) escaped(functions, name, fmi2Error, "logStatusError", msg);
        free(importer);
    }
    return s;
}

FMI2_Export void fmi2FreeInstance(fmi2Component c) {
    mgc_system *s = c;
    void *imp;
    if (!s) return;
    imp = s->importer;
    core_fmu_free(s);
    free(imp);
}

FMI2_Export const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
FMI2_Export const char *fmi2GetVersion(void) { return fmi2Version; }

FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn,
                                           size_t nCategories, const fmi2String categories[]) {
    mgc_system *s = c;
    (void)nCategories;
    (void)categories;
    LIVE(s, "fmi2SetDebugLogging");
    s->logging = loggingOn != 0;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                                           fmi2Real tolerance, fmi2Real startTime,
                                           fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    mgc_system *s = c;
    (void)toleranceDefined;
    (void)tolerance;
    LIVE(s, "fmi2SetupExperiment");
    if (s->state != F_INSTANTIATED)
        return refuse(s, "fmi2SetupExperiment: only after fmi2Instantiate or fmi2Reset");
    return (fmi2Status)core_fmu_setup(s, "fmi2SetupExperiment", startTime, stopTimeDefined != 0,
                                      stopTime);
}

FMI2_Export fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    mgc_system *s = c;
    LIVE(s, "fmi2EnterInitializationMode");
    if (s->state != F_INSTANTIATED)
        return refuse(s, "fmi2EnterInitializationMode: only after fmi2Instantiate");
    return (fmi2Status)core_fmu_enter_init(s, "fmi2EnterInitializationMode");
}

FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    mgc_system *s = c;
    LIVE(s, "fmi2ExitInitializationMode");
    if (s->state != F_INIT) return refuse(s, "fmi2ExitInitializationMode: not in initialization");
    return (fmi2Status)core_fmu_exit_init(s, "fmi2ExitInitializationMode");
}

FMI2_Export fmi2Status fmi2Terminate(fmi2Component c) {
    mgc_system *s = c;
    LIVE(s, "fmi2Terminate");
    if (s->state != F_STEPPING && s->state != F_INIT && s->state != F_ERROR)
        return refuse(s, "fmi2Terminate: not initialized");
    return (fmi2Status)core_fmu_terminate(s, "fmi2Terminate");
}

FMI2_Export fmi2Status fmi2Reset(fmi2Component c) {
    mgc_system *s = c;
    LIVE(s, "fmi2Reset");
    return (fmi2Status)core_fmu_reset(s, "fmi2Reset");
}

/* -------------------------------------------------------------- variables */

static fmi2Status get_values(fmi2Component c, const char *fname, int type,
                             const fmi2ValueReference vr[], size_t n, double *real,
                             fmi2Integer *integer) {
    LIVE(c, fname);
    return (fmi2Status)core_fmu_get(c, fname, type, vr, n, real, integer, NULL);
}

FMI2_Export fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                   fmi2Real value[]) {
    return get_values(c, "fmi2GetReal", T_REAL, vr, nvr, value, NULL);
}

FMI2_Export fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      fmi2Integer value[]) {
    return get_values(c, "fmi2GetInteger", T_INTEGER, vr, nvr, NULL, value);
}

FMI2_Export fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      fmi2Boolean value[]) {
    return get_values(c, "fmi2GetBoolean", T_BOOLEAN, vr, nvr, NULL, value);
}

FMI2_Export fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                     fmi2String value[]) {
    (void)vr;
    (void)value;
    LIVE(c, "fmi2GetString");
    if (nvr) return refuse(c, "fmi2GetString: the system FMU has no String variables");
    return fmi2OK;
}

static fmi2Status set_values(fmi2Component c, const char *fname, int type,
                             const fmi2ValueReference vr[], size_t n, const double *real,
                             const fmi2Integer *integer) {
    LIVE(c, fname);
    return (fmi2Status)core_fmu_set(c, fname, type, vr, n, real, integer, NULL);
}

FMI2_Export fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                   const fmi2Real value[]) {
    return set_values(c, "fmi2SetReal", T_REAL, vr, nvr, value, NULL);
}

FMI2_Export fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Integer value[]) {
    return set_values(c, "fmi2SetInteger", T_INTEGER, vr, nvr, NULL, value);
}

FMI2_Export fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Boolean value[]) {
    return set_values(c, "fmi2SetBoolean", T_BOOLEAN, vr, nvr, NULL, value);
}

FMI2_Export fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                     const fmi2String value[]) {
    (void)vr;
    (void)value;
    LIVE(c, "fmi2SetString");
    if (nvr) return refuse(c, "fmi2SetString: the system FMU has no String variables");
    return fmi2OK;
}

/* ------------------------------------------------------------------ stepping */

FMI2_Export fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real H,
                                  fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    mgc_system *s = c;
    (void)noSetFMUStatePriorToCurrentPoint;
    LIVE(s, "fmi2DoStep");
    if (s->state != F_STEPPING)
        return refuse(s, "fmi2DoStep: the instance is not initialized (or failed)");
    return (fmi2Status)core_fmu_do_step(s, "fmi2DoStep", t, H);
}

FMI2_Export fmi2Status fmi2CancelStep(fmi2Component c) {
    LIVE(c, "fmi2CancelStep");
    return refuse(c, "fmi2CancelStep: doStep is synchronous");
}

FMI2_Export fmi2Status fmi2SetRealInputDerivatives(fmi2Component c,
                                                   const fmi2ValueReference vr[], size_t nvr,
                                                   const fmi2Integer order[],
                                                   const fmi2Real value[]) {
    (void)vr;
    (void)order;
    (void)value;
    LIVE(c, "fmi2SetRealInputDerivatives");
    if (!nvr) return fmi2OK;
    return refuse(c, "fmi2SetRealInputDerivatives: canInterpolateInputs is false");
}

FMI2_Export fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c,
                                                    const fmi2ValueReference vr[], size_t nvr,
                                                    const fmi2Integer order[], fmi2Real value[]) {
    (void)vr;
    (void)order;
    (void)value;
    LIVE(c, "fmi2GetRealOutputDerivatives");
    if (!nvr) return fmi2OK;
    return refuse(c, "fmi2GetRealOutputDerivatives: maxOutputDerivativeOrder is 0");
}

FMI2_Export fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s;
    (void)value;
    LIVE(c, "fmi2GetStatus");
    return fmi2Discard;
}

FMI2_Export fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *value) {
    mgc_system *s = c;
    LIVE(s, "fmi2GetRealStatus");
    if (k == fmi2LastSuccessfulTime && value) {
        *value = s->t;
        return fmi2OK;
    }
    return fmi2Discard;
}

FMI2_Export fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s,
                                            fmi2Integer *value) {
    (void)s;
    (void)value;
    LIVE(c, "fmi2GetIntegerStatus");
    return fmi2Discard;
}

FMI2_Export fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k,
                                            fmi2Boolean *value) {
    mgc_system *s = c;
    LIVE(s, "fmi2GetBooleanStatus");
    if (k == fmi2Terminated && value) {
        *value = fmi2False;
        return fmi2OK;
    }
    return fmi2Discard;
}

FMI2_Export fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s,
                                           fmi2String *value) {
    (void)s;
    (void)value;
    LIVE(c, "fmi2GetStringStatus");
    return fmi2Discard;
}

/* --------------------------------------------------- not supported (capability flags) */

FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    (void)state;
    LIVE(c, "fmi2GetFMUstate");
    return refuse(c, "fmi2GetFMUstate: canGetAndSetFMUstate is false");
}

FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    (void)state;
    LIVE(c, "fmi2SetFMUstate");
    return refuse(c, "fmi2SetFMUstate: canGetAndSetFMUstate is false");
}

FMI2_Export fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    (void)state;
    LIVE(c, "fmi2FreeFMUstate");
    return refuse(c, "fmi2FreeFMUstate: canGetAndSetFMUstate is false");
}

FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state,
                                                  size_t *size) {
    (void)state;
    (void)size;
    LIVE(c, "fmi2SerializedFMUstateSize");
    return refuse(c, "fmi2SerializedFMUstateSize: canSerializeFMUstate is false");
}

FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state,
                                             fmi2Byte serializedState[], size_t size) {
    (void)state;
    (void)serializedState;
    (void)size;
    LIVE(c, "fmi2SerializeFMUstate");
    return refuse(c, "fmi2SerializeFMUstate: canSerializeFMUstate is false");
}

FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                               size_t size, fmi2FMUstate *state) {
    (void)serializedState;
    (void)size;
    (void)state;
    LIVE(c, "fmi2DeSerializeFMUstate");
    return refuse(c, "fmi2DeSerializeFMUstate: canSerializeFMUstate is false");
}

FMI2_Export fmi2Status fmi2GetDirectionalDerivative(fmi2Component c,
                                                    const fmi2ValueReference vUnknown_ref[],
                                                    size_t nUnknown,
                                                    const fmi2ValueReference vKnown_ref[],
                                                    size_t nKnown, const fmi2Real dvKnown[],
                                                    fmi2Real dvUnknown[]) {
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    LIVE(c, "fmi2GetDirectionalDerivative");
    return refuse(c, "fmi2GetDirectionalDerivative: providesDirectionalDerivative is false");
}
