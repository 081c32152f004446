/* Typed get and set calls on a unit's elements: one call per kind, FMI 3.0 arrays whole. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mgcore_impl.h"

static const char *const CALL_NAMES[2][2][3] = {
    {{"fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean"},
     {"fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean"}},
    {{"fmi3GetFloat64", "fmi3GetInt32", "fmi3GetBoolean"},
     {"fmi3SetFloat64", "fmi3SetInt32", "fmi3SetBoolean"}}};

const char *core_call_name(const Unit *u, int set, int type) {
    if (type < T_REAL || type > T_BOOLEAN) return set ? "set" : "get";
    return CALL_NAMES[u->version == 3][set != 0][type];
}

/* the size of one value in the C type of a call (FMI 2.0 Integer and Boolean are ints) */
static size_t value_size(int version, int type) {
    if (type == T_REAL) return sizeof(double);
    if (version == 2) return sizeof(fmi2Integer);
    return type == T_INTEGER ? sizeof(fmi3Int32) : sizeof(fmi3Boolean);
}

void core_calls_free(Calls *cs) {
    int k;
    for (k = 0; k < cs->ncalls; k++) {
        Call *c = &cs->calls[k];
        free(c->vr);
        free(c->buf);
        free(c->elem);
        free(c->pos);
        free(c->arr);
        free(c->arr_at);
        free(c->label);
    }
    free(cs->calls);
    cs->calls = NULL;
    cs->ncalls = 0;
}

/* the call of the elements of one kind: the distinct value references in order of first
 * appearance, each with room for its whole array (FMI 3.0) or one value */
static int build_call(mgc_system *s, const Unit *un, const int *vars, int n, int set, int type,
                      Call *c) {
    size_t *start;
    int i, j;
    char buf[600];
    const char *first = un->vars[vars[0]].name;
    c->type = type;
    c->vr = malloc((size_t)n * sizeof *c->vr);
    c->elem = malloc((size_t)n * sizeof *c->elem);
    c->pos = malloc((size_t)n * sizeof *c->pos);
    c->arr = malloc((size_t)n * sizeof *c->arr);
    c->arr_at = malloc((size_t)n * sizeof *c->arr_at);
    start = malloc((size_t)n * sizeof *start);
    if (!c->vr || !c->elem || !c->pos || !c->arr || !c->arr_at || !start) {
        free(start);
        return core_invalid(s, "out of memory");
    }
    for (i = 0; i < n; i++) {
        const Var *v = &un->vars[vars[i]];
        int in_array = un->version == 3 && v->array >= 0;
        if (v->type != type) continue;
        for (j = 0; j < c->nvr && c->vr[j] != v->vr; j++) {
        }
        if (j == c->nvr) { /* a new value reference: its values follow the others' */
            c->vr[j] = v->vr;
            start[j] = c->nvalues;
            c->nvalues += in_array ? (size_t)un->arrays[v->array].n : 1;
            if (in_array) {
                c->arr[c->narr] = v->array;
                c->arr_at[c->narr++] = start[j];
            }
            c->nvr++;
        }
        c->elem[c->n] = i;
        c->pos[c->n++] = start[j] + (in_array ? (size_t)v->index : 0);
    }
    free(start);
    c->buf = calloc(c->nvalues ? c->nvalues : 1, value_size(un->version, type));
    /* the label names the first of all the elements and their number, as the Python
     * engine's Reader and Writer do */
    if (n == 1) snprintf(buf, sizeof buf, "%s(%s)", core_call_name(un, set, type), first);
    else
        snprintf(buf, sizeof buf, "%s(%.400s, ... (%d values))", core_call_name(un, set, type),
                 first, n);
    c->label = core_strdup(buf);
    if (!c->buf || !c->label) return core_invalid(s, "out of memory");
    return 0;
}

int core_calls_build(mgc_system *s, int u, const int *vars, int n, int set, Calls *out) {
    const Unit *un = &s->units[u];
    int kinds[3], nk = 0, i, k;
    memset(out, 0, sizeof *out);
    for (i = 0; i < n; i++) {
        int t = un->vars[vars[i]].type;
        if (t < T_REAL || t > T_BOOLEAN)
            return core_invalid(s, "unit %s: %s is not a Real, Integer or Boolean", un->name,
                                un->vars[vars[i]].name);
        for (k = 0; k < nk && kinds[k] != t; k++) {
        }
        if (k == nk) kinds[nk++] = t;
    }
    out->calls = calloc((size_t)(nk ? nk : 1), sizeof(Call));
    if (!out->calls) return core_invalid(s, "out of memory");
    out->ncalls = nk;
    for (k = 0; k < nk; k++)
        if (build_call(s, un, vars, n, set, kinds[k], &out->calls[k])) return -1;
    return 0;
}

