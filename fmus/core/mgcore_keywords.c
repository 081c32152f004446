/* The description's line kinds: the field readers and the keyword table of handlers. */
#include <errno.h>
#include <limits.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mgcore_impl.h"

#define MAX_UNITS 4096

static const char *const CAUSALITY_NAMES[] = {"parameter", "calculatedParameter", "input",
                                        "output",    "local",               "independent"};
static const char *const VARIABILITY_NAMES[] = {"constant", "fixed", "tunable", "discrete",
                                          "continuous"};

static int lookup(const char *tok, const char *const *names, int n) {
    int i;
    for (i = 0; i < n; i++)
        if (strcmp(tok, names[i]) == 0) return i;
    return -1;
}

static int perr(P *p, const char *fmt, ...) {
    char msg[MGC_MSG];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    return core_invalid(p->s, "line %d (%s): %s", p->l->lineno, p->l->tok[0], msg);
}

static int want(P *p, int n) {
    if (p->l->ntok != n) return perr(p, "expected %d fields, got %d", n - 1, p->l->ntok - 1);
    return 0;
}

static int num(P *p, int k, const char *what, double *out) {
    char *end;
    const char *tok = p->l->tok[k];
    errno = 0;
    *out = strtod(tok, &end);
    if (end == tok || *end) return perr(p, "%s = '%s' is not a number", what, tok);
    return 0;
}

static int fnum(P *p, int k, const char *what, double *out) {
    if (num(p, k, what, out)) return -1;
    if (!core_finite(*out)) return perr(p, "%s = %s must be finite", what, p->l->tok[k]);
    return 0;
}

static int inum(P *p, int k, const char *what, long lo, long hi, long *out) {
    char *end;
    long long v;
    const char *tok = p->l->tok[k];
    errno = 0;
    v = strtoll(tok, &end, 10);
    if (end == tok || *end || errno) return perr(p, "%s = '%s' is not an integer", what, tok);
    if (v < lo || v > hi) return perr(p, "%s = %s must be in [%ld, %ld]", what, tok, lo, hi);
    *out = (long)v;
    return 0;
}

static unsigned hash_str(const char *s) {
    unsigned h = 2166136261u;
    while (*s) h = (h ^ (unsigned char)*s++) * 16777619u;
    return h;
}

static int find_unit(const mgc_system *s, const char *name) {
    int i;
    for (i = 0; i < s->nunits; i++)
        if (strcmp(s->units[i].name, name) == 0) return i;
    return -1;
}

int core_find_var(const Unit *u, const char *name) {
    unsigned h;
    int m, i;
    if (!u->hash_size) return -1;
    m = u->hash_size - 1;
    for (h = hash_str(name) & (unsigned)m;; h = (h + 1) & (unsigned)m) {
        i = u->hash[h];
        if (i < 0) return -1;
        if (strcmp(u->vars[i].name, name) == 0) return i;
    }
}

static int add_hash(Unit *u, int idx) {
    unsigned h, m;
    if (2 * (u->nvars + 1) > u->hash_size) {
        int size = u->hash_size ? 2 * u->hash_size : 64, i;
        int *t = malloc((size_t)size * sizeof(int));
        if (!t) return -1;
        for (i = 0; i < size; i++) t[i] = -1;
        free(u->hash);
        u->hash = t;
        u->hash_size = size;
        for (i = 0; i < idx; i++) {
            m = (unsigned)size - 1;
            for (h = hash_str(u->vars[i].name) & m; t[h] >= 0; h = (h + 1) & m) {
            }
            t[h] = i;
        }
    }
    m = (unsigned)u->hash_size - 1;
    for (h = hash_str(u->vars[idx].name) & m; u->hash[h] >= 0; h = (h + 1) & m) {
    }
    u->hash[h] = idx;
    return 0;
}

/* unit and variable by the tokens k, k+1; names them in the error like the Python master */
static int unit_tok(P *p, int k, const char *where, int *u) {
    *u = find_unit(p->s, p->l->tok[k]);
    if (*u < 0) return perr(p, "%sunknown component '%s'", where, p->l->tok[k]);
    return 0;
}

static int var_tok(P *p, int u, int k, int *v) {
    *v = core_find_var(&p->s->units[u], p->l->tok[k]);
    if (*v < 0)
        return perr(p, "component %s has no variable '%s'", p->s->units[u].name, p->l->tok[k]);
    return 0;
}

