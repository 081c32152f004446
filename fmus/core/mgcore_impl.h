/* Internal structures and functions of the mgcosim core, shared by its source files. */
#ifndef MGCORE_IMPL_H
#define MGCORE_IMPL_H

#include <stddef.h>
#include <stdint.h>

#include "fmi2Functions.h"
#include "fmi3FunctionTypes.h"
#include "mgcore.h"

#define MGC_MSG 1024

enum { T_REAL, T_INTEGER, T_BOOLEAN, T_STRING };
enum { C_PARAMETER, C_CALCULATED, C_INPUT, C_OUTPUT, C_LOCAL, C_INDEPENDENT };
enum { V_CONSTANT, V_FIXED, V_TUNABLE, V_DISCRETE, V_CONTINUOUS };
/* profile kinds (mgc_profile); a negative kind: not timed (a call inside another) */
enum { K_GET, K_SET, K_DER, K_STEP, K_EVENT, K_SETUP, K_NKINDS };
/* where the Jacobi ordering records a value at t (Master's record_point) */
enum { RP_MIXED, RP_BEFORE_INPUTS, RP_AFTER_INPUTS };

/* fmi3UpdateDiscreteStates calls at one event before the unit is taken to be stuck (as
 * orchestrator.cosim.fmi.MAX_EVENT_ITERATIONS) */
#define MAX_EVENT_ITERATIONS 100

/* A scalar element of a unit: an FMI 2.0 variable, an FMI 3.0 scalar or one element of an
 * FMI 3.0 array (the array's value reference, its position in the array's values) */
typedef struct {
    char *name;
    fmi2ValueReference vr;
    int type, causality, variability;
    int ndeps; /* -1: depends on every input */
    int *deps; /* variable indices */
    char **dep_names;
    int array; /* FMI 3.0: index into the unit's arrays, -1 for a scalar */
    int index; /* the element's 0-based position in the array's values */
} Var;

/* An FMI 3.0 array variable: fmi3Set sets it whole, so the core keeps the values last set
 * (its start values first) for the elements a call does not set */
typedef struct {
    fmi2ValueReference vr;
    int type, n;
    void *shadow; /* n values of the call's C type (double, fmi3Int32, fmi3Boolean) */
} Array;

/* One FMI get or set call on elements of one kind of one unit (mgcore_values.c): the
 * distinct value references in order of first appearance (an FMI 3.0 array whole), a buffer
 * of all their values in the call's C type, and the position of each element in it.  What
 * orchestrator.cosim.fmi's Reader and Writer call, with the same labels. */
typedef struct {
    int type, nvr;
    fmi2ValueReference *vr;
    size_t nvalues;
    void *buf;
    int n;       /* elements */
    int *elem;   /* each one's index in the caller's list of values */
    size_t *pos; /* and its position in buf */
    int narr;    /* the FMI 3.0 arrays in buf: (index into the unit's arrays, first position) */
    int *arr;
    size_t *arr_at;
    char *label; /* "fmi3GetFloat64(y[1], ... (2 values))" */
} Call;

/* the calls of one get or set: one per kind, in order of the kinds' first appearance */
typedef struct {
    int ncalls;
    Call *calls;
} Calls;

/* A unit's FMI state, after the Co-Simulation state machines of FMI 2.0 and FMI 3.0, and the
 * calls the core makes on units: core_unit_allows says whether the standard allows a call in
 * a state (the calling-sequence table of the unit's version), core_unit_after moves the state
 * on by the call's status. */
