/* The mgcosim co-simulation core: parses a system description, plans the FMI calls of one
 * communication point (Jacobi or feedthrough ordering, from the units' ModelStructure), and
 * steps FMI 2.0 Co-Simulation FMUs loaded with dlopen on a fixed step with per-connection
 * delay lines, phasor input extrapolation (fmi2SetRealInputDerivatives), events at exact
 * times, time signals and recording at a decimation by time.
 *
 * It reproduces orchestrator/cosim/master.py (the Python engine) call for call: the same
 * plan, the same values, the same order, so the two engines agree to the last bit.  See
 * fmus/core/README.md for the description format and the semantics. */
#define _POSIX_C_SOURCE 200809L

#include <dlfcn.h>
#include <errno.h>
#include <limits.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "mgcore_impl.h"

#if defined(__x86_64__) || defined(_M_X64)
#define MGC_PLATFORM "linux64"
#elif defined(__aarch64__)
#define MGC_PLATFORM "aarch64-linux"
#else
#define MGC_PLATFORM "linux32"
#endif

#define MAX_UNITS 4096
#define MAX_COUNT 100000000L

/* ------------------------------------------------------------------ small helpers */

static double ab(double x) { return x < 0 ? -x : x; }
static int finite(double x) { return x == x && ab(x) <= 1.7976931348623157e308; }
static double mx(double a, double b) { return a > b ? a : b; }

/* floor, ceil and round without libm (the source-code FMU is built without -lm) */
static double m_floor(double x) {
    double i;
    if (!(ab(x) < 4503599627370496.0)) return x;
    i = (double)(long long)x;
    return i > x ? i - 1.0 : i;
}

static double m_ceil(double x) {
    double i;
    if (!(ab(x) < 4503599627370496.0)) return x;
    i = (double)(long long)x;
    return i < x ? i + 1.0 : i;
}

double core_round(double x) {
    double f, d;
    if (!(ab(x) < 4503599627370496.0)) return x;
    f = m_floor(x);
    d = x - f;
    if (d > 0.5) return f + 1.0;
    if (d < 0.5) return f;
    return ((long long)f % 2 == 0) ? f : f + 1.0;
}

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static char *dupstr(const char *s) {
    size_t n = strlen(s) + 1;
    char *p = malloc(n);
    if (p) memcpy(p, s, n);
    return p;
}

/* grow *p (element size sz) so that it holds n + 1 elements */
static int grow(void **p, int n, int *cap, size_t sz) {
    void *q;
    int c;
    if (n < *cap) return 0;
    if (*cap > INT_MAX / 2) return -1;
    c = *cap ? 2 * *cap : 8;
    q = realloc(*p, (size_t)c * sz);
    if (!q) return -1;
    memset((char *)q + (size_t)*cap * sz, 0, (size_t)(c - *cap) * sz);
    *p = q;
    *cap = c;
    return 0;
}
#define GROW(arr, n, cap) grow((void **)&(arr), (n), &(cap), sizeof *(arr))

static const char *TYPE_NAMES[] = {"Real", "Integer", "Boolean", "String"};
static const char *CAUSALITY_NAMES[] = {"parameter", "calculatedParameter", "input",
                                        "output",    "local",               "independent"};
static const char *VARIABILITY_NAMES[] = {"constant", "fixed", "tunable", "discrete",
                                          "continuous"};

static int lookup(const char *tok, const char **names, int n) {
    int i;
    for (i = 0; i < n; i++)
        if (strcmp(tok, names[i]) == 0) return i;
    return -1;
}

/* -------------------------------------------------------------------- errors */

static int invalid(mgc_system *s, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(s->message, sizeof s->message, fmt, ap);
    va_end(ap);
    return -1;
}

static int fmu_failed(mgc_system *s, int u, fmi2Status st, const char *call) {
    Unit *un = &s->units[u];
    if (!s->err_set) {
        s->err_set = 1;
        snprintf(s->err_unit, sizeof s->err_unit, "%s", un->name);
        snprintf(s->err_call, sizeof s->err_call, "%s", call);
        snprintf(s->err_msg, sizeof s->err_msg, "%s", un->msg);
        s->err_time = s->t;
        s->err_status = (int)st;
    }
    un->failed = 1;
    if (st == fmi2Fatal) un->fatal = 1;
    return -1;
}

#define CHECK(s, u, st, call)                                                                  \
    do {                                                                                       \
        fmi2Status st_ = (st);                                                                 \
        if (st_ > fmi2Warning) return fmu_failed((s), (u), st_, (call));                       \
    } while (0)

/* time a call when profiling */
#define TIMED(s, un, kind, st, expr)                                                           \
    do {                                                                                       \
        if ((s)->profile) {                                                                    \
            double t_ = now_s();                                                               \
            st = (expr);                                                                       \
            (un)->prof_s[kind] += now_s() - t_;                                                \
            (un)->prof_n[kind]++;                                                              \
        } else {                                                                               \
            st = (expr);                                                                       \
        }                                                                                      \
    } while (0)

/* ------------------------------------------------------------------- tokenizer */

typedef struct {
    int lineno, ntok;
    char **tok;
} TLine;

typedef struct {
    TLine *lines;
    int n, cap;
    char **toks;
    long ntoks;
} Tokens;

/* split the (NUL-free) buffer in place into lines of tokens */
static int tokenize(mgc_system *s, char *buf, size_t len, Tokens *tk) {
    size_t i = 0, start;
    int lineno = 0;
    long ntok_total = 0, cap_tok = 0;
    /* a first pass bounds the number of tokens */
    for (i = 0; i < len; i++)
        if (buf[i] == ' ' || buf[i] == '\t' || buf[i] == '\n' || buf[i] == '\r') cap_tok++;
    cap_tok += 2;
    tk->toks = malloc((size_t)cap_tok * sizeof(char *));
    if (!tk->toks) return invalid(s, "out of memory");
    i = 0;
    while (i < len) {
        TLine line;
        char *out;
        start = i;
        lineno++;
        while (i < len && buf[i] != '\n') i++;
        buf[i] = 0; /* the buffer has one byte more than len */
        line.lineno = lineno;
        line.ntok = 0;
        line.tok = tk->toks + ntok_total;
        {
            char *p = buf + start, *end = buf + i;
            while (p < end) {
                while (p < end && (*p == ' ' || *p == '\t' || *p == '\r')) p++;
                if (p >= end || *p == '#') break;
                if (ntok_total >= cap_tok) return invalid(s, "line %d: too many tokens", lineno);
                if (*p == '"') {
                    char *q = ++p;
                    out = p;
                    tk->toks[ntok_total++] = out;
                    line.ntok++;
                    while (q < end && *q != '"') {
                        if (*q == '\\' && q + 1 < end) q++;
                        *out++ = *q++;
                    }
                    if (q >= end) return invalid(s, "line %d: unterminated string", lineno);
                    *out = 0;
                    p = q + 1;
                } else {
                    tk->toks[ntok_total++] = p;
                    line.ntok++;
                    while (p < end && *p != ' ' && *p != '\t' && *p != '\r') p++;
                    if (p < end) *p++ = 0;
                }
            }
        }
        i++;
        if (line.ntok) {
            if (GROW(tk->lines, tk->n, tk->cap)) return invalid(s, "out of memory");
            tk->lines[tk->n++] = line;
        }
    }
    tk->ntoks = ntok_total;
    return 0;
}

/* ------------------------------------------------------------------- parsing */

typedef struct {
    mgc_system *s;
    const TLine *l;
    const unsigned char *blob;
    size_t blob_len;
    int in_delivery; /* devent lines still expected */
} P;

static int perr(P *p, const char *fmt, ...) {
    char msg[MGC_MSG];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    return invalid(p->s, "line %d (%s): %s", p->l->lineno, p->l->tok[0], msg);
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
    if (!finite(*out)) return perr(p, "%s = %s must be finite", what, p->l->tok[k]);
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

static int find_var(const Unit *u, const char *name) {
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
    *v = find_var(&p->s->units[u], p->l->tok[k]);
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

static int make_label(mgc_system *s, SetOp *op) {
    const Unit *u = &s->units[op->unit];
    char buf[600];
    if (op->n == 1)
        snprintf(buf, sizeof buf, "fmi2Set%s(%s)", TYPE_NAMES[op->type], u->vars[op->var[0]].name);
    else
        snprintf(buf, sizeof buf, "fmi2Set%s(%s, ... (%d values))", TYPE_NAMES[op->type],
                 u->vars[op->var[0]].name, op->n);
    op->label = dupstr(buf);
    return op->label ? 0 : invalid(s, "out of memory");
}

/* the values of an event: tokens k.. are "n var value var value ..." */
static int parse_setop(P *p, int k_unit, int k_type, int k_n, SetOp *op, const char *what) {
    long n;
    int i, type;
    memset(op, 0, sizeof *op);
    op->line = p->l->lineno;
    if (unit_tok(p, k_unit, "", &op->unit)) return -1;
    type = lookup(p->l->tok[k_type], TYPE_NAMES, 3);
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
                        u->vars[op->var[i]].name, TYPE_NAMES[u->vars[op->var[i]].type], what,
                        TYPE_NAMES[type]);
        if (parse_value(p, k + 1, type, u->vars[op->var[i]].name, &op->real[i], &op->integer[i]))
            return -1;
    }
    return make_label(p->s, op);
}

