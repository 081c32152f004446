/* The unit FMUs: loading, instantiating, setting values, their log and the failed call. */
#define _POSIX_C_SOURCE 200809L

#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mgcore_impl.h"

/* the platform folders of the binaries, FMI 2.0 and FMI 3.0 */
#if defined(__x86_64__) || defined(_M_X64)
#define MGC_PLATFORM2 "linux64"
#define MGC_PLATFORM3 "x86_64-linux"
#elif defined(__aarch64__)
#define MGC_PLATFORM2 "aarch64-linux"
#define MGC_PLATFORM3 "aarch64-linux"
#else
#define MGC_PLATFORM2 "linux32"
#define MGC_PLATFORM3 "x86-linux"
#endif

/* The calling-sequence tables of Co-Simulation, FMI 2.0 and FMI 3.0 (without Configuration
 * Mode, Clock Activation Mode and Scheduled Execution, which the core does not use): the
 * states each call is allowed in */
#define IN(st) (1u << (st))
static const unsigned ALLOWED2[UC_NCALLS] = {
    [UC_INSTANTIATE] = IN(U_NONE),
    [UC_FREE] = IN(U_INSTANTIATED) | IN(U_INIT) | IN(U_STEP) | IN(U_STEP_FAILED) |
                IN(U_TERMINATED) | IN(U_ERROR),
    [UC_SETUP] = IN(U_INSTANTIATED),
    [UC_ENTER_INIT] = IN(U_INSTANTIATED),
    [UC_EXIT_INIT] = IN(U_INIT),
    [UC_SET] = IN(U_INSTANTIATED) | IN(U_INIT) | IN(U_STEP),
    [UC_GET] = IN(U_INIT) | IN(U_STEP) | IN(U_STEP_FAILED) | IN(U_TERMINATED) | IN(U_ERROR),
    [UC_DER] = IN(U_INSTANTIATED) | IN(U_INIT) | IN(U_STEP),
    [UC_STEP] = IN(U_STEP),
    [UC_TERMINATE] = IN(U_STEP) | IN(U_STEP_FAILED),
};
static const unsigned ALLOWED3[UC_NCALLS] = {
    [UC_INSTANTIATE] = IN(U_NONE),
    [UC_FREE] = IN(U_INSTANTIATED) | IN(U_INIT) | IN(U_STEP) | IN(U_EVENT) | IN(U_STEP_FAILED) |
                IN(U_TERMINATED) | IN(U_ERROR),
    [UC_ENTER_INIT] = IN(U_INSTANTIATED),
    [UC_EXIT_INIT] = IN(U_INIT),
    /* in Intermediate Update Mode only the intermediateUpdate inputs (the rotating ones) */
    [UC_SET] = IN(U_INSTANTIATED) | IN(U_INIT) | IN(U_STEP) | IN(U_EVENT) | IN(U_INTERMEDIATE),
    [UC_GET] = IN(U_INIT) | IN(U_STEP) | IN(U_EVENT) | IN(U_STEP_FAILED) | IN(U_TERMINATED) |
               IN(U_ERROR),
    [UC_STEP] = IN(U_STEP),
    [UC_ENTER_EVENT] = IN(U_STEP),
    [UC_UPDATE] = IN(U_EVENT),
    [UC_ENTER_STEP] = IN(U_EVENT),
    [UC_TERMINATE] = IN(U_STEP) | IN(U_EVENT) | IN(U_STEP_FAILED),
};

static const char *const STATE_NAMES2[] = {
    "NoInstance", "Instantiated", "InitializationMode", "StepComplete", "EventMode",
    "IntermediateUpdateMode", "StepFailed", "Terminated", "Error", "Fatal"};
static const char *const STATE_NAMES3[] = {
    "NoInstance", "Instantiated", "InitializationMode", "StepMode", "EventMode",
    "IntermediateUpdateMode", "StepDiscarded", "Terminated", "Error", "Fatal"};