static int parse_value(P *p, int k, int type, const char *what, double *real, int *integer) {
    const char *tok = p->l->tok[k];
    long v;
    *real = 0;
    *integer = 0;
    if (type == T_REAL) return num(p, k, what, real);
    if (type == T_BOOLEAN) {
        if (!strcmp(tok, "true") || !strcmp(tok, "1")) *integer = 1;
        else if (!strcmp(tok, "false") || !strcmp(tok, "0")) *integer = 0;
        else return perr(p, "%s = '%s' is not a Boolean (true, false)", what, tok);
        return 0;
    }
    if (type == T_INTEGER) {
        if (inum(p, k, what, INT_MIN, INT_MAX, &v)) return -1;
        *integer = (int)v;
        return 0;
    }
    return perr(p, "%s: String values are not supported", what);
}

/* the values of an event: tokens k.. are "n var value var value ..." */
static int parse_setop(P *p, int k_unit, int k_type, int k_n, SetOp *op, const char *what) {
    long n = 0;
    int i, type;
    memset(op, 0, sizeof *op);
    op->line = p->l->lineno;
    if (unit_tok(p, k_unit, "", &op->unit)) return -1;
    type = lookup(p->l->tok[k_type], CORE_TYPE_NAMES, 3);
    if (type < 0) return perr(p, "type = '%s' must be Real, Integer or Boolean", p->l->tok[k_type]);
    if (inum(p, k_n, "n", 1, 1000000, &n)) return -1;
    if (p->l->ntok != k_n + 1 + 2 * n)
        return perr(p, "n = %ld values need %ld fields after n, the line has %d", n, 2 * n,
                    p->l->ntok - k_n - 1);
    op->type = type;
    op->n = (int)n;
    op->var = calloc((size_t)n, sizeof(int));
    op->real = calloc((size_t)n, sizeof(double));
    op->integer = calloc((size_t)n, sizeof(int));
    if (!op->var || !op->real || !op->integer) return perr(p, "out of memory");
    for (i = 0; i < n; i++) {
        const Unit *u = &p->s->units[op->unit];
        int k = k_n + 1 + 2 * i;
        if (var_tok(p, op->unit, k, &op->var[i])) return -1;
        if (u->vars[op->var[i]].type != type)
            return perr(p, "%s: %s.%s is a %s, the %s sets %s values", what, u->name,
                        u->vars[op->var[i]].name, CORE_TYPE_NAMES[u->vars[op->var[i]].type], what,
                        CORE_TYPE_NAMES[type]);
        if (parse_value(p, k + 1, type, u->vars[op->var[i]].name, &op->real[i], &op->integer[i]))
            return -1;
    }
    return core_setop_label(p->s, op);
}

/* ------------------------------------------------------------ one handler per keyword */

/* name N, guid G */
static int set_text(P *p, char **dst) {
    free(*dst);
    *dst = core_strdup(p->l->tok[1]);
    return *dst ? 0 : perr(p, "out of memory");
}

static int name_line(P *p) { return set_text(p, &p->s->name); }

static int guid_line(P *p) { return set_text(p, &p->s->guid); }

static int step_line(P *p) {
    double x;
    if (fnum(p, 1, "step", &x)) return -1;
    if (!(x > 0)) return perr(p, "step = %s must be > 0", p->l->tok[1]);
    p->s->h = x;
    return 0;
}

static int start_time_line(P *p) { return fnum(p, 1, "start_time", &p->s->t0); }

static int stop_time_line(P *p) {
    if (fnum(p, 1, "stop_time", &p->s->t1)) return -1;
    p->s->has_stop = 1;
    return 0;
}

static int link_delay_line(P *p) {
    double x;
    if (fnum(p, 1, "link_delay", &x)) return -1;
    if (x < 0) return perr(p, "link_delay = %s must be >= 0", p->l->tok[1]);
    p->s->link_delay = x;
    return 0;
}

static int ordering_line(P *p) {
    const char *o = p->l->tok[1];
    if (!strcmp(o, "jacobi")) p->s->jacobi = 1;
    else if (!strcmp(o, "feedthrough")) p->s->jacobi = 0;
    else return perr(p, "ordering = '%s' must be jacobi or feedthrough", o);
    return 0;
}

/* record_point mixed|before-inputs|after-inputs: where the Jacobi ordering records */
static int record_point_line(P *p) {
    static const char *const names[] = {"mixed", "before-inputs", "after-inputs"};
    int k = lookup(p->l->tok[1], names, 3);
    if (k < 0)
        return perr(p, "record_point = '%s' must be mixed, before-inputs or after-inputs",
                    p->l->tok[1]);
    p->s->record_point = k;
    return 0;
}

static int decimation_line(P *p) {
    long n = 0;
    if (inum(p, 1, "decimation", 1, INT_MAX, &n)) return -1;
    p->s->decimation = (int)n;
    return 0;
}

/* event_substeps N: the steps that start at an event point are taken in N equal parts */
static int event_substeps_line(P *p) {
    long n = 0;
    if (inum(p, 1, "event_substeps", 1, 64, &n)) return -1;
    p->s->event_substeps = (int)n;
    return 0;
}

