/* Reading a system description: tokenizer, header, lines, whole-system checks; freeing it. */
#define _POSIX_C_SOURCE 200809L

#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mgcore_impl.h"

/* the description's lines of tokens (pointers into the text, split in place) */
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
    if (!tk->toks) return core_invalid(s, "out of memory");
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
                if (ntok_total >= cap_tok)
                    return core_invalid(s, "line %d: too many tokens", lineno);
                if (*p == '"') {
                    char *q = ++p;
                    out = p;
                    tk->toks[ntok_total++] = out;
                    line.ntok++;
                    while (q < end && *q != '"') {
                        if (*q == '\\' && q + 1 < end) q++;
                        *out++ = *q++;
                    }
                    if (q >= end) return core_invalid(s, "line %d: unterminated string", lineno);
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
            if (GROW(tk->lines, tk->n, tk->cap)) return core_invalid(s, "out of memory");
            tk->lines[tk->n++] = line;
        }
    }
    tk->ntoks = ntok_total;
    return 0;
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
            if (!var->deps) return core_invalid(s, "out of memory");
            for (k = 0; k < var->ndeps; k++) {
                int d = core_find_var(un, var->dep_names[k]);
                if (d < 0 || un->vars[d].causality != C_INPUT)
                    return core_invalid(s, "unit %s: %s depends on '%s', which is not an input",
                                        un->name, var->name, var->dep_names[k]);
                var->deps[k] = d;
            }
            free(var->dep_names);
            var->dep_names = NULL;
        }
    }
    return 0;
}

/* a delay is a multiple of the step */
static int delay_ok(const mgc_system *s, double d) {
    double n = d / s->h;
    return core_abs(n - core_round(n)) <= 1e-9 * core_max(1.0, n);
}

/* An exposed input takes its value from the importer only: refused when a connection or a
 * signal feeds it too, or another exposed input is the same unit input.  Linear: one source
 * per unit variable (base[u] + var) */
static int check_exposed_inputs(mgc_system *s) {
    int u, i, total = 0, rc = 0;
    int *base = malloc(((size_t)s->nunits + 1) * sizeof(int)), *src, *exposed;
    if (!base) return core_invalid(s, "out of memory");
    for (u = 0; u < s->nunits; u++) {
        base[u] = total;
        total += s->units[u].nvars;
    }
    src = calloc((size_t)total + 1, sizeof(int));     /* 1 + connection, -1 - signal */
    exposed = calloc((size_t)total + 1, sizeof(int)); /* 1 + exposed variable */
    if (!src || !exposed) rc = core_invalid(s, "out of memory");
    for (i = 0; !rc && i < s->nconns; i++) {
        int *k = &src[base[s->conns[i].dst_unit] + s->conns[i].dst_var];
        if (!*k) *k = 1 + i;
    }
    for (i = 0; !rc && i < s->nsignals; i++) {
        int *k = &src[base[s->signals[i].unit] + s->signals[i].var];
        if (!*k) *k = -1 - i;
    }
    for (i = 0; !rc && i < s->nx; i++) {
        const Exposed *x = &s->x[i];
        const Unit *un;
        int k, by;
        if (x->kind != X_INPUT) continue;
        un = &s->units[x->unit];
        k = base[x->unit] + x->var;
        by = src[k];
        if (exposed[k])
            rc = core_invalid(s, "line %d (input): %s.%s is exposed already, as %s on line %d",
                              x->lineno, un->name, un->vars[x->var].name,
                              s->x[exposed[k] - 1].name, s->x[exposed[k] - 1].lineno);
        else if (by > 0) {
            const Conn *c = &s->conns[by - 1];
            rc = core_invalid(s, "line %d (input): %s.%s is fed by the connection on line %d "
                              "(%s.%s -> %s.%s): an exposed input takes its value from the "
                              "importer only", x->lineno, un->name, un->vars[x->var].name,
                              c->lineno, s->units[c->src_unit].name,
                              s->units[c->src_unit].vars[c->src_var].name, un->name,
                              un->vars[x->var].name);
        } else if (by < 0)
            rc = core_invalid(s, "line %d (input): %s.%s is fed by the signal on line %d: an "
                              "exposed input takes its value from the importer only",
                              x->lineno, un->name, un->vars[x->var].name,
                              s->signals[-1 - by].lineno);
        exposed[k] = 1 + i;
    }
    free(base);
    free(src);
    free(exposed);
    return rc;
}