typedef enum {
    U_NONE,         /* no instance */
    U_INSTANTIATED, /* instantiated (or reset) */
    U_INIT,         /* initialization mode */
    U_STEP,         /* stepping: step complete (FMI 2.0), Step Mode (FMI 3.0) */
    U_EVENT,        /* FMI 3.0 Event Mode */
    U_INTERMEDIATE, /* FMI 3.0 Intermediate Update Mode: inside the unit's callback */
    U_STEP_FAILED,  /* a doStep returned Discard */
    U_TERMINATED,
    U_ERROR,        /* a call returned Error: only get, reset and free */
    U_FATAL         /* a call returned Fatal: nothing, on no instance of its FMU */
} UnitState;
typedef enum {
    UC_INSTANTIATE,
    UC_FREE,
    UC_SETUP, /* fmi2SetupExperiment */
    UC_ENTER_INIT,
    UC_EXIT_INIT,
    UC_SET, /* fmi2Set{Real,Integer,Boolean}, fmi3Set{Float64,Int32,Boolean} */
    UC_GET, /* the getters */
    UC_DER, /* fmi2SetRealInputDerivatives */
    UC_STEP,
    UC_ENTER_EVENT,   /* fmi3EnterEventMode */
    UC_UPDATE,        /* fmi3UpdateDiscreteStates */
    UC_ENTER_STEP,    /* fmi3EnterStepMode */
    UC_TERMINATE,
    UC_NCALLS
} UnitCall;

/* the FMI 3.0 functions the core calls on a unit */
typedef struct {
    fmi3InstantiateCoSimulationTYPE *instantiate;
    fmi3FreeInstanceTYPE *free_instance;
    fmi3EnterInitializationModeTYPE *enter_init;
    fmi3ExitInitializationModeTYPE *exit_init;
    fmi3TerminateTYPE *terminate;
    fmi3GetFloat64TYPE *get_float64;
    fmi3SetFloat64TYPE *set_float64;
    fmi3GetInt32TYPE *get_int32;
    fmi3SetInt32TYPE *set_int32;
    fmi3GetBooleanTYPE *get_boolean;
    fmi3SetBooleanTYPE *set_boolean;
    fmi3DoStepTYPE *do_step;
    fmi3EnterEventModeTYPE *enter_event_mode;
    fmi3UpdateDiscreteStatesTYPE *update_discrete_states;
    fmi3EnterStepModeTYPE *enter_step_mode;
} Fmi3;

typedef struct {
    char *name, *dir, *model_id, *guid; /* guid: the instantiationToken of an FMI 3.0 unit */
    int version;    /* 2 or 3 */
    int event_mode; /* FMI 3.0 hasEventMode: eventModeUsed = earlyReturnAllowed = true */
    int provides_iu; /* FMI 3.0 providesIntermediateUpdate */
    int wants_iu;   /* it has a rotating input: the Intermediate Update callback is passed */
    Var *vars;
    int nvars, cap;
    int *hash; /* open addressing over vars, size hash_size (power of 2) */
    int hash_size;
    Array *arrays; /* FMI 3.0 arrays */
    int narrays, caparrays;
    int *ders; /* FMI 3.0: the plan's A_DER actions of this unit (its Intermediate Update) */
    int nders;
    long n_event_mode, n_intermediate; /* event-mode entries, Intermediate Update callbacks */
    /* loaded library and instance */
    void *lib;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup_experiment;
    fmi2EnterInitializationModeTYPE *enter_init;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2TerminateTYPE *terminate;
    fmi2GetRealTYPE *get_real;
    fmi2SetRealTYPE *set_real;
    fmi2GetIntegerTYPE *get_integer;
    fmi2SetIntegerTYPE *set_integer;
    fmi2GetBooleanTYPE *get_boolean;
    fmi2SetBooleanTYPE *set_boolean;
    fmi2SetRealInputDerivativesTYPE *set_derivatives;
    fmi2DoStepTYPE *do_step;
    Fmi3 f3;
    void *c; /* fmi2Component or fmi3Instance */
    UnitState state;
    fmi2CallbackFunctions cb;
    struct mgc_system *sys;
    char msg[MGC_MSG]; /* last log message */
    double prof_s[K_NKINDS];
    long prof_n[K_NKINDS];
} Unit;

