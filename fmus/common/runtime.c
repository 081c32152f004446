/* The shared FMI 2.0 runtime (Co-Simulation and Model Exchange) for every FMU kind.
 *
 * Each fmi2* function checks that the instance is in a state where the call is allowed (a
 * bit mask per function, after the FMI 2.0 state machines), validates its arguments and
 * escalates: any fmi2Error moves the instance to ST_ERROR, where only getters, reset,
 * terminate and free are allowed.  Nothing here aborts the process.
 */
#include <ctype.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "runtime.h"

#define ANY_STATE 0x7f
#define NOT_ERROR (ANY_STATE & ~ST_ERROR)
#define AFTER_INIT (ST_EVENT | ST_CONTINUOUS | ST_STEP_COMPLETE)
#define MSG_LEN 1024
#define SERIAL_MAGIC 0x4d47434fu /* "MGCO" */
#define MAX_SUBSTEPS 1e9 /* sub-steps in one fmi2DoStep (a bound, not a hang) */

static void extrapolate_inputs(ModelInstance *comp, double t);

/* ---------------------------------------------------------------- logging */

/* The logger gets the finished text as its format string with no arguments (importers such
 * as fmpy cannot read variadic arguments), so every '%' is doubled. */
static void emit(ModelInstance *comp, fmi2Status status, const char *category, const char *msg) {
    char safe[2 * MSG_LEN];
    size_t i, n = 0;
    for (i = 0; msg[i] && n + 2 < sizeof safe; i++) {
        if (msg[i] == '%') safe[n++] = '%';
        safe[n++] = msg[i];
    }
    safe[n] = 0;
    comp->cb.logger(comp->cb.componentEnvironment, comp->instance_name, status, category, safe);
}

static void vlog(ModelInstance *comp, fmi2Status status, const char *category, const char *fmt,
                 va_list ap) {
    char msg[MSG_LEN];
    if (!comp || !comp->cb.logger) return;
    vsnprintf(msg, sizeof msg, fmt, ap);
    emit(comp, status, category, msg);
}

/* Each message goes out only if its category is enabled (fmi2Instantiate's loggingOn and
 * fmi2SetDebugLogging set comp->log_mask). */
void log_error(ModelInstance *comp, const char *fmt, ...) {
    va_list ap;
    if (!(comp->log_mask & LOG_ERROR)) return;
    va_start(ap, fmt);
    vlog(comp, fmi2Error, "logStatusError", fmt, ap);
    va_end(ap);
}

void log_warning(ModelInstance *comp, const char *fmt, ...) {
    va_list ap;
    if (!(comp->log_mask & LOG_WARNING)) return;
    va_start(ap, fmt);
    vlog(comp, fmi2Warning, "logStatusWarning", fmt, ap);
    va_end(ap);
}

void log_event(ModelInstance *comp, const char *fmt, ...) {
    va_list ap;
    if (!(comp->log_mask & LOG_EVENTS)) return;
    va_start(ap, fmt);
    vlog(comp, fmi2OK, "logEvents", fmt, ap);
    va_end(ap);
}

static void log_call(ModelInstance *comp, const char *fname) {
    if (comp->log_mask & LOG_ALL) emit(comp, fmi2OK, "logAll", fname);
}

const char *var_name(int vr) {
    return (vr >= 0 && vr < N_VARIABLES) ? MODEL_VARIABLES[vr].name : "?";
}

/* Name of continuous state number j (for messages). */
static const char *state_var_name(int j) {
    int vr;
    for (vr = 0; vr < N_VARIABLES; vr++)
        if ((MODEL_VARIABLES[vr].flags & VF_STATE) && MODEL_VARIABLES[vr].index == STATE_INDEX[j])
            return MODEL_VARIABLES[vr].name;
    return "?";
}

int require_positive(ModelInstance *comp, const char *what, double v) {
    if (!(isfinite(v) && v > 0.0)) {
        log_error(comp, "%s: %s = %g must be finite and > 0", MODEL_NAME, what, v);
        return 0;
    }
    return 1;
}

void *model_calloc(ModelInstance *comp, size_t n, size_t size) {
    (void)comp;
    return calloc(n, size);
}

void model_freemem(ModelInstance *comp, void *p) {
    (void)comp;
    free(p);
}

/* Escalate: an error puts the instance into the error state. */
static fmi2Status finish(ModelInstance *comp, fmi2Status status) {
    if (status == fmi2Error || status == fmi2Fatal) comp->state = ST_ERROR;
    return status;
}

static const char *state_name(InstanceState s) {
    switch (s) {
    case ST_INSTANTIATED: return "Instantiated";
    case ST_INITIALIZATION: return "InitializationMode";
    case ST_EVENT: return "EventMode";
    case ST_CONTINUOUS: return "ContinuousTimeMode";
    case ST_STEP_COMPLETE: return "StepComplete";
    case ST_TERMINATED: return "Terminated";
    case ST_ERROR: return "Error";
    }
    return "?";
}

/* The allowed-state check every call makes first. */
static int allowed(ModelInstance *comp, const char *fname, unsigned mask) {
    if (!comp) return 0;
    log_call(comp, fname);
    if (comp->state & mask) return 1;
    log_error(comp, "%s: %s is not allowed in state %s", MODEL_NAME, fname,
              state_name(comp->state));
    comp->state = ST_ERROR;
    return 0;
}

#define CHECK(fname, mask)                                                                         \
    do {                                                                                           \
        if (!allowed(comp, fname, mask)) return fmi2Error;                                         \
    } while (0)

/* ------------------------------------------------------------- resources */

int resource_path(ModelInstance *comp, const char *file, char *buf, size_t size) {
    const char *loc = comp->resource_location;
    size_t n = 0;
    if (!loc || !*loc) {
        log_error(comp, "%s: no fmuResourceLocation was given, cannot read %s", MODEL_NAME,
                  file);
        return -1;
    }
    if (strncmp(loc, "file:///", 8) == 0) {
        loc += 7; /* keep the leading '/' */
    } else if (strncmp(loc, "file://localhost/", 17) == 0) {
        loc += 16;
    } else if (strncmp(loc, "file:/", 6) == 0) {
        loc += 5;
    } else {
        log_error(comp, "%s: fmuResourceLocation '%s' is not a file URI", MODEL_NAME, loc);
        return -1;
    }
    /* percent-decoding */
    while (*loc && n + 1 < size) {
        if (loc[0] == '%' && isxdigit((unsigned char)loc[1]) && isxdigit((unsigned char)loc[2])) {
            char hex[3] = {loc[1], loc[2], 0};
            buf[n++] = (char)strtol(hex, NULL, 16);
            loc += 3;
        } else {
            buf[n++] = *loc++;
        }
    }
    if (n > 0 && buf[n - 1] != '/' && n + 1 < size) buf[n++] = '/';
    if (n + strlen(file) + 1 > size) {
        log_error(comp, "%s: resource path too long", MODEL_NAME);
        return -1;
    }
    memcpy(buf + n, file, strlen(file) + 1);
    return 0;
}

