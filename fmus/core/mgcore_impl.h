/* Internal structures of the mgcosim core, shared by mgcore.c (parsing, planning, stepping)
 * and mgcore_fmi2.c (the system FMU's FMI 2.0 API). */
#ifndef MGCORE_IMPL_H
#define MGCORE_IMPL_H

#include <stddef.h>
#include <stdint.h>

#include "fmi2Functions.h"
#include "mgcore.h"

#define MGC_MSG 1024

enum { T_REAL, T_INTEGER, T_BOOLEAN, T_STRING };
enum { C_PARAMETER, C_CALCULATED, C_INPUT, C_OUTPUT, C_LOCAL, C_INDEPENDENT };
enum { V_CONSTANT, V_FIXED, V_TUNABLE, V_DISCRETE, V_CONTINUOUS };
enum { K_GET, K_SET, K_DER, K_STEP, K_EVENT, K_SETUP, K_NKINDS };

typedef struct {
    char *name;
    fmi2ValueReference vr;
    int type, causality, variability;
    int ndeps; /* -1: depends on every input */
    int *deps; /* variable indices */
    char **dep_names;
} Var;

typedef struct {
    char *name, *dir, *model_id, *guid;
    Var *vars;
    int nvars, cap;
    int *hash; /* open addressing over vars, size hash_size (power of 2) */
    int hash_size;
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
    fmi2Component c;
    fmi2CallbackFunctions cb;
    struct mgc_system *sys;
    int failed; /* a call returned Error or Fatal */
    int fatal;
    int terminated;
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
} Signal;

typedef struct {
    int unit, re, im, rate_unit, rate_var;
    double omega_b;
} Rotation;

enum { A_GET, A_SET, A_DER };
enum { S_BUS, S_LINE, S_SIGNAL };

typedef struct {
    int kind, unit, n;
    fmi2ValueReference *vr;
    int slot0;    /* A_GET: first bus slot */
    int nsend;    /* A_GET: lines fed by these outputs */
    int *send;
    int *src_kind; /* A_SET */
    int *src;
    double *buf;
    int rate, re, im; /* A_DER: bus slots */
    double omega_b;
    char *label;
} Action;

/* a variable of the system FMU */
enum { X_OUTPUT, X_INPUT, X_PARAMETER, X_SCHEDULE, X_LINK_DELAY, X_DELAY };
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
} Exposed;

struct mgc_system {
    char *text; /* tokens point into it */
    unsigned char *blob; /* signal tables (a copy, aligned) */
    size_t blob_len;
    char *base_dir;
    char *name, *guid;
    double h, t0, t1; /* t1 = stop time, or +inf */
    int has_stop;
    int jacobi, decimation;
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
    int nslots;
    int *slot_unit, *slot_var;
    double *bus;
    int *rec_slot;
    Line *lines;
    int nlines;
    Action *plan;
    int nplan, split;
    char *plan_text;

    /* run state */
    int state; /* 0 created, 1 units loaded, 2 instantiated, 3 init mode, 4 stepping, 5 done */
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
    /* forwarded values (system FMU inputs and parameters) */
    SetOp *fw;
    int nfw, capfw;
    /* recorded rows */
    double *times, *rows;
    long nrows, caprows;
    /* the failure */
    int err_set;
    char err_unit[256], err_call[512], err_msg[MGC_MSG];
    double err_time;
    int err_status;
    char message[2 * MGC_MSG];
    /* the system FMU's importer */
    const fmi2CallbackFunctions *importer;
    char *instance_name;
    int logging;
};

/* mgcore.c, used by mgcore_fmi2.c */
mgc_system *core_parse(const char *text, size_t len, const void *blob, size_t blob_len,
                       const char *base_dir, int fmu_mode, char *err, size_t errlen);
int core_load_units(mgc_system *s);
int core_instantiate(mgc_system *s);
int core_enter_init(mgc_system *s);
int core_exit_init(mgc_system *s);
int core_step(mgc_system *s); /* one communication step; MGC_FINISHED at the stop time */
int core_evaluate_now(mgc_system *s); /* evaluate the present point again, with its events */
double core_regular(const mgc_system *s, long k);
int core_replan(mgc_system *s);
void core_sort_deliveries(mgc_system *s);
double core_next_point(mgc_system *s, int peek);
void core_free_instances(mgc_system *s);
void core_reset_run(mgc_system *s);
int core_forward(mgc_system *s, int unit, int var, int type, double real, int integer);
int core_apply_now(mgc_system *s, int unit, int var, int type, double real, int integer);
double core_round(double x); /* nearest integer, ties to even */

#endif