int core_unit_allows(const Unit *u, UnitCall call) {
    return ((u->version == 3 ? ALLOWED3 : ALLOWED2)[call] & IN(u->state)) != 0;
}

int core_out_of_order(mgc_system *s, int u, const char *call) {
    const Unit *un = &s->units[u];
    return core_invalid(s, "internal: unit %s: %s is not allowed in its FMI state %s", un->name,
                        call, (un->version == 3 ? STATE_NAMES3 : STATE_NAMES2)[un->state]);
}

/* Fatal: no call may reach any instance of that FMU again (they share its library) */
static void unit_dead(mgc_system *s, int u) {
    int v;
    for (v = 0; v < s->nunits; v++)
        if (v == u || (s->units[v].lib && s->units[v].lib == s->units[u].lib))
            s->units[v].state = U_FATAL;
}

void core_unit_after(mgc_system *s, int u, UnitCall call, fmi2Status st) {
    Unit *un = &s->units[u];
    if (st == fmi2Fatal) unit_dead(s, u);
    else if (st == fmi2Error) un->state = U_ERROR;
    else if (st == fmi2Discard) {
        if (call == UC_STEP) un->state = U_STEP_FAILED;
    } else if (call == UC_ENTER_INIT) un->state = U_INIT;
    else if (call == UC_EXIT_INIT) un->state = un->version == 3 && un->event_mode ? U_EVENT : U_STEP;
    else if (call == UC_ENTER_EVENT) un->state = U_EVENT;
    else if (call == UC_ENTER_STEP) un->state = U_STEP;
    else if (call == UC_TERMINATE) un->state = U_TERMINATED;
}

int core_fmu_failed_at(mgc_system *s, int u, int st, const char *call, double t,
                       const char *message) {
    Unit *un = &s->units[u];
    if (!s->err_set) {
        s->err_set = 1;
        snprintf(s->err_unit, sizeof s->err_unit, "%s", un->name);
        snprintf(s->err_call, sizeof s->err_call, "%s", call);
        snprintf(s->err_msg, sizeof s->err_msg, "%s", message ? message : un->msg);
        s->err_time = t;
        s->err_status = st;
    }
    if (un->c) core_unit_after(s, u, UC_NCALLS, (fmi2Status)st);
    return -1;
}

int core_fmu_failed(mgc_system *s, int u, fmi2Status st, const char *call) {
    return core_fmu_failed_at(s, u, (int)st, call, s->t, NULL);
}

fmi2Status core_terminate_unit(mgc_system *s, int u) {
    Unit *un = &s->units[u];
    fmi2Status st;
    if (!un->c || !core_unit_allows(un, UC_TERMINATE)) return fmi2OK;
    st = un->version == 3 ? (fmi2Status)un->f3.terminate(un->c) : un->terminate(un->c);
    core_unit_after(s, u, UC_TERMINATE, st);
    return st;
}

/* a unit's log message: kept (the failure names it) and passed to a system FMU's importer */
static void unit_message(Unit *u, int status, const char *category) {
    const mgc_system *s = u->sys;
    if (s && s->importer_log && (status > fmi2Warning || s->logging)) {
        char text[MGC_MSG + 256];
        snprintf(text, sizeof text, "%s: %s", u->name, u->msg);
        s->importer_log(s, status, category ? category : "logAll", text);
    }
}

/* FMI 2.0: the message is a printf format */
static void unit_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                        fmi2String category, fmi2String message, ...) {
    Unit *u = env;
    va_list ap;
    (void)instance;
    if (!u) return;
    va_start(ap, message);
    vsnprintf(u->msg, sizeof u->msg, message ? message : "", ap);
    va_end(ap);
    unit_message(u, (int)status, category);
}

/* FMI 3.0: the message is plain text */
static void unit_logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                         fmi3String message) {
    Unit *u = env;
    if (!u) return;
    snprintf(u->msg, sizeof u->msg, "%s", message ? message : "");
    unit_message(u, (int)status, category);
}

static void *sym(void *lib, const char *name) { return dlsym(lib, name); }