/* a value set on one unit in one FMI call (an event, a start value, a forwarded input) */
typedef struct {
    double time;
    int unit, type, n;
    int *var;
    double *real;
    int *integer; /* Integer and Boolean values */
    char *label;
    int line;
    Calls *calls; /* FMI 3.0 units: its typed calls, made at the first use */
} SetOp;

typedef struct {
    double t_send, extra, quantum, arrival;
    int nev, first; /* its events: sys->dev[first .. first + nev) */
    int order;      /* declaration order (ties of the arrival time) */
    int done;
} Delivery;

typedef struct {
    int src_unit, src_var, dst_unit, dst_var;
    double delay, quantum;
    int arrivals; /* per-packet arrival times from mgc_set_arrivals */
    int line;     /* index into sys->lines, -1 if ideal */
    int lineno;
} Conn;

typedef struct {
    double arrival, sent, value;
    int delivered;
} Packet;

typedef struct {
    int conn, src_slot;
    double held, held_sent, last_sent;
    int last_lost, has_last;
    int lowered; /* the delay was lowered in this run: packets may overtake those in flight */
    Packet *q;
    int head, count, cap;
    double *arr; /* arrival per communication point (arrivals lines) */
    long narr;
} Line;

typedef struct {
    int unit, var;
    long n;
    const double *t, *v;
    long cursor;
    int lineno;
} Signal;

typedef struct {
    int unit, re, im, rate_unit, rate_var;
    double omega_b;
} Rotation;

/* an extrapolated scalar input (extrapolate UNIT VAR PERIOD); period 0: not sampled */
typedef struct {
    int unit, var;
    double period;
} Extrapolated;

/* the extrapolation methods (orchestrator.cosim.extrapolation.METHODS) */
enum { X_ROTATION, X_DIFFERENCE, X_DEROTATED };

/* the values of one communication point an extrapolation differences (A_DER) */
typedef struct {
    int set, epoch;
    double t;
    double *u, *rate, *j; /* n inputs, npair rates, n - 2 npair sample indices */
} History;

enum { A_GET, A_SET, A_DER };
enum { S_BUS, S_LINE, S_SIGNAL };

typedef struct {
    int kind, unit, n;
    fmi2ValueReference *vr;
    int fast;     /* FMI 2.0 Reals only: one fmi2GetReal / fmi2SetReal of vr (else calls) */
    Calls calls;  /* the typed calls (A_DER of an FMI 3.0 unit: the set of re, im) */
    int slot0;    /* A_GET: first bus slot */
    int nsend;    /* A_GET: lines fed by these outputs */
    int *send;
    int *src_kind; /* A_SET */
    int *src;
    double *buf;
    /* A_DER: one unit's extrapolated inputs, its npair phasor pairs (re, im) first, then
     * its n - 2 npair scalars; the line u + du (t - t_k) from t_k (core_extrapolation) */
    int npair;
    fmi2Integer *order;       /* 1 for each input */
    int *xsrc, *xrate;        /* bus slots: of each input, of each pair's rate */
    double *xomega, *xperiod; /* omega_b of each pair, sampling period of each scalar */
    double t_k, *u, *du;
    History last, prev; /* the latest point and the one before it */
    char *label;
} Action;

/* a variable of the system FMU */
enum { X_OUTPUT, X_INPUT, X_PARAMETER, X_SCHEDULE, X_LINK_DELAY, X_DELAY, X_TIME };
typedef struct {
    fmi2ValueReference vr;
    char *name;
    int kind, type, unit, var, conn, slot;
    double real; /* present value */
    int integer;
    double start_real; /* the value after instantiation (fmi2Reset) */
    int start_integer;
    double sent_real; /* the value the unit has (forward on change) */
    int sent_integer;
    int lineno;
} Exposed;