/* ----------------------------------------------------- values and checks */

static void set_start_values(ModelInstance *comp) {
    int vr;
    memset(&comp->s, 0, sizeof comp->s);
    for (vr = 0; vr < N_VARIABLES; vr++) {
        const VarInfo *v = &MODEL_VARIABLES[vr];
        switch (v->type) {
        case VT_REAL: comp->s.r[v->index] = v->start; break;
        case VT_INTEGER: comp->s.i[v->index] = (int)v->start; break;
        case VT_BOOLEAN: comp->s.b[v->index] = v->start != 0.0; break;
        }
    }
    comp->s.time = 0.0;
    comp->s.next_event_defined = 0;
}

/* May variable v be set in the current state? */
static int settable(ModelInstance *comp, const VarInfo *v, const char *fname, int vr) {
    int ok = 0;
    const int before_init = comp->state & (ST_INSTANTIATED | ST_INITIALIZATION);
    switch (v->causality) {
    case CA_INPUT:
        /* FMI 2.0 ME state table: ContinuousTimeMode takes continuous-time inputs only,
         * discrete ones (Integer, Boolean, discrete Real) are set in EventMode */
        ok = !(comp->state & ST_CONTINUOUS) || v->variability == VA_CONTINUOUS;
        break;
    case CA_PARAMETER:
        ok = before_init || (v->variability == VA_TUNABLE &&
                             (comp->state & (ST_EVENT | ST_STEP_COMPLETE)));
        break;
    case CA_LOCAL:
        /* states with initial="exact" before initialization (they are set through
         * fmi2SetContinuousStates afterwards) */
        ok = before_init && (v->flags & VF_EXACT);
        break;
    default: ok = 0;
    }
    if (!ok) {
        log_error(comp, "%s: %s: variable '%s' (vr %d, %s) cannot be set in state %s",
                  MODEL_NAME, fname, v->name, vr,
                  v->causality == CA_OUTPUT ? "an output"
                  : v->causality == CA_PARAMETER && v->variability == VA_FIXED
                      ? "a fixed parameter"
                  : v->causality == CA_INPUT ? "a discrete input"
                                             : "not settable",
                  state_name(comp->state));
    }
    return ok;
}

static int check_real(ModelInstance *comp, const VarInfo *v, double x) {
    if (!isfinite(x)) {
        log_error(comp, "%s: %s = %g is not a finite number", MODEL_NAME, v->name, x);
        return 0;
    }
    if ((v->flags & VF_POSITIVE) && !(x > 0.0)) {
        log_error(comp, "%s: %s = %g must be > 0", MODEL_NAME, v->name, x);
        return 0;
    }
    if ((v->flags & VF_MIN) && x < v->min) {
        log_error(comp, "%s: %s = %g is below its minimum %g", MODEL_NAME, v->name, x, v->min);
        return 0;
    }
    if ((v->flags & VF_MAX) && x > v->max) {
        log_error(comp, "%s: %s = %g is above its maximum %g", MODEL_NAME, v->name, x, v->max);
        return 0;
    }
    return 1;
}

static const VarInfo *lookup(ModelInstance *comp, const char *fname, fmi2ValueReference vr,
                             VarType type) {
    static const char *tn[] = {"Real", "Integer", "Boolean"};
    if (vr >= (fmi2ValueReference)N_VARIABLES) {
        log_error(comp, "%s: %s: unknown value reference %u", MODEL_NAME, fname, (unsigned)vr);
        return NULL;
    }
    if (MODEL_VARIABLES[vr].type != type) {
        log_error(comp, "%s: %s: variable '%s' (vr %u) is not of type %s", MODEL_NAME, fname,
                  MODEL_VARIABLES[vr].name, (unsigned)vr, tn[type]);
        return NULL;
    }
    return &MODEL_VARIABLES[vr];
}

/* Bring outputs and derivatives up to date with states and inputs. */
static fmi2Status update(ModelInstance *comp) {
    fmi2Status st = fmi2OK;
    if (!comp->dirty) return fmi2OK;
    if (comp->state & ST_INITIALIZATION) {
        /* initial unknowns follow from parameters and inputs */
        st = model_validate(comp);
        if (st == fmi2OK) st = model_initialize(comp);
        if (st == fmi2OK) comp->s.initialized = 1;
    }
    if (st == fmi2OK && comp->s.initialized) {
        if (N_STATES > 0) st = model_derivatives(comp);
        if (st == fmi2OK) st = model_outputs(comp);
    }
    if (st == fmi2OK) comp->dirty = 0;
    return st;
}

/* ------------------------------------------------------ common functions */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

/* FMI 2.0 (2.1.5): loggingOn with no categories enables every category, with k categories
 * exactly those k; loggingOn = false with no categories disables every category, with k
 * categories those k only.  An unknown category is answered with fmi2Warning (and changes
 * nothing); the known ones of the same call are applied. */
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    ModelInstance *comp = (ModelInstance *)c;
    static const char *names[] = {"logEvents", "logStatusWarning", "logStatusError", "logAll"};
    const unsigned all = LOG_EVENTS | LOG_WARNING | LOG_ERROR | LOG_ALL;
    unsigned given = 0;
    fmi2Status st = fmi2OK;
    size_t k;
    CHECK("fmi2SetDebugLogging", ANY_STATE);
    if (nCategories > 0 && !categories) {
        log_error(comp, "%s: fmi2SetDebugLogging: categories is NULL for %u categories",
                  MODEL_NAME, (unsigned)nCategories);
        return finish(comp, fmi2Error);
    }
    for (k = 0; k < nCategories; k++) {
        unsigned j, found = 0;
        for (j = 0; j < 4; j++) {
            if (categories[k] && strcmp(categories[k], names[j]) == 0) {
                given |= 1u << j;
                found = 1;
            }
        }
        if (!found) {
            log_warning(comp,
                        "%s: fmi2SetDebugLogging: unknown log category '%s' ignored (known: "
                        "logEvents, logStatusWarning, logStatusError, logAll)",
                        MODEL_NAME, categories[k] ? categories[k] : "(null)");
            st = fmi2Warning;
        }
    }
    if (nCategories == 0)
        comp->log_mask = loggingOn ? all : 0u;
    else if (loggingOn)
        comp->log_mask = given;
    else
        comp->log_mask &= ~given;
    return st;
}