#define LOAD(fp, sym_name)                                                                     \
    do {                                                                                       \
        union {                                                                                \
            void *p;                                                                           \
            __typeof__(fp) f;                                                                  \
        } u_;                                                                                  \
        u_.p = sym(un->lib, sym_name);                                                         \
        if (!u_.p) return core_invalid(s, "unit %s: %s has no %s", un->name, path, sym_name);  \
        fp = u_.f;                                                                             \
    } while (0)

static void unit_dir(const mgc_system *s, const Unit *un, char *out, size_t n) {
    if (un->dir[0] == '/') snprintf(out, n, "%s", un->dir);
    else snprintf(out, n, "%s/%s", s->base_dir, un->dir);
}

static int load_fmi2(mgc_system *s, Unit *un, const char *path) {
    LOAD(un->instantiate, "fmi2Instantiate");
    LOAD(un->free_instance, "fmi2FreeInstance");
    LOAD(un->setup_experiment, "fmi2SetupExperiment");
    LOAD(un->enter_init, "fmi2EnterInitializationMode");
    LOAD(un->exit_init, "fmi2ExitInitializationMode");
    LOAD(un->terminate, "fmi2Terminate");
    LOAD(un->get_real, "fmi2GetReal");
    LOAD(un->set_real, "fmi2SetReal");
    LOAD(un->get_integer, "fmi2GetInteger");
    LOAD(un->set_integer, "fmi2SetInteger");
    LOAD(un->get_boolean, "fmi2GetBoolean");
    LOAD(un->set_boolean, "fmi2SetBoolean");
    LOAD(un->set_derivatives, "fmi2SetRealInputDerivatives");
    LOAD(un->do_step, "fmi2DoStep");
    return 0;
}

static int load_fmi3(mgc_system *s, Unit *un, const char *path) {
    Fmi3 *f = &un->f3;
    LOAD(f->instantiate, "fmi3InstantiateCoSimulation");
    LOAD(f->free_instance, "fmi3FreeInstance");
    LOAD(f->enter_init, "fmi3EnterInitializationMode");
    LOAD(f->exit_init, "fmi3ExitInitializationMode");
    LOAD(f->terminate, "fmi3Terminate");
    LOAD(f->get_float64, "fmi3GetFloat64");
    LOAD(f->set_float64, "fmi3SetFloat64");
    LOAD(f->get_int32, "fmi3GetInt32");
    LOAD(f->set_int32, "fmi3SetInt32");
    LOAD(f->get_boolean, "fmi3GetBoolean");
    LOAD(f->set_boolean, "fmi3SetBoolean");
    LOAD(f->do_step, "fmi3DoStep");
    LOAD(f->enter_event_mode, "fmi3EnterEventMode");
    LOAD(f->update_discrete_states, "fmi3UpdateDiscreteStates");
    LOAD(f->enter_step_mode, "fmi3EnterStepMode");
    return 0;
}

int core_load_units(mgc_system *s) {
    int i;
    for (i = 0; i < s->nunits; i++) {
        Unit *un = &s->units[i];
        char dir[4096], path[4600];
        if (un->lib) continue;
        unit_dir(s, un, dir, sizeof dir);
        snprintf(path, sizeof path, "%s/binaries/%s/%s.so", dir,
                 un->version == 3 ? MGC_PLATFORM3 : MGC_PLATFORM2, un->model_id);
        un->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
        if (!un->lib) {
            const char *e = dlerror();
            return core_invalid(s, "unit %s: cannot load %s: %s", un->name, path, e ? e : "?");
        }
        if ((un->version == 3 ? load_fmi3 : load_fmi2)(s, un, path)) return -1;
    }
    return 0;
}