struct mgc_system {
    char *text; /* tokens point into it */
    unsigned char *blob; /* signal tables (a copy, aligned) */
    size_t blob_len;
    char *base_dir;
    char *name, *guid;
    double h, t0, t1; /* t1 = stop time, or +inf */
    int has_stop;
    /* the system FMU: the description's start and stop time (restored by fmi2Reset), and
     * whether the stop time t1 is the importer's (fmi2SetupExperiment) */
    double desc_t0, desc_t1;
    int desc_has_stop, stop_by_importer;
    int jacobi, decimation;
    int record_point; /* RP_MIXED, ... (Jacobi only) */
    double link_delay; /* dT_d of the deliveries */
    int schedule;      /* apply the events and deliveries */
    int profile;
    int fmu_mode; /* the system FMU: nothing is stored */

    Unit *units;
    int nunits, capunits;
    SetOp *starts;
    int nstarts, capstarts;
    Conn *conns;
    int nconns, capconns;
    Signal *signals;
    int nsignals, capsignals;
    Rotation *rots;
    int nrots, caprots;
    Extrapolated *xins;
    int nxins, capxins;
    int xmethod;           /* X_ROTATION, ... */
    int epoch, read_epoch; /* event points applied; their number the values read show */
    int *rec_unit, *rec_var;
    int nrec, caprec, caprec2;
    SetOp *ev;
    int nev, capev;
    Delivery *dl;
    int ndl, capdl;
    SetOp *dev;
    int ndev, capdev;
    Exposed *x;
    int nx, capx;

    /* plan */
    int nslots, nlate; /* the bus: nslots read slots, then nlate recorded link sources read
                        * again after the inputs are set (record_point after-inputs) */
    int *slot_unit, *slot_var;
    double *bus;
    int *rec_slot;
    Line *lines;
    int nlines;
    Action *plan;
    int nplan, split;
    char *plan_text;

    /* run state: 0 created, 1 units loaded, 2 instantiated, 3 init mode, 4 stepping, 5 done,
     * RUN_FAILED (the engine API) or the system FMU's own states (mgcore_fmi2.c) */
    int state;
    double t;  /* present communication point */
    long gi;   /* its index */
    long steps;
    int fe, fd; /* next fixed event, next delivery (in order) */
    int *dl_order;
    /* grid generator */
    long g_k;       /* next regular index */
    double g_prev;  /* last candidate */
    int g_first;
    int g_t1_done;
    int g_ev, g_dl; /* candidate cursors */
    /* a step that starts at a point where events were applied is taken in event_substeps
     * equal parts (docs/convergence.md): its inner points are communication points that
     * record nothing and send no packets */
    int event_substeps;
    int split_due;       /* events were applied at the present point */
    int sub_on, sub_j;   /* inside a split step; the inner point it has reached */
    double sub_a, sub_b; /* the split step's ends (grid points) */
    int inner;           /* the point being evaluated is an inner point */
    /* forwarded values (system FMU inputs and parameters) */
    SetOp *fw;
    int nfw, capfw;
    /* recorded rows (since the last mgc_clear_rows); at most rowcap of them if rowcap > 0 */
    double *times, *rows;
    long nrows, caprows, rowcap;
    /* the failure */
    int err_set;
    char err_unit[256], err_call[512], err_msg[MGC_MSG];
    double err_time;
    int err_status;
    char message[2 * MGC_MSG];
    /* the system FMU's importer: its logger takes a plain message (the API layer adapts it,
     * mgcore_sysfmu.c), what the API layer keeps of it, and the FMU's own state */
    void (*importer_log)(const mgc_system *s, int status, const char *category,
                         const char *message);
    void *importer;
    char *instance_name;
    int logging;
    int api; /* the system FMU's FMI version: 3 puts the instance into F_ERROR at any error */
};

/* ------------------------------------------------------------------ the parser's lines */

/* a line of the description: its number and its tokens (tok[0] is the keyword) */
typedef struct {
    int lineno, ntok;
    char **tok;
} TLine;