static int schedule_line(P *p) {
    long n = 0;
    if (inum(p, 1, "schedule", 0, 1, &n)) return -1;
    p->s->schedule = (int)n;
    return 0;
}

/* a folder inside the description's own: relative, with no component ".." */
static int inside(const char *dir) {
    const char *c = dir;
    if (dir[0] == '/') return 0;
    for (;;) {
        const char *e = strchr(c, '/');
        size_t n = e ? (size_t)(e - c) : strlen(c);
        if (n == 2 && c[0] == '.' && c[1] == '.') return 0;
        if (!e) return 1;
        c = e + 1;
    }
}

/* unit NAME DIR MODEL_ID GUID [VERSION [FLAG...]] */
static int unit_line(P *p) {
    mgc_system *s = p->s;
    char **tok = p->l->tok;
    Unit *u;
    int k, version = 2;
    if (p->l->ntok > 5) {
        if (!strcmp(tok[5], "3")) version = 3;
        else if (strcmp(tok[5], "2") != 0)
            return perr(p, "unit %s: FMI version = '%s' must be 2 or 3", tok[1], tok[5]);
        if (version == 2 && p->l->ntok > 6)
            return perr(p, "unit %s: '%s': an FMI 2.0 unit takes no flags", tok[1], tok[6]);
    }
    if (find_unit(s, tok[1]) >= 0) return perr(p, "unit '%s' is declared twice", tok[1]);
    /* DIR/binaries/<platform>/MODEL_ID.so is loaded (its constructor runs then): a system FMU
     * loads nothing from outside its resources/; the engine API takes absolute folders (the
     * Python side writes the ones fmpy extracted to) */
    if (strchr(tok[3], '/') || !tok[3][0])
        return perr(p, "unit %s: modelIdentifier = '%s' must not hold '/' (nor be empty)",
                    tok[1], tok[3]);
    if (s->fmu_mode && !inside(tok[2]))
        return perr(p, "unit %s: folder = '%s' must be a path inside resources/ (relative, "
                    "without '..')", tok[1], tok[2]);
    if (s->nunits >= MAX_UNITS) return perr(p, "more than %d units", MAX_UNITS);
    if (GROW(s->units, s->nunits, s->capunits)) return perr(p, "out of memory");
    u = &s->units[s->nunits];
    memset(u, 0, sizeof *u);
    u->name = core_strdup(tok[1]);
    u->dir = core_strdup(tok[2]);
    u->model_id = core_strdup(tok[3]);
    u->guid = core_strdup(tok[4]);
    u->sys = s;
    u->version = version;
    s->nunits++;
    if (!u->name || !u->dir || !u->model_id || !u->guid) return perr(p, "out of memory");
    if (!u->name[0]) return perr(p, "the unit name is empty");
    /* FMI 3.0 capabilities: hasEventMode, providesIntermediateUpdate */
    for (k = 6; k < p->l->ntok; k++) {
        if (!strcmp(tok[k], "event_mode")) u->event_mode = 1;
        else if (!strcmp(tok[k], "intermediate_update")) u->provides_iu = 1;
        else
            return perr(p, "unit %s: unknown flag '%s' (event_mode, intermediate_update)", tok[1],
                        tok[k]);
    }
    return 0;
}

static int find_array(const Unit *u, long vr) {
    int i;
    for (i = 0; i < u->narrays; i++)
        if ((long)u->arrays[i].vr == vr) return i;
    return -1;
}

/* array UNIT VR TYPE N START_1 ... START_N: an FMI 3.0 array variable and the values its
 * elements hold until they are set */
static int array_line(P *p) {
    const TLine *l = p->l;
    int u, type, k;
    long vr, n;
    Unit *un;
    Array *a;
    size_t size;
    if (unit_tok(p, 1, "", &u)) return -1;
    un = &p->s->units[u];
    if (un->version != 3) return perr(p, "unit %s is not an FMI 3.0 unit", un->name);
    if (inum(p, 2, "valueReference", 0, 4294967295L, &vr)) return -1;
    if (find_array(un, vr) >= 0)
        return perr(p, "unit %s: array %ld is declared twice", un->name, vr);
    type = lookup(l->tok[3], CORE_TYPE_NAMES, 3);
    if (type < 0) return perr(p, "type = '%s' must be Real, Integer or Boolean", l->tok[3]);
    if (inum(p, 4, "n", 1, MAX_COUNT, &n)) return -1;
    if (n != l->ntok - 5)
        return perr(p, "n = %ld values need %ld fields after n, the line has %d", n, n,
                    l->ntok - 5);
    if (GROW(un->arrays, un->narrays, un->caparrays)) return perr(p, "out of memory");
    a = &un->arrays[un->narrays];
    size = type == T_REAL ? sizeof(double) : type == T_INTEGER ? sizeof(fmi3Int32)
                                                               : sizeof(fmi3Boolean);
    a->shadow = calloc((size_t)n, size);
    if (!a->shadow) return perr(p, "out of memory");
    a->vr = (fmi2ValueReference)vr;
    a->type = type;
    a->n = (int)n;
    un->narrays++;
    for (k = 0; k < n; k++) {
        double r;
        int iv;
        if (parse_value(p, 5 + k, type, "start", &r, &iv)) return -1;
        if (type == T_REAL) ((double *)a->shadow)[k] = r;
        else if (type == T_INTEGER) ((fmi3Int32 *)a->shadow)[k] = (fmi3Int32)iv;
        else ((fmi3Boolean *)a->shadow)[k] = iv != 0;
    }
    return 0;
}