/* the checks of the whole system once every line is read, then its plan */
static int check_system(mgc_system *s) {
    int i;
    if (!(s->h > 0)) return core_invalid(s, "the description has no step");
    if (s->record_point != RP_MIXED && !s->jacobi)
        return core_invalid(s, "record_point = '%s' applies to the Jacobi ordering",
                            s->record_point == RP_BEFORE_INPUTS ? "before-inputs"
                                                                : "after-inputs");
    if (s->has_stop && !(s->t1 > s->t0))
        return core_invalid(s, "stop_time = %.17g must be > start_time = %.17g", s->t1, s->t0);
    if (core_grid_range(s, "start_time", s->t0) ||
        (s->has_stop && core_grid_range(s, "stop_time", s->t1)))
        return -1;
    for (i = 0; i < s->nconns; i++) {
        const Conn *c = &s->conns[i];
        if (!c->arrivals && !delay_ok(s, c->delay))
            return core_invalid(s,
                                "line %d (connect): connection %s.%s -> %s.%s: delay = %.17g is "
                                "not a multiple of step = %.17g",
                                c->lineno, s->units[c->src_unit].name,
                                s->units[c->src_unit].vars[c->src_var].name,
                                s->units[c->dst_unit].name,
                                s->units[c->dst_unit].vars[c->dst_var].name, c->delay, s->h);
        if (c->arrivals && s->fmu_mode)
            return core_invalid(s, "line %d (connect): per-packet arrivals need the engine API",
                                c->lineno);
    }
    for (i = 0; i < s->nev; i++) {
        const SetOp *e = &s->ev[i];
        if (e->time < s->t0 - 1e-9 * core_max(1.0, core_abs(s->t0)) ||
            (s->has_stop && e->time > s->t1 + 1e-9 * core_max(1.0, core_abs(s->t1))))
            return core_invalid(s, "line %d (event): time = %.17g is outside [%.17g, %.17g]",
                                e->line, e->time, s->t0, s->has_stop ? s->t1 : 1e308);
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
    if (check_exposed_inputs(s)) return -1;
    return core_build_plan(s);
}

void core_free_system(mgc_system *s) {
    int i, v;
    if (!s) return;
    core_free_instances(s);
    core_free_plan(s);
    for (i = 0; i < s->nunits; i++) {
        Unit *u = &s->units[i];
        for (v = 0; v < u->nvars; v++) {
            free(u->vars[v].name);
            free(u->vars[v].deps);
            free(u->vars[v].dep_names);
        }
        free(u->vars);
        free(u->hash);
        for (v = 0; v < u->narrays; v++) free(u->arrays[v].shadow);
        free(u->arrays);
        free(u->name);
        free(u->dir);
        free(u->model_id);
        free(u->guid);
        if (u->lib) dlclose(u->lib);
    }
    free(s->units);
    for (i = 0; i < s->nstarts; i++) core_free_setop(&s->starts[i]);
    free(s->starts);
    for (i = 0; i < s->nev; i++) core_free_setop(&s->ev[i]);
    free(s->ev);
    for (i = 0; i < s->ndev; i++) core_free_setop(&s->dev[i]);
    free(s->dev);
    for (i = 0; i < s->nfw; i++) core_free_setop(&s->fw[i]);
    free(s->fw);
    free(s->dl);
    free(s->dl_order);
    for (i = 0; i < s->nx; i++) free(s->x[i].name);
    free(s->x);
    free(s->conns);
    free(s->signals);
    free(s->rots);
    free(s->xins);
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
    s->event_substeps = 1;
    s->schedule = 1;
    s->fmu_mode = fmu_mode;
    s->t1 = 1e308;
    s->base_dir = core_strdup(base_dir ? base_dir : ".");
    s->text = malloc(len + 1);
    if (!s->text || !s->base_dir) {
        core_invalid(s, "out of memory");
        goto out;
    }
    if (len && memchr(text, 0, len)) {
        core_invalid(s, "the description holds a NUL byte at offset %ld",
                     (long)((const char *)memchr(text, 0, len) - text));
        goto out;
    }
    memcpy(s->text, text, len);
    s->text[len] = 0;
    if (blob && blob_len) {
        s->blob = malloc(blob_len);
        if (!s->blob) {
            core_invalid(s, "out of memory");
            goto out;
        }
        memcpy(s->blob, blob, blob_len);
        s->blob_len = blob_len;
    }
    if (tokenize(s, s->text, len, &tk)) goto out;
    if (tk.n == 0 || strcmp(tk.lines[0].tok[0], "mgcosim-system") != 0 || tk.lines[0].ntok != 2 ||
        strcmp(tk.lines[0].tok[1], "1") != 0) {
        core_invalid(s, "line %d: the description must start with 'mgcosim-system 1'",
                     tk.n ? tk.lines[0].lineno : 1);
        goto out;
    }
    memset(&p, 0, sizeof p);
    p.s = s;
    p.blob = s->blob;
    p.blob_len = s->blob_len;
    for (i = 1; i < tk.n; i++) {
        p.l = &tk.lines[i];
        if (core_parse_line(&p)) goto out;
    }
    if (p.in_delivery) {
        core_invalid(s, "the last delivery misses %d devent lines", p.in_delivery);
        goto out;
    }
    if (resolve_deps(s)) goto out;
    s->dl_order = malloc(((size_t)s->ndl + 1) * sizeof(int));
    if (!s->dl_order) {
        core_invalid(s, "out of memory");
        goto out;
    }
    if (check_system(s)) goto out;
    core_sort_events(s);
    core_sort_deliveries(s);
    rc = 0;
out:
    free(tk.lines);
    free(tk.toks);
    if (rc) {
        if (err && errlen) snprintf(err, errlen, "%s", s->message);
        core_free_system(s);
        return NULL;
    }
    return s;
}