static int get_one(Unit *un, Call *c) {
    if (un->version == 3) {
        const fmi3ValueReference *vr = c->vr;
        switch (c->type) {
        case T_REAL: return un->f3.get_float64(un->c, vr, (size_t)c->nvr, c->buf, c->nvalues);
        case T_INTEGER: return un->f3.get_int32(un->c, vr, (size_t)c->nvr, c->buf, c->nvalues);
        default: return un->f3.get_boolean(un->c, vr, (size_t)c->nvr, c->buf, c->nvalues);
        }
    }
    switch (c->type) {
    case T_REAL: return un->get_real(un->c, c->vr, (size_t)c->nvr, c->buf);
    case T_INTEGER: return un->get_integer(un->c, c->vr, (size_t)c->nvr, c->buf);
    default: return un->get_boolean(un->c, c->vr, (size_t)c->nvr, c->buf);
    }
}

static int set_one(Unit *un, Call *c) {
    if (un->version == 3) {
        const fmi3ValueReference *vr = c->vr;
        switch (c->type) {
        case T_REAL: return un->f3.set_float64(un->c, vr, (size_t)c->nvr, c->buf, c->nvalues);
        case T_INTEGER: return un->f3.set_int32(un->c, vr, (size_t)c->nvr, c->buf, c->nvalues);
        default: return un->f3.set_boolean(un->c, vr, (size_t)c->nvr, c->buf, c->nvalues);
        }
    }
    switch (c->type) {
    case T_REAL: return un->set_real(un->c, c->vr, (size_t)c->nvr, c->buf);
    case T_INTEGER: return un->set_integer(un->c, c->vr, (size_t)c->nvr, c->buf);
    default: return un->set_boolean(un->c, c->vr, (size_t)c->nvr, c->buf);
    }
}

/* a value of the call's type as a double */
static double to_double(const Unit *un, const Call *c, size_t k) {
    if (c->type == T_REAL) return ((const double *)c->buf)[k];
    if (un->version == 2) return (double)((const fmi2Integer *)c->buf)[k];
    if (c->type == T_INTEGER) return (double)((const fmi3Int32 *)c->buf)[k];
    return ((const fmi3Boolean *)c->buf)[k] ? 1.0 : 0.0;
}

/* an Integer from a double: rounded, ties to even; NaN and values outside the 32-bit range
 * become INT32_MIN (what numpy's cast of the Python engine gives on this platform) */
static int to_int(double v) {
    double r = core_round(v);
    if (!(r >= -2147483648.0 && r <= 2147483647.0)) return (int)(-2147483647 - 1);
    return (int)r;
}

static void from_double(const Unit *un, Call *c, size_t k, double v) {
    if (c->type == T_REAL) ((double *)c->buf)[k] = v;
    else if (un->version == 2)
        ((fmi2Integer *)c->buf)[k] = c->type == T_INTEGER ? to_int(v) : (v != 0.0);
    else if (c->type == T_INTEGER) ((fmi3Int32 *)c->buf)[k] = (fmi3Int32)to_int(v);
    else ((fmi3Boolean *)c->buf)[k] = v != 0.0;
}

int core_calls_get(mgc_system *s, int u, Calls *cs, double *out, int kind, double t) {
    Unit *un = &s->units[u];
    int k, i;
    if (!core_unit_allows(un, UC_GET))
        return core_out_of_order(s, u, cs->ncalls ? cs->calls[0].label : "get");
    for (k = 0; k < cs->ncalls; k++) {
        Call *c = &cs->calls[k];
        int st;
        TIMED(s, un, kind, st, get_one(un, c));
        if (st > fmi2Warning) return core_fmu_failed_at(s, u, st, c->label, t, NULL);
        for (i = 0; i < c->n; i++) out[c->elem[i]] = to_double(un, c, c->pos[i]);
    }
    return 0;
}

int core_calls_set(mgc_system *s, int u, Calls *cs, const double *values, int kind, double t) {
    Unit *un = &s->units[u];
    int k, i;
    if (!core_unit_allows(un, UC_SET))
        return core_out_of_order(s, u, cs->ncalls ? cs->calls[0].label : "set");
    for (k = 0; k < cs->ncalls; k++) {
        Call *c = &cs->calls[k];
        size_t size = value_size(un->version, c->type);
        int st;
        /* the arrays' other elements keep the values last set */
        for (i = 0; i < c->narr; i++) {
            const Array *a = &un->arrays[c->arr[i]];
            memcpy((char *)c->buf + c->arr_at[i] * size, a->shadow, (size_t)a->n * size);
        }
        for (i = 0; i < c->n; i++) from_double(un, c, c->pos[i], values[c->elem[i]]);
        for (i = 0; i < c->narr; i++) {
            Array *a = &un->arrays[c->arr[i]];
            memcpy(a->shadow, (char *)c->buf + c->arr_at[i] * size, (size_t)a->n * size);
        }
        TIMED(s, un, kind, st, set_one(un, c));
        if (st > fmi2Warning) return core_fmu_failed_at(s, u, st, c->label, t, NULL);
    }
    return 0;
}