/* var UNIT NAME VR TYPE CAUSALITY VARIABILITY NDEPS DEP... [K] (K: the element's 1-based
 * position in the FMI 3.0 array VR) */
static int var_line(P *p) {
    const TLine *l = p->l;
    int u, type, caus, varia, k, arr = -1;
    long vr, nd, pos = 0;
    Unit *un;
    Var *v;
    if (unit_tok(p, 1, "", &u)) return -1;
    un = &p->s->units[u];
    if (core_find_var(un, l->tok[2]) >= 0)
        return perr(p, "unit %s: variable '%s' is declared twice", un->name, l->tok[2]);
    if (inum(p, 3, "valueReference", 0, 4294967295L, &vr)) return -1;
    type = lookup(l->tok[4], CORE_TYPE_NAMES, 4);
    caus = lookup(l->tok[5], CAUSALITY_NAMES, 6);
    varia = lookup(l->tok[6], VARIABILITY_NAMES, 5);
    if (type < 0)
        return perr(p, "type = '%s' must be Real, Integer, Boolean or String", l->tok[4]);
    if (caus < 0) return perr(p, "causality = '%s' is not an FMI causality", l->tok[5]);
    if (varia < 0) return perr(p, "variability = '%s' is not an FMI variability", l->tok[6]);
    if (inum(p, 7, "dependencies", -1, l->ntok - 8, &nd)) return -1;
    if (l->ntok == 9 + (nd > 0 ? (int)nd : 0) && type != T_STRING) {
        /* an element of an FMI 3.0 array */
        arr = find_array(un, vr);
        if (arr < 0)
            return perr(p, "unit %s: %s: no array line declares valueReference %ld", un->name,
                        l->tok[2], vr);
        if (un->arrays[arr].type != type)
            return perr(p, "unit %s: %s is a %s, its array %ld holds %s values", un->name,
                        l->tok[2], CORE_TYPE_NAMES[type], vr,
                        CORE_TYPE_NAMES[un->arrays[arr].type]);
        if (inum(p, l->ntok - 1, "element", 1, un->arrays[arr].n, &pos)) return -1;
    } else {
        if (want(p, 8 + (nd > 0 ? (int)nd : 0))) return -1;
        if (type != T_STRING && find_array(un, vr) >= 0)
            return perr(p, "unit %s: %s: valueReference %ld is an array's: give the element's "
                        "position", un->name, l->tok[2], vr);
    }
    if (GROW(un->vars, un->nvars, un->cap)) return perr(p, "out of memory");
    v = &un->vars[un->nvars];
    memset(v, 0, sizeof *v);
    v->name = core_strdup(l->tok[2]);
    v->vr = (fmi2ValueReference)vr;
    v->type = type;
    v->causality = caus;
    v->variability = varia;
    v->ndeps = (int)nd;
    v->array = arr;
    v->index = arr >= 0 ? (int)pos - 1 : 0;
    if (!v->name) return perr(p, "out of memory");
    if (nd > 0) {
        v->dep_names = malloc((size_t)nd * sizeof(char *));
        if (!v->dep_names) return perr(p, "out of memory");
        for (k = 0; k < nd; k++) v->dep_names[k] = l->tok[8 + k];
    }
    if (add_hash(un, un->nvars)) return perr(p, "out of memory");
    un->nvars++;
    return 0;
}

/* start UNIT VAR VALUE */
static int start_line(P *p) {
    mgc_system *s = p->s;
    SetOp *op;
    int u, v;
    if (unit_tok(p, 1, "", &u) || var_tok(p, u, 2, &v)) return -1;
    if (GROW(s->starts, s->nstarts, s->capstarts)) return perr(p, "out of memory");
    op = &s->starts[s->nstarts++];
    memset(op, 0, sizeof *op);
    op->unit = u;
    op->n = 1;
    op->type = s->units[u].vars[v].type;
    op->line = p->l->lineno;
    op->var = malloc(sizeof(int));
    op->real = malloc(sizeof(double));
    op->integer = malloc(sizeof(int));
    if (!op->var || !op->real || !op->integer) return perr(p, "out of memory");
    op->var[0] = v;
    if (op->type == T_STRING)
        return perr(p, "%s.%s: String start values are not supported", s->units[u].name,
                    p->l->tok[2]);
    if (parse_value(p, 3, op->type, p->l->tok[2], op->real, op->integer)) return -1;
    return core_setop_label(s, op);
}