/* the parser's state while it reads the lines after the header */
typedef struct {
    mgc_system *s;
    const TLine *l;
    const unsigned char *blob;
    size_t blob_len;
    int in_delivery; /* devent lines still expected */
} P;

#define MAX_COUNT 100000000L /* a bound on a signal's knots (ten times it: on the grid's points) */

/* The grid's range: its times are whole nanoseconds, counted exactly in a double up to 2^53 ns
 * (about 104 days), and its step indices exact up to 2^53 too.  A run outside it is refused
 * before the first step (core_grid_range), so the integer arithmetic of the grid never
 * overflows; orchestrator.cosim.system.time_grid refuses the same runs with the same words. */
#define GRID_NS_MAX 9007199254740992.0 /* 2^53 */
#define GRID_T_MAX 9007199.254740992   /* 2^53 ns in seconds */

/* ------------------------------------------------ small helpers (mgcore_util.c) */

static inline double core_abs(double x) { return x < 0 ? -x : x; }
static inline int core_finite(double x) {
    return x == x && core_abs(x) <= 1.7976931348623157e308;
}
static inline double core_max(double a, double b) { return a > b ? a : b; }

/* floor, ceil and round without libm (the source-code FMU is built without -lm) */
double core_floor(double x);
double core_ceil(double x);
double core_round(double x); /* nearest integer, ties to even */
double core_quantize(double t, double q); /* t rounded up to a multiple of q > 0 */
double core_now(void); /* monotonic seconds */
char *core_strdup(const char *s);
/* grow *p (element size sz) so that it holds n + 1 elements */
int core_grow(void **p, int n, int *cap, size_t sz);
#define GROW(arr, n, cap) core_grow((void **)&(arr), (n), &(cap), sizeof *(arr))
/* the reason of MGC_INVALID into s->message; returns -1 */
int core_invalid(mgc_system *s, const char *fmt, ...);
extern const char *const CORE_TYPE_NAMES[4]; /* indexed by T_REAL .. T_STRING */
/* "fmi2Error", or "fmi3Error" when the call is an fmi3 one */
const char *core_status_name(const char *call, int status);
/* a double as Python's repr writes it (shortest round trip), for messages the Python engine
 * writes too */
void core_repr(double x, char *out, size_t n);

/* ------------------------------------- reading a description (mgcore_parse.c, _keywords.c) */

mgc_system *core_parse(const char *text, size_t len, const void *blob, size_t blob_len,
                       const char *base_dir, int fmu_mode, char *err, size_t errlen);
void core_free_system(mgc_system *s);
int core_parse_line(P *p); /* one line after the header, by the keyword table */
int core_find_var(const Unit *u, const char *name); /* -1 if the unit has none */

/* ------------------------------------------------------------- the plan (mgcore_plan.c) */

int core_build_plan(mgc_system *s); /* also when a delay changes between zero and non-zero */
void core_free_plan(mgc_system *s);
/* "fmi2GetReal(a, b, c)": the label of a call on some of a unit's variables (malloc'd) */
char *core_names_label(const char *call, const Unit *u, const int *vars, int n);

/* ------------------------------------------------------ the unit FMUs (mgcore_units.c) */

#define RUN_FAILED 8 /* mgc_start or mgc_advance failed: the run cannot go on */

int core_load_units(mgc_system *s);
int core_instantiate(mgc_system *s);
/* terminate (where the unit's state allows it) and free every instance but a fatal one's */
void core_free_instances(mgc_system *s);
int core_unit_allows(const Unit *u, UnitCall call);
void core_unit_after(mgc_system *s, int u, UnitCall call, fmi2Status st);
fmi2Status core_terminate_unit(mgc_system *s, int u); /* if its state allows it, else OK */
/* "internal: unit a: fmi2DoStep is not allowed in its FMI state Error"; returns -1 */
int core_out_of_order(mgc_system *s, int u, const char *call);
/* keep the first failure (unit u, the call, the time, the status, its log) and move the unit
 * to its error (or fatal) state; returns -1 */
