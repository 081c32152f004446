/* The call plan of one communication point (Jacobi or feedthrough), from ModelStructure. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mgcore_impl.h"

/* the source of a unit input: a bus slot (S_BUS), a delay line (S_LINE) or a signal */
typedef struct {
    int var, kind, idx;
} Item;

void core_free_plan(mgc_system *s) {
    int i;
    for (i = 0; i < s->nplan; i++) {
        Action *a = &s->plan[i];
        free(a->vr);
        free(a->send);
        free(a->src_kind);
        free(a->src);
        free(a->buf);
        free(a->label);
        free(a->order);
        free(a->xsrc);
        free(a->xrate);
        free(a->xomega);
        free(a->xperiod);
        free(a->u);
        free(a->du);
        free(a->last.u);
        free(a->last.rate);
        free(a->last.j);
        free(a->prev.u);
        free(a->prev.rate);
        free(a->prev.j);
        core_calls_free(&a->calls);
    }
    for (i = 0; i < s->nunits; i++) {
        free(s->units[i].ders);
        s->units[i].ders = NULL;
        s->units[i].nders = 0;
    }
    free(s->plan);
    s->plan = NULL;
    s->nplan = 0;
    for (i = 0; i < s->nlines; i++) {
        free(s->lines[i].q);
        free(s->lines[i].arr);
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
    s->nslots = s->nlate = 0;
    free(s->plan_text);
    s->plan_text = NULL;
}

/* the planner's scratch */
typedef struct {
    int **rd; /* reads per unit: var indices */
    int *nrd;
    Item **items; /* inputs per unit, with their sources */
    int *nitems;
    int *slot_of; /* per unit: first slot */
    int *ready, *run; /* per read of one unit: can be read now; a run of them */
    int *late_of;     /* per slot: its second slot (record_point after-inputs) or -1 */
    char *buf; /* the plan's text */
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
char *core_names_label(const char *call, const Unit *u, const int *vars, int n) {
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

/* FMI 2.0 Reals only: one fmi2GetReal or fmi2SetReal straight from or into the bus (else
 * typed calls: orchestrator.cosim.master._Get and _Set decide the same) */
static int fast(const Unit *un, const int *vars, int n) {
    int i;
    if (un->version != 2) return 0;
    for (i = 0; i < n; i++)
        if (un->vars[vars[i]].type != T_REAL) return 0;
    return 1;
}

/* the action's calls: one fmi2GetReal/SetReal of vr, or the typed calls */
static int plan_calls(mgc_system *s, Action *a, const int *vars, int set) {
    const Unit *un = &s->units[a->unit];
    int i;
    a->fast = fast(un, vars, a->n);
    a->vr = malloc((size_t)a->n * sizeof(fmi2ValueReference));
    a->label = core_names_label(a->fast ? (set ? "fmi2SetReal" : "fmi2GetReal")
                                        : (set ? "set" : "get"),
                                un, vars, a->n);
    if (!a->vr || !a->label) return core_invalid(s, "out of memory");
    for (i = 0; i < a->n; i++) a->vr[i] = un->vars[vars[i]].vr;
    return a->fast ? 0 : core_calls_build(s, a->unit, vars, a->n, set, &a->calls);
}

/* read vars of unit u into the bus from slot0 (-1: their own slots, which must be
 * contiguous); the lines fed by them are sent (not from a second slot) */
static int plan_get(mgc_system *s, Build *b, int u, const int *vars, int n, int slot0) {
    Action *a;
    int i, k, first = slot0 >= 0 ? slot0 : slot(b, u, vars[0]);
    const Unit *un = &s->units[u];
    for (i = 0; slot0 < 0 && i < n; i++)
        if (slot(b, u, vars[i]) != first + i)
            return core_invalid(s, "internal: the reads of %s are not contiguous", un->name);
    new_action(s, &a);
    a->kind = A_GET;
    a->unit = u;
    a->n = n;
    a->slot0 = first;
    a->send = malloc((size_t)(s->nlines + 1) * sizeof(int));
    if (!a->send) return core_invalid(s, "out of memory");
    if (plan_calls(s, a, vars, 0)) return -1;
    for (k = 0; slot0 < 0 && k < s->nlines; k++)
        if (s->lines[k].src_slot >= first && s->lines[k].src_slot < first + n)
            a->send[a->nsend++] = k;
    return 0;
}

static int plan_set(mgc_system *s, Build *b, int u) {
    Action *a;
    int i, rc, n = b->nitems[u];
    int *vars = malloc((size_t)n * sizeof(int));
    if (!vars) return core_invalid(s, "out of memory");
    for (i = 0; i < n; i++) vars[i] = b->items[u][i].var;
    new_action(s, &a);
    a->kind = A_SET;
    a->unit = u;
    a->n = n;
    a->src_kind = malloc((size_t)n * sizeof(int));
    a->src = malloc((size_t)n * sizeof(int));
    a->buf = calloc((size_t)n, sizeof(double));
    rc = !a->src_kind || !a->src || !a->buf ? core_invalid(s, "out of memory")
                                            : plan_calls(s, a, vars, 1);
    free(vars);
    if (rc) return -1;
    for (i = 0; i < n; i++) {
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
    static const char *const kinds[] = {"get", "set", "der"};
    b->blen = 0;
    if (append_text(b, "")) return core_invalid(s, "out of memory");
    for (i = 0; i <= s->nplan; i++) {
        if (i == s->split && append_text(b, "events\n")) return core_invalid(s, "out of memory");
        if (i == s->nplan) break;
        {
            const Action *a = &s->plan[i];
            const Unit *un = &s->units[a->unit];
            const char *open = strchr(a->label, '(');
            if (append_text(b, kinds[a->kind]) || append_text(b, " ") ||
                append_text(b, un->name) || append_text(b, " "))
                return core_invalid(s, "out of memory");
            /* the names, comma separated without spaces */
            for (k = 1; open && open[k] && open[k + 1]; k++) {
                char c[2] = {open[k], 0};
                if (open[k] == ' ' && open[k - 1] == ',') continue;
                if (append_text(b, c)) return core_invalid(s, "out of memory");
            }
            if (append_text(b, "\n")) return core_invalid(s, "out of memory");
        }
    }
    s->plan_text = core_strdup(b->buf);
    return s->plan_text ? 0 : core_invalid(s, "out of memory");
}

static int oom(mgc_system *s) { return core_invalid(s, "out of memory"); }

static int build_alloc(mgc_system *s, Build *b) {
    int u;
    b->rd = calloc((size_t)s->nunits + 1, sizeof(int *));
    b->nrd = calloc((size_t)s->nunits + 1, sizeof(int));
    b->items = calloc((size_t)s->nunits + 1, sizeof(Item *));
    b->nitems = calloc((size_t)s->nunits + 1, sizeof(int));
    b->slot_of = calloc((size_t)s->nunits + 1, sizeof(int));
    if (!b->rd || !b->nrd || !b->items || !b->nitems || !b->slot_of) return oom(s);
    for (u = 0; u < s->nunits; u++) {
        int nmax = s->nconns + s->nrec + s->nrots + s->nx + 1;
        b->rd[u] = malloc((size_t)nmax * sizeof(int));
        b->items[u] = malloc((size_t)(s->nconns + s->nsignals + 1) * sizeof(Item));
        if (!b->rd[u] || !b->items[u]) return oom(s);
    }
    return 0;
}

static void build_free(Build *b, int nunits) {
    int u;
    if (b->rd)
        for (u = 0; u < nunits; u++) free(b->rd[u]);
    if (b->items)
        for (u = 0; u < nunits; u++) free(b->items[u]);
    free(b->rd);
    free(b->nrd);
    free(b->items);
    free(b->nitems);
    free(b->slot_of);
    free(b->ready);
    free(b->run);
    free(b->late_of);
    free(b->buf);
}

/* the bus: one slot per variable read (link sources, recorded variables, rates of rotating
 * inputs, FMU outputs), each unit's slots contiguous */
static int plan_reads(mgc_system *s, Build *b) {
    int u, i, nslots = 0;
    for (i = 0; i < s->nconns; i++) add_read(b, s, s->conns[i].src_unit, s->conns[i].src_var);
    for (i = 0; i < s->nrec; i++) add_read(b, s, s->rec_unit[i], s->rec_var[i]);
    for (i = 0; i < s->nrots; i++) add_read(b, s, s->rots[i].rate_unit, s->rots[i].rate_var);
    for (i = 0; i < s->nx; i++)
        if (s->x[i].kind == X_OUTPUT) add_read(b, s, s->x[i].unit, s->x[i].var);
    for (u = 0; u < s->nunits; u++) {
        b->slot_of[u] = nslots;
        nslots += b->nrd[u];
    }
    s->nslots = nslots;
    s->nlate = 0;
    b->late_of = malloc(((size_t)nslots + 1) * sizeof(int));
    if (!b->late_of) return oom(s);
    for (i = 0; i < nslots; i++) b->late_of[i] = -1;
    if (s->jacobi && s->record_point == RP_AFTER_INPUTS) {
        /* the recorded link sources are read again after the inputs are set, into slots of
         * their own after the others (the links keep the values read before) */
        char *linked = calloc((size_t)nslots + 1, 2), *rec = linked + nslots + 1;
        if (!linked) return oom(s);
        for (i = 0; i < s->nconns; i++)
            linked[slot(b, s->conns[i].src_unit, s->conns[i].src_var)] = 1;
        for (i = 0; i < s->nrec; i++) rec[slot(b, s->rec_unit[i], s->rec_var[i])] = 1;
        for (i = 0; i < nslots; i++)
            if (linked[i] && rec[i]) b->late_of[i] = nslots + s->nlate++;
        free(linked);
    }
    s->bus = calloc((size_t)(nslots + s->nlate) + 1, sizeof(double));
    s->slot_unit = malloc(((size_t)nslots + 1) * sizeof(int));
    s->slot_var = malloc(((size_t)nslots + 1) * sizeof(int));
    s->rec_slot = malloc(((size_t)s->nrec + 1) * sizeof(int));
    if (!s->bus || !s->slot_unit || !s->slot_var || !s->rec_slot) return oom(s);
    for (u = 0; u < s->nunits; u++)
        for (i = 0; i < b->nrd[u]; i++) {
            s->slot_unit[b->slot_of[u] + i] = u;
            s->slot_var[b->slot_of[u] + i] = b->rd[u][i];
        }
    for (i = 0; i < s->nrec; i++) {
        int k = slot(b, s->rec_unit[i], s->rec_var[i]);
        s->rec_slot[i] = b->late_of[k] >= 0 ? b->late_of[k] : k;
    }
    for (i = 0; i < s->nx; i++)
        if (s->x[i].kind == X_OUTPUT) s->x[i].slot = slot(b, s->x[i].unit, s->x[i].var);
    return 0;
}

/* delay lines: the connections that are not ideal */
static int plan_lines(mgc_system *s, Build *b) {
    int i;
    s->lines = calloc((size_t)s->nconns + 1, sizeof(Line));
    if (!s->lines) return oom(s);
    for (i = 0; i < s->nconns; i++) {
        Conn *c = &s->conns[i];
        if (c->delay == 0 && !c->arrivals) {
            c->line = -1;
            continue;
        }
        c->line = s->nlines;
        s->lines[s->nlines].conn = i;
        s->lines[s->nlines].src_slot = slot(b, c->src_unit, c->src_var);
        s->nlines++;
    }
    return 0;
}

/* the source of each linked input and each signal input; an input fed twice is refused
 * (linear: a count per variable, its second source names it) */
static int plan_sources(mgc_system *s, Build *b) {
    int u, i, maxv = 1, rc = 0;
    int *count;
    for (i = 0; i < s->nconns; i++) {
        Conn *c = &s->conns[i];
        Item it;
        it.var = c->dst_var;
        it.kind = c->line < 0 ? S_BUS : S_LINE;
        it.idx = c->line < 0 ? slot(b, c->src_unit, c->src_var) : c->line;
        b->items[c->dst_unit][b->nitems[c->dst_unit]++] = it;
    }
    for (i = 0; i < s->nsignals; i++) {
        Item it;
        it.var = s->signals[i].var;
        it.kind = S_SIGNAL;
        it.idx = i;
        b->items[s->signals[i].unit][b->nitems[s->signals[i].unit]++] = it;
    }
    for (u = 0; u < s->nunits; u++)
        if (s->units[u].nvars > maxv) maxv = s->units[u].nvars;
    count = calloc((size_t)maxv, sizeof(int));
    if (!count) return oom(s);
    for (u = 0; u < s->nunits && !rc; u++) {
        const Item *items = b->items[u];
        int ndup = 0;
        char names[MGC_MSG];
        size_t len = 0;
        names[0] = 0;
        for (i = 0; i < b->nitems[u]; i++) count[items[i].var] = 0;
        for (i = 0; i < b->nitems[u]; i++)
            if (count[items[i].var]++ == 1 && len + 80 < sizeof names) {
                len += (size_t)snprintf(names + len, sizeof names - len, "%s'%.60s'",
                                        ndup ? ", " : "", s->units[u].vars[items[i].var].name);
                ndup++;
            }
        if (ndup)
            rc = core_invalid(s, "component %s: input(s) [%s] are fed twice", s->units[u].name,
                              names);
    }
    free(count);
    return rc;
}

/* the reads of each unit whose slot is (linked = 1) or is not (0) a link source, or all of
 * them (2); or (3) the second reads of recorded link sources, into their own slots */
static int jacobi_gets(mgc_system *s, Build *b, const char *is_linked, int linked) {
    int u, i;
    for (u = 0; u < s->nunits; u++) {
        int n = 0, first = -1;
        for (i = 0; i < b->nrd[u]; i++) {
            int k = b->slot_of[u] + i;
            if (linked == 3 ? b->late_of[k] >= 0 : linked == 2 || is_linked[k] == linked) {
                if (first < 0) first = linked == 3 ? b->late_of[k] : -1;
                b->run[n++] = b->rd[u][i];
            }
        }
        if (n && plan_get(s, b, u, b->run, n, first)) return -1;
    }
    return 0;
}

/* Jacobi: read every link source, (events,) set every input, read the rest; where the values
 * are recorded (record_point, as Master._build): "mixed" as above, "before-inputs" everything
 * read before the inputs are set, "after-inputs" the recorded link sources read again after */
static int plan_jacobi(mgc_system *s, Build *b) {
    int u, i, rc = -1, before = s->record_point == RP_BEFORE_INPUTS;
    char *is_linked = calloc((size_t)s->nslots + 1, 1);
    if (!is_linked) return oom(s);
    for (i = 0; i < s->nconns; i++)
        is_linked[slot(b, s->conns[i].src_unit, s->conns[i].src_var)] = 1;
    if (jacobi_gets(s, b, is_linked, before ? 2 : 1)) goto done;
    s->split = s->nplan;
    for (u = 0; u < s->nunits; u++)
        if (b->nitems[u] && plan_set(s, b, u)) goto done;
    if (!before && jacobi_gets(s, b, is_linked, 0)) goto done;
    if (s->record_point == RP_AFTER_INPUTS && jacobi_gets(s, b, is_linked, 3)) goto done;
    rc = 0;
done:
    free(is_linked);
    return rc;
}

/* the state of the feedthrough ordering: which reads are pending and done, whose inputs are
 * set, and which inputs are linked (per unit, maxv entries) */
typedef struct {
    char *pending, *read_done, *set_done, *linked;
    int npending, nset, nsetunits, maxv, progress;
} Feed;

/* unit u's pending reads that wait for nothing (state-only outputs, or its inputs are set),
 * in runs of contiguous slots */
static int feed_reads(mgc_system *s, Build *b, Feed *f, int u) {
    const char *lk = f->linked + (size_t)u * (size_t)f->maxv;
    int i, k, n = 0;
    for (i = 0; i < b->nrd[u]; i++) {
        const Var *v = &s->units[u].vars[b->rd[u][i]];
        int waits = 0;
        b->ready[i] = 0;
        if (!f->pending[b->slot_of[u] + i]) continue;
        if (!f->set_done[u]) {
            if (v->causality == C_OUTPUT && v->ndeps >= 0) {
                for (k = 0; k < v->ndeps; k++)
                    if (lk[v->deps[k]]) waits = 1;
            } else {
                waits = b->nitems[u] > 0; /* every input, all of them linked ones */
            }
        }
        b->ready[i] = !waits;
    }
    for (i = 0; i < b->nrd[u]; i++) {
        if (b->ready[i]) {
            b->run[n++] = b->rd[u][i];
        } else if (n) {
            if (plan_get(s, b, u, b->run, n, -1)) return -1;
            n = 0;
        }
    }
    if (n && plan_get(s, b, u, b->run, n, -1)) return -1;
    for (i = 0; i < b->nrd[u]; i++)
        if (b->ready[i]) {
            f->pending[b->slot_of[u] + i] = 0;
            f->read_done[b->slot_of[u] + i] = 1;
            f->npending--;
            f->progress = 1;
        }
    return 0;
}

/* unit u's inputs, once each zero-delay source is read */
static int feed_set(mgc_system *s, Build *b, Feed *f, int u) {
    int i, ok = 1;
    if (!b->nitems[u] || f->set_done[u]) return 0;
    for (i = 0; i < b->nitems[u]; i++) {
        const Item *it = &b->items[u][i];
        if (it->kind == S_BUS && !f->read_done[it->idx]) ok = 0;
        if (it->kind == S_LINE && s->conns[s->lines[it->idx].conn].delay == 0 &&
            !f->read_done[s->lines[it->idx].src_slot])
            ok = 0;
    }
    if (!ok) return 0;
    if (plan_set(s, b, u)) return -1;
    f->set_done[u] = 1;
    f->nset++;
    f->progress = 1;
    return 0;
}

/* no progress: the pending outputs, sorted, are an algebraic loop */
static int loop_error(mgc_system *s, const Feed *f) {
    int ns = 0, k, rc = -1;
    size_t len = 0;
    char **stuck = malloc(((size_t)f->npending + 1) * sizeof(char *));
    if (!stuck) return oom(s);
    for (k = 0; k < s->nslots; k++)
        if (f->pending[k]) {
            const Unit *un = &s->units[s->slot_unit[k]];
            const char *vn = un->vars[s->slot_var[k]].name;
            stuck[ns] = malloc(strlen(un->name) + strlen(vn) + 2);
            if (!stuck[ns]) {
                oom(s);
                goto done;
            }
            sprintf(stuck[ns], "%s.%s", un->name, vn);
            ns++;
        }
    qsort(stuck, (size_t)ns, sizeof(char *), cmp_str);
    len = (size_t)snprintf(s->message, sizeof s->message,
                           "algebraic loop of zero-delay direct feedthrough through ");
    for (k = 0; k < ns && len < sizeof s->message; k++)
        len += (size_t)snprintf(s->message + len, sizeof s->message - len, "%s%s",
                                k ? ", " : "", stuck[k]);
    if (f->nset < f->nsetunits && ns == 0) {
        /* every output is read, yet an input waits: a zero-delay line whose source is read
         * nowhere cannot happen; report it anyway */
        snprintf(s->message, sizeof s->message, "internal: inputs wait forever");
    }
done:
    for (k = 0; k < ns; k++) free(stuck[k]);
    free(stuck);
    return rc;
}

/* feedthrough: (events,) the outputs that wait for no linked input, each unit's inputs as
 * soon as their zero-delay sources are read, the feedthrough outputs after their inputs */
static int plan_feedthrough(mgc_system *s, Build *b) {
    Feed f;
    int u, i, rc = -1;
    memset(&f, 0, sizeof f);
    f.npending = s->nslots;
    f.maxv = 1;
    s->split = 0;
    f.pending = malloc((size_t)s->nslots + 1);
    f.read_done = calloc((size_t)s->nslots + 1, 1);
    f.set_done = calloc((size_t)s->nunits + 1, 1);
    for (u = 0; u < s->nunits; u++) {
        if (s->units[u].nvars > f.maxv) f.maxv = s->units[u].nvars;
        if (b->nitems[u]) f.nsetunits++;
    }
    f.linked = calloc((size_t)s->nunits * (size_t)f.maxv + 1, 1);
    if (!f.pending || !f.read_done || !f.set_done || !f.linked) {
        oom(s);
        goto done;
    }
    memset(f.pending, 1, (size_t)s->nslots + 1);
    for (u = 0; u < s->nunits; u++)
        for (i = 0; i < b->nitems[u]; i++)
            f.linked[(size_t)u * (size_t)f.maxv + (size_t)b->items[u][i].var] = 1;
    while (f.npending > 0 || f.nset < f.nsetunits) {
        f.progress = 0;
        for (u = 0; u < s->nunits; u++)
            if (feed_reads(s, b, &f, u)) goto done;
        for (u = 0; u < s->nunits; u++)
            if (feed_set(s, b, &f, u)) goto done;
        if (!f.progress) {
            loop_error(s, &f);
            goto done;
        }
    }
    rc = 0;
done:
    free(f.pending);
    free(f.read_done);
    free(f.set_done);
    free(f.linked);
    return rc;
}

/* the bus slot that feeds input var of unit u through a zero-delay connection, or -1 */
static int feed_slot(mgc_system *s, Build *b, int u, int var) {
    int j;
    for (j = 0; j < s->nconns; j++) {
        const Conn *c = &s->conns[j];
        if (c->line < 0 && c->dst_unit == u && c->dst_var == var)
            return slot(b, c->src_unit, c->src_var);
    }
    return -1;
}

/* one unit's extrapolated inputs as one A_DER action: its rotating pairs, then its scalars
 * (orchestrator.cosim.master._Extrapolate groups them the same way) */
static int plan_unit_derivatives(mgc_system *s, Build *b, int u) {
    Unit *un = &s->units[u];
    int i, k = 0, npair = 0, nsc = 0, n, *vars;
    Action *a;
    for (i = 0; i < s->nrots; i++) npair += s->rots[i].unit == u;
    for (i = 0; i < s->nxins; i++) nsc += s->xins[i].unit == u;
    n = 2 * npair + nsc;
    new_action(s, &a);
    a->kind = A_DER;
    a->unit = u;
    a->n = n;
    a->npair = npair;
    a->vr = malloc((size_t)n * sizeof(fmi2ValueReference));
    vars = malloc((size_t)n * sizeof(int));
    a->xsrc = malloc((size_t)n * sizeof(int));
    a->xrate = malloc(((size_t)npair + 1) * sizeof(int));
    a->xomega = malloc(((size_t)npair + 1) * sizeof(double));
    a->xperiod = malloc(((size_t)nsc + 1) * sizeof(double));
    a->u = calloc((size_t)n, sizeof(double));
    a->du = calloc((size_t)n, sizeof(double));
    a->buf = calloc((size_t)n, sizeof(double));
    a->order = malloc((size_t)n * sizeof(fmi2Integer));
    a->last.u = calloc((size_t)n, sizeof(double));
    a->prev.u = calloc((size_t)n, sizeof(double));
    a->last.rate = calloc((size_t)npair + 1, sizeof(double));
    a->prev.rate = calloc((size_t)npair + 1, sizeof(double));
    a->last.j = calloc((size_t)nsc + 1, sizeof(double));
    a->prev.j = calloc((size_t)nsc + 1, sizeof(double));
    if (!a->vr || !vars || !a->xsrc || !a->xrate || !a->xomega || !a->xperiod || !a->u ||
        !a->du || !a->buf || !a->order || !a->last.u || !a->prev.u || !a->last.rate || !a->prev.rate ||
        !a->last.j || !a->prev.j) {
        free(vars);
        return oom(s);
    }
    for (i = 0; i < s->nrots; i++) {
        const Rotation *r = &s->rots[i];
        if (r->unit != u) continue;
        a->xsrc[k] = feed_slot(s, b, u, r->re);
        a->xsrc[k + 1] = feed_slot(s, b, u, r->im);
        if (a->xsrc[k] < 0 || a->xsrc[k + 1] < 0) {
            free(vars);
            return core_invalid(s, "rotating input %s.%s/%s must be fed by zero-delay connections",
                                un->name, un->vars[r->re].name, un->vars[r->im].name);
        }
        vars[k] = r->re;
        vars[k + 1] = r->im;
        a->xrate[k / 2] = slot(b, r->rate_unit, r->rate_var);
        a->xomega[k / 2] = r->omega_b;
        k += 2;
    }
    for (i = 0; i < s->nxins; i++) {
        const Extrapolated *x = &s->xins[i];
        if (x->unit != u) continue;
        a->xsrc[k] = feed_slot(s, b, u, x->var);
        if (a->xsrc[k] < 0) {
            free(vars);
            return core_invalid(s, "extrapolated input %s.%s must be fed by zero-delay connections",
                                un->name, un->vars[x->var].name);
        }
        if (un->vars[x->var].type != T_REAL || un->vars[x->var].causality != C_INPUT ||
            un->vars[x->var].variability != V_CONTINUOUS) {
            free(vars);
            return core_invalid(s, "extrapolated input %s.%s is not a continuous Real input",
                                un->name, un->vars[x->var].name);
        }
        vars[k] = x->var;
        a->xperiod[k - 2 * npair] = x->period;
        k++;
    }
    for (i = 0; i < n; i++) {
        a->vr[i] = un->vars[vars[i]].vr;
        a->order[i] = 1;
    }
    a->label = core_names_label("fmi2SetRealInputDerivatives", un, vars, n);
    if (!a->label) {
        free(vars);
        return oom(s);
    }
    if (un->version == 3) {
        int *d = realloc(un->ders, ((size_t)un->nders + 1) * sizeof(int));
        if (!d) {
            free(vars);
            return oom(s);
        }
        un->ders = d;
        un->ders[un->nders++] = s->nplan - 1;
        if (core_calls_build(s, u, vars, n, 1, &a->calls)) {
            free(vars);
            return -1;
        }
    }
    free(vars);
    return 0;
}

/* the derivatives of the extrapolated inputs, from the values just read, one action per unit
 * in order of first appearance among the rotating inputs, then the scalars (an FMI 3.0 unit
 * keeps them for its Intermediate Update, in which the action's calls set the inputs) */
static int plan_derivatives(mgc_system *s, Build *b) {
    int k, u, *done;
    if (s->xmethod == X_ROTATION && s->nxins)
        return core_invalid(s, "extrapolated inputs need extrapolation difference or derotated "
                            "(rotation extrapolates rotating inputs only)");
    done = calloc((size_t)s->nunits + 1, sizeof(int));
    if (!done) return oom(s);
    for (k = 0; k < s->nrots + s->nxins; k++) {
        u = k < s->nrots ? s->rots[k].unit : s->xins[k - s->nrots].unit;
        if (done[u]) continue;
        done[u] = 1;
        if (plan_unit_derivatives(s, b, u)) {
            free(done);
            return -1;
        }
    }
    free(done);
    return 0;
}

/* room for every action: the gets and sets of each unit and one derivative call per
 * rotating input; the scratch of one unit's reads */
static int plan_alloc(mgc_system *s, Build *b) {
    int u, nact = 0;
    for (u = 0; u < s->nunits; u++) nact += 2 * b->nrd[u] + 2;
    nact += s->nrots + s->nxins + 1;
    s->plan = calloc((size_t)nact, sizeof(Action));
    b->ready = malloc(((size_t)s->nslots + 1) * sizeof(int));
    b->run = malloc(((size_t)s->nslots + 1) * sizeof(int));
    return s->plan && b->ready && b->run ? 0 : oom(s);
}

/* what Master._build and Master._feedthrough_plan of the Python engine compute */
int core_build_plan(mgc_system *s) {
    Build b;
    int rc;
    memset(&b, 0, sizeof b);
    core_free_plan(s);
    rc = build_alloc(s, &b) || plan_reads(s, &b) || plan_lines(s, &b) ||
         plan_sources(s, &b) || plan_alloc(s, &b) ||
         (s->jacobi ? plan_jacobi(s, &b) : plan_feedthrough(s, &b)) ||
         plan_derivatives(s, &b) || make_plan_text(s, &b);
    build_free(&b, s->nunits);
    return rc ? -1 : 0;
}