/* connect SRC SVAR DST DVAR DELAY QUANTUM [arrivals] */
static int connect_line(P *p) {
    mgc_system *s = p->s;
    char **tok = p->l->tok;
    const Var *sv, *dv;
    Conn *c;
    char where[700];
    if (GROW(s->conns, s->nconns, s->capconns)) return perr(p, "out of memory");
    c = &s->conns[s->nconns];
    memset(c, 0, sizeof *c);
    c->lineno = p->l->lineno;
    snprintf(where, sizeof where, "connection %.100s.%.200s -> %.100s.%.200s: ", tok[1], tok[2],
             tok[3], tok[4]);
    if (unit_tok(p, 1, where, &c->src_unit) || var_tok(p, c->src_unit, 2, &c->src_var))
        return -1;
    if (unit_tok(p, 3, where, &c->dst_unit) || var_tok(p, c->dst_unit, 4, &c->dst_var))
        return -1;
    sv = &s->units[c->src_unit].vars[c->src_var];
    dv = &s->units[c->dst_unit].vars[c->dst_var];
    if (dv->causality != C_INPUT) return perr(p, "%s%s.%s is not an input", where, tok[3], tok[4]);
    /* one kind at both ends (the bus and the delay lines hold every kind as doubles) */
    if (sv->type == T_STRING)
        return perr(p, "%s%s.%s is a String (connections carry Real, Integer and Boolean "
                    "values)", where, tok[1], tok[2]);
    if (dv->type != sv->type)
        return perr(p, "%s%s.%s is not a %s (it is a %s)", where, tok[3], tok[4],
                    CORE_TYPE_NAMES[sv->type], CORE_TYPE_NAMES[dv->type]);
    if (fnum(p, 5, "delay", &c->delay) || fnum(p, 6, "quantum", &c->quantum)) return -1;
    if (c->delay < 0) return perr(p, "%sdelay = %s must be >= 0", where, tok[5]);
    if (c->quantum < 0) return perr(p, "%squantum = %s must be >= 0", where, tok[6]);
    if (p->l->ntok == 8) {
        if (strcmp(tok[7], "arrivals") != 0)
            return perr(p, "%sunknown option '%s' (arrivals)", where, tok[7]);
        c->arrivals = 1;
    }
    c->line = -1;
    s->nconns++;
    return 0;
}

/* signal UNIT VAR N OFFSET: N times, then N values at OFFSET in the signal file */
static int signal_line(P *p) {
    mgc_system *s = p->s;
    Signal *sg;
    long off;
    const Var *v;
    int u, k;
    if (unit_tok(p, 1, "signal: ", &u)) return -1;
    if (GROW(s->signals, s->nsignals, s->capsignals)) return perr(p, "out of memory");
    sg = &s->signals[s->nsignals];
    memset(sg, 0, sizeof *sg);
    sg->unit = u;
    sg->lineno = p->l->lineno;
    if (var_tok(p, u, 2, &sg->var)) return -1;
    v = &s->units[u].vars[sg->var];
    if (v->causality != C_INPUT)
        return perr(p, "signal %s.%s is not an input", s->units[u].name, v->name);
    if (v->type != T_REAL) return perr(p, "signal %s.%s is not a Real", s->units[u].name, v->name);
    if (inum(p, 3, "n", 1, MAX_COUNT, &sg->n) || inum(p, 4, "offset", 0, LONG_MAX, &off))
        return -1;
    if (off % 8 != 0) return perr(p, "offset = %ld is not a multiple of 8", off);
    if ((size_t)off > p->blob_len || (p->blob_len - (size_t)off) / 16 < (size_t)sg->n)
        return perr(p, "%ld knots at offset %ld do not fit the %lu-byte signal file", sg->n, off,
                    (unsigned long)p->blob_len);
    sg->t = (const double *)(const void *)(p->blob + off);
    sg->v = sg->t + sg->n;
    for (k = 0; k < sg->n; k++) {
        if (!core_finite(sg->t[k]))
            return perr(p, "knot %d: time %g is not finite", k, sg->t[k]);
        if (k && !(sg->t[k] > sg->t[k - 1]))
            return perr(p, "knot %d: times must increase (%.17g after %.17g)", k, sg->t[k],
                        sg->t[k - 1]);
    }
    s->nsignals++;
    return 0;
}

