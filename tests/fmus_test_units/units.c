/* Two small FMI 2.0 Co-Simulation units with closed-form behaviour, for the tests of the
 * master's input extrapolation (tests/cosim/test_coupling_order.py).  Built twice from this
 * file, by tests/fmus_test_units/build.py:
 *
 *   -DUNIT_LAG   "Lag": a complex first-order lag  T x' = u - x  (x, u phasors as re/im
 *                pairs), output x (no direct feedthrough).  Its input may be extrapolated
 *                (fmi2SetRealInputDerivatives, order 1: u(t) = u_set + du (t - t_set)), and a
 *                step integrates the lag EXACTLY for such an input, so the only error of a
 *                coupled run is the master's.
 *   -DUNIT_LINK  "Link": an algebraic coupling of two lags a and b,
 *                ua = s ga yb,  ub = s gb ya  (complex gains ga, gb; s a Real input that an
 *                event switches), with direct feedthrough; and the output r = rate (a
 *                parameter), the rate a master turns the phasors with.
 *
 * Self-contained (only the FMI 2.0 headers), not the project's FMU runtime: the tests check
 * the master against units that do not share its code.  Value references are those of
 * Lag.xml and Link.xml beside this file. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#if defined(UNIT_LAG)
enum { NV = 7, NI = 2 };
enum { V_T, V_X0RE, V_X0IM, V_URE, V_UIM, V_XRE, V_XIM };
static const int INPUT_VR[NI] = {V_URE, V_UIM};
#elif defined(UNIT_LINK)
enum { NV = 15, NI = 5 };
enum { V_GARE, V_GAIM, V_GBRE, V_GBIM, V_RATE, V_YARE, V_YAIM, V_YBRE, V_YBIM, V_S,
       V_UARE, V_UAIM, V_UBRE, V_UBIM, V_R };
static const int INPUT_VR[NI] = {V_YARE, V_YAIM, V_YBRE, V_YBIM, V_S};
#else
#error "define UNIT_LAG or UNIT_LINK"
#endif

typedef struct {
    double time;
    double v[NV];
    double du[NV], u_set[NV], t_set[NV]; /* input extrapolation */
    int initialized;
} State;

typedef struct {
    State s;
    fmi2CallbackFunctions cb;
    char name[64];
} Unit;

static void fail(Unit *u, const char *msg) {
    if (u->cb.logger) u->cb.logger(u->cb.componentEnvironment, u->name, fmi2Error, "error", msg);
}

static int is_input(int vr) {
    int k;
    for (k = 0; k < NI; k++)
        if (INPUT_VR[k] == vr) return 1;
    return 0;
}

/* the inputs at time t (extrapolated where a derivative was set) */
static double input_at(const Unit *u, int vr, double t) {
    return u->s.du[vr] != 0.0 ? u->s.u_set[vr] + u->s.du[vr] * (t - u->s.t_set[vr]) : u->s.v[vr];
}