int core_fmu_failed(mgc_system *s, int u, fmi2Status st, const char *call);
/* the same at time t, with the message given (NULL: the unit's last log message) */
int core_fmu_failed_at(mgc_system *s, int u, int st, const char *call, double t,
                       const char *message);
int core_apply_setop(mgc_system *s, SetOp *op);  /* one set call per kind */
int core_setop_label(mgc_system *s, SetOp *op);  /* op->label: "fmi2SetReal(x)" */
void core_free_setop(SetOp *op);
/* the Intermediate Update callback of an FMI 3.0 unit with rotating inputs */
void core_intermediate_update(fmi3InstanceEnvironment env, fmi3Float64 t,
                              fmi3Boolean set_requested, fmi3Boolean get_allowed,
                              fmi3Boolean step_finished, fmi3Boolean can_return_early,
                              fmi3Boolean *early_return_requested, fmi3Float64 *early_return_time);

/* ----------------------------------------- typed get and set calls (mgcore_values.c) */

/* the get (set = 0) or set calls of the elements vars[0..n) of unit u */
int core_calls_build(mgc_system *s, int u, const int *vars, int n, int set, Calls *out);
void core_calls_free(Calls *c);
/* read the elements into out[0..n) (as doubles); profile kind k; t for a failure */
int core_calls_get(mgc_system *s, int u, Calls *c, double *out, int k, double t);
/* set the elements to values[0..n) (Integer: rounded, ties to even; Boolean: != 0) */
int core_calls_set(mgc_system *s, int u, Calls *c, const double *values, int k, double t);
/* "fmi3SetFloat64": the name of a unit's getter (set = 0) or setter of a type */
const char *core_call_name(const Unit *u, int set, int type);

/* ------------------------------------------- input extrapolation (mgcore_extrap.c) */

/* (u_k, du_k) of the extrapolated inputs of action a (A_DER) at the present point t_k, from
 * the values just read and those of the point before it (kept in the action): what an FMI
 * 2.0 unit gets through fmi2SetRealInputDerivatives */
void core_extrapolation(const mgc_system *s, Action *a);
/* the inputs at t inside the step from t_k: v[i] = u_k + du_k (t - t_k), i < a->n (FMI 3.0
 * Intermediate Update) */
void core_extrapolate(const Action *a, double t, double *v);
/* forget the history of every A_DER action (a new run) */
void core_extrapolation_reset(mgc_system *s);

/* a call the unit's FMI state does not allow returns from the calling function */
#define ALLOWED(s, u, call, name)                                                              \
    do {                                                                                       \
        if (!core_unit_allows(&(s)->units[u], (call))) return core_out_of_order((s), (u), (name)); \
    } while (0)

/* a unit call's status: a failure returns from the calling function */
#define CHECK(s, u, st, call)                                                                  \
    do {                                                                                       \
        fmi2Status st_ = (fmi2Status)(st);                                                     \
        if (st_ > fmi2Warning) return core_fmu_failed((s), (u), st_, (call));                  \
    } while (0)

/* time a call when profiling (a negative kind: not timed) */
#define TIMED(s, un, kind, st, expr)                                                           \
    do {                                                                                       \
        if ((s)->profile && (kind) >= 0) {                                                     \
            double t_ = core_now();                                                            \
            st = (expr);                                                                       \
            (un)->prof_s[kind] += core_now() - t_;                                             \
            (un)->prof_n[kind]++;                                                              \
        } else {                                                                               \
            st = (expr);                                                                       \
        }                                                                                      \
    } while (0)

/* ------------------------------------------------------- delay lines (mgcore_delay.c) */

int core_line_send(mgc_system *s, Line *l, double t, double value);
double core_line_receive(mgc_system *s, Line *l, double t);
void core_line_reset(Line *l, double held);