/* file URI of dir/resources, percent-encoded as Python's pathlib.Path.as_uri does */
static void resource_uri(const char *dir, char *out, size_t n) {
    static const char hex[] = "0123456789ABCDEF";
    char path[4200];
    size_t i, k = 0;
    snprintf(path, sizeof path, "%s/resources", dir);
    k = (size_t)snprintf(out, n, "file://");
    for (i = 0; path[i] && k + 4 < n; i++) {
        unsigned char c = (unsigned char)path[i];
        if ((c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') ||
            strchr("/-._~", c)) {
            out[k++] = (char)c;
        } else {
            out[k++] = '%';
            out[k++] = hex[c >> 4];
            out[k++] = hex[c & 15];
        }
    }
    out[k] = 0;
}

/* one unit's instance, as orchestrator.cosim.fmi instantiates it */
static void *instantiate(mgc_system *s, Unit *un, const char *dir) {
    if (un->version == 3) {
        /* resourcePath: the native path of resources/ with a trailing separator */
        char res[4200];
        const fmi3Boolean ev = un->event_mode ? fmi3True : fmi3False;
        snprintf(res, sizeof res, "%s/resources/", dir);
        return un->f3.instantiate(un->name, un->guid, res, fmi3False, fmi3False, ev, ev, NULL, 0,
                                  un, unit_logger3,
                                  un->wants_iu ? core_intermediate_update : NULL);
    } else {
        char uri[13000];
        resource_uri(dir, uri, sizeof uri);
        un->cb.logger = unit_logger;
        un->cb.allocateMemory = calloc;
        un->cb.freeMemory = free;
        un->cb.stepFinished = NULL;
        un->cb.componentEnvironment = un;
        (void)s;
        return un->instantiate(un->name, fmi2CoSimulation, un->guid, uri, &un->cb, fmi2False,
                               fmi2False);
    }
}

int core_instantiate(mgc_system *s) {
    int i;
    for (i = 0; i < s->nunits; i++) {
        Unit *un = &s->units[i];
        const char *call = un->version == 3 ? "fmi3InstantiateCoSimulation" : "fmi2Instantiate";
        char dir[4096];
        if (un->c) continue;
        unit_dir(s, un, dir, sizeof dir);
        un->msg[0] = 0;
        un->n_event_mode = un->n_intermediate = 0;
        ALLOWED(s, i, UC_INSTANTIATE, call);
        {
            double t_ = s->profile ? core_now() : 0;
            un->c = instantiate(s, un, dir);
            if (s->profile) {
                un->prof_s[K_SETUP] += core_now() - t_;
                un->prof_n[K_SETUP]++;
            }
        }
        if (!un->c) return core_fmu_failed(s, i, fmi2Error, call);
        un->state = U_INSTANTIATED;
    }
    s->state = 2;
    return 0;
}

void core_free_instances(mgc_system *s) {
    int i;
    for (i = 0; i < s->nunits; i++) {
        Unit *un = &s->units[i];
        if (!un->c) continue;
        core_terminate_unit(s, i);
        if (core_unit_allows(un, UC_FREE)) {
            if (un->version == 3) un->f3.free_instance(un->c);
            else un->free_instance(un->c);
            un->state = U_NONE;
        }
        un->c = NULL; /* a fatal one stays U_FATAL: never instantiated again */
    }
    if (s->state > 1 && s->state != RUN_FAILED) s->state = 1;
}

/* an FMI 3.0 unit's values: one call per kind, the arrays whole (their other elements keep
 * the values last set) */
static int apply_setop3(mgc_system *s, SetOp *op) {
    double v[64], *values = v;
    int i, rc;
    if (!op->calls) {
        op->calls = calloc(1, sizeof *op->calls);
        if (!op->calls || core_calls_build(s, op->unit, op->var, op->n, 1, op->calls))
            return core_invalid(s, "out of memory");
    }
    if (op->n > 64 && !(values = malloc((size_t)op->n * sizeof *values)))
        return core_invalid(s, "out of memory");
    for (i = 0; i < op->n; i++)
        values[i] = op->type == T_REAL ? op->real[i] : (double)op->integer[i];
    rc = core_calls_set(s, op->unit, op->calls, values, K_EVENT, s->t);
    if (values != v) free(values);
    return rc;
}

int core_apply_setop(mgc_system *s, SetOp *op) {
    Unit *un = &s->units[op->unit];
    fmi2ValueReference vr[64], *vrs = vr;
    fmi2Status st;
    int i, rc = 0;
    if (!core_unit_allows(un, UC_SET))
        return core_out_of_order(s, op->unit, op->label ? op->label : "set");
    if (un->version == 3) return apply_setop3(s, op);
    if (op->n > 64) {
        vrs = malloc((size_t)op->n * sizeof *vrs);
        if (!vrs) return core_invalid(s, "out of memory");
    }
    for (i = 0; i < op->n; i++) vrs[i] = un->vars[op->var[i]].vr;
    if (op->type == T_REAL) {
        TIMED(s, un, K_EVENT, st, un->set_real(un->c, vrs, (size_t)op->n, op->real));
    } else if (op->type == T_INTEGER) {
        TIMED(s, un, K_EVENT, st, un->set_integer(un->c, vrs, (size_t)op->n, op->integer));
    } else {
        TIMED(s, un, K_EVENT, st, un->set_boolean(un->c, vrs, (size_t)op->n, op->integer));
    }
    if (vrs != vr) free(vrs);
    if (st > fmi2Warning) rc = core_fmu_failed(s, op->unit, st, op->label);
    return rc;
}

/* the label of a set: "fmi2SetReal(x)", "fmi3SetFloat64(x, ... (3 values))" */
int core_setop_label(mgc_system *s, SetOp *op) {
    const Unit *u = &s->units[op->unit];
    const char *fn = core_call_name(u, 1, op->type);
    char buf[600];
    if (op->n == 1)
        snprintf(buf, sizeof buf, "%s(%s)", fn, u->vars[op->var[0]].name);
    else
        snprintf(buf, sizeof buf, "%s(%s, ... (%d values))", fn, u->vars[op->var[0]].name,
                 op->n);
    op->label = core_strdup(buf);
    return op->label ? 0 : core_invalid(s, "out of memory");
}

void core_free_setop(SetOp *op) {
    free(op->var);
    free(op->real);
    free(op->integer);
    free(op->label);
    if (op->calls) core_calls_free(op->calls);
    free(op->calls);
    op->var = NULL;
    op->real = NULL;
    op->integer = NULL;
    op->label = NULL;
    op->calls = NULL;
}

/* The Intermediate Update of an FMI 3.0 unit inside its fmi3DoStep from t_k: each of its
 * extrapolated inputs set to u_k + du_k (t - t_k) in one fmi3SetFloat64; nothing else is set or
 * read, and no early return is requested (docs/ssp-run.md).  A failed set is the run's
 * failure (at t); the unit is then in error and is not called back into again. */
void core_intermediate_update(fmi3InstanceEnvironment env, fmi3Float64 t,
                              fmi3Boolean set_requested, fmi3Boolean get_allowed,
                              fmi3Boolean step_finished, fmi3Boolean can_return_early,
                              fmi3Boolean *early_return_requested, fmi3Float64 *early_return_time) {
    Unit *un = env;
    mgc_system *s;
    int u, i;
    (void)get_allowed;
    (void)step_finished;
    (void)can_return_early;
    (void)early_return_time;
    if (early_return_requested) *early_return_requested = fmi3False;
    if (!un || !(s = un->sys)) return;
    un->n_intermediate++;
    if (!set_requested || un->state != U_STEP || s->err_set) return;
    u = (int)(un - s->units);
    un->state = U_INTERMEDIATE;
    for (i = 0; i < un->nders; i++) {
        Action *a = &s->plan[un->ders[i]];
        core_extrapolate(a, t, a->buf);
        /* not timed: the time is inside the fmi3DoStep that calls back */
        if (core_calls_set(s, u, &a->calls, a->buf, -1, t)) break;
    }
    if (un->state == U_INTERMEDIATE) un->state = U_STEP;
}
