/* The shared FMI 2.0 runtime: what every model implements and what it may call.
 *
 * runtime.c implements every fmi2* function (state machine with an allowed-state check per
 * call, status escalation, logging through the callback, Co-Simulation doStep with fixed
 * internal RK4 sub-steps and exact time events, Model Exchange, FMU state get/set/serialize)
 * on top of the short contract below.  A model folder holds model.toml (its variables),
 * model.h (its private data, ModelData) and model.c (its equations).
 */
#ifndef RUNTIME_H
#define RUNTIME_H

#include <stddef.h>

#include "fmi2Functions.h"
#include "model_vars.h"
#include "model.h"

/* Everything that makes up the FMU state: copied by fmi2GetFMUstate and serialized. */
typedef struct {
    double time;
    double r[N_REALS];
    int i[N_INTEGERS];
    int b[N_BOOLEANS];
    double next_event_time; /* valid when next_event_defined */
    int next_event_defined;
    int initialized; /* states hold an initialized value */
    int states_changed; /* the model changed continuous states at an event (ME must re-read) */
    int machine_state; /* InstanceState when the state was stored (fmi2GetFMUstate) */
    /* Co-Simulation input extrapolation (fmi2SetRealInputDerivatives, first order):
     * within a step an input with a derivative is u(t) = u_set + du (t - t_set) */
    double u_set[N_REALS];
    double du[N_REALS];
    double t_set[N_REALS];
    int n_du; /* number of inputs with a non-zero derivative */
    ModelData d;     /* the model's own flat (pointer-free) data */
} ModelState;

typedef enum {
    ST_INSTANTIATED = 1 << 0,
    ST_INITIALIZATION = 1 << 1,
    ST_EVENT = 1 << 2,
    ST_CONTINUOUS = 1 << 3,
    ST_STEP_COMPLETE = 1 << 4,
    ST_TERMINATED = 1 << 5,
    ST_ERROR = 1 << 6
} InstanceState;

typedef struct ModelInstance {
    ModelState s;
    InstanceState state;
    fmi2Type type;
    char *instance_name;
    char *resource_location;
    fmi2CallbackFunctions cb;
    unsigned log_mask; /* enabled log categories (LOG_EVENTS | LOG_WARNING | LOG_ERROR | LOG_ALL) */
    double start_time;
    double stop_time;
    int stop_time_defined;
    int dirty; /* outputs/derivatives must be recomputed before they are read */
    void *res; /* the model's constant data (e.g. parsed resource files); not part of the state */
} ModelInstance;

/* the log categories of modelDescription.xml, one bit each */
enum { LOG_EVENTS = 1u << 0, LOG_WARNING = 1u << 1, LOG_ERROR = 1u << 2, LOG_ALL = 1u << 3 };

/* storage accessors for model code: R(x) is the Real named x, RA(x, k) element k (0-based) */
#define R(name) (comp->s.r[IR_##name])
#define RA(name, k) (comp->s.r[IR_##name + (k)])
#define B(name) (comp->s.b[IB_##name])
#define BA(name, k) (comp->s.b[IB_##name + (k)])
#define I(name) (comp->s.i[II_##name])
#define IA(name, k) (comp->s.i[II_##name + (k)])
#define DATA (comp->s.d)

/* ---- the contract every model implements (model.c) ---- */

/* After instantiation (start values set): load resources into comp->res. */
fmi2Status model_instantiate(ModelInstance *comp);
/* Release what model_instantiate allocated. */
void model_free(ModelInstance *comp);
/* Check the parameters beyond their table limits (finite, min/max, positive are done by the
 * runtime when a value is set).  Called before initialization and after a tunable change. */
fmi2Status model_validate(ModelInstance *comp);
/* Compute the initial (equilibrium) states from parameters and inputs. */
fmi2Status model_initialize(ModelInstance *comp);
/* Compute der(x) from the states and inputs (runtime calls it at each RK4 stage). */
fmi2Status model_derivatives(ModelInstance *comp);
/* Compute outputs and locals from the states and inputs. */
fmi2Status model_outputs(ModelInstance *comp);
/* Discrete update at a time event (comp->s.time == next_event_time); may set the next one. */
fmi2Status model_event(ModelInstance *comp);
/* Check the model's own data (s->d) of a state that came from outside the FMU
 * (fmi2DeSerializeFMUstate) before it is used: every size, index and flag it holds must be in
 * range, every number finite.  The runtime has checked the rest of *s.  Returns 1 if s->d is
 * a state the model can run from; else logs what is wrong (log_error) and returns 0. */
int model_check_state(ModelInstance *comp, const ModelState *s);

/* ---- services for models ---- */
void log_error(ModelInstance *comp, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
void log_event(ModelInstance *comp, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
void log_warning(ModelInstance *comp, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
/* Name of the variable with value reference vr (for messages). */
const char *var_name(int vr);
/* Require a finite value > 0 (time constants): logs "<model>: <what> = <v> must be ..." */
int require_positive(ModelInstance *comp, const char *what, double v);
/* Turn fmuResourceLocation + file name into a local path; returns 0 on success. */
int resource_path(ModelInstance *comp, const char *file, char *buf, size_t size);
/* Allocation through the importer's callbacks */
void *model_calloc(ModelInstance *comp, size_t n, size_t size);
void model_freemem(ModelInstance *comp, void *p);

#endif /* RUNTIME_H */