static char *dupstr(const char *s) {
    char *d;
    if (!s) return NULL;
    d = (char *)malloc(strlen(s) + 1);
    if (d) memcpy(d, s, strlen(s) + 1);
    return d;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    ModelInstance *comp;
    ModelInstance tmp;
    (void)visible;
    if (!functions || !functions->logger) return NULL; /* nobody to tell */
    memset(&tmp, 0, sizeof tmp);
    tmp.cb = *functions;
    tmp.log_mask = LOG_WARNING | LOG_ERROR;
    tmp.instance_name = (char *)(instanceName ? instanceName : "?");
    if (!instanceName || !*instanceName) {
        log_error(&tmp, "%s: fmi2Instantiate: instanceName is empty", MODEL_NAME);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        log_error(&tmp, "%s: fmi2Instantiate: GUID %s does not match this binary's %s", MODEL_NAME,
                  fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
        return NULL;
    }
    if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation) {
        log_error(&tmp, "%s: fmi2Instantiate: unknown fmuType %d", MODEL_NAME, (int)fmuType);
        return NULL;
    }
    comp = (ModelInstance *)calloc(1, sizeof *comp);
    if (!comp) {
        log_error(&tmp, "%s: out of memory", MODEL_NAME);
        return NULL;
    }
    comp->cb = *functions;
    comp->instance_name = dupstr(instanceName);
    comp->resource_location = dupstr(fmuResourceLocation);
    comp->type = fmuType;
    /* debug logging (events, every call) as asked; warnings and errors always */
    comp->log_mask = loggingOn ? (LOG_EVENTS | LOG_WARNING | LOG_ERROR | LOG_ALL)
                               : (LOG_WARNING | LOG_ERROR);
    comp->state = ST_INSTANTIATED;
    comp->dirty = 1;
    set_start_values(comp);
    if (!comp->instance_name || model_instantiate(comp) != fmi2OK) {
        free(comp->instance_name);
        free(comp->resource_location);
        free(comp);
        return NULL;
    }
    return comp;
}

void fmi2FreeInstance(fmi2Component c) {
    ModelInstance *comp = (ModelInstance *)c;
    if (!comp) return;
    model_free(comp);
    free(comp->instance_name);
    free(comp->resource_location);
    free(comp);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    ModelInstance *comp = (ModelInstance *)c;
    (void)toleranceDefined;
    (void)tolerance;
    CHECK("fmi2SetupExperiment", ST_INSTANTIATED);
    if (!isfinite(startTime) || (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime))) {
        log_error(comp, "%s: fmi2SetupExperiment: invalid start time %g / stop time %g",
                  MODEL_NAME, startTime, stopTime);
        return finish(comp, fmi2Error);
    }
    comp->start_time = startTime;
    comp->s.time = startTime;
    comp->stop_time = stopTime;
    comp->stop_time_defined = stopTimeDefined ? 1 : 0;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    ModelInstance *comp = (ModelInstance *)c;
    CHECK("fmi2EnterInitializationMode", ST_INSTANTIATED);
    comp->state = ST_INITIALIZATION;
    comp->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    ModelInstance *comp = (ModelInstance *)c;
    fmi2Status st;
    CHECK("fmi2ExitInitializationMode", ST_INITIALIZATION);
    comp->dirty = 1;
    st = update(comp);
    if (st != fmi2OK) return finish(comp, st);
    comp->state = comp->type == fmi2ModelExchange ? ST_EVENT : ST_STEP_COMPLETE;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    ModelInstance *comp = (ModelInstance *)c;
    CHECK("fmi2Terminate", AFTER_INIT | ST_ERROR);
    comp->state = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    ModelInstance *comp = (ModelInstance *)c;
    CHECK("fmi2Reset", ANY_STATE);
    set_start_values(comp);
    comp->s.time = comp->start_time = 0.0;
    comp->stop_time = 0.0; /* fmi2SetupExperiment's settings are gone with the reset */
    comp->stop_time_defined = 0;
    comp->state = ST_INSTANTIATED;
    comp->dirty = 1;
    return fmi2OK;
}

/* ------------------------------------------------------- getters/setters */

#define GETTER_STATES (ST_INITIALIZATION | AFTER_INIT | ST_TERMINATED | ST_ERROR)
#define SETTER_STATES (ST_INSTANTIATED | ST_INITIALIZATION | ST_EVENT | ST_CONTINUOUS | ST_STEP_COMPLETE)