/* rotate UNIT RE IM RATE_UNIT RATE_VAR OMEGA_B */
static int rotate_line(P *p) {
    mgc_system *s = p->s;
    Rotation *r;
    if (GROW(s->rots, s->nrots, s->caprots)) return perr(p, "out of memory");
    r = &s->rots[s->nrots];
    memset(r, 0, sizeof *r);
    if (unit_tok(p, 1, "rotating input: ", &r->unit) || var_tok(p, r->unit, 2, &r->re) ||
        var_tok(p, r->unit, 3, &r->im))
        return -1;
    if (unit_tok(p, 4, "rotating input: ", &r->rate_unit) ||
        var_tok(p, r->rate_unit, 5, &r->rate_var))
        return -1;
    if (s->units[r->rate_unit].vars[r->rate_var].type != T_REAL)
        return perr(p, "rotating input: the rate %s.%s is not a Real", p->l->tok[4],
                    p->l->tok[5]);
    if (fnum(p, 6, "omega_b", &r->omega_b)) return -1;
    s->nrots++;
    {
        Unit *un = &s->units[r->unit];
        const Var *re = &un->vars[r->re], *im = &un->vars[r->im];
        if (re->type != T_REAL || im->type != T_REAL || re->causality != C_INPUT ||
            im->causality != C_INPUT)
            return perr(p, "rotating input %s.%s/%s: both must be Real inputs", un->name,
                        re->name, im->name);
        /* an FMI 3.0 unit gets the extrapolated phasor in its Intermediate Update */
        if (un->version == 3 && !un->provides_iu)
            return perr(p, "rotating input %s.%s: an FMI 3.0 unit takes it through Intermediate "
                        "Update (providesIntermediateUpdate and the input's "
                        "intermediateUpdate=\"true\"), which this unit does not declare",
                        un->name, re->name);
        un->wants_iu = 1;
    }
    return 0;
}

/* extrapolation rotation|difference|derotated: the method of the input extrapolation */
static int extrapolation_line(P *p) {
    static const char *const names[] = {"rotation", "difference", "derotated"};
    int k = lookup(p->l->tok[1], names, 3);
    if (k < 0)
        return perr(p, "extrapolation = '%s' must be rotation, difference or derotated",
                    p->l->tok[1]);
    p->s->xmethod = k; /* X_ROTATION, X_DIFFERENCE, X_DEROTATED */
    return 0;
}

/* extrapolate UNIT VAR PERIOD: a scalar input extrapolated from its last two points; PERIOD
 * > 0 is its source's sampling period (0: continuous between events) */
static int extrapolate_line(P *p) {
    mgc_system *s = p->s;
    Extrapolated *x;
    const Var *v;
    Unit *un;
    int i, k;
    if (GROW(s->xins, s->nxins, s->capxins)) return perr(p, "out of memory");
    x = &s->xins[s->nxins];
    memset(x, 0, sizeof *x);
    if (unit_tok(p, 1, "extrapolated input: ", &x->unit) || var_tok(p, x->unit, 2, &x->var))
        return -1;
    if (fnum(p, 3, "sample period", &x->period)) return -1;
    un = &s->units[x->unit];
    v = &un->vars[x->var];
    if (x->period < 0.0)
        return perr(p, "extrapolated input %s.%s: sample period = %s must be >= 0 (0: not "
                    "sampled)", un->name, v->name, p->l->tok[3]);
    for (i = 0; i < s->nxins; i++)
        if (s->xins[i].unit == x->unit && s->xins[i].var == x->var) break;
    for (k = 0; k < s->nrots; k++)
        if (s->rots[k].unit == x->unit && (s->rots[k].re == x->var || s->rots[k].im == x->var))
            break;
    if (i < s->nxins || k < s->nrots)
        return perr(p, "extrapolated input %s.%s: %s.%s is extrapolated twice", un->name, v->name,
                    un->name, v->name);
    if (un->version == 3 && !un->provides_iu)
        return perr(p, "extrapolated input %s.%s: an FMI 3.0 unit takes it through "
                    "Intermediate Update (providesIntermediateUpdate and the input's "
                    "intermediateUpdate=\"true\"), which this unit does not declare",
                    un->name, v->name);
    un->wants_iu = 1;
    s->nxins++;
    return 0;
}

/* record UNIT VAR */
static int record_line(P *p) {
    mgc_system *s = p->s;
    int u, v;
    if (unit_tok(p, 1, "record: ", &u) || var_tok(p, u, 2, &v)) return -1;
    if (s->units[u].vars[v].type == T_STRING)
        return perr(p, "record: %s.%s is a String (Real, Integer and Boolean values can be "
                    "recorded)", p->l->tok[1], p->l->tok[2]);
    if (GROW(s->rec_unit, s->nrec, s->caprec) || GROW(s->rec_var, s->nrec, s->caprec2))
        return perr(p, "out of memory");
    s->rec_unit[s->nrec] = u;
    s->rec_var[s->nrec] = v;
    s->nrec++;
    return 0;
}