static void outputs(Unit *u) {
#if defined(UNIT_LINK)
    double *v = u->s.v, s = v[V_S];
    v[V_UARE] = s * (v[V_GARE] * v[V_YBRE] - v[V_GAIM] * v[V_YBIM]);
    v[V_UAIM] = s * (v[V_GARE] * v[V_YBIM] + v[V_GAIM] * v[V_YBRE]);
    v[V_UBRE] = s * (v[V_GBRE] * v[V_YARE] - v[V_GBIM] * v[V_YAIM]);
    v[V_UBIM] = s * (v[V_GBRE] * v[V_YAIM] + v[V_GBIM] * v[V_YARE]);
    v[V_R] = v[V_RATE];
#else
    (void)u;
#endif
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible,
                              fmi2Boolean logging) {
    Unit *u;
    (void)guid; (void)res; (void)visible; (void)logging;
    if (type != fmi2CoSimulation || !cb) return NULL;
    u = (Unit *)calloc(1, sizeof *u);
    if (!u) return NULL;
    u->cb = *cb;
    strncpy(u->name, name ? name : "", sizeof u->name - 1);
#if defined(UNIT_LAG)
    u->s.v[V_T] = 1.0;
#else
    u->s.v[V_S] = 1.0;
#endif
    return u;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean stopDef, fmi2Real t1) {
    (void)tolDef; (void)tol; (void)stopDef; (void)t1;
    ((Unit *)c)->s.time = t0;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Unit *u = (Unit *)c;
#if defined(UNIT_LAG)
    if (!(u->s.v[V_T] > 0.0 && isfinite(u->s.v[V_T]))) {
        fail(u, "T must be finite and > 0");
        return fmi2Error;
    }
    u->s.v[V_XRE] = u->s.v[V_X0RE];
    u->s.v[V_XIM] = u->s.v[V_X0IM];
#endif
    u->s.initialized = 1;
    outputs(u);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { (void)c; return fmi2Error; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Unit *u = (Unit *)c;
    size_t k;
    outputs(u);
    for (k = 0; k < n; k++) {
        if (vr[k] >= NV) return fmi2Error;
        v[k] = u->s.v[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real v[]) {
    Unit *u = (Unit *)c;
    size_t k;
    for (k = 0; k < n; k++) {
        if (vr[k] >= NV || !isfinite(v[k])) {
            fail(u, "fmi2SetReal: bad value reference or value");
            return fmi2Error;
        }
        u->s.v[vr[k]] = v[k];
        u->s.du[vr[k]] = 0.0; /* a new value cancels the old derivative */
    }
    return fmi2OK;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[]) {
    Unit *u = (Unit *)c;
    size_t k;
    for (k = 0; k < n; k++) {
        if (vr[k] >= NV || !is_input((int)vr[k]) || order[k] != 1 || !isfinite(v[k])) {
            fail(u, "fmi2SetRealInputDerivatives: not a continuous input, order 1, finite");
            return fmi2Error;
        }
        u->s.du[vr[k]] = v[k];
        u->s.u_set[vr[k]] = u->s.v[vr[k]];
        u->s.t_set[vr[k]] = u->s.time;
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    Unit *u = (Unit *)c;
    (void)noSetPrior;
    if (!(h > 0.0) || fabs(t - u->s.time) > 1e-9 * (1.0 + fabs(t))) {
        fail(u, "fmi2DoStep: bad step or time");
        return fmi2Error;
    }
#if defined(UNIT_LAG)
    {
        /* T x' = u0 + du tau - x  =>  x(tau) = u0 + du (tau - T) + (x0 - u0 + du T) e^(-tau/T) */
        const double T = u->s.v[V_T], e = exp(-h / T);
        int k;
        for (k = 0; k < 2; k++) {
            const int ui = k ? V_UIM : V_URE, xi = k ? V_XIM : V_XRE;
            const double u0 = input_at(u, ui, t), du = u->s.du[ui];
            u->s.v[xi] = u0 + du * (h - T) + (u->s.v[xi] - u0 + du * T) * e;
        }
    }
#else
    {
        int k;
        for (k = 0; k < NI; k++) u->s.v[INPUT_VR[k]] = input_at(u, INPUT_VR[k], t + h);
    }
#endif
    u->s.time = t + h;
    outputs(u);
    return fmi2OK;
}

/* FMU state: a copy of State (what a predictor-corrector master rolls back to) */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *st) {
    State *copy = *st ? (State *)*st : (State *)malloc(sizeof(State));
    if (!copy) return fmi2Error;
    *copy = ((Unit *)c)->s;
    *st = copy;
    return fmi2OK;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate st) {
    if (!st) return fmi2Error;
    ((Unit *)c)->s = *(State *)st;
    return fmi2OK;
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *st) {
    (void)c;
    if (st) { free(*st); *st = NULL; }
    return fmi2OK;
}

/* what these units do not provide */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)c; (void)on; (void)n; (void)cat;
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    (void)c; (void)vr; (void)v;
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    (void)c; (void)vr; (void)v;
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    (void)c; (void)vr; (void)v;
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    (void)c; (void)vr; (void)v;
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    (void)c; (void)vr; (void)v;
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    (void)c; (void)vr; (void)v;
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate st, size_t *size) {
    (void)c; (void)st; (void)size;
    return fmi2Error;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate st, fmi2Byte b[], size_t size) {
    (void)c; (void)st; (void)b; (void)size;
    return fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t size, fmi2FMUstate *st) {
    (void)c; (void)b; (void)size; (void)st;
    return fmi2Error;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
                                        fmi2Real dz[]) {
    (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[]) {
    (void)c; (void)vr; (void)order; (void)v;
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) {
    (void)c; (void)s; (void)v;
    return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    (void)c; (void)s; (void)v;
    return fmi2Discard;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) {
    (void)c; (void)s; (void)v;
    return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    (void)c; (void)s; (void)v;
    return fmi2Discard;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) {
    (void)c; (void)s; (void)v;
    return fmi2Discard;
}