/* -------------------------------------------- the time grid and events (mgcore_grid.c) */

void core_sort_events(mgc_system *s);
void core_sort_deliveries(mgc_system *s); /* with the present link delay */
double core_regular(const mgc_system *s, long k);
/* time t of the run (called what in the message) inside the grid's range, and at most 2^53
 * steps from t0; else -1 with the reason in s->message */
int core_grid_range(mgc_system *s, const char *what, double t);
void core_grid_reset(mgc_system *s);
double core_next_point(mgc_system *s, int peek); /* NaN after the last */
int core_apply_due(mgc_system *s, double t);

/* --------------------------------------------------------- recording (mgcore_record.c) */

int core_record(mgc_system *s); /* the present point's row, if it is recorded */
int core_rows_full(const mgc_system *s); /* the row buffer holds rowcap rows: flush first */
int core_set_row_capacity(mgc_system *s, long cap); /* bound the buffer (0: unbounded) */

/* ----------------------------------------------------------- the run (mgcore_step.c) */

void core_reset_run(mgc_system *s);
int core_enter_init(mgc_system *s);
int core_exit_init(mgc_system *s);
int core_step(mgc_system *s); /* one communication step; MGC_FINISHED at the stop time */
int core_evaluate_now(mgc_system *s); /* evaluate the present point again, with its events */
int core_forward(mgc_system *s, int unit, int var, int type, double real, int integer);
int core_apply_now(mgc_system *s, int unit, int var, int type, double real, int integer);

/* ---------------------------------- the system FMU's API layers share (mgcore_sysfmu.c) */

/* a system FMU instance's states (s->state: the core's run state numbers where they agree) */
enum { F_INSTANTIATED = 2, F_INIT = 3, F_STEPPING = 4, F_TERMINATED = 6, F_ERROR = 7, F_FATAL = 9 };

typedef void (*core_log_fn)(const mgc_system *s, int status, const char *category,
                            const char *message);
/* a message to the importer (not when logging is off, for OK and Warning) */
void core_fmu_log(const mgc_system *s, int status, const char *category, const char *fmt, ...);
/* a refused call: its reason logged; returns Error (FMI 3.0: the instance is in error) */
int core_fmu_refuse(mgc_system *s, const char *fmt, ...);
/* a core call that failed (a unit's or the description's), logged: Error, or Fatal after a
 * unit's Fatal (then only FreeInstance) */
int core_fmu_fail(mgc_system *s, const char *fname);
int core_fmu_dead(mgc_system *s, const char *fname); /* a call on a dead instance: Fatal */
/* Read resources/system.txt (and signals.bin) under dir, check the token, load and
 * instantiate the units.  NULL with the reason in msg when it cannot. */
mgc_system *core_fmu_instantiate(int api, const char *fname, const char *dir, const char *token,
                                 const char *name, int logging, core_log_fn log, void *importer,
                                 char *msg, size_t n);
void core_fmu_free(mgc_system *s);
int core_fmu_setup(mgc_system *s, const char *fname, double start, int stop_defined,
                   double stop);
int core_fmu_enter_init(mgc_system *s, const char *fname);
int core_fmu_exit_init(mgc_system *s, const char *fname);
int core_fmu_terminate(mgc_system *s, const char *fname);
int core_fmu_reset(mgc_system *s, const char *fname);
/* the values of the FMU's variables of one type (Booleans into boolean, if given, as
 * fmi3Boolean, else into integer) */
int core_fmu_get(mgc_system *s, const char *fname, int type, const fmi2ValueReference vr[],
                 size_t n, double *real, int *integer, fmi3Boolean *boolean);
int core_fmu_set(mgc_system *s, const char *fname, int type, const fmi2ValueReference vr[],
                 size_t n, const double *real, const int *integer, const fmi3Boolean *boolean);
int core_fmu_do_step(mgc_system *s, const char *fname, double t, double H);

#endif