/* event TIME UNIT TYPE N VAR VALUE ... */
static int event_line(P *p) {
    mgc_system *s = p->s;
    SetOp *op;
    if (GROW(s->ev, s->nev, s->capev)) return perr(p, "out of memory");
    op = &s->ev[s->nev];
    if (parse_setop(p, 2, 3, 4, op, "event")) {
        s->nev++; /* freed with the rest */
        return -1;
    }
    s->nev++;
    return fnum(p, 1, "time", &op->time);
}

/* delivery T_SEND EXTRA QUANTUM N, then N devent lines */
static int delivery_line(P *p) {
    mgc_system *s = p->s;
    Delivery *d;
    long n = 0;
    if (GROW(s->dl, s->ndl, s->capdl)) return perr(p, "out of memory");
    d = &s->dl[s->ndl];
    memset(d, 0, sizeof *d);
    if (fnum(p, 1, "t_send", &d->t_send) || fnum(p, 2, "extra", &d->extra) ||
        fnum(p, 3, "quantum", &d->quantum) || inum(p, 4, "events", 1, 1000000, &n))
        return -1;
    if (d->extra < 0 || d->quantum < 0)
        return perr(p, "extra = %s and quantum = %s must be >= 0", p->l->tok[2], p->l->tok[3]);
    d->nev = (int)n;
    d->first = s->ndev;
    d->order = s->ndl;
    s->ndl++;
    p->in_delivery = (int)n;
    return 0;
}

/* devent UNIT TYPE N VAR VALUE ... (one of the delivery's events) */
static int devent_line(P *p) {
    mgc_system *s = p->s;
    SetOp *op;
    if (GROW(s->dev, s->ndev, s->capdev)) return perr(p, "out of memory");
    op = &s->dev[s->ndev];
    if (parse_setop(p, 1, 2, 3, op, "devent")) {
        s->ndev++;
        return -1;
    }
    s->ndev++;
    p->in_delivery--;
    return 0;
}

/* the system FMU's variables: VR NAME first, a new value reference and a new name */
static int new_exposed(P *p, Exposed **out) {
    mgc_system *s = p->s;
    const char *name = p->l->tok[2];
    Exposed *x;
    long vr;
    int i;
    if (inum(p, 1, "valueReference", 0, 4294967295L, &vr)) return -1;
    for (i = 0; i < s->nx; i++) {
        if (s->x[i].vr == (fmi2ValueReference)vr)
            return perr(p, "valueReference %ld is used twice", vr);
        if (!strcmp(s->x[i].name, name)) return perr(p, "variable '%s' is declared twice", name);
    }
    if (GROW(s->x, s->nx, s->capx)) return perr(p, "out of memory");
    x = &s->x[s->nx];
    memset(x, 0, sizeof *x);
    x->vr = (fmi2ValueReference)vr;
    x->name = core_strdup(name);
    x->unit = x->var = x->conn = x->slot = -1;
    x->lineno = p->l->lineno;
    s->nx++;
    *out = x;
    return x->name ? 0 : perr(p, "out of memory");
}

/* ... UNIT VAR: the unit variable behind an output, input or parameter */
static int exposed_var(P *p, Exposed **out) {
    Exposed *x;
    if (new_exposed(p, out)) return -1;
    x = *out;
    if (unit_tok(p, 3, "", &x->unit)) return -1;
    if (p->l->ntok < 5) return want(p, 5);
    if (var_tok(p, x->unit, 4, &x->var)) return -1;
    x->type = p->s->units[x->unit].vars[x->var].type;
    if (x->type == T_STRING) return perr(p, "String variables are not supported");
    return 0;
}

/* output VR NAME UNIT VAR */
static int output_line(P *p) {
    Exposed *x;
    if (exposed_var(p, &x) || want(p, 5)) return -1;
    if (x->type != T_REAL) return perr(p, "output %s is not a Real", x->name);
    x->kind = X_OUTPUT;
    return 0;
}

/* input|parameter VR NAME UNIT VAR START: forwarded to the unit when it changes */
static int forwarded(P *p, int kind) {
    Exposed *x;
    const Var *v;
    const char *unit;
    if (exposed_var(p, &x) || want(p, 6)) return -1;
    v = &p->s->units[x->unit].vars[x->var];
    unit = p->s->units[x->unit].name;
    if (kind == X_INPUT && v->causality != C_INPUT)
        return perr(p, "%s.%s is not an input", unit, v->name);
    if (kind == X_PARAMETER && (v->causality != C_PARAMETER || v->variability == V_CONSTANT))
        return perr(p, "%s.%s is not a settable parameter", unit, v->name);
    x->kind = kind;
    if (parse_value(p, 5, x->type, "start", &x->real, &x->integer)) return -1;
    x->sent_real = x->start_real = x->real;
    x->sent_integer = x->start_integer = x->integer;
    return 0;
}