static int check_array(ModelInstance *comp, const char *fname, const void *vr, size_t nvr,
                       const void *value) {
    if (nvr > 0 && (!vr || !value)) {
        log_error(comp, "%s: %s: NULL array for %u values", MODEL_NAME, fname, (unsigned)nvr);
        return 0;
    }
    return 1;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    ModelInstance *comp = (ModelInstance *)c;
    size_t k;
    CHECK("fmi2GetReal", GETTER_STATES);
    if (!check_array(comp, "fmi2GetReal", vr, nvr, value)) return finish(comp, fmi2Error);
    if (nvr == 0) return fmi2OK;
    if (comp->state != ST_ERROR && comp->state != ST_TERMINATED && update(comp) != fmi2OK)
        return finish(comp, fmi2Error);
    for (k = 0; k < nvr; k++) {
        const VarInfo *v = lookup(comp, "fmi2GetReal", vr[k], VT_REAL);
        if (!v) return finish(comp, fmi2Error);
        value[k] = comp->s.r[v->index];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    ModelInstance *comp = (ModelInstance *)c;
    size_t k;
    CHECK("fmi2GetInteger", GETTER_STATES);
    if (!check_array(comp, "fmi2GetInteger", vr, nvr, value)) return finish(comp, fmi2Error);
    if (nvr == 0) return fmi2OK;
    if (comp->state != ST_ERROR && comp->state != ST_TERMINATED && update(comp) != fmi2OK)
        return finish(comp, fmi2Error);
    for (k = 0; k < nvr; k++) {
        const VarInfo *v = lookup(comp, "fmi2GetInteger", vr[k], VT_INTEGER);
        if (!v) return finish(comp, fmi2Error);
        value[k] = comp->s.i[v->index];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    ModelInstance *comp = (ModelInstance *)c;
    size_t k;
    CHECK("fmi2GetBoolean", GETTER_STATES);
    if (!check_array(comp, "fmi2GetBoolean", vr, nvr, value)) return finish(comp, fmi2Error);
    if (nvr == 0) return fmi2OK;
    if (comp->state != ST_ERROR && comp->state != ST_TERMINATED && update(comp) != fmi2OK)
        return finish(comp, fmi2Error);
    for (k = 0; k < nvr; k++) {
        const VarInfo *v = lookup(comp, "fmi2GetBoolean", vr[k], VT_BOOLEAN);
        if (!v) return finish(comp, fmi2Error);
        value[k] = comp->s.b[v->index] ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    ModelInstance *comp = (ModelInstance *)c;
    (void)value;
    CHECK("fmi2GetString", GETTER_STATES);
    if (nvr == 0) return fmi2OK;
    log_error(comp, "%s: fmi2GetString: no String variables (vr %u)", MODEL_NAME,
              vr ? (unsigned)vr[0] : 0u);
    return finish(comp, fmi2Error);
}

/* After a tunable parameter changed past initialization, check the whole set again. */
static fmi2Status after_set(ModelInstance *comp, int tunable_changed) {
    comp->dirty = 1;
    if (tunable_changed && (comp->state & AFTER_INIT)) return finish(comp, model_validate(comp));
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    ModelInstance *comp = (ModelInstance *)c;
    size_t k;
    int tunable = 0;
    CHECK("fmi2SetReal", SETTER_STATES);
    if (!check_array(comp, "fmi2SetReal", vr, nvr, value)) return finish(comp, fmi2Error);
    /* check everything first so that a rejected call changes nothing */
    for (k = 0; k < nvr; k++) {
        const VarInfo *v = lookup(comp, "fmi2SetReal", vr[k], VT_REAL);
        if (!v || !settable(comp, v, "fmi2SetReal", (int)vr[k]) || !check_real(comp, v, value[k]))
            return finish(comp, fmi2Error);
    }
    for (k = 0; k < nvr; k++) {
        const VarInfo *v = &MODEL_VARIABLES[vr[k]];
        comp->s.r[v->index] = value[k];
        tunable |= v->causality == CA_PARAMETER;
        if (comp->s.du[v->index] != 0.0) { /* a new value cancels the old derivative */
            comp->s.du[v->index] = 0.0;
            comp->s.n_du--;
        }
    }
    return after_set(comp, tunable);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    ModelInstance *comp = (ModelInstance *)c;
    size_t k;
    int tunable = 0;
    CHECK("fmi2SetInteger", SETTER_STATES);
    if (!check_array(comp, "fmi2SetInteger", vr, nvr, value)) return finish(comp, fmi2Error);
    for (k = 0; k < nvr; k++) {
        const VarInfo *v = lookup(comp, "fmi2SetInteger", vr[k], VT_INTEGER);
        if (!v || !settable(comp, v, "fmi2SetInteger", (int)vr[k])) return finish(comp, fmi2Error);
        if (((v->flags & VF_MIN) && value[k] < v->min) || ((v->flags & VF_MAX) && value[k] > v->max)) {
            log_error(comp, "%s: %s = %d is outside [%g, %g]", MODEL_NAME, v->name, (int)value[k],
                      v->min, v->max);
            return finish(comp, fmi2Error);
        }
    }
    for (k = 0; k < nvr; k++) {
        const VarInfo *v = &MODEL_VARIABLES[vr[k]];
        comp->s.i[v->index] = value[k];
        tunable |= v->causality == CA_PARAMETER;
    }
    return after_set(comp, tunable);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    ModelInstance *comp = (ModelInstance *)c;
    size_t k;
    int tunable = 0;
    CHECK("fmi2SetBoolean", SETTER_STATES);
    if (!check_array(comp, "fmi2SetBoolean", vr, nvr, value)) return finish(comp, fmi2Error);
    for (k = 0; k < nvr; k++) {
        const VarInfo *v = lookup(comp, "fmi2SetBoolean", vr[k], VT_BOOLEAN);
        if (!v || !settable(comp, v, "fmi2SetBoolean", (int)vr[k])) return finish(comp, fmi2Error);
    }
    for (k = 0; k < nvr; k++) {
        const VarInfo *v = &MODEL_VARIABLES[vr[k]];
        comp->s.b[v->index] = value[k] ? 1 : 0;
        tunable |= v->causality == CA_PARAMETER;
    }
    return after_set(comp, tunable);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    ModelInstance *comp = (ModelInstance *)c;
    (void)value;
    CHECK("fmi2SetString", SETTER_STATES);
    if (nvr == 0) return fmi2OK;
    log_error(comp, "%s: fmi2SetString: no String variables (vr %u)", MODEL_NAME,
              vr ? (unsigned)vr[0] : 0u);
    return finish(comp, fmi2Error);
}

/* ------------------------------------------------------------ FMU state */

/* The serialized state: this header, then the ModelState as it is in memory.  The header
 * carries the format version, the payload size, a CRC-32 of the payload (IEEE 802.3, as
 * zlib.crc32) and the GUID (zero-padded to 64 bytes); fmi2DeSerializeFMUstate checks all of
 * them and then every field of the payload (check_state), so neither a corrupted nor a
 * crafted blob can put the instance into a state the model cannot run from. */
#define SERIAL_VERSION 2u
typedef struct {
    uint32_t magic;
    uint32_t version;
    uint32_t size;
    uint32_t crc;
    char guid[64];
} SerialHeader;

static uint32_t crc32_of(const unsigned char *p, size_t n) {
    uint32_t crc = 0xffffffffu;
    size_t k;
    int b;
    for (k = 0; k < n; k++) {
        crc ^= p[k];
        for (b = 0; b < 8; b++) crc = (crc >> 1) ^ (0xedb88320u & (0u - (crc & 1u)));
    }
    return crc ^ 0xffffffffu;
}

/* The instance states a stored state may bring back, by interface. */
static int restorable(const ModelInstance *comp, int machine_state) {
    const int common = ST_INSTANTIATED | ST_INITIALIZATION | ST_TERMINATED;
    const int by_type =
        comp->type == fmi2CoSimulation ? ST_STEP_COMPLETE : (ST_EVENT | ST_CONTINUOUS);
    switch (machine_state) {
    case ST_INSTANTIATED:
    case ST_INITIALIZATION:
    case ST_EVENT:
    case ST_CONTINUOUS:
    case ST_STEP_COMPLETE:
    case ST_TERMINATED: return (machine_state & (common | by_type)) != 0;
    default: return 0;
    }
}

static int is_flag(int x) { return x == 0 || x == 1; }

/* Every field of a state that came from outside: 1 if the model can run from it. */
static int check_state(ModelInstance *comp, const ModelState *s) {
    const char *fn = "fmi2DeSerializeFMUstate";
    int vr, k, n_du = 0;
    if (!restorable(comp, s->machine_state)) {
        log_error(comp, "%s: %s: the state was stored in instance state %s (code %d), which a %s "
                  "instance cannot take", MODEL_NAME, fn,
                  state_name((InstanceState)s->machine_state), s->machine_state,
                  comp->type == fmi2CoSimulation ? "Co-Simulation" : "Model Exchange");
        return 0;
    }
    if (!isfinite(s->time)) {
        log_error(comp, "%s: %s: time = %g is not finite", MODEL_NAME, fn, s->time);
        return 0;
    }
    if (!is_flag(s->next_event_defined) || !is_flag(s->initialized) ||
        !is_flag(s->states_changed) ||
        (s->next_event_defined && !isfinite(s->next_event_time))) {
        log_error(comp, "%s: %s: bad event or initialization flags (next_event_defined = %d, "
                  "next_event_time = %g, initialized = %d, states_changed = %d)", MODEL_NAME, fn,
                  s->next_event_defined, s->next_event_time, s->initialized, s->states_changed);
        return 0;
    }
    if ((s->machine_state & (AFTER_INIT | ST_TERMINATED)) && !s->initialized) {
        log_error(comp, "%s: %s: a state stored in %s must be initialized", MODEL_NAME, fn,
                  state_name((InstanceState)s->machine_state));
        return 0;
    }
    for (vr = 0; vr < N_VARIABLES; vr++) {
        const VarInfo *v = &MODEL_VARIABLES[vr];
        switch (v->type) {
        case VT_REAL: {
            const double x = s->r[v->index];
            if (!isfinite(x)) {
                log_error(comp, "%s: %s: %s = %g is not finite", MODEL_NAME, fn, v->name, x);
                return 0;
            }
            if (v->causality == CA_PARAMETER && !check_real(comp, v, x)) return 0;
            break;
        }
        case VT_INTEGER: {
            const int x = s->i[v->index];
            if (((v->flags & VF_MIN) && x < v->min) || ((v->flags & VF_MAX) && x > v->max)) {
                log_error(comp, "%s: %s: %s = %d is outside [%g, %g]", MODEL_NAME, fn, v->name,
                          x, v->min, v->max);
                return 0;
            }
            break;
        }
        case VT_BOOLEAN:
            if (!is_flag(s->b[v->index])) {
                log_error(comp, "%s: %s: Boolean %s = %d is neither 0 nor 1", MODEL_NAME, fn,
                          v->name, s->b[v->index]);
                return 0;
            }
            break;
        }
    }
    for (k = 0; k < N_REALS; k++) {
        if (!isfinite(s->u_set[k]) || !isfinite(s->du[k]) || !isfinite(s->t_set[k])) {
            log_error(comp, "%s: %s: input extrapolation data of Real %d is not finite",
                      MODEL_NAME, fn, k);
            return 0;
        }
        if (s->du[k] != 0.0) n_du++;
    }
    for (vr = 0; vr < N_VARIABLES; vr++) {
        const VarInfo *v = &MODEL_VARIABLES[vr];
        if (v->type == VT_REAL && s->du[v->index] != 0.0 &&
            !(v->causality == CA_INPUT && v->variability == VA_CONTINUOUS)) {
            log_error(comp, "%s: %s: %s has an input derivative but is no continuous input",
                      MODEL_NAME, fn, v->name);
            return 0;
        }
    }
    if (s->n_du != n_du) {
        log_error(comp, "%s: %s: n_du = %d but %d inputs have a derivative", MODEL_NAME, fn,
                  s->n_du, n_du);
        return 0;
    }
    return model_check_state(comp, s);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    ModelInstance *comp = (ModelInstance *)c;
    ModelState *copy;
    CHECK("fmi2GetFMUstate", NOT_ERROR);
    if (!FMUstate) {
        log_error(comp, "%s: fmi2GetFMUstate: NULL pointer", MODEL_NAME);
        return finish(comp, fmi2Error);
    }
    copy = (ModelState *)(*FMUstate ? *FMUstate : calloc(1, sizeof *copy));
    if (!copy) {
        log_error(comp, "%s: fmi2GetFMUstate: out of memory", MODEL_NAME);
        return finish(comp, fmi2Error);
    }
    *copy = comp->s;
    copy->machine_state = (int)comp->state;
    *FMUstate = copy;
    return fmi2OK;
}

/* Allowed in the error state too (FMI 2.0, 2.1.3): an importer may restart from a state it
 * stored before the error; the instance takes the instance state it was stored in. */
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    ModelInstance *comp = (ModelInstance *)c;
    const ModelState *st = (const ModelState *)FMUstate;
    CHECK("fmi2SetFMUstate", ANY_STATE);
    if (!st) {
        log_error(comp, "%s: fmi2SetFMUstate: NULL state", MODEL_NAME);
        return finish(comp, fmi2Error);
    }
    if (!restorable(comp, st->machine_state)) {
        log_error(comp, "%s: fmi2SetFMUstate: the state was stored in instance state %s, which "
                  "this %s instance cannot take", MODEL_NAME,
                  state_name((InstanceState)st->machine_state),
                  comp->type == fmi2CoSimulation ? "Co-Simulation" : "Model Exchange");
        return finish(comp, fmi2Error);
    }
    comp->s = *st;
    comp->state = (InstanceState)st->machine_state;
    comp->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    ModelInstance *comp = (ModelInstance *)c;
    CHECK("fmi2FreeFMUstate", ANY_STATE);
    if (FMUstate && *FMUstate) {
        free(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    ModelInstance *comp = (ModelInstance *)c;
    (void)FMUstate;
    CHECK("fmi2SerializedFMUstateSize", ANY_STATE);
    if (!size) {
        log_error(comp, "%s: fmi2SerializedFMUstateSize: NULL size", MODEL_NAME);
        return finish(comp, fmi2Error);
    }
    *size = sizeof(SerialHeader) + sizeof(ModelState);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    ModelInstance *comp = (ModelInstance *)c;
    SerialHeader h;
    CHECK("fmi2SerializeFMUstate", ANY_STATE);
    if (!FMUstate || !serializedState || size < sizeof h + sizeof(ModelState)) {
        log_error(comp, "%s: fmi2SerializeFMUstate: need a state and %u bytes, got %u", MODEL_NAME,
                  (unsigned)(sizeof h + sizeof(ModelState)), (unsigned)size);
        return finish(comp, fmi2Error);
    }
    memset(&h, 0, sizeof h);
    h.magic = SERIAL_MAGIC;
    h.version = SERIAL_VERSION;
    h.size = (uint32_t)sizeof(ModelState);
    h.crc = crc32_of((const unsigned char *)FMUstate, sizeof(ModelState));
    strncpy(h.guid, MODEL_GUID, sizeof h.guid - 1);
    memcpy(serializedState, &h, sizeof h);
    memcpy(serializedState + sizeof h, FMUstate, sizeof(ModelState));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    ModelInstance *comp = (ModelInstance *)c;
    SerialHeader h;
    char guid[sizeof h.guid];
    ModelState *tmp, *st;
    CHECK("fmi2DeSerializeFMUstate", ANY_STATE);
    if (!serializedState || !FMUstate || size != sizeof h + sizeof(ModelState)) {
        log_error(comp, "%s: fmi2DeSerializeFMUstate: expected %u bytes, got %u", MODEL_NAME,
                  (unsigned)(sizeof h + sizeof(ModelState)), (unsigned)size);
        return finish(comp, fmi2Error);
    }
    memcpy(&h, serializedState, sizeof h);
    memset(guid, 0, sizeof guid);
    strncpy(guid, MODEL_GUID, sizeof guid - 1);
    if (h.magic != SERIAL_MAGIC || h.version != SERIAL_VERSION || h.size != sizeof(ModelState)) {
        log_error(comp, "%s: fmi2DeSerializeFMUstate: the bytes are not a state of this FMU "
                  "(magic 0x%08x, format version %u, payload %u bytes; expected 0x%08x, %u, %u)",
                  MODEL_NAME, (unsigned)h.magic, (unsigned)h.version, (unsigned)h.size,
                  SERIAL_MAGIC, SERIAL_VERSION, (unsigned)sizeof(ModelState));
        return finish(comp, fmi2Error);
    }
    if (memcmp(h.guid, guid, sizeof guid) != 0) {
        log_error(comp, "%s: fmi2DeSerializeFMUstate: the state is of another GUID than this "
                  "FMU's %s", MODEL_NAME, MODEL_GUID);
        return finish(comp, fmi2Error);
    }
    if (crc32_of((const unsigned char *)serializedState + sizeof h, sizeof(ModelState)) != h.crc) {
        log_error(comp, "%s: fmi2DeSerializeFMUstate: checksum mismatch: the bytes were changed "
                  "after fmi2SerializeFMUstate", MODEL_NAME);
        return finish(comp, fmi2Error);
    }
    /* check a private copy first: *FMUstate is changed only for a valid state */
    tmp = (ModelState *)malloc(sizeof *tmp);
    if (!tmp) {
        log_error(comp, "%s: out of memory", MODEL_NAME);
        return finish(comp, fmi2Error);
    }
    memcpy(tmp, serializedState + sizeof h, sizeof *tmp);
    if (!check_state(comp, tmp)) {
        free(tmp);
        return finish(comp, fmi2Error);
    }
    if (*FMUstate) {
        st = (ModelState *)*FMUstate;
        *st = *tmp;
        free(tmp);
    } else {
        st = tmp;
    }
    *FMUstate = st;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    ModelInstance *comp = (ModelInstance *)c;
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    CHECK("fmi2GetDirectionalDerivative", ANY_STATE);
    log_error(comp, "%s: directional derivatives are not provided (providesDirectionalDerivative=false)",
              MODEL_NAME);
    return finish(comp, fmi2Error);
}

/* ------------------------------------------------------- time events */

static double time_eps(double t) { return 1e-12 * (fabs(t) > 1.0 ? fabs(t) : 1.0); }

/* Run the model's discrete update if a time event is due now. */
static fmi2Status handle_time_event(ModelInstance *comp) {
    fmi2Status st;
    if (!comp->s.next_event_defined || comp->s.time + time_eps(comp->s.time) < comp->s.next_event_time)
        return fmi2OK;
    comp->s.next_event_defined = 0;
    st = model_event(comp);
    comp->dirty = 1;
    if (st == fmi2OK) log_event(comp, "time event at t = %.9g", comp->s.time);
    return st;
}

/* --------------------------------------------------- Model Exchange */

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    ModelInstance *comp = (ModelInstance *)c;
    CHECK("fmi2EnterEventMode", ST_EVENT | ST_CONTINUOUS);
    comp->state = ST_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    ModelInstance *comp = (ModelInstance *)c;
    fmi2Status st;
    CHECK("fmi2NewDiscreteStates", ST_EVENT);
    if (!info) {
        log_error(comp, "%s: fmi2NewDiscreteStates: NULL eventInfo", MODEL_NAME);
        return finish(comp, fmi2Error);
    }
    st = handle_time_event(comp);
    if (st != fmi2OK) return finish(comp, st);
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = comp->s.states_changed ? fmi2True : fmi2False;
    comp->s.states_changed = 0;
    info->nextEventTimeDefined = comp->s.next_event_defined ? fmi2True : fmi2False;
    info->nextEventTime = comp->s.next_event_time;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    ModelInstance *comp = (ModelInstance *)c;
    CHECK("fmi2EnterContinuousTimeMode", ST_EVENT);
    comp->state = ST_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    ModelInstance *comp = (ModelInstance *)c;
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK("fmi2CompletedIntegratorStep", ST_CONTINUOUS);
    if (!enterEventMode || !terminateSimulation) {
        log_error(comp, "%s: fmi2CompletedIntegratorStep: NULL argument", MODEL_NAME);
        return finish(comp, fmi2Error);
    }
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    ModelInstance *comp = (ModelInstance *)c;
    CHECK("fmi2SetTime", ST_EVENT | ST_CONTINUOUS);
    if (!isfinite(time)) {
        log_error(comp, "%s: fmi2SetTime: time %g is not finite", MODEL_NAME, time);
        return finish(comp, fmi2Error);
    }
    comp->s.time = time;
    comp->dirty = 1;
    return fmi2OK;
}

static int check_nx(ModelInstance *comp, const char *fname, size_t nx, const void *p) {
    if (nx != (size_t)N_STATES || (nx > 0 && !p)) {
        log_error(comp, "%s: %s: expected %d states, got %u", MODEL_NAME, fname, N_STATES,
                  (unsigned)nx);
        return 0;
    }
    return 1;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    ModelInstance *comp = (ModelInstance *)c;
    size_t k;
    CHECK("fmi2SetContinuousStates", ST_CONTINUOUS | ST_EVENT);
    if (!check_nx(comp, "fmi2SetContinuousStates", nx, x)) return finish(comp, fmi2Error);
    for (k = 0; k < nx; k++) {
        if (!isfinite(x[k])) {
            log_error(comp, "%s: fmi2SetContinuousStates: state %s = %g is not finite", MODEL_NAME,
                      state_var_name((int)k), x[k]);
            return finish(comp, fmi2Error);
        }
    }
    for (k = 0; k < nx; k++) comp->s.r[STATE_INDEX[k]] = x[k];
    comp->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    ModelInstance *comp = (ModelInstance *)c;
    size_t k;
    CHECK("fmi2GetDerivatives", AFTER_INIT | ST_TERMINATED | ST_ERROR);
    if (!check_nx(comp, "fmi2GetDerivatives", nx, derivatives)) return finish(comp, fmi2Error);
    if (comp->state != ST_ERROR && update(comp) != fmi2OK) return finish(comp, fmi2Error);
    for (k = 0; k < nx; k++) derivatives[k] = comp->s.r[DERIVATIVE_INDEX[k]];
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    ModelInstance *comp = (ModelInstance *)c;
    (void)eventIndicators;
    CHECK("fmi2GetEventIndicators", GETTER_STATES);
    if (ni != 0) {
        log_error(comp, "%s: fmi2GetEventIndicators: this FMU has no event indicators, asked for %u",
                  MODEL_NAME, (unsigned)ni);
        return finish(comp, fmi2Error);
    }
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    ModelInstance *comp = (ModelInstance *)c;
    size_t k;
    CHECK("fmi2GetContinuousStates", GETTER_STATES);
    if (!check_nx(comp, "fmi2GetContinuousStates", nx, x)) return finish(comp, fmi2Error);
    if ((comp->state & ST_INITIALIZATION) && update(comp) != fmi2OK) return finish(comp, fmi2Error);
    for (k = 0; k < nx; k++) x[k] = comp->s.r[STATE_INDEX[k]];
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    ModelInstance *comp = (ModelInstance *)c;
    size_t k;
    CHECK("fmi2GetNominalsOfContinuousStates", ANY_STATE);
    if (!check_nx(comp, "fmi2GetNominalsOfContinuousStates", nx, x_nominal))
        return finish(comp, fmi2Error);
    for (k = 0; k < nx; k++) x_nominal[k] = 1.0;
    return fmi2OK;
}

/* ---------------------------------------------------- Co-Simulation */

/* One classic Runge-Kutta step of size h for the states, inputs held constant.  A model
 * whose model.h defines MODEL_STEP advances its states itself (model_step, e.g. linear
 * filters discretized exactly): it gets the inputs at the step's start (phase 0), then at
 * its end (phase 1, inputs linear in between). */
static fmi2Status rk4(ModelInstance *comp, double h) {
#if defined(MODEL_STEP)
    const double t0 = comp->s.time;
    extrapolate_inputs(comp, t0);
    if (model_step(comp, h, 0) != fmi2OK) return fmi2Error;
    comp->s.time = t0 + h;
    extrapolate_inputs(comp, t0 + h);
    return model_step(comp, h, 1);
#elif N_STATES > 0
    double x0[N_STATES], k1[N_STATES], k2[N_STATES], k3[N_STATES];
    double *r = comp->s.r;
    const double t0 = comp->s.time;
    int j;
    for (j = 0; j < N_STATES; j++) x0[j] = r[STATE_INDEX[j]];
    extrapolate_inputs(comp, t0);
    if (model_derivatives(comp) != fmi2OK) return fmi2Error;
    for (j = 0; j < N_STATES; j++) {
        k1[j] = r[DERIVATIVE_INDEX[j]];
        r[STATE_INDEX[j]] = x0[j] + 0.5 * h * k1[j];
    }
    comp->s.time = t0 + 0.5 * h;
    extrapolate_inputs(comp, t0 + 0.5 * h);
    if (model_derivatives(comp) != fmi2OK) return fmi2Error;
    for (j = 0; j < N_STATES; j++) {
        k2[j] = r[DERIVATIVE_INDEX[j]];
        r[STATE_INDEX[j]] = x0[j] + 0.5 * h * k2[j];
    }
    if (model_derivatives(comp) != fmi2OK) return fmi2Error;
    for (j = 0; j < N_STATES; j++) {
        k3[j] = r[DERIVATIVE_INDEX[j]];
        r[STATE_INDEX[j]] = x0[j] + h * k3[j];
    }
    comp->s.time = t0 + h;
    extrapolate_inputs(comp, t0 + h);
    if (model_derivatives(comp) != fmi2OK) return fmi2Error;
    for (j = 0; j < N_STATES; j++) {
        const double x = x0[j] + h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + r[DERIVATIVE_INDEX[j]]);
        if (!isfinite(x)) {
            log_error(comp, "%s: state %s is not finite at t = %.9g", MODEL_NAME, state_var_name(j), t0 + h);
            return fmi2Error;
        }
        r[STATE_INDEX[j]] = x;
    }
#else
    comp->s.time += h;
#endif
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    ModelInstance *comp = (ModelInstance *)c;
    double t_end, h_sub, n_sub;
    long n;
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK("fmi2DoStep", ST_STEP_COMPLETE);
    if (comp->type != fmi2CoSimulation) {
        log_error(comp, "%s: fmi2DoStep on a Model Exchange instance", MODEL_NAME);
        return finish(comp, fmi2Error);
    }
    if (!(isfinite(communicationStepSize) && communicationStepSize > 0.0)) {
        log_error(comp, "%s: fmi2DoStep: communicationStepSize = %g must be finite and > 0",
                  MODEL_NAME, communicationStepSize);
        return finish(comp, fmi2Error);
    }
    if (!isfinite(currentCommunicationPoint) ||
        fabs(currentCommunicationPoint - comp->s.time) > 1e-9 * (1.0 + fabs(comp->s.time))) {
        log_error(comp, "%s: fmi2DoStep: currentCommunicationPoint = %.12g but the FMU is at t = %.12g",
                  MODEL_NAME, currentCommunicationPoint, comp->s.time);
        return finish(comp, fmi2Error);
    }
    t_end = currentCommunicationPoint + communicationStepSize;
    if (comp->stop_time_defined && t_end > comp->stop_time + time_eps(comp->stop_time)) {
        log_error(comp,
                  "%s: fmi2DoStep: the step from t = %.12g by %.12g ends at %.12g, after the "
                  "stopTime = %.12g of fmi2SetupExperiment",
                  MODEL_NAME, currentCommunicationPoint, communicationStepSize, t_end,
                  comp->stop_time);
        return finish(comp, fmi2Error);
    }
    if (comp->dirty && update(comp) != fmi2OK) return finish(comp, fmi2Error);
    /* equal sub-steps no longer than h_int; time events cut them */
    n_sub = ceil(communicationStepSize / R(h_int) - 1e-9);
    if (!(n_sub <= MAX_SUBSTEPS)) {
        log_error(comp, "%s: fmi2DoStep: communicationStepSize = %g would take %.3g sub-steps of "
                  "h_int = %g (at most %g in one step)", MODEL_NAME, communicationStepSize,
                  n_sub, R(h_int), MAX_SUBSTEPS);
        return finish(comp, fmi2Error);
    }
    n = n_sub < 1.0 ? 1 : (long)n_sub;
    h_sub = communicationStepSize / (double)n;
    comp->s.time = currentCommunicationPoint;
    while (comp->s.time < t_end - time_eps(t_end)) {
        double t_next = comp->s.time + h_sub;
        if (t_next > t_end - time_eps(t_end)) t_next = t_end;
        if (handle_time_event(comp) != fmi2OK) return finish(comp, fmi2Error);
        if (comp->s.next_event_defined && comp->s.next_event_time > comp->s.time + time_eps(comp->s.time) &&
            comp->s.next_event_time < t_next)
            t_next = comp->s.next_event_time;
        if (rk4(comp, t_next - comp->s.time) != fmi2OK) return finish(comp, fmi2Error);
        comp->s.time = t_next;
    }
    comp->s.time = t_end;
    extrapolate_inputs(comp, t_end);
    if (handle_time_event(comp) != fmi2OK) return finish(comp, fmi2Error);
    comp->dirty = 1;
    if (update(comp) != fmi2OK) return finish(comp, fmi2Error);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    ModelInstance *comp = (ModelInstance *)c;
    CHECK("fmi2CancelStep", ST_STEP_COMPLETE);
    log_error(comp, "%s: fmi2CancelStep: steps are synchronous, nothing to cancel", MODEL_NAME);
    return finish(comp, fmi2Error);
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    ModelInstance *comp = (ModelInstance *)c;
    size_t k;
    CHECK("fmi2SetRealInputDerivatives", ST_INSTANTIATED | ST_INITIALIZATION | ST_STEP_COMPLETE);
    if (nvr > 0 && (!vr || !order || !value)) {
        log_error(comp, "%s: fmi2SetRealInputDerivatives: NULL array", MODEL_NAME);
        return finish(comp, fmi2Error);
    }
    if (comp->type != fmi2CoSimulation) {
        log_error(comp, "%s: fmi2SetRealInputDerivatives is a Co-Simulation function", MODEL_NAME);
        return finish(comp, fmi2Error);
    }
    for (k = 0; k < nvr; k++) {
        const VarInfo *v = lookup(comp, "fmi2SetRealInputDerivatives", vr[k], VT_REAL);
        if (!v) return finish(comp, fmi2Error);
        if (v->causality != CA_INPUT || v->variability != VA_CONTINUOUS) {
            log_error(comp, "%s: fmi2SetRealInputDerivatives: '%s' is not a continuous input",
                      MODEL_NAME, v->name);
            return finish(comp, fmi2Error);
        }
        if (order[k] != 1) {
            log_error(comp, "%s: fmi2SetRealInputDerivatives: order %d of '%s' is not supported "
                            "(first order only)", MODEL_NAME, (int)order[k], v->name);
            return finish(comp, fmi2Error);
        }
        if (!isfinite(value[k])) {
            log_error(comp, "%s: derivative of %s = %g is not finite", MODEL_NAME, v->name,
                      value[k]);
            return finish(comp, fmi2Error);
        }
    }
    for (k = 0; k < nvr; k++) {
        const int i = MODEL_VARIABLES[vr[k]].index;
        if (comp->s.du[i] == 0.0 && value[k] != 0.0) comp->s.n_du++;
        if (comp->s.du[i] != 0.0 && value[k] == 0.0) comp->s.n_du--;
        comp->s.du[i] = value[k];
        comp->s.u_set[i] = comp->s.r[i];
        comp->s.t_set[i] = comp->s.time;
    }
    return fmi2OK;
}

/* Inputs at time t: first-order extrapolation of those with a derivative. */
static void extrapolate_inputs(ModelInstance *comp, double t) {
    int k;
    if (comp->s.n_du == 0) return;
    for (k = 0; k < N_REAL_INPUTS; k++) {
        const int i = REAL_INPUT_INDEX[k];
        if (comp->s.du[i] != 0.0) comp->s.r[i] = comp->s.u_set[i] + comp->s.du[i] * (t - comp->s.t_set[i]);
    }
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    ModelInstance *comp = (ModelInstance *)c;
    (void)vr; (void)order; (void)value;
    CHECK("fmi2GetRealOutputDerivatives", ST_STEP_COMPLETE | ST_ERROR | ST_TERMINATED);
    if (nvr == 0) return fmi2OK;
    log_error(comp, "%s: output derivatives are not provided (maxOutputDerivativeOrder=0)", MODEL_NAME);
    return finish(comp, fmi2Error);
}

static fmi2Status status_query(ModelInstance *comp, const char *fname) {
    CHECK(fname, ST_STEP_COMPLETE | ST_ERROR | ST_TERMINATED);
    log_error(comp, "%s: %s: steps are synchronous, there is no pending status", MODEL_NAME, fname);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value;
    return status_query((ModelInstance *)c, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    ModelInstance *comp = (ModelInstance *)c;
    if (s == fmi2LastSuccessfulTime && value) {
        CHECK("fmi2GetRealStatus", ST_STEP_COMPLETE | ST_ERROR | ST_TERMINATED);
        *value = comp->s.time;
        return fmi2OK;
    }
    return status_query(comp, "fmi2GetRealStatus");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    return status_query((ModelInstance *)c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    ModelInstance *comp = (ModelInstance *)c;
    if (s == fmi2Terminated && value) {
        CHECK("fmi2GetBooleanStatus", ST_STEP_COMPLETE | ST_ERROR | ST_TERMINATED);
        *value = fmi2False;
        return fmi2OK;
    }
    return status_query(comp, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    return status_query((ModelInstance *)c, "fmi2GetStringStatus");
}