static int parse_line(P *p) {
    mgc_system *s = p->s;
    const TLine *l = p->l;
    const char *kw = l->tok[0];
    double x;
    long n;
    if (p->in_delivery && strcmp(kw, "devent") != 0)
        return perr(p, "the delivery above expects %d more devent lines", p->in_delivery);
    if (!strcmp(kw, "name") || !strcmp(kw, "guid")) {
        char **dst = kw[0] == 'n' ? &s->name : &s->guid;
        if (want(p, 2)) return -1;
        free(*dst);
        *dst = dupstr(l->tok[1]);
        return *dst ? 0 : perr(p, "out of memory");
    }
    if (!strcmp(kw, "step")) {
        if (want(p, 2) || fnum(p, 1, "step", &x)) return -1;
        if (!(x > 0)) return perr(p, "step = %s must be > 0", l->tok[1]);
        s->h = x;
        return 0;
    }
    if (!strcmp(kw, "start_time") || !strcmp(kw, "stop_time") || !strcmp(kw, "link_delay")) {
        if (want(p, 2) || fnum(p, 1, kw, &x)) return -1;
        if (kw[1] == 't' && kw[2] == 'a') s->t0 = x;
        else if (kw[0] == 's') {
            s->t1 = x;
            s->has_stop = 1;
        } else {
            if (x < 0) return perr(p, "link_delay = %s must be >= 0", l->tok[1]);
            s->link_delay = x;
        }
        return 0;
    }
    if (!strcmp(kw, "ordering")) {
        if (want(p, 2)) return -1;
        if (!strcmp(l->tok[1], "jacobi")) s->jacobi = 1;
        else if (!strcmp(l->tok[1], "feedthrough")) s->jacobi = 0;
        else return perr(p, "ordering = '%s' must be jacobi or feedthrough", l->tok[1]);
        return 0;
    }
    if (!strcmp(kw, "decimation")) {
        if (want(p, 2) || inum(p, 1, "decimation", 1, INT_MAX, &n)) return -1;
        s->decimation = (int)n;
        return 0;
    }
    if (!strcmp(kw, "schedule")) {
        if (want(p, 2) || inum(p, 1, "schedule", 0, 1, &n)) return -1;
        s->schedule = (int)n;
        return 0;
    }
    if (!strcmp(kw, "unit")) {
        Unit *u;
        if (want(p, 5)) return -1;
        if (find_unit(s, l->tok[1]) >= 0) return perr(p, "unit '%s' is declared twice", l->tok[1]);
        if (s->nunits >= MAX_UNITS) return perr(p, "more than %d units", MAX_UNITS);
        if (GROW(s->units, s->nunits, s->capunits)) return perr(p, "out of memory");
        u = &s->units[s->nunits];
        memset(u, 0, sizeof *u);
        u->name = dupstr(l->tok[1]);
        u->dir = dupstr(l->tok[2]);
        u->model_id = dupstr(l->tok[3]);
        u->guid = dupstr(l->tok[4]);
        u->sys = s;
        s->nunits++;
        if (!u->name || !u->dir || !u->model_id || !u->guid) return perr(p, "out of memory");
        if (!u->name[0]) return perr(p, "the unit name is empty");
        return 0;
    }
    if (!strcmp(kw, "var")) {
        int u, type, caus, varia, k;
        long vr, nd;
        Unit *un;
        Var *v;
        if (l->ntok < 8) return want(p, 8);
        if (unit_tok(p, 1, "", &u)) return -1;
        un = &s->units[u];
        if (find_var(un, l->tok[2]) >= 0)
            return perr(p, "unit %s: variable '%s' is declared twice", un->name, l->tok[2]);
        if (inum(p, 3, "valueReference", 0, 4294967295L, &vr)) return -1;
        type = lookup(l->tok[4], TYPE_NAMES, 4);
        caus = lookup(l->tok[5], CAUSALITY_NAMES, 6);
        varia = lookup(l->tok[6], VARIABILITY_NAMES, 5);
        if (type < 0) return perr(p, "type = '%s' is not an FMI 2.0 type", l->tok[4]);
        if (caus < 0) return perr(p, "causality = '%s' is not an FMI 2.0 causality", l->tok[5]);
        if (varia < 0) return perr(p, "variability = '%s' is not an FMI 2.0 one", l->tok[6]);
        if (inum(p, 7, "dependencies", -1, l->ntok - 8, &nd)) return -1;
        if (want(p, 8 + (nd > 0 ? (int)nd : 0))) return -1;
        if (GROW(un->vars, un->nvars, un->cap)) return perr(p, "out of memory");
        v = &un->vars[un->nvars];
        memset(v, 0, sizeof *v);
        v->name = dupstr(l->tok[2]);
        v->vr = (fmi2ValueReference)vr;
        v->type = type;
        v->causality = caus;
        v->variability = varia;
        v->ndeps = (int)nd;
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
    if (!strcmp(kw, "start")) {
        SetOp *op;
        int u, v;
        if (want(p, 4) || unit_tok(p, 1, "", &u) || var_tok(p, u, 2, &v)) return -1;
        if (GROW(s->starts, s->nstarts, s->capstarts)) return perr(p, "out of memory");
        op = &s->starts[s->nstarts++];
        memset(op, 0, sizeof *op);
        op->unit = u;
        op->n = 1;
        op->type = s->units[u].vars[v].type;
        op->line = l->lineno;
        op->var = malloc(sizeof(int));
        op->real = malloc(sizeof(double));
        op->integer = malloc(sizeof(int));
        if (!op->var || !op->real || !op->integer) return perr(p, "out of memory");
        op->var[0] = v;
        if (op->type == T_STRING)
            return perr(p, "%s.%s: String start values are not supported", s->units[u].name,
                        l->tok[2]);
        if (parse_value(p, 3, op->type, l->tok[2], op->real, op->integer)) return -1;
        return make_label(s, op);
    }
    if (!strcmp(kw, "connect")) {
        Conn *c;
        char where[700];
        if (l->ntok != 7 && l->ntok != 8) return want(p, 7);
        if (GROW(s->conns, s->nconns, s->capconns)) return perr(p, "out of memory");
        c = &s->conns[s->nconns];
        memset(c, 0, sizeof *c);
        c->lineno = l->lineno;
        snprintf(where, sizeof where, "connection %.100s.%.200s -> %.100s.%.200s: ", l->tok[1],
                 l->tok[2], l->tok[3], l->tok[4]);
        if (unit_tok(p, 1, where, &c->src_unit) || var_tok(p, c->src_unit, 2, &c->src_var))
            return -1;
        if (unit_tok(p, 3, where, &c->dst_unit) || var_tok(p, c->dst_unit, 4, &c->dst_var))
            return -1;
        {
            const Var *sv = &s->units[c->src_unit].vars[c->src_var];
            const Var *dv = &s->units[c->dst_unit].vars[c->dst_var];
            if (dv->causality != C_INPUT)
                return perr(p, "%s%s.%s is not an input", where, l->tok[3], l->tok[4]);
            if (sv->type != T_REAL)
                return perr(p, "%s%s.%s is not a Real (it is a %s)", where, l->tok[1], l->tok[2],
                            TYPE_NAMES[sv->type]);
            if (dv->type != T_REAL)
                return perr(p, "%s%s.%s is not a Real (it is a %s)", where, l->tok[3], l->tok[4],
                            TYPE_NAMES[dv->type]);
        }
        if (fnum(p, 5, "delay", &c->delay) || fnum(p, 6, "quantum", &c->quantum)) return -1;
        if (c->delay < 0) return perr(p, "%sdelay = %s must be >= 0", where, l->tok[5]);
        if (c->quantum < 0) return perr(p, "%squantum = %s must be >= 0", where, l->tok[6]);
        if (l->ntok == 8) {
            if (strcmp(l->tok[7], "arrivals") != 0)
                return perr(p, "%sunknown option '%s' (arrivals)", where, l->tok[7]);
            c->arrivals = 1;
        }
        c->line = -1;
        s->nconns++;
        return 0;
    }
    if (!strcmp(kw, "signal")) {
        Signal *sg;
        long off;
        const Var *v;
        int u, k;
        if (want(p, 5)) return -1;
        if (unit_tok(p, 1, "signal: ", &u)) return -1;
        if (GROW(s->signals, s->nsignals, s->capsignals)) return perr(p, "out of memory");
        sg = &s->signals[s->nsignals];
        memset(sg, 0, sizeof *sg);
        sg->unit = u;
        if (var_tok(p, u, 2, &sg->var)) return -1;
        v = &s->units[u].vars[sg->var];
        if (v->causality != C_INPUT)
            return perr(p, "signal %s.%s is not an input", s->units[u].name, v->name);
        if (v->type != T_REAL)
            return perr(p, "signal %s.%s is not a Real", s->units[u].name, v->name);
        if (inum(p, 3, "n", 1, MAX_COUNT, &sg->n) || inum(p, 4, "offset", 0, LONG_MAX, &off))
            return -1;
        if (off % 8 != 0) return perr(p, "offset = %ld is not a multiple of 8", off);
        if ((size_t)off > p->blob_len || (p->blob_len - (size_t)off) / 16 < (size_t)sg->n)
            return perr(p, "%ld knots at offset %ld do not fit the %lu-byte signal file", sg->n,
                        off, (unsigned long)p->blob_len);
        sg->t = (const double *)(const void *)(p->blob + off);
        sg->v = sg->t + sg->n;
        for (k = 0; k < sg->n; k++) {
            if (!finite(sg->t[k])) return perr(p, "knot %d: time %g is not finite", k, sg->t[k]);
            if (k && !(sg->t[k] > sg->t[k - 1]))
                return perr(p, "knot %d: times must increase (%.17g after %.17g)", k, sg->t[k],
                            sg->t[k - 1]);
        }
        s->nsignals++;
        return 0;
    }
    if (!strcmp(kw, "rotate")) {
        Rotation *r;
        if (want(p, 7)) return -1;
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
            return perr(p, "rotating input: the rate %s.%s is not a Real", l->tok[4], l->tok[5]);
        if (fnum(p, 6, "omega_b", &r->omega_b)) return -1;
        s->nrots++;
        return 0;
    }
    if (!strcmp(kw, "record")) {
        int u, v;
        if (want(p, 3) || unit_tok(p, 1, "record: ", &u) || var_tok(p, u, 2, &v)) return -1;
        if (s->units[u].vars[v].type != T_REAL)
            return perr(p, "record: %s.%s is not a Real", l->tok[1], l->tok[2]);
        if (GROW(s->rec_unit, s->nrec, s->caprec) || GROW(s->rec_var, s->nrec, s->caprec2))
            return perr(p, "out of memory");
        s->rec_unit[s->nrec] = u;
        s->rec_var[s->nrec] = v;
        s->nrec++;
        return 0;
    }
    if (!strcmp(kw, "event")) {
        SetOp *op;
        if (l->ntok < 7) return want(p, 7);
        if (GROW(s->ev, s->nev, s->capev)) return perr(p, "out of memory");
        op = &s->ev[s->nev];
        if (parse_setop(p, 2, 3, 4, op, "event")) {
            s->nev++; /* freed with the rest */
            return -1;
        }
        s->nev++;
        if (fnum(p, 1, "time", &op->time)) return -1;
        return 0;
    }
    if (!strcmp(kw, "delivery")) {
        Delivery *d;
        if (want(p, 5)) return -1;
        if (GROW(s->dl, s->ndl, s->capdl)) return perr(p, "out of memory");
        d = &s->dl[s->ndl];
        memset(d, 0, sizeof *d);
        if (fnum(p, 1, "t_send", &d->t_send) || fnum(p, 2, "extra", &d->extra) ||
            fnum(p, 3, "quantum", &d->quantum) || inum(p, 4, "events", 1, 1000000, &n))
            return -1;
        if (d->extra < 0 || d->quantum < 0)
            return perr(p, "extra = %s and quantum = %s must be >= 0", l->tok[2], l->tok[3]);
        d->nev = (int)n;
        d->first = s->ndev;
        d->order = s->ndl;
        s->ndl++;
        p->in_delivery = (int)n;
        return 0;
    }
    if (!strcmp(kw, "devent")) {
        SetOp *op;
        if (!p->in_delivery) return perr(p, "devent without a delivery line before it");
        if (l->ntok < 6) return want(p, 6);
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
    if (!strcmp(kw, "output") || !strcmp(kw, "input") || !strcmp(kw, "parameter") ||
        !strcmp(kw, "sysparam")) {
        Exposed *x;
        long vr;
        int i;
        if (l->ntok < 4) return want(p, 5);
        if (inum(p, 1, "valueReference", 0, 4294967295L, &vr)) return -1;
        for (i = 0; i < s->nx; i++) {
            if (s->x[i].vr == (fmi2ValueReference)vr)
                return perr(p, "valueReference %ld is used twice", vr);
            if (!strcmp(s->x[i].name, l->tok[2]))
                return perr(p, "variable '%s' is declared twice", l->tok[2]);
        }
        if (GROW(s->x, s->nx, s->capx)) return perr(p, "out of memory");
        x = &s->x[s->nx];
        memset(x, 0, sizeof *x);
        x->vr = (fmi2ValueReference)vr;
        x->name = dupstr(l->tok[2]);
        x->unit = x->var = x->conn = x->slot = -1;
        s->nx++;
        if (!x->name) return perr(p, "out of memory");
        if (kw[0] == 's') {
            const char *what = l->tok[3];
            if (!strcmp(what, "schedule")) {
                if (want(p, 4)) return -1;
                x->kind = X_SCHEDULE;
                x->type = T_BOOLEAN;
            } else if (!strcmp(what, "link_delay")) {
                if (want(p, 4)) return -1;
                x->kind = X_LINK_DELAY;
                x->type = T_REAL;
            } else if (!strcmp(what, "delay")) {
                if (want(p, 5) || inum(p, 4, "connection", 1, s->nconns, &n)) return -1;
                x->kind = X_DELAY;
                x->type = T_REAL;
                x->conn = (int)n - 1;
            } else
                return perr(p, "'%s' is not a system parameter (schedule, link_delay, delay)",
                            what);
            return 0;
        }
        if (unit_tok(p, 3, "", &x->unit)) return -1;
        if (l->ntok < 5) return want(p, 5);
        if (var_tok(p, x->unit, 4, &x->var)) return -1;
        x->type = s->units[x->unit].vars[x->var].type;
        if (x->type == T_STRING) return perr(p, "String variables are not supported");
        if (kw[0] == 'o') {
            if (want(p, 5)) return -1;
            if (x->type != T_REAL) return perr(p, "output %s is not a Real", x->name);
            x->kind = X_OUTPUT;
            return 0;
        }
        if (want(p, 6)) return -1;
        {
            const Var *v = &s->units[x->unit].vars[x->var];
            if (kw[0] == 'i' && v->causality != C_INPUT)
                return perr(p, "%s.%s is not an input", s->units[x->unit].name, v->name);
            if (kw[0] == 'p' && (v->causality != C_PARAMETER || v->variability == V_CONSTANT))
                return perr(p, "%s.%s is not a settable parameter", s->units[x->unit].name,
                            v->name);
        }
        x->kind = kw[0] == 'i' ? X_INPUT : X_PARAMETER;
        if (parse_value(p, 5, x->type, "start", &x->real, &x->integer)) return -1;
        x->sent_real = x->start_real = x->real;
        x->sent_integer = x->start_integer = x->integer;
        return 0;
    }
    if (!strcmp(kw, "mgcosim-system")) return perr(p, "a second header");
    return perr(p, "unknown keyword");
}

/* resolve the dependency names once every variable is known */
static int resolve_deps(mgc_system *s) {
    int u, v, k;
    for (u = 0; u < s->nunits; u++) {
        Unit *un = &s->units[u];
        for (v = 0; v < un->nvars; v++) {
            Var *var = &un->vars[v];
            if (var->ndeps <= 0) continue;
            var->deps = malloc((size_t)var->ndeps * sizeof(int));
            if (!var->deps) return invalid(s, "out of memory");
            for (k = 0; k < var->ndeps; k++) {
                int d = find_var(un, var->dep_names[k]);
                if (d < 0 || un->vars[d].causality != C_INPUT)
                    return invalid(s, "unit %s: %s depends on '%s', which is not an input",
                                   un->name, var->name, var->dep_names[k]);
                var->deps[k] = d;
            }
            free(var->dep_names);
            var->dep_names = NULL;
        }
    }
    return 0;
}

/* ------------------------------------------------------------------ planning */

typedef struct {
    int var, kind, idx;
} Item;

static void free_plan(mgc_system *s) {
    int i;
    for (i = 0; i < s->nplan; i++) {
        Action *a = &s->plan[i];
        free(a->vr);
        free(a->send);
        free(a->src_kind);
        free(a->src);
        free(a->buf);
        free(a->label);
    }
    free(s->plan);
    s->plan = NULL;
    s->nplan = 0;
    for (i = 0; i < s->nlines; i++) {
        free(s->lines[i].q);
    }
    free(s->lines);
    s->lines = NULL;
    s->nlines = 0;
    free(s->slot_unit);
    free(s->slot_var);
    free(s->bus);
    free(s->rec_slot);
    s->slot_unit = s->slot_var = s->rec_slot = NULL;
    s->bus = NULL;
    s->nslots = 0;
    free(s->plan_text);
    s->plan_text = NULL;
}

typedef struct {
    int **rd; /* reads per unit: var indices */
    int *nrd;
    Item **items;
    int *nitems;
    int *slot_of; /* per unit: first slot */
    char *buf;
    size_t blen, bcap;
} Build;

static int add_read(Build *b, const mgc_system *s, int u, int v) {
    int i;
    (void)s;
    for (i = 0; i < b->nrd[u]; i++)
        if (b->rd[u][i] == v) return 0;
    b->rd[u][b->nrd[u]++] = v;
    return 0;
}

static int slot(const Build *b, int u, int v) {
    int i;
    for (i = 0; i < b->nrd[u]; i++)
        if (b->rd[u][i] == v) return b->slot_of[u] + i;
    return -1;
}

static int new_action(mgc_system *s, Action **a) {
    int cap = s->nplan; /* plan is allocated with room for every action up front */
    (void)cap;
    *a = &s->plan[s->nplan++];
    memset(*a, 0, sizeof **a);
    return 0;
}

/* "fmi2GetReal(a, b, c)" */
static char *names_label(const char *call, const Unit *u, const int *vars, int n) {
    size_t len = strlen(call) + 3;
    int i;
    char *out;
    for (i = 0; i < n; i++) len += strlen(u->vars[vars[i]].name) + 2;
    out = malloc(len);
    if (!out) return NULL;
    strcpy(out, call);
    strcat(out, "(");
    for (i = 0; i < n; i++) {
        if (i) strcat(out, ", ");
        strcat(out, u->vars[vars[i]].name);
    }
    strcat(out, ")");
    return out;
}

static int plan_get(mgc_system *s, Build *b, int u, const int *vars, int n) {
    Action *a;
    int i, k, first = slot(b, u, vars[0]);
    const Unit *un = &s->units[u];
    for (i = 0; i < n; i++)
        if (slot(b, u, vars[i]) != first + i)
            return invalid(s, "internal: the reads of %s are not contiguous", un->name);
    new_action(s, &a);
    a->kind = A_GET;
    a->unit = u;
    a->n = n;
    a->slot0 = first;
    a->vr = malloc((size_t)n * sizeof(fmi2ValueReference));
    a->send = malloc((size_t)(s->nlines + 1) * sizeof(int));
    a->label = names_label("fmi2GetReal", un, vars, n);
    if (!a->vr || !a->send || !a->label) return invalid(s, "out of memory");
    for (i = 0; i < n; i++) a->vr[i] = un->vars[vars[i]].vr;
    for (k = 0; k < s->nlines; k++)
        if (s->lines[k].src_slot >= first && s->lines[k].src_slot < first + n)
            a->send[a->nsend++] = k;
    return 0;
}

static int plan_set(mgc_system *s, Build *b, int u) {
    Action *a;
    int i, n = b->nitems[u];
    int *vars = malloc((size_t)n * sizeof(int));
    const Unit *un = &s->units[u];
    if (!vars) return invalid(s, "out of memory");
    for (i = 0; i < n; i++) vars[i] = b->items[u][i].var;
    new_action(s, &a);
    a->kind = A_SET;
    a->unit = u;
    a->n = n;
    a->vr = malloc((size_t)n * sizeof(fmi2ValueReference));
    a->src_kind = malloc((size_t)n * sizeof(int));
    a->src = malloc((size_t)n * sizeof(int));
    a->buf = calloc((size_t)n, sizeof(double));
    a->label = names_label("fmi2SetReal", un, vars, n);
    free(vars);
    if (!a->vr || !a->src_kind || !a->src || !a->buf || !a->label)
        return invalid(s, "out of memory");
    for (i = 0; i < n; i++) {
        a->vr[i] = un->vars[b->items[u][i].var].vr;
        a->src_kind[i] = b->items[u][i].kind;
        a->src[i] = b->items[u][i].idx;
    }
    return 0;
}

static int cmp_str(const void *a, const void *b) {
    return strcmp(*(char *const *)a, *(char *const *)b);
}

static int append_text(Build *b, const char *str) {
    size_t n = strlen(str);
    if (b->blen + n + 1 > b->bcap) {
        size_t c = (b->bcap + n + 1) * 2;
        char *q = realloc(b->buf, c);
        if (!q) return -1;
        b->buf = q;
        b->bcap = c;
    }
    memcpy(b->buf + b->blen, str, n + 1);
    b->blen += n;
    return 0;
}

static int make_plan_text(mgc_system *s, Build *b) {
    int i, k;
    static const char *kinds[] = {"get", "set", "der"};
    b->blen = 0;
    if (append_text(b, "")) return invalid(s, "out of memory");
    for (i = 0; i <= s->nplan; i++) {
        if (i == s->split && append_text(b, "events\n")) return invalid(s, "out of memory");
        if (i == s->nplan) break;
        {
            const Action *a = &s->plan[i];
            const Unit *un = &s->units[a->unit];
            const char *open = strchr(a->label, '(');
            if (append_text(b, kinds[a->kind]) || append_text(b, " ") ||
                append_text(b, un->name) || append_text(b, " "))
                return invalid(s, "out of memory");
            /* the names, comma separated without spaces */
            for (k = 1; open && open[k] && open[k + 1]; k++) {
                char c[2] = {open[k], 0};
                if (open[k] == ' ' && open[k - 1] == ',') continue;
                if (append_text(b, c)) return invalid(s, "out of memory");
            }
            if (append_text(b, "\n")) return invalid(s, "out of memory");
        }
    }
    s->plan_text = dupstr(b->buf);
    return s->plan_text ? 0 : invalid(s, "out of memory");
}

/* what Master._build and Master._feedthrough_plan of the Python engine compute */
static int build_plan(mgc_system *s) {
    Build b;
    int u, i, k, rc = -1, nslots = 0;
    char *pending = NULL, *read_done = NULL, *set_done = NULL, *linked = NULL;
    char **stuck = NULL;
    int *ready = NULL, *run = NULL;
    memset(&b, 0, sizeof b);
    free_plan(s);
    b.rd = calloc((size_t)s->nunits + 1, sizeof(int *));
    b.nrd = calloc((size_t)s->nunits + 1, sizeof(int));
    b.items = calloc((size_t)s->nunits + 1, sizeof(Item *));
    b.nitems = calloc((size_t)s->nunits + 1, sizeof(int));
    b.slot_of = calloc((size_t)s->nunits + 1, sizeof(int));
    if (!b.rd || !b.nrd || !b.items || !b.nitems || !b.slot_of) goto oom;
    for (u = 0; u < s->nunits; u++) {
        int nmax = s->nconns + s->nrec + s->nrots + s->nx + 1;
        b.rd[u] = malloc((size_t)nmax * sizeof(int));
        b.items[u] = malloc((size_t)(s->nconns + s->nsignals + 1) * sizeof(Item));
        if (!b.rd[u] || !b.items[u]) goto oom;
    }
    /* reads: link sources, recorded variables, rates of rotating inputs, FMU outputs */
    for (i = 0; i < s->nconns; i++) add_read(&b, s, s->conns[i].src_unit, s->conns[i].src_var);
    for (i = 0; i < s->nrec; i++) add_read(&b, s, s->rec_unit[i], s->rec_var[i]);
    for (i = 0; i < s->nrots; i++) add_read(&b, s, s->rots[i].rate_unit, s->rots[i].rate_var);
    for (i = 0; i < s->nx; i++)
        if (s->x[i].kind == X_OUTPUT) add_read(&b, s, s->x[i].unit, s->x[i].var);
    for (u = 0; u < s->nunits; u++) {
        b.slot_of[u] = nslots;
        nslots += b.nrd[u];
    }
    s->nslots = nslots;
    s->bus = calloc((size_t)nslots + 1, sizeof(double));
    s->slot_unit = malloc(((size_t)nslots + 1) * sizeof(int));
    s->slot_var = malloc(((size_t)nslots + 1) * sizeof(int));
    s->rec_slot = malloc(((size_t)s->nrec + 1) * sizeof(int));
    if (!s->bus || !s->slot_unit || !s->slot_var || !s->rec_slot) goto oom;
    for (u = 0; u < s->nunits; u++)
        for (i = 0; i < b.nrd[u]; i++) {
            s->slot_unit[b.slot_of[u] + i] = u;
            s->slot_var[b.slot_of[u] + i] = b.rd[u][i];
        }
    for (i = 0; i < s->nrec; i++) s->rec_slot[i] = slot(&b, s->rec_unit[i], s->rec_var[i]);
    for (i = 0; i < s->nx; i++)
        if (s->x[i].kind == X_OUTPUT) s->x[i].slot = slot(&b, s->x[i].unit, s->x[i].var);
    /* delay lines: connections that are not ideal */
    s->lines = calloc((size_t)s->nconns + 1, sizeof(Line));
    if (!s->lines) goto oom;
    for (i = 0; i < s->nconns; i++) {
        Conn *c = &s->conns[i];
        if (c->delay == 0 && !c->arrivals) {
            c->line = -1;
            continue;
        }
        c->line = s->nlines;
        s->lines[s->nlines].conn = i;
        s->lines[s->nlines].src_slot = slot(&b, c->src_unit, c->src_var);
        s->nlines++;
    }
    /* the source of each linked input */
    for (i = 0; i < s->nconns; i++) {
        Conn *c = &s->conns[i];
        Item it;
        it.var = c->dst_var;
        it.kind = c->line < 0 ? S_BUS : S_LINE;
        it.idx = c->line < 0 ? slot(&b, c->src_unit, c->src_var) : c->line;
        b.items[c->dst_unit][b.nitems[c->dst_unit]++] = it;
    }
    for (i = 0; i < s->nsignals; i++) {
        Item it;
        it.var = s->signals[i].var;
        it.kind = S_SIGNAL;
        it.idx = i;
        b.items[s->signals[i].unit][b.nitems[s->signals[i].unit]++] = it;
    }
    for (u = 0; u < s->nunits; u++) {
        int j, ndup = 0;
        char names[MGC_MSG];
        size_t len = 0;
        names[0] = 0;
        for (i = 0; i < b.nitems[u]; i++)
            for (j = 0; j < i; j++)
                if (b.items[u][j].var == b.items[u][i].var) {
                    int seen = 0, m;
                    for (m = 0; m < j; m++)
                        if (b.items[u][m].var == b.items[u][i].var) seen = 1;
                    for (m = j + 1; m < i; m++)
                        if (b.items[u][m].var == b.items[u][i].var) seen = 1;
                    if (!seen && len + 80 < sizeof names) {
                        len += (size_t)snprintf(names + len, sizeof names - len, "%s'%.60s'",
                                                ndup ? ", " : "",
                                                s->units[u].vars[b.items[u][i].var].name);
                        ndup++;
                    }
                }
        if (ndup) {
            invalid(s, "component %s: input(s) [%s] are fed twice", s->units[u].name, names);
            goto fail;
        }
    }
    /* the actions */
    {
        int nact = 0;
        for (u = 0; u < s->nunits; u++) nact += 2 * b.nrd[u] + 2;
        nact += s->nrots + 1;
        s->plan = calloc((size_t)nact, sizeof(Action));
        if (!s->plan) goto oom;
    }
    ready = malloc(((size_t)nslots + 1) * sizeof(int));
    run = malloc(((size_t)nslots + 1) * sizeof(int));
    if (!ready || !run) goto oom;
    if (s->jacobi) {
        char *is_linked = calloc((size_t)nslots + 1, 1);
        if (!is_linked) goto oom;
        for (i = 0; i < s->nconns; i++)
            is_linked[slot(&b, s->conns[i].src_unit, s->conns[i].src_var)] = 1;
        for (u = 0; u < s->nunits; u++) {
            int n = 0;
            for (i = 0; i < b.nrd[u]; i++)
                if (is_linked[b.slot_of[u] + i]) run[n++] = b.rd[u][i];
            if (n && plan_get(s, &b, u, run, n)) {
                free(is_linked);
                goto fail;
            }
        }
        s->split = s->nplan;
        for (u = 0; u < s->nunits; u++)
            if (b.nitems[u] && plan_set(s, &b, u)) {
                free(is_linked);
                goto fail;
            }
        for (u = 0; u < s->nunits; u++) {
            int n = 0;
            for (i = 0; i < b.nrd[u]; i++)
                if (!is_linked[b.slot_of[u] + i]) run[n++] = b.rd[u][i];
            if (n && plan_get(s, &b, u, run, n)) {
                free(is_linked);
                goto fail;
            }
        }
        free(is_linked);
    } else {
        int npending = nslots, nset = 0, nsetunits = 0, maxv = 1;
        s->split = 0;
        pending = malloc((size_t)nslots + 1);
        read_done = calloc((size_t)nslots + 1, 1);
        set_done = calloc((size_t)s->nunits + 1, 1);
        for (u = 0; u < s->nunits; u++) {
            if (s->units[u].nvars > maxv) maxv = s->units[u].nvars;
            if (b.nitems[u]) nsetunits++;
        }
        linked = calloc((size_t)s->nunits * (size_t)maxv + 1, 1);
        if (!pending || !read_done || !set_done || !linked) goto oom;
        memset(pending, 1, (size_t)nslots + 1);
        for (u = 0; u < s->nunits; u++)
            for (i = 0; i < b.nitems[u]; i++)
                linked[(size_t)u * (size_t)maxv + (size_t)b.items[u][i].var] = 1;
        while (npending > 0 || nset < nsetunits) {
            int progress = 0;
            for (u = 0; u < s->nunits; u++) {
                int n = 0;
                const char *lk = linked + (size_t)u * (size_t)maxv;
                for (i = 0; i < b.nrd[u]; i++) {
                    const Var *v = &s->units[u].vars[b.rd[u][i]];
                    int waits = 0;
                    ready[i] = 0;
                    if (!pending[b.slot_of[u] + i]) continue;
                    if (!set_done[u]) {
                        if (v->causality == C_OUTPUT && v->ndeps >= 0) {
                            for (k = 0; k < v->ndeps; k++)
                                if (lk[v->deps[k]]) waits = 1;
                        } else {
                            waits = b.nitems[u] > 0; /* every input, all of them linked ones */
                        }
                    }
                    ready[i] = !waits;
                }
                for (i = 0; i < b.nrd[u]; i++) {
                    if (ready[i]) {
                        run[n++] = b.rd[u][i];
                    } else if (n) {
                        if (plan_get(s, &b, u, run, n)) goto fail;
                        n = 0;
                    }
                }
                if (n && plan_get(s, &b, u, run, n)) goto fail;
                for (i = 0; i < b.nrd[u]; i++)
                    if (ready[i]) {
                        pending[b.slot_of[u] + i] = 0;
                        read_done[b.slot_of[u] + i] = 1;
                        npending--;
                        progress = 1;
                    }
            }
            for (u = 0; u < s->nunits; u++) {
                int ok = 1;
                if (!b.nitems[u] || set_done[u]) continue;
                for (i = 0; i < b.nitems[u]; i++) {
                    const Item *it = &b.items[u][i];
                    if (it->kind == S_BUS && !read_done[it->idx]) ok = 0;
                    if (it->kind == S_LINE && s->conns[s->lines[it->idx].conn].delay == 0 &&
                        !read_done[s->lines[it->idx].src_slot])
                        ok = 0;
                }
                if (ok) {
                    if (plan_set(s, &b, u)) goto fail;
                    set_done[u] = 1;
                    nset++;
                    progress = 1;
                }
            }
            if (!progress) {
                int ns = 0;
                size_t len = 0;
                stuck = malloc(((size_t)npending + 1) * sizeof(char *));
                if (!stuck) goto oom;
                for (k = 0; k < nslots; k++)
                    if (pending[k]) {
                        const Unit *un = &s->units[s->slot_unit[k]];
                        const char *vn = un->vars[s->slot_var[k]].name;
                        stuck[ns] = malloc(strlen(un->name) + strlen(vn) + 2);
                        if (!stuck[ns]) goto oom;
                        sprintf(stuck[ns], "%s.%s", un->name, vn);
                        ns++;
                    }
                qsort(stuck, (size_t)ns, sizeof(char *), cmp_str);
                len = (size_t)snprintf(s->message, sizeof s->message,
                                       "algebraic loop of zero-delay direct feedthrough through ");
                for (k = 0; k < ns && len < sizeof s->message; k++)
                    len += (size_t)snprintf(s->message + len, sizeof s->message - len, "%s%s",
                                            k ? ", " : "", stuck[k]);
                for (k = 0; k < ns; k++) free(stuck[k]);
                if (nset < nsetunits && ns == 0) {
                    /* every output is read, yet an input waits: a zero-delay line whose
                     * source is read nowhere cannot happen; report it anyway */
                    snprintf(s->message, sizeof s->message, "internal: inputs wait forever");
                }
                goto fail;
            }
        }
    }
    /* the derivatives of rotating phasor inputs, from the values just read */
    for (i = 0; i < s->nrots; i++) {
        const Rotation *r = &s->rots[i];
        int re = -1, im = -1, j;
        Action *a;
        int vars[2];
        for (j = 0; j < s->nconns; j++) {
            const Conn *c = &s->conns[j];
            if (c->line >= 0 || c->dst_unit != r->unit) continue;
            if (c->dst_var == r->re) re = slot(&b, c->src_unit, c->src_var);
            if (c->dst_var == r->im) im = slot(&b, c->src_unit, c->src_var);
        }
        if (re < 0 || im < 0) {
            invalid(s, "rotating input %s.%s/%s must be fed by zero-delay connections",
                    s->units[r->unit].name, s->units[r->unit].vars[r->re].name,
                    s->units[r->unit].vars[r->im].name);
            goto fail;
        }
        new_action(s, &a);
        a->kind = A_DER;
        a->unit = r->unit;
        a->n = 2;
        a->vr = malloc(2 * sizeof(fmi2ValueReference));
        vars[0] = r->re;
        vars[1] = r->im;
        a->label = names_label("fmi2SetRealInputDerivatives", &s->units[r->unit], vars, 2);
        a->buf = calloc(2, sizeof(double));
        if (!a->vr || !a->label || !a->buf) goto oom;
        a->vr[0] = s->units[r->unit].vars[r->re].vr;
        a->vr[1] = s->units[r->unit].vars[r->im].vr;
        a->rate = slot(&b, r->rate_unit, r->rate_var);
        a->re = re;
        a->im = im;
        a->omega_b = r->omega_b;
    }
    if (make_plan_text(s, &b)) goto fail;
    rc = 0;
    goto done;
oom:
    invalid(s, "out of memory");
fail:
    rc = -1;
done:
    if (b.rd)
        for (u = 0; u < s->nunits; u++) free(b.rd[u]);
    if (b.items)
        for (u = 0; u < s->nunits; u++) free(b.items[u]);
    free(b.rd);
    free(b.nrd);
    free(b.items);
    free(b.nitems);
    free(b.slot_of);
    free(b.buf);
    free(pending);
    free(read_done);
    free(set_done);
    free(linked);
    free(stuck);
    free(ready);
    free(run);
    return rc;
}

int core_replan(mgc_system *s) { return build_plan(s); }

/* ------------------------------------------------------------ whole-system checks */

static int delay_ok(const mgc_system *s, double d) {
    double n = d / s->h;
    return ab(n - core_round(n)) <= 1e-9 * mx(1.0, n);
}

static int check_system(mgc_system *s) {
    int i;
    if (!(s->h > 0)) return invalid(s, "the description has no step");
    if (s->has_stop && !(s->t1 > s->t0))
        return invalid(s, "stop_time = %.17g must be > start_time = %.17g", s->t1, s->t0);
    for (i = 0; i < s->nconns; i++) {
        const Conn *c = &s->conns[i];
        if (!c->arrivals && !delay_ok(s, c->delay))
            return invalid(s, "line %d (connect): connection %s.%s -> %s.%s: delay = %.17g is not "
                              "a multiple of step = %.17g",
                           c->lineno, s->units[c->src_unit].name,
                           s->units[c->src_unit].vars[c->src_var].name, s->units[c->dst_unit].name,
                           s->units[c->dst_unit].vars[c->dst_var].name, c->delay, s->h);
        if (c->arrivals && s->fmu_mode)
            return invalid(s, "line %d (connect): per-packet arrivals need the engine API",
                           c->lineno);
    }
    for (i = 0; i < s->nev; i++) {
        const SetOp *e = &s->ev[i];
        if (e->time < s->t0 - 1e-9 * mx(1.0, ab(s->t0)) ||
            (s->has_stop && e->time > s->t1 + 1e-9 * mx(1.0, ab(s->t1))))
            return invalid(s, "line %d (event): time = %.17g is outside [%.17g, %.17g]", e->line,
                           e->time, s->t0, s->has_stop ? s->t1 : 1e308);
    }
    for (i = 0; i < s->nx; i++) {
        Exposed *x = &s->x[i];
        if (x->kind == X_SCHEDULE) x->integer = s->schedule;
        else if (x->kind == X_LINK_DELAY) x->real = s->link_delay;
        else if (x->kind == X_DELAY) x->real = s->conns[x->conn].delay;
        else continue;
        x->start_real = x->sent_real = x->real;
        x->start_integer = x->sent_integer = x->integer;
    }
    return build_plan(s);
}

/* stable sort of the fixed events by time (insertion: they are nearly sorted) */
static void sort_events(mgc_system *s) {
    int i, j;
    for (i = 1; i < s->nev; i++) {
        SetOp e = s->ev[i];
        for (j = i - 1; j >= 0 && s->ev[j].time > e.time; j--) s->ev[j + 1] = s->ev[j];
        s->ev[j + 1] = e;
    }
}

static double quantize(double t, double q) {
    double k;
    if (!(q > 0)) return t;
    k = m_ceil((t - 1e-9 * q) / q);
    return k * q;
}

/* the arrival of every delivery with the present link delay, and their order */
void core_sort_deliveries(mgc_system *s) {
    int i, j;
    for (i = 0; i < s->ndl; i++)
        s->dl[i].arrival = quantize(s->dl[i].t_send + s->link_delay + s->dl[i].extra,
                                    s->dl[i].quantum);
    for (i = 0; i < s->ndl; i++) s->dl_order[i] = i;
    for (i = 1; i < s->ndl; i++) {
        int k = s->dl_order[i];
        for (j = i - 1; j >= 0; j--) {
            const Delivery *a = &s->dl[s->dl_order[j]], *b = &s->dl[k];
            if (a->arrival > b->arrival || (a->arrival == b->arrival && a->order > b->order))
                s->dl_order[j + 1] = s->dl_order[j];
            else
                break;
        }
        s->dl_order[j + 1] = k;
    }
}

static void free_setop(SetOp *op) {
    free(op->var);
    free(op->real);
    free(op->integer);
    free(op->label);
}

static void free_system(mgc_system *s) {
    int i, v;
    if (!s) return;
    core_free_instances(s);
    free_plan(s);
    for (i = 0; i < s->nunits; i++) {
        Unit *u = &s->units[i];
        for (v = 0; v < u->nvars; v++) {
            free(u->vars[v].name);
            free(u->vars[v].deps);
            free(u->vars[v].dep_names);
        }
        free(u->vars);
        free(u->hash);
        free(u->name);
        free(u->dir);
        free(u->model_id);
        free(u->guid);
        if (u->lib) dlclose(u->lib);
    }
    free(s->units);
    for (i = 0; i < s->nstarts; i++) free_setop(&s->starts[i]);
    free(s->starts);
    for (i = 0; i < s->nev; i++) free_setop(&s->ev[i]);
    free(s->ev);
    for (i = 0; i < s->ndev; i++) free_setop(&s->dev[i]);
    free(s->dev);
    for (i = 0; i < s->nfw; i++) free_setop(&s->fw[i]);
    free(s->fw);
    free(s->dl);
    free(s->dl_order);
    for (i = 0; i < s->nx; i++) free(s->x[i].name);
    free(s->x);
    free(s->conns);
    free(s->signals);
    free(s->rots);
    free(s->rec_unit);
    free(s->rec_var);
    free(s->times);
    free(s->rows);
    free(s->text);
    free(s->blob);
    free(s->base_dir);
    free(s->name);
    free(s->guid);
    free(s->instance_name);
    free(s);
}

mgc_system *core_parse(const char *text, size_t len, const void *blob, size_t blob_len,
                       const char *base_dir, int fmu_mode, char *err, size_t errlen) {
    mgc_system *s = calloc(1, sizeof *s);
    Tokens tk;
    P p;
    int i, rc = -1;
    memset(&tk, 0, sizeof tk);
    if (!s) {
        if (err && errlen) snprintf(err, errlen, "out of memory");
        return NULL;
    }
    s->decimation = 1;
    s->schedule = 1;
    s->fmu_mode = fmu_mode;
    s->t1 = 1e308;
    s->base_dir = dupstr(base_dir ? base_dir : ".");
    s->text = malloc(len + 1);
    if (!s->text || !s->base_dir) {
        invalid(s, "out of memory");
        goto out;
    }
    if (len && memchr(text, 0, len)) {
        invalid(s, "the description holds a NUL byte at offset %ld",
                (long)((const char *)memchr(text, 0, len) - text));
        goto out;
    }
    memcpy(s->text, text, len);
    s->text[len] = 0;
    if (blob && blob_len) {
        s->blob = malloc(blob_len);
        if (!s->blob) {
            invalid(s, "out of memory");
            goto out;
        }
        memcpy(s->blob, blob, blob_len);
        s->blob_len = blob_len;
    }
    if (tokenize(s, s->text, len, &tk)) goto out;
    if (tk.n == 0 || strcmp(tk.lines[0].tok[0], "mgcosim-system") != 0 || tk.lines[0].ntok != 2 ||
        strcmp(tk.lines[0].tok[1], "1") != 0) {
        invalid(s, "line %d: the description must start with 'mgcosim-system 1'",
                tk.n ? tk.lines[0].lineno : 1);
        goto out;
    }
    memset(&p, 0, sizeof p);
    p.s = s;
    p.blob = s->blob;
    p.blob_len = s->blob_len;
    for (i = 1; i < tk.n; i++) {
        p.l = &tk.lines[i];
        if (parse_line(&p)) goto out;
    }
    if (p.in_delivery) {
        invalid(s, "the last delivery misses %d devent lines", p.in_delivery);
        goto out;
    }
    if (resolve_deps(s)) goto out;
    s->dl_order = malloc(((size_t)s->ndl + 1) * sizeof(int));
    if (!s->dl_order) {
        invalid(s, "out of memory");
        goto out;
    }
    if (check_system(s)) goto out;
    sort_events(s);
    core_sort_deliveries(s);
    rc = 0;
out:
    free(tk.lines);
    free(tk.toks);
    if (rc) {
        if (err && errlen) snprintf(err, errlen, "%s", s->message);
        free_system(s);
        return NULL;
    }
    return s;
}

/* ----------------------------------------------------------------- the units */

static void unit_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                        fmi2String category, fmi2String message, ...) {
    Unit *u = env;
    va_list ap;
    (void)instance;
    if (!u) return;
    va_start(ap, message);
    vsnprintf(u->msg, sizeof u->msg, message ? message : "", ap);
    va_end(ap);
    if (u->sys && u->sys->importer && u->sys->importer->logger &&
        (status > fmi2Warning || u->sys->logging)) {
        char safe[2 * MGC_MSG + 256], text[MGC_MSG + 256];
        size_t i, n = 0;
        snprintf(text, sizeof text, "%s: %s", u->name, u->msg);
        for (i = 0; text[i] && n + 2 < sizeof safe; i++) {
            if (text[i] == '%') safe[n++] = '%';
            safe[n++] = text[i];
        }
        safe[n] = 0;
        u->sys->importer->logger(u->sys->importer->componentEnvironment, u->sys->instance_name,
                                 status, category ? category : "logAll", safe);
    }
}

static void *sym(void *lib, const char *name) { return dlsym(lib, name); }

#define LOAD(fp, sym_name)                                                                         \
    do {                                                                                       \
        union {                                                                                \
            void *p;                                                                           \
            __typeof__(fp) f;                                                                  \
        } u_;                                                                                  \
        u_.p = sym(un->lib, sym_name);                                                             \
        if (!u_.p) return invalid(s, "unit %s: %s has no %s", un->name, path, sym_name);           \
        fp = u_.f;                                                                             \
    } while (0)

static void unit_dir(const mgc_system *s, const Unit *un, char *out, size_t n) {
    if (un->dir[0] == '/') snprintf(out, n, "%s", un->dir);
    else snprintf(out, n, "%s/%s", s->base_dir, un->dir);
}

int core_load_units(mgc_system *s) {
    int i;
    for (i = 0; i < s->nunits; i++) {
        Unit *un = &s->units[i];
        char dir[4096], path[4600];
        if (un->lib) continue;
        unit_dir(s, un, dir, sizeof dir);
        snprintf(path, sizeof path, "%s/binaries/%s/%s.so", dir, MGC_PLATFORM, un->model_id);
        un->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
        if (!un->lib) {
            const char *e = dlerror();
            return invalid(s, "unit %s: cannot load %s: %s", un->name, path, e ? e : "?");
        }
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

int core_instantiate(mgc_system *s) {
    int i;
    for (i = 0; i < s->nunits; i++) {
        Unit *un = &s->units[i];
        char dir[4096], uri[13000];
        if (un->c) continue;
        unit_dir(s, un, dir, sizeof dir);
        resource_uri(dir, uri, sizeof uri);
        un->cb.logger = unit_logger;
        un->cb.allocateMemory = calloc;
        un->cb.freeMemory = free;
        un->cb.stepFinished = NULL;
        un->cb.componentEnvironment = un;
        un->msg[0] = 0;
        un->failed = un->fatal = 0;
        {
            double t_ = s->profile ? now_s() : 0;
            un->c = un->instantiate(un->name, fmi2CoSimulation, un->guid, uri, &un->cb, fmi2False,
                                    fmi2False);
            if (s->profile) {
                un->prof_s[K_SETUP] += now_s() - t_;
                un->prof_n[K_SETUP]++;
            }
        }
        if (!un->c) return fmu_failed(s, i, fmi2Error, "fmi2Instantiate");
    }
    s->state = 2;
    return 0;
}

void core_free_instances(mgc_system *s) {
    int i;
    for (i = 0; i < s->nunits; i++) {
        Unit *un = &s->units[i];
        if (!un->c) continue;
        if (!un->fatal) {
            if (!un->terminated) un->terminate(un->c);
            un->free_instance(un->c);
        }
        un->c = NULL;
        un->terminated = 0;
    }
    if (s->state > 1) s->state = 1;
}

static int apply_setop(mgc_system *s, const SetOp *op) {
    Unit *un = &s->units[op->unit];
    fmi2ValueReference vr[64], *vrs = vr;
    fmi2Status st;
    int i, rc = 0;
    if (op->n > 64) {
        vrs = malloc((size_t)op->n * sizeof *vrs);
        if (!vrs) return invalid(s, "out of memory");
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
    if (st > fmi2Warning) rc = fmu_failed(s, op->unit, st, op->label);
    return rc;
}

/* ----------------------------------------------------------------- delay lines */

static int line_push(Line *l, double arrival, double t, double value) {
    Packet *p;
    if (l->count == l->cap) {
        int c = l->cap ? 2 * l->cap : 16, i;
        Packet *q = malloc((size_t)c * sizeof(Packet));
        if (!q) return -1;
        for (i = 0; i < l->count; i++) q[i] = l->q[(l->head + i) % l->cap];
        free(l->q);
        l->q = q;
        l->head = 0;
        l->cap = c;
    }
    p = &l->q[(l->head + l->count) % l->cap];
    p->arrival = arrival;
    p->sent = t;
    p->value = value;
    p->delivered = 0;
    l->count++;
    return 0;
}

static int line_send(mgc_system *s, Line *l, double t, double value) {
    const Conn *c = &s->conns[l->conn];
    double a;
    if (l->has_last && t == l->last_sent) {
        Packet *last;
        if (l->last_lost) return 0;
        last = l->count ? &l->q[(l->head + l->count - 1) % l->cap] : NULL;
        if (last && last->sent == t && !last->delivered) last->value = value;
        else if (l->held_sent == t) l->held = value;
        return 0;
    }
    l->has_last = 1;
    l->last_sent = t;
    if (c->arrivals) {
        if (!l->arr || s->gi >= l->narr)
            return invalid(s, "connection %d: no arrival time for point %ld", l->conn + 1, s->gi);
        a = l->arr[s->gi];
        l->last_lost = a != a;
        if (l->last_lost) return 0;
    } else {
        l->last_lost = 0;
        a = quantize(t + c->delay + 0.0, c->quantum);
    }
    if (line_push(l, a, t, value)) return invalid(s, "out of memory");
    return 0;
}

static double line_receive(mgc_system *s, Line *l, double t) {
    const int monotone = !s->conns[l->conn].arrivals;
    double lim = t + 1e-9 * mx(1.0, ab(t));
    int i;
    for (i = 0; i < l->count; i++) {
        Packet *p = &l->q[(l->head + i) % l->cap];
        if (p->delivered) continue;
        if (p->arrival <= lim) {
            if (p->sent > l->held_sent) {
                l->held = p->value;
                l->held_sent = p->sent;
            }
            p->delivered = 1;
        } else if (monotone) {
            break;
        }
    }
    while (l->count && l->q[l->head].delivered) {
        l->head = (l->head + 1) % l->cap;
        l->count--;
    }
    return l->held;
}

static void line_reset(Line *l, double held) {
    l->held = held;
    l->held_sent = -1e308 * 10; /* -inf */
    l->has_last = 0;
    l->last_lost = 0;
    l->count = 0;
    l->head = 0;
}

/* ----------------------------------------------------------------- signals */

static double signal_at(Signal *g, double t) {
    long c = g->cursor;
    if (c >= g->n) c = g->n - 1;
    if (c < 0) c = 0;
    while (c > 0 && g->t[c] > t) c--;
    while (c + 1 < g->n && g->t[c + 1] <= t) c++;
    g->cursor = c;
    if (t == g->t[c]) return g->v[c];
    if (t < g->t[0]) return g->v[0];
    if (c + 1 >= g->n) return g->v[g->n - 1];
    return g->v[c] + (g->v[c + 1] - g->v[c]) * ((t - g->t[c]) / (g->t[c + 1] - g->t[c]));
}

/* ---------------------------------------------------------------- one point */

static int act(mgc_system *s, Action *a) {
    Unit *un = &s->units[a->unit];
    fmi2Status st;
    int i;
    if (a->kind == A_GET) {
        TIMED(s, un, K_GET, st, un->get_real(un->c, a->vr, (size_t)a->n, s->bus + a->slot0));
        CHECK(s, a->unit, st, a->label);
        for (i = 0; i < a->nsend; i++) {
            Line *l = &s->lines[a->send[i]];
            if (line_send(s, l, s->t, s->bus[l->src_slot])) return -1;
        }
    } else if (a->kind == A_SET) {
        for (i = 0; i < a->n; i++) {
            if (a->src_kind[i] == S_BUS) a->buf[i] = s->bus[a->src[i]];
            else if (a->src_kind[i] == S_LINE) a->buf[i] = line_receive(s, &s->lines[a->src[i]], s->t);
            else a->buf[i] = signal_at(&s->signals[a->src[i]], s->t);
        }
        TIMED(s, un, K_SET, st, un->set_real(un->c, a->vr, (size_t)a->n, a->buf));
        CHECK(s, a->unit, st, a->label);
    } else {
        static const fmi2Integer order[2] = {1, 1};
        double w = a->omega_b * s->bus[a->rate];
        a->buf[0] = -w * s->bus[a->im];
        a->buf[1] = w * s->bus[a->re];
        TIMED(s, un, K_DER, st, un->set_derivatives(un->c, a->vr, 2, order, a->buf));
        CHECK(s, a->unit, st, a->label);
    }
    return 0;
}

/* the events due at t: fixed events and deliveries in the order of a stable sort by time
 * (fixed events first at equal times), then the values an importer set */
static int apply_due(mgc_system *s, double t) {
    double lim = t + 1e-9 * mx(1.0, ab(t));
    int i;
    if (s->schedule) {
        for (;;) {
            int fix = s->fe < s->nev && s->ev[s->fe].time <= lim;
            int del = 0;
            const Delivery *d = NULL;
            while (s->fd < s->ndl && s->dl[s->dl_order[s->fd]].done) s->fd++;
            if (s->fd < s->ndl) {
                d = &s->dl[s->dl_order[s->fd]];
                del = d->arrival <= lim;
            }
            if (fix && del) fix = s->ev[s->fe].time <= d->arrival;
            if (fix) {
                if (apply_setop(s, &s->ev[s->fe++])) return -1;
            } else if (del) {
                Delivery *dd = &s->dl[s->dl_order[s->fd++]];
                dd->done = 1;
                for (i = 0; i < dd->nev; i++)
                    if (apply_setop(s, &s->dev[dd->first + i])) return -1;
            } else {
                break;
            }
        }
    }
    for (i = 0; i < s->nfw; i++) {
        int rc = apply_setop(s, &s->fw[i]);
        if (rc) {
            int j;
            for (j = 0; j < s->nfw; j++) free_setop(&s->fw[j]);
            s->nfw = 0;
            return rc;
        }
    }
    for (i = 0; i < s->nfw; i++) free_setop(&s->fw[i]);
    s->nfw = 0;
    return 0;
}

static int evaluate(mgc_system *s, int events) {
    int i;
    for (i = 0; i < s->split; i++)
        if (act(s, &s->plan[i])) return -1;
    if (events && apply_due(s, s->t)) return -1;
    for (i = s->split; i < s->nplan; i++)
        if (act(s, &s->plan[i])) return -1;
    return 0;
}

static int recorded(const mgc_system *s, double t) {
    double k = core_round((t - s->t0) / s->h);
    if (!(ab(t - (s->t0 + k * s->h)) <= 1e-9 * s->h)) return 0;
    return (long long)k % s->decimation == 0;
}

static int record(mgc_system *s) {
    int i;
    if (s->fmu_mode || !recorded(s, s->t)) return 0;
    if (s->nrows == s->caprows) {
        long c = s->caprows ? 2 * s->caprows : 1024;
        double *t = realloc(s->times, (size_t)c * sizeof(double));
        double *r;
        if (!t) return invalid(s, "out of memory");
        s->times = t;
        r = realloc(s->rows, (size_t)c * (size_t)(s->nrec ? s->nrec : 1) * sizeof(double));
        if (!r) return invalid(s, "out of memory");
        s->rows = r;
        s->caprows = c;
    }
    s->times[s->nrows] = s->t;
    for (i = 0; i < s->nrec; i++) s->rows[s->nrows * s->nrec + i] = s->bus[s->rec_slot[i]];
    s->nrows++;
    return 0;
}

/* ---------------------------------------------------------------- the grid */

/* the regular point k: on an integer-nanosecond clock when h and t0 are whole nanoseconds */
double core_regular(const mgc_system *s, long k) {
    double hn = s->h * 1e9, t0n = s->t0 * 1e9;
    if (ab(hn - core_round(hn)) <= 1e-6 * hn && ab(t0n - core_round(t0n)) <= 1e-6)
        return (double)((long long)core_round(t0n) + (long long)core_round(hn) * (long long)k) / 1e9;
    return s->t0 + s->h * (double)k;
}

static void grid_reset(mgc_system *s) {
    s->g_k = 0;
    s->g_first = 1;
    s->g_t1_done = 0;
    s->g_prev = s->t0;
    s->g_ev = 0;
}

/* The next communication point, as Master._time_grid computes them: the union of the
 * regular points, the stop time and the event times in (t0, t1), sorted, each dropped that is
 * within 1e-9 h of the point before it in the union.  Returns NaN after the last. */
double core_next_point(mgc_system *s, int peek) {
    double tol = 1e-9 * s->h;
    long n_reg = s->has_stop ? (long)m_floor((s->t1 - s->t0) / s->h + 1e-9) : LONG_MAX;
    long k0 = s->g_k;
    double prev0 = s->g_prev;
    int first0 = s->g_first, t1d0 = s->g_t1_done, ev0 = s->g_ev;
    double out = 0.0 / 0.0;
    for (;;) {
        double c = 1e308, e;
        int which = -1, i;
        if (s->g_k <= n_reg) {
            c = core_regular(s, s->g_k);
            which = 0;
        }
        if (s->has_stop && !s->g_t1_done) {
            if (core_regular(s, n_reg) < s->t1 - 1e-9 * s->h) {
                if (s->t1 < c) {
                    c = s->t1;
                    which = 1;
                }
            } else {
                s->g_t1_done = 1;
            }
        }
        if (s->schedule) {
            while (s->g_ev < s->nev && !(s->ev[s->g_ev].time > s->g_prev || s->g_first)) s->g_ev++;
            if (s->g_ev < s->nev) {
                e = s->ev[s->g_ev].time;
                if (e > s->t0 && e < s->t1 && e < c) {
                    c = e;
                    which = 2;
                } else if (!(e > s->t0)) {
                    s->g_ev++;
                    continue;
                }
            }
            for (i = 0; i < s->ndl; i++) {
                e = s->dl[i].arrival;
                if (s->dl[i].done || !(e > s->g_prev) || !(e > s->t0) || !(e < s->t1)) continue;
                if (e < c) {
                    c = e;
                    which = 3;
                }
            }
        }
        if (which < 0) break;
        if (which == 0) s->g_k++;
        else if (which == 1) s->g_t1_done = 1;
        else if (which == 2) s->g_ev++;
        if (s->g_first) {
            s->g_first = 0;
            s->g_prev = c;
            out = c;
            break;
        }
        if (c - s->g_prev > tol) {
            s->g_prev = c;
            out = c;
            break;
        }
        s->g_prev = c;
    }
    if (peek) {
        s->g_k = k0;
        s->g_prev = prev0;
        s->g_first = first0;
        s->g_t1_done = t1d0;
        s->g_ev = ev0;
    }
    return out;
}

/* ------------------------------------------------------------------ the run */

void core_reset_run(mgc_system *s) {
    int i;
    s->t = s->t0;
    s->gi = 0;
    s->steps = 0;
    s->fe = s->fd = 0;
    for (i = 0; i < s->ndl; i++) s->dl[i].done = 0;
    for (i = 0; i < s->nsignals; i++) s->signals[i].cursor = 0;
    s->nrows = 0;
    s->err_set = 0;
    grid_reset(s);
    core_next_point(s, 0); /* the first point is t0 itself */
}

int core_enter_init(mgc_system *s) {
    int u, i;
    fmi2Status st;
    core_reset_run(s);
    for (u = 0; u < s->nunits; u++) {
        Unit *un = &s->units[u];
        TIMED(s, un, K_SETUP, st, un->setup_experiment(un->c, fmi2False, 0.0, s->t0, fmi2False, 0.0));
        CHECK(s, u, st, "fmi2SetupExperiment");
        for (i = 0; i < s->nstarts; i++)
            if (s->starts[i].unit == u && apply_setop(s, &s->starts[i])) return -1;
        /* system FMU parameters and inputs set before initialization */
        for (i = 0; i < s->nx; i++) {
            Exposed *x = &s->x[i];
            if ((x->kind == X_PARAMETER || x->kind == X_INPUT) && x->unit == u &&
                (x->real != x->sent_real || x->integer != x->sent_integer)) {
                if (core_apply_now(s, u, x->var, x->type, x->real, x->integer)) return -1;
                x->sent_real = x->real;
                x->sent_integer = x->integer;
            }
        }
        TIMED(s, un, K_SETUP, st, un->enter_init(un->c));
        CHECK(s, u, st, "fmi2EnterInitializationMode");
    }
    s->state = 3;
    /* the events at t0, then a plain read of everything (it sends nothing) */
    if (apply_due(s, s->t0)) return -1;
    for (u = 0; u < s->nunits; u++) {
        /* one get per unit of all its reads */
        int n = 0, first = -1, k;
        for (k = 0; k < s->nslots; k++)
            if (s->slot_unit[k] == u) {
                if (first < 0) first = k;
                n++;
            }
        if (n) {
            Unit *un = &s->units[u];
            fmi2ValueReference vr[256], *vrs = vr;
            int vars[256], *vv = vars;
            char *label;
            if (n > 256) {
                vrs = malloc((size_t)n * sizeof *vrs);
                vv = malloc((size_t)n * sizeof *vv);
                if (!vrs || !vv) {
                    free(vrs == vr ? NULL : vrs);
                    free(vv == vars ? NULL : vv);
                    return invalid(s, "out of memory");
                }
            }
            for (k = 0; k < n; k++) {
                vv[k] = s->slot_var[first + k];
                vrs[k] = un->vars[vv[k]].vr;
            }
            TIMED(s, un, K_GET, st, un->get_real(un->c, vrs, (size_t)n, s->bus + first));
            if (st > fmi2Warning) {
                label = names_label("fmi2GetReal", un, vv, n);
                fmu_failed(s, u, st, label ? label : "fmi2GetReal");
                free(label);
            }
            if (vrs != vr) free(vrs);
            if (vv != vars) free(vv);
            if (st > fmi2Warning) return -1;
        }
    }
    return 0;
}

int core_exit_init(mgc_system *s) {
    int u, i;
    fmi2Status st;
    if (s->nfw) {
        /* values an importer set in initialization mode */
        if (apply_due(s, s->t0)) return -1;
    }
    for (i = 0; i < s->nlines; i++) line_reset(&s->lines[i], s->bus[s->lines[i].src_slot]);
    /* the initial values propagate through the links (twice: feedthrough chains) */
    for (i = 0; i < 2; i++)
        if (evaluate(s, 0)) return -1;
    for (u = 0; u < s->nunits; u++) {
        Unit *un = &s->units[u];
        TIMED(s, un, K_SETUP, st, un->exit_init(un->c));
        CHECK(s, u, st, "fmi2ExitInitializationMode");
    }
    s->state = 4;
    if (evaluate(s, 1)) return -1;
    return record(s);
}

int core_evaluate_now(mgc_system *s) { return evaluate(s, 1); }

int core_step(mgc_system *s) {
    double t_next = core_next_point(s, 0), h;
    int u;
    fmi2Status st;
    if (t_next != t_next) return MGC_FINISHED;
    h = t_next - s->t;
    for (u = 0; u < s->nunits; u++) {
        Unit *un = &s->units[u];
        TIMED(s, un, K_STEP, st, un->do_step(un->c, s->t, h, fmi2True));
        CHECK(s, u, st, "fmi2DoStep");
    }
    s->steps++;
    s->t = t_next;
    s->gi++;
    if (evaluate(s, 1) || record(s)) return -1;
    return MGC_OK;
}

/* set a unit's variable at once (one FMI call) */
int core_apply_now(mgc_system *s, int unit, int var, int type, double real, int integer) {
    SetOp op;
    int v = var, rc;
    memset(&op, 0, sizeof op);
    op.unit = unit;
    op.type = type;
    op.n = 1;
    op.var = &v;
    op.real = &real;
    op.integer = &integer;
    if (make_label(s, &op)) return -1;
    rc = apply_setop(s, &op);
    free(op.label);
    return rc;
}

/* set a unit's variable at the next communication point's events */
int core_forward(mgc_system *s, int unit, int var, int type, double real, int integer) {
    SetOp *op;
    if (GROW(s->fw, s->nfw, s->capfw)) return invalid(s, "out of memory");
    op = &s->fw[s->nfw];
    memset(op, 0, sizeof *op);
    op->unit = unit;
    op->type = type;
    op->n = 1;
    op->var = malloc(sizeof(int));
    op->real = malloc(sizeof(double));
    op->integer = malloc(sizeof(int));
    if (!op->var || !op->real || !op->integer) {
        free_setop(op);
        return invalid(s, "out of memory");
    }
    op->var[0] = var;
    op->real[0] = real;
    op->integer[0] = integer;
    s->nfw++;
    return make_label(s, op);
}

/* --------------------------------------------------------------- engine API */

MGC_API mgc_system *mgc_create(const char *text, size_t text_len, const void *blob,
                               size_t blob_len, const char *base_dir, char *err, size_t errlen) {
    if (!text) {
        if (err && errlen) snprintf(err, errlen, "no description");
        return NULL;
    }
    return core_parse(text, text_len, blob, blob_len, base_dir, 0, err, errlen);
}

MGC_API void mgc_free(mgc_system *s) { free_system(s); }

MGC_API const char *mgc_message(const mgc_system *s) { return s ? s->message : ""; }

MGC_API const char *mgc_plan(const mgc_system *s) { return s && s->plan_text ? s->plan_text : ""; }

MGC_API long mgc_grid(mgc_system *s, double *out, long cap) {
    long n = 0;
    double t;
    if (!s || !s->has_stop) {
        if (s) invalid(s, "the grid needs a stop_time");
        return -1;
    }
    grid_reset(s);
    for (;;) {
        t = core_next_point(s, 0);
        if (t != t) break;
        if (out && n < cap) out[n] = t;
        n++;
        if (n > MAX_COUNT * 10) break;
    }
    grid_reset(s);
    return n;
}

MGC_API int mgc_set_arrivals(mgc_system *s, int k, const double *arrival, long n) {
    int i, m = -1;
    if (!s) return MGC_INVALID;
    for (i = 0; i < s->nlines; i++)
        if (s->conns[s->lines[i].conn].arrivals && ++m == k) {
            Line *l = &s->lines[i];
            free(l->arr);
            l->arr = malloc((size_t)(n > 0 ? n : 1) * sizeof(double));
            if (!l->arr) return invalid(s, "out of memory"), MGC_INVALID;
            memcpy(l->arr, arrival, (size_t)n * sizeof(double));
            l->narr = n;
            return MGC_OK;
        }
    invalid(s, "there is no arrivals line %d", k);
    return MGC_INVALID;
}

MGC_API void mgc_set_profile(mgc_system *s, int on) {
    if (s) s->profile = on != 0;
}

static int status_of(mgc_system *s) { return s->err_set ? MGC_FMU_ERROR : MGC_INVALID; }

MGC_API int mgc_start(mgc_system *s) {
    int i;
    if (!s) return MGC_INVALID;
    if (s->state != 0) return invalid(s, "mgc_start: already started"), MGC_INVALID;
    if (!s->has_stop) return invalid(s, "the run needs a stop_time"), MGC_INVALID;
    for (i = 0; i < s->nlines; i++) {
        const Line *l = &s->lines[i];
        if (s->conns[l->conn].arrivals && !l->arr)
            return invalid(s, "connection %d has no arrival times", l->conn + 1), MGC_INVALID;
    }
    if (core_load_units(s)) return MGC_INVALID;
    s->state = 1;
    s->t = s->t0;
    if (core_instantiate(s) || core_enter_init(s) || core_exit_init(s)) return status_of(s);
    return MGC_OK;
}

MGC_API int mgc_advance(mgc_system *s, long max_steps, long *done) {
    long k;
    int rc = MGC_OK;
    if (done) *done = 0;
    if (!s || s->state != 4) {
        if (s && s->state == 5) return MGC_FINISHED;
        if (s) invalid(s, "mgc_advance: not started");
        return MGC_INVALID;
    }
    for (k = 0; k < max_steps; k++) {
        rc = core_step(s);
        if (rc == MGC_FINISHED) {
            s->state = 5;
            break;
        }
        if (rc) {
            rc = status_of(s);
            break;
        }
        if (done) (*done)++;
    }
    if (rc == MGC_OK && s->state == 4 && core_next_point(s, 1) != core_next_point(s, 1)) {
        s->state = 5;
        rc = MGC_FINISHED;
    }
    return rc;
}

MGC_API void mgc_stop(mgc_system *s) {
    if (s) core_free_instances(s);
}

MGC_API long mgc_steps(const mgc_system *s) { return s ? s->steps : 0; }
MGC_API long mgc_rows(const mgc_system *s) { return s ? s->nrows : 0; }
MGC_API int mgc_columns(const mgc_system *s) { return s ? s->nrec : 0; }
MGC_API const double *mgc_times(const mgc_system *s) { return s ? s->times : NULL; }
MGC_API const double *mgc_values(const mgc_system *s) { return s ? s->rows : NULL; }

MGC_API int mgc_error_info(const mgc_system *s, const char **unit, const char **call,
                           double *time, int *status, const char **message) {
    if (!s || !s->err_set) return 0;
    if (unit) *unit = s->err_unit;
    if (call) *call = s->err_call;
    if (time) *time = s->err_time;
    if (status) *status = s->err_status;
    if (message) *message = s->err_msg;
    return 1;
}

MGC_API double mgc_profile(const mgc_system *s, int u, int kind, long *calls) {
    double sec = 0;
    long n = 0;
    int i, k;
    if (!s) return 0;
    for (i = 0; i < s->nunits; i++) {
        if (u >= 0 && i != u) continue;
        for (k = 0; k < K_NKINDS; k++) {
            if (kind >= 0 && k != kind) continue;
            sec += s->units[i].prof_s[k];
            n += s->units[i].prof_n[k];
        }
    }
    if (calls) *calls = n;
    return sec;
}

/* the time one empty timed region measures (what profiling adds to each call's time) */
MGC_API double mgc_timer_cost(void) {
    double acc = 0, t;
    int i;
    for (i = 0; i < 100000; i++) {
        t = now_s();
        acc += now_s() - t;
    }
    return acc / 100000;
}

MGC_API int mgc_units(const mgc_system *s) { return s ? s->nunits : 0; }
MGC_API const char *mgc_unit_name(const mgc_system *s, int u) {
    return (s && u >= 0 && u < s->nunits) ? s->units[u].name : "";
}