static int input_line(P *p) { return forwarded(p, X_INPUT); }

static int parameter_line(P *p) { return forwarded(p, X_PARAMETER); }

/* sysparam VR NAME schedule|link_delay|delay K */
static int sysparam_line(P *p) {
    const char *what = p->l->tok[3];
    Exposed *x;
    long n = 0;
    if (new_exposed(p, &x)) return -1;
    if (!strcmp(what, "schedule")) {
        if (want(p, 4)) return -1;
        x->kind = X_SCHEDULE;
        x->type = T_BOOLEAN;
    } else if (!strcmp(what, "link_delay")) {
        if (want(p, 4)) return -1;
        x->kind = X_LINK_DELAY;
        x->type = T_REAL;
    } else if (!strcmp(what, "time")) { /* FMI 3.0: the independent variable */
        if (want(p, 4)) return -1;
        x->kind = X_TIME;
        x->type = T_REAL;
    } else if (!strcmp(what, "delay")) {
        if (want(p, 5) || inum(p, 4, "connection", 1, p->s->nconns, &n)) return -1;
        x->kind = X_DELAY;
        x->type = T_REAL;
        x->conn = (int)n - 1;
    } else {
        return perr(p, "'%s' is not a system parameter (schedule, link_delay, delay, time)",
                    what);
    }
    return 0;
}

static int header_line(P *p) { return perr(p, "a second header"); }

/* ------------------------------------------------------------------ the keyword table */

#define MANY INT_MAX

/* A line kind: its keyword, the fields that may follow it (min .. max) and its handler; a line
 * with fewer or more is refused as "expected <named> fields".  named is min but for the system
 * FMU's variables, whose handlers check their exact count once they know their kind. */
static const struct {
    const char *keyword;
    int min, max, named;
    int (*handle)(P *p);
} KEYWORDS[] = {
    {"name", 1, 1, 1, name_line},
    {"guid", 1, 1, 1, guid_line},
    {"step", 1, 1, 1, step_line},
    {"start_time", 1, 1, 1, start_time_line},
    {"stop_time", 1, 1, 1, stop_time_line},
    {"link_delay", 1, 1, 1, link_delay_line},
    {"ordering", 1, 1, 1, ordering_line},
    {"decimation", 1, 1, 1, decimation_line},
    {"schedule", 1, 1, 1, schedule_line},
    {"record_point", 1, 1, 1, record_point_line},
    {"unit", 4, MANY, 4, unit_line},
    {"array", 4, MANY, 4, array_line},
    {"var", 7, MANY, 7, var_line},
    {"start", 3, 3, 3, start_line},
    {"connect", 6, 7, 6, connect_line},
    {"signal", 4, 4, 4, signal_line},
    {"rotate", 6, 6, 6, rotate_line},
    {"extrapolation", 1, 1, 1, extrapolation_line},
    {"event_substeps", 1, 1, 1, event_substeps_line},
    {"extrapolate", 3, 3, 3, extrapolate_line},
    {"record", 2, 2, 2, record_line},
    {"event", 6, MANY, 6, event_line},
    {"delivery", 4, 4, 4, delivery_line},
    {"devent", 5, MANY, 5, devent_line},
    {"output", 3, MANY, 4, output_line},
    {"input", 3, MANY, 4, input_line},
    {"parameter", 3, MANY, 4, parameter_line},
    {"sysparam", 3, MANY, 4, sysparam_line},
    {"mgcosim-system", 0, MANY, 0, header_line},
};

int core_parse_line(P *p) {
    const char *kw = p->l->tok[0];
    int nfields = p->l->ntok - 1, devent = !strcmp(kw, "devent");
    size_t k;
    /* a delivery's devent lines follow it, and only them */
    if (p->in_delivery && !devent)
        return perr(p, "the delivery above expects %d more devent lines", p->in_delivery);
    if (!p->in_delivery && devent) return perr(p, "devent without a delivery line before it");
    for (k = 0; k < sizeof KEYWORDS / sizeof KEYWORDS[0]; k++) {
        if (strcmp(kw, KEYWORDS[k].keyword) != 0) continue;
        if (nfields < KEYWORDS[k].min || nfields > KEYWORDS[k].max)
            return want(p, KEYWORDS[k].named + 1);
        return KEYWORDS[k].handle(p);
    }
    return perr(p, "unknown keyword");
}
