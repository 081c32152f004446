/* Strict reader of the Network resource file (see netdata.h and README.md).
 *
 * The same rules are implemented in orchestrator/microgrid/network/resource.py (parse_resource); the tests
 * check that both accept and reject the same files.  Numbers are parsed here, not with
 * strtod, so that the result does not depend on the process locale.
 */
#include "netdata.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_TOKENS (NET_MAX_LINE / 2 + 2)

typedef struct {
    const char *p;
    size_t n;
} Tok;

/* Names of one record kind, found in O(1): open addressing, slot = record index + 1 (0 empty);
 * the names themselves are the records' (first member, fixed stride). */
typedef struct {
    int *slot;
    unsigned mask;
    const char *names; /* the first record's name */
    size_t stride;     /* bytes from one record's name to the next */
} NameIndex;

typedef struct {
    const char *buf;
    size_t len, pos; /* next unread byte */
    int lineno;      /* line number of the current record */
    int next_line;   /* line number of the next line to read */
    int last_line;   /* number of lines of the file (line ends + 1) */
    Tok *tok;
    int ntok;
    char *err;
    size_t errlen;
    NameIndex nodes, branches;
} Reader;

static int fail(Reader *rd, int line, const char *field, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;

static int fail(Reader *rd, int line, const char *field, const char *fmt, ...) {
    char msg[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    snprintf(rd->err, rd->errlen, "line %d, field %s: %s", line, field, msg);
    return -1;
}

/* Quote at most 40 characters of a token for a message. */
static const char *quote(const Tok *t, char *out, size_t size) {
    size_t n = t->n < 40 ? t->n : 40;
    if (size < 4) return "";
    if (n > size - 3) n = size - 3;
    out[0] = '\'';
    memcpy(out + 1, t->p, n);
    out[n + 1] = '\'';
    out[n + 2] = 0;
    return out;
}

static int tok_is(const Tok *t, const char *s) {
    return t->n == strlen(s) && memcmp(t->p, s, t->n) == 0;
}

static unsigned name_hash(const char *s) {
    unsigned h = 2166136261u; /* FNV-1a */
    while (*s) h = (h ^ (unsigned char)*s++) * 16777619u;
    return h;
}

/* An empty index for up to count names of records at names (stride bytes apart). */
static int ix_init(NameIndex *ix, int count, const char *names, size_t stride) {
    unsigned cap = 16;
    while (cap < 2u * (unsigned)count) cap *= 2;
    ix->slot = (int *)calloc(cap, sizeof *ix->slot);
    ix->mask = cap - 1;
    ix->names = names;
    ix->stride = stride;
    return ix->slot ? 0 : -1;
}

/* The index of the record named s, or -1. */
static int ix_find(const NameIndex *ix, const char *s) {
    unsigned h = name_hash(s) & ix->mask;
    while (ix->slot[h]) {
        const int i = ix->slot[h] - 1;
        if (strcmp(ix->names + (size_t)i * ix->stride, s) == 0) return i;
        h = (h + 1) & ix->mask;
    }
    return -1;
}

/* Enter record i (its name is in place); the name must not be in the index yet. */
static void ix_add(NameIndex *ix, int i) {
    unsigned h = name_hash(ix->names + (size_t)i * ix->stride) & ix->mask;
    while (ix->slot[h]) h = (h + 1) & ix->mask;
    ix->slot[h] = i + 1;
}

/* Read the next line that holds a record; 0 at the end of the buffer, -1 on error. */
static int next_record(Reader *rd) {
    while (rd->pos < rd->len) {
        const char *start = rd->buf + rd->pos;
        const char *nl;
        size_t raw, body, k;
        int line = rd->next_line;
        nl = (const char *)memchr(start, '\n', rd->len - rd->pos);
        raw = nl ? (size_t)(nl - start) : rd->len - rd->pos;
        rd->pos += raw + (nl ? 1 : 0);
        rd->next_line++;
        if (raw > NET_MAX_LINE)
            return fail(rd, line, "-", "line longer than %d bytes", NET_MAX_LINE);
        body = raw;
        {
            const char *hash = (const char *)memchr(start, '#', raw);
            if (hash) body = (size_t)(hash - start);
        }
        if (body > 0 && start[body - 1] == '\r') body--;
        for (k = 0; k < body; k++) {
            const unsigned char c = (unsigned char)start[k];
            if (!(c == 9 || (c >= 32 && c < 127)))
                return fail(rd, line, "-", "invalid byte 0x%02x", (unsigned)c);
        }
        rd->ntok = 0;
        k = 0;
        while (k < body) {
            size_t s;
            while (k < body && (start[k] == ' ' || start[k] == '\t')) k++;
            if (k >= body) break;
            s = k;
            while (k < body && start[k] != ' ' && start[k] != '\t') k++;
            if (rd->ntok >= MAX_TOKENS) return fail(rd, line, "-", "too many fields");
            rd->tok[rd->ntok].p = start + s;
            rd->tok[rd->ntok].n = k - s;
            rd->ntok++;
        }
        if (rd->ntok > 0) {
            rd->lineno = line;
            return 1;
        }
    }
    return 0;
}

/* Read the next record and require its keyword. */
static int expect_record(Reader *rd, const char *kw) {
    int st = next_record(rd);
    char q[48];
    if (st < 0) return -1;
    if (st == 0)
        return fail(rd, rd->last_line, kw, "file ends before the '%s' record (truncated?)", kw);
    if (!tok_is(&rd->tok[0], kw))
        return fail(rd, rd->lineno, "record", "expected a '%s' record, got %s", kw,
                    quote(&rd->tok[0], q, sizeof q));
    return 0;
}

/* Require exactly the fields named in names (NULL-terminated). */
static int require_fields(Reader *rd, const char *rec, const char *const *names) {
    int want = 0;
    char f[64];
    while (names[want]) want++;
    if (rd->ntok - 1 < want) {
        snprintf(f, sizeof f, "%s.%s", rec, names[rd->ntok - 1]);
        return fail(rd, rd->lineno, f, "missing: '%s' needs %d fields", rec, want);
    }
    if (rd->ntok - 1 > want) {
        snprintf(f, sizeof f, "%s.%d", rec, rd->ntok - 1);
        return fail(rd, rd->lineno, f, "too many fields: '%s' takes %d", rec, want);
    }
    return 0;
}

static int name_char(char c) {
    return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') ||
           c == '_' || c == '.' || c == ':' || c == '+' || c == '-';
}

static int get_name(Reader *rd, const char *field, const Tok *t, char out[NET_NAME_LEN]) {
    size_t k;
    char q[48];
    int ok = t->n >= 1 && t->n <= NET_NAME_LEN - 1;
    for (k = 0; ok && k < t->n; k++) ok = name_char(t->p[k]);
    if (!ok) return fail(rd, rd->lineno, field, "%s is not a valid name", quote(t, q, sizeof q));
    memcpy(out, t->p, t->n);
    out[t->n] = 0;
    return 0;
}

static int is_digit(char c) { return c >= '0' && c <= '9'; }

/* [+-]?(d+(.d*)?|.d+)([eE][+-]?d+)? -> value (locale independent). 0 if not a number. */
static int parse_number(const Tok *t, double *out) {
    size_t k = 0;
    int neg = 0, ndig = 0, nsig = 0, dexp = 0, e = 0, eneg = 0, edig = 0;
    double mant = 0.0;
    if (k < t->n && (t->p[k] == '+' || t->p[k] == '-')) neg = t->p[k++] == '-';
    while (k < t->n && is_digit(t->p[k])) {
        if (nsig < 19) {
            if (nsig > 0 || t->p[k] != '0') {
                mant = mant * 10.0 + (t->p[k] - '0');
                nsig++;
            }
        } else {
            dexp++;
        }
        k++;
        ndig++;
    }
    if (k < t->n && t->p[k] == '.') {
        k++;
        while (k < t->n && is_digit(t->p[k])) {
            if (nsig < 19) {
                if (nsig > 0 || t->p[k] != '0') {
                    mant = mant * 10.0 + (t->p[k] - '0');
                    nsig++;
                }
                dexp--;
            }
            k++;
            ndig++;
        }
    }
    if (ndig == 0) return 0;
    if (k < t->n && (t->p[k] == 'e' || t->p[k] == 'E')) {
        k++;
        if (k < t->n && (t->p[k] == '+' || t->p[k] == '-')) eneg = t->p[k++] == '-';
        while (k < t->n && is_digit(t->p[k])) {
            if (e < 100000) e = e * 10 + (t->p[k] - '0');
            k++;
            edig++;
        }
        if (edig == 0) return 0;
    }
    if (k != t->n) return 0;
    e = (eneg ? -e : e) + dexp;
    if (mant == 0.0) {
        *out = neg ? -0.0 : 0.0;
        return 1;
    }
    /* mant < 1e19 is exact to ~1 ulp; scale in two steps to avoid overflow of 10^e alone */
    if (e > 400) {
        *out = neg ? -HUGE_VAL : HUGE_VAL;
    } else if (e < -400) {
        *out = neg ? -0.0 : 0.0;
    } else if (e < -300) {
        *out = (neg ? -mant : mant) * pow(10.0, e + 300) * 1e-300;
    } else {
        *out = (neg ? -mant : mant) * pow(10.0, e);
    }
    return 1;
}

/* flags: 1 = must be >= 0, 2 = must be > 0 */
static int get_number(Reader *rd, const char *field, const Tok *t, int flags, double *out) {
    char q[48];
    if (!parse_number(t, out))
        return fail(rd, rd->lineno, field, "%s is not a number", quote(t, q, sizeof q));
    if (!isfinite(*out))
        return fail(rd, rd->lineno, field, "%s is not a finite number", quote(t, q, sizeof q));
    if ((flags & 2) && !(*out > 0.0))
        return fail(rd, rd->lineno, field, "%s must be > 0", quote(t, q, sizeof q));
    if ((flags & 1) && *out < 0.0)
        return fail(rd, rd->lineno, field, "%s must be >= 0", quote(t, q, sizeof q));
    return 0;
}

static int get_int(Reader *rd, const char *field, const Tok *t, int lo, int hi, int *out) {
    size_t k;
    long v = 0;
    char q[48];
    int ok = t->n >= 1 && t->n <= 9;
    for (k = 0; ok && k < t->n; k++) ok = is_digit(t->p[k]);
    if (!ok)
        return fail(rd, rd->lineno, field, "%s is not a non-negative integer",
                    quote(t, q, sizeof q));
    for (k = 0; k < t->n; k++) v = v * 10 + (t->p[k] - '0');
    if (v < lo || v > hi)
        return fail(rd, rd->lineno, field, "%ld is outside [%d, %d]", v, lo, hi);
    *out = (int)v;
    return 0;
}

/* Match t against options (NULL-terminated); index or -1 (with the message). */
static int get_choice(Reader *rd, const char *field, const Tok *t, const char *const *options) {
    int k;
    char q[48], list[128] = "";
    for (k = 0; options[k]; k++)
        if (tok_is(t, options[k])) return k;
    for (k = 0; options[k]; k++) {
        if (k) strncat(list, ", ", sizeof list - strlen(list) - 1);
        strncat(list, options[k], sizeof list - strlen(list) - 1);
    }
    fail(rd, rd->lineno, field, "%s is not one of %s", quote(t, q, sizeof q), list);
    return -1;
}

static int node_ref(Reader *rd, const NetData *net, const char *field, const Tok *t, int *out) {
    char id[NET_NAME_LEN];
    (void)net;
    if (get_name(rd, field, t, id)) return -1;
    *out = ix_find(&rd->nodes, id);
    if (*out < 0) return fail(rd, rd->lineno, field, "unknown node id %s", id);
    return 0;
}

static const char *const F_NAME[] = {"name", NULL};
static const char *const F_BASE[] = {"s_base_mva", "v_base_kv", "f_hz", NULL};
static const char *const F_COUNTS[] = {"nodes", "branches", "switches", "dgs", "areas", "pv", NULL};
static const char *const F_NODE[] = {"id", "p0", "q0", "zp", "ip", "pp", "zq", "iq", "pq", NULL};
static const char *const F_BRANCH[] = {"name", "from", "to", "r", "x", "b", "in_service", NULL};
static const char *const F_SWITCH[] = {"name", "branch", "kind", "normal", "initial", NULL};
static const char *const F_DG[] = {"name", "node", "kind", "s_rated_mva", NULL};
static const char *const F_PV[] = {"name", "node", NULL};
static const char *const F_END[] = {NULL};
static const char *const O_SWKIND[] = {"sectionalizing", "tie", NULL};
static const char *const O_STATE[] = {"open", "closed", NULL};
static const char *const O_DGKIND[] = {"synchronous", "inverter", NULL};
static const char *const O_CRIT[] = {"yes", "no", NULL};

static int parse_body(Reader *rd, const NetExpect *expect, NetData *net) {
    char f[64];
    int k, j, st;
    double v[8];

    /* header */
    st = next_record(rd);
    if (st < 0) return -1;
    if (st == 0 || !tok_is(&rd->tok[0], NET_FORMAT))
        return fail(rd, st == 0 ? 1 : rd->lineno, "format",
                    "not a Network resource file (the first record must be '%s %d')", NET_FORMAT,
                    NET_VERSION);
    {
        int ver = 0;
        size_t q;
        int ok = rd->ntok == 2 && rd->tok[1].n >= 1 && rd->tok[1].n <= 9;
        for (q = 0; ok && q < rd->tok[1].n; q++) ok = is_digit(rd->tok[1].p[q]);
        if (!ok) return fail(rd, rd->lineno, "version", "expected one integer version");
        for (q = 0; q < rd->tok[1].n; q++) ver = ver * 10 + (rd->tok[1].p[q] - '0');
        if (ver != NET_VERSION)
            return fail(rd, rd->lineno, "version",
                        "version %d is not supported (this reader knows %d)", ver, NET_VERSION);
    }

    if (expect_record(rd, "name") || require_fields(rd, "name", F_NAME) ||
        get_name(rd, "name.name", &rd->tok[1], net->name))
        return -1;

    if (expect_record(rd, "base") || require_fields(rd, "base", F_BASE)) return -1;
    for (k = 0; k < 3; k++) {
        snprintf(f, sizeof f, "base.%s", F_BASE[k]);
        if (get_number(rd, f, &rd->tok[k + 1], 2, &v[k])) return -1;
    }
    net->s_base = v[0];
    net->v_base = v[1];
    net->f_hz = v[2];

    if (expect_record(rd, "counts") || require_fields(rd, "counts", F_COUNTS)) return -1;
    net->counts_line = rd->lineno;
    {
        int c[6];
        for (k = 0; k < 6; k++) {
            snprintf(f, sizeof f, "counts.%s", F_COUNTS[k]);
            if (get_int(rd, f, &rd->tok[k + 1], k < 2 ? 1 : 0, NET_MAX_COUNT, &c[k])) return -1;
        }
        for (k = 0; k < 6; k++) {
            if (expect && expect->count[k] >= 0 && c[k] != expect->count[k]) {
                snprintf(f, sizeof f, "counts.%s", F_COUNTS[k]);
                return fail(rd, rd->lineno, f,
                            "%d %s, but this FMU is built for %d (rebuild it with a matching "
                            "structural size)",
                            c[k], F_COUNTS[k], expect->count[k]);
            }
        }
        net->n_node = c[0];
        net->n_branch = c[1];
        net->n_sw = c[2];
        net->n_dg = c[3];
        net->n_area = c[4];
        net->n_pv = c[5];
    }
    net->node = (NetNode *)calloc((size_t)net->n_node, sizeof *net->node);
    net->branch = (NetBranch *)calloc((size_t)net->n_branch, sizeof *net->branch);
    net->sw = (NetSwitch *)calloc((size_t)net->n_sw + 1, sizeof *net->sw);
    net->dg = (NetDg *)calloc((size_t)net->n_dg + 1, sizeof *net->dg);
    net->area = (NetArea *)calloc((size_t)net->n_area + 1, sizeof *net->area);
    net->pv = (NetPv *)calloc((size_t)net->n_pv + 1, sizeof *net->pv);
    if (!net->node || !net->branch || !net->sw || !net->dg || !net->area || !net->pv ||
        ix_init(&rd->nodes, net->n_node, net->node[0].id, sizeof *net->node) ||
        ix_init(&rd->branches, net->n_branch, net->branch[0].name, sizeof *net->branch))
        return fail(rd, net->counts_line, "counts", "out of memory");

    /* nodes: read them all first, so that n_node is the number defined so far */
    {
        int total = net->n_node;
        net->n_node = 0;
        for (k = 0; k < total; k++) {
            NetNode *nd = &net->node[k];
            if (expect_record(rd, "node") || require_fields(rd, "node", F_NODE)) return -1;
            if (get_name(rd, "node.id", &rd->tok[1], nd->id)) return -1;
            if (ix_find(&rd->nodes, nd->id) >= 0)
                return fail(rd, rd->lineno, "node.id", "node %s is defined twice", nd->id);
            ix_add(&rd->nodes, k);
            for (j = 0; j < 8; j++) {
                snprintf(f, sizeof f, "node.%s", F_NODE[j + 1]);
                if (get_number(rd, f, &rd->tok[j + 2], 0, &v[j])) return -1;
            }
            if (fabs(v[2] + v[3] + v[4] - 1.0) > 1e-9)
                return fail(rd, rd->lineno, "node.pp", "the ZIP coefficients must sum to 1");
            if (fabs(v[5] + v[6] + v[7] - 1.0) > 1e-9)
                return fail(rd, rd->lineno, "node.pq", "the ZIP coefficients must sum to 1");
            nd->p0 = v[0];
            nd->q0 = v[1];
            nd->zp = v[2];
            nd->ip = v[3];
            nd->pp = v[4];
            nd->zq = v[5];
            nd->iq = v[6];
            nd->pq = v[7];
            net->n_node = k + 1;
        }
    }

    for (k = 0; k < net->n_branch; k++) {
        NetBranch *b = &net->branch[k];
        if (expect_record(rd, "branch") || require_fields(rd, "branch", F_BRANCH)) return -1;
        if (get_name(rd, "branch.name", &rd->tok[1], b->name)) return -1;
        if (ix_find(&rd->branches, b->name) >= 0)
            return fail(rd, rd->lineno, "branch.name", "branch %s is defined twice", b->name);
        ix_add(&rd->branches, k);
        if (node_ref(rd, net, "branch.from", &rd->tok[2], &b->from) ||
            node_ref(rd, net, "branch.to", &rd->tok[3], &b->to))
            return -1;
        if (b->from == b->to)
            return fail(rd, rd->lineno, "branch.to", "a branch must join two different nodes");
        if (get_number(rd, "branch.r", &rd->tok[4], 1, &b->r) ||
            get_number(rd, "branch.x", &rd->tok[5], 1, &b->x))
            return -1;
        if (b->r == 0.0 && b->x == 0.0)
            return fail(rd, rd->lineno, "branch.x", "r and x are both zero");
        if (get_number(rd, "branch.b", &rd->tok[6], 1, &b->b) ||
            get_int(rd, "branch.in_service", &rd->tok[7], 0, 1, &b->in_service))
            return -1;
        b->sw = -1;
    }

    for (k = 0; k < net->n_sw; k++) {
        NetSwitch *s = &net->sw[k];
        char br[NET_NAME_LEN];
        int c;
        if (expect_record(rd, "switch") || require_fields(rd, "switch", F_SWITCH)) return -1;
        if (get_name(rd, "switch.name", &rd->tok[1], s->name)) return -1;
        for (j = 0; j < k; j++)
            if (strcmp(net->sw[j].name, s->name) == 0)
                return fail(rd, rd->lineno, "switch.name", "switch %s is defined twice", s->name);
        if (get_name(rd, "switch.branch", &rd->tok[2], br)) return -1;
        s->branch = ix_find(&rd->branches, br);
        if (s->branch < 0) return fail(rd, rd->lineno, "switch.branch", "unknown branch %s", br);
        if (net->branch[s->branch].sw >= 0)
            return fail(rd, rd->lineno, "switch.branch", "branch %s already carries a switch", br);
        net->branch[s->branch].sw = k;
        if ((c = get_choice(rd, "switch.kind", &rd->tok[3], O_SWKIND)) < 0) return -1;
        s->tie = c == 1;
        if ((c = get_choice(rd, "switch.normal", &rd->tok[4], O_STATE)) < 0) return -1;
        s->normal_closed = c == 1;
        if ((c = get_choice(rd, "switch.initial", &rd->tok[5], O_STATE)) < 0) return -1;
        s->initial_closed = c == 1;
    }

    for (k = 0; k < net->n_dg; k++) {
        NetDg *d = &net->dg[k];
        int c;
        if (expect_record(rd, "dg") || require_fields(rd, "dg", F_DG)) return -1;
        if (get_name(rd, "dg.name", &rd->tok[1], d->name)) return -1;
        for (j = 0; j < k; j++)
            if (strcmp(net->dg[j].name, d->name) == 0)
                return fail(rd, rd->lineno, "dg.name", "DG %s is defined twice", d->name);
        if (node_ref(rd, net, "dg.node", &rd->tok[2], &d->node)) return -1;
        if ((c = get_choice(rd, "dg.kind", &rd->tok[3], O_DGKIND)) < 0) return -1;
        d->synchronous = c == 0;
        if (get_number(rd, "dg.s_rated_mva", &rd->tok[4], 2, &d->s_rated)) return -1;
    }

    /* areas: the node lists go to one array (grown as needed) */
    {
        int cap = 0;
        for (k = 0; k < net->n_area; k++) {
            NetArea *a = &net->area[k];
            int c, n, m;
            st = expect_record(rd, "area");
            if (st) return -1;
            if (rd->ntok < 4) {
                static const char *const miss[] = {"name", "critical", "n"};
                snprintf(f, sizeof f, "area.%s", miss[rd->ntok - 1]);
                return fail(rd, rd->lineno, f,
                            "missing: 'area' needs name, critical, n and n node ids");
            }
            if (get_name(rd, "area.name", &rd->tok[1], a->name)) return -1;
            for (j = 0; j < k; j++)
                if (strcmp(net->area[j].name, a->name) == 0)
                    return fail(rd, rd->lineno, "area.name", "area %s is defined twice", a->name);
            if ((c = get_choice(rd, "area.critical", &rd->tok[2], O_CRIT)) < 0) return -1;
            a->critical = c == 0;
            if (get_int(rd, "area.n", &rd->tok[3], 1, NET_MAX_COUNT, &n)) return -1;
            if (rd->ntok - 4 != n)
                return fail(rd, rd->lineno, "area.nodes", "%d node ids, n says %d",
                            rd->ntok - 4, n);
            if (net->n_area_node + n > cap) {
                int newcap = 2 * (net->n_area_node + n);
                int *p = (int *)realloc(net->area_node, (size_t)newcap * sizeof *p);
                if (!p) return fail(rd, rd->lineno, "area.nodes", "out of memory");
                net->area_node = p;
                cap = newcap;
            }
            a->first = net->n_area_node;
            a->n = n;
            for (m = 0; m < n; m++) {
                int idx, q;
                snprintf(f, sizeof f, "area.node%d", m + 1);
                if (node_ref(rd, net, f, &rd->tok[4 + m], &idx)) return -1;
                for (q = 0; q < m; q++)
                    if (net->area_node[a->first + q] == idx)
                        return fail(rd, rd->lineno, f, "node %s is listed twice",
                                    net->node[idx].id);
                net->area_node[a->first + m] = idx;
            }
            net->n_area_node += n;
        }
    }

    for (k = 0; k < net->n_pv; k++) {
        NetPv *p = &net->pv[k];
        if (expect_record(rd, "pv") || require_fields(rd, "pv", F_PV)) return -1;
        if (get_name(rd, "pv.name", &rd->tok[1], p->name)) return -1;
        for (j = 0; j < k; j++)
            if (strcmp(net->pv[j].name, p->name) == 0)
                return fail(rd, rd->lineno, "pv.name", "PV site %s is defined twice", p->name);
        if (node_ref(rd, net, "pv.node", &rd->tok[2], &p->node)) return -1;
    }

    if (expect_record(rd, "end") || require_fields(rd, "end", F_END)) return -1;
    st = next_record(rd);
    if (st < 0) return -1;
    if (st > 0) return fail(rd, rd->lineno, "record", "records after 'end'");
    return 0;
}

int net_parse(const char *buf, size_t len, const NetExpect *expect, NetData *net, char *err,
              size_t errlen) {
    Reader rd;
    size_t k;
    int st;
    memset(net, 0, sizeof *net);
    memset(&rd, 0, sizeof rd);
    rd.buf = buf ? buf : "";
    rd.len = buf ? len : 0;
    rd.err = err;
    rd.errlen = errlen;
    rd.next_line = 1;
    rd.last_line = 1;
    for (k = 0; k < rd.len; k++)
        if (rd.buf[k] == '\n') rd.last_line++;
    rd.tok = (Tok *)calloc(MAX_TOKENS, sizeof *rd.tok);
    if (!rd.tok) {
        snprintf(err, errlen, "line 0, field -: out of memory");
        return -1;
    }
    st = parse_body(&rd, expect, net);
    free(rd.tok);
    free(rd.nodes.slot);
    free(rd.branches.slot);
    if (st) net_release(net);
    return st;
}

int net_read_file(const char *path, const NetExpect *expect, NetData *net, char *err,
                  size_t errlen) {
    FILE *fp;
    char *buf = NULL;
    size_t len = 0, cap = 0;
    int st;
    memset(net, 0, sizeof *net);
    errno = 0;
    fp = fopen(path, "rb");
    if (!fp) {
        snprintf(err, errlen, "cannot open the resource file: %s",
                 errno ? strerror(errno) : "unknown error");
        return -1;
    }
    for (;;) {
        size_t got;
        if (len == cap) {
            char *p;
            if (cap >= (size_t)NET_MAX_FILE) {
                snprintf(err, errlen, "the resource file is larger than %ld bytes", NET_MAX_FILE);
                free(buf);
                fclose(fp);
                return -1;
            }
            cap = cap ? 2 * cap : 65536;
            p = (char *)realloc(buf, cap);
            if (!p) {
                snprintf(err, errlen, "out of memory reading the resource file");
                free(buf);
                fclose(fp);
                return -1;
            }
            buf = p;
        }
        got = fread(buf + len, 1, cap - len, fp);
        len += got;
        if (got == 0) break;
    }
    if (ferror(fp)) {
        snprintf(err, errlen, "error reading the resource file");
        free(buf);
        fclose(fp);
        return -1;
    }
    fclose(fp);
    st = net_parse(buf, len, expect, net, err, errlen);
    free(buf);
    return st;
}

void net_release(NetData *net) {
    if (!net) return;
    free(net->node);
    free(net->branch);
    free(net->sw);
    free(net->dg);
    free(net->area);
    free(net->area_node);
    free(net->pv);
    memset(net, 0, sizeof *net);
}
