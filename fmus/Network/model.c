/* Network: the algebraic network of the microgrid (see README.md in this folder).
 *
 * Unknowns: the node voltages V (system pu, positive sequence, frame rotating at f0).  At an
 * energized node i the nodal current balance is
 *
 *     sum_j Y_ij V_j - sum_{DG k at i} I_N,k + I_load,i(V_i) - I_pv,i(V_i) = 0,
 *
 * with Y the bus admittance matrix of the conducting branches (pi models) plus each DG's
 * Norton admittance G_N + jB_N at its node, I_N the DGs' Norton currents (inputs),
 * I_load = conj(S_load / V) of the ZIP load S_load = load_scale (p0 (zp m^2 + ip m + pp)
 * + j q0 (zq m^2 + iq m + pq)), m = |V|, and I_pv = P_pv / conj(V).  Below m = V_lo the
 * load and the PV injection become the constant admittance that draws their power at V_lo.
 * A de-energized node (no path of conducting branches to a DG node) has V = 0.
 *
 * Sparse solve.  The Jacobian of the real form (2 unknowns per node) has the sparsity of Y:
 * one 2 x 2 block per node and per branch.  At instantiation the nodes are put in a
 * minimum-degree order of the graph of every in-service branch (on a radial feeder: leaves
 * first, no fill; each loop adds a little) and the LU factorization is planned once for
 * that pattern (its fill and the list of block updates), so that a factorization of any
 * topology is one pass over a fixed list and a solve two passes over the factors: the cost
 * grows linearly with the number of nodes on a feeder with few loops.  A branch that does
 * not conduct is a zero block of the pattern, a de-energized node an identity row.  Pivots
 * are the 2 x 2 diagonal blocks (no row exchanges: the diagonal of an admittance matrix
 * dominates its rows in practice); a pivot block whose smaller singular value is below
 * 1e-13 of the largest matrix entry is reported as a singular island.
 *
 * Newton's method with a chord variant: the last LU factorization of the Jacobian is reused
 * (also across solves: Y, the Norton admittances and the loads' constant-impedance part
 * change only at switch operations and parameter changes, the rest of the Jacobian with the
 * voltages) while each step cuts the mismatch by 100x or more; a step that cuts it less
 * renews the factorization at the new point, a step that does not reduce it is redone with
 * a new one, and a fresh Newton step that does not reduce it is shortened (backtracking).
 * Warm start: the last solution.
 */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "netdata.h"
#include "runtime.h"

#define RESOURCE_FILE "network.txt"
#define MSG 600

typedef struct {
    NetData d;
    char path[1024];
    int n, nb; /* nodes, branches */
    /* Y: the complex bus admittance matrix in natural order, CSR over the pattern of every
     * in-service branch (entries of branches that do not conduct are 0) */
    int *y_start, *y_col; /* n + 1, ny: row i is the diagonal, then ascending columns */
    double *y_val;        /* 2 ny: g, b of each entry */
    int *y_diag;          /* n: the diagonal entry of row i (its first) */
    int *br_pos;          /* 4 per branch: entries (f,f), (t,t), (f,t), (t,f); -1 out of service */
    int *y2lu;            /* ny: the LU entry of each Y entry */
    /* LU factors of the real-form Jacobian, 2 x 2 blocks (row-major) in the fill-reducing
     * order: row p is node perm[p]; CSR over the filled pattern, columns ascending */
    int *perm, *pos;                /* n, n */
    int *l_start, *l_col, *l_diag;  /* n + 1, nl, n */
    double *lu;                     /* 4 nl: L (unit diagonal, not stored) and U */
    double *dinv;                   /* 4 n: inverse of each pivot block */
    int *upd_start, *upd;           /* per L entry e: update pairs upd[2u] -= L_e * upd[2u+1] */
    int nl, nupd;
    double *work;                 /* the allocation of the vectors below */
    double *x, *F, *dx, *xt, *Ft, *w; /* 2n each (x, F and xt, Ft swap places) */
    double *x_fac;                /* 2n: the point of the factorization */
    double *gs, *bs;              /* series admittance of each branch */
    int *closed;                  /* per branch: conducts */
    int *closed_y;                /* the closed[] that Y was built for */
    int *live;                    /* per node: energized */
    int *queue;                   /* BFS order of the energized nodes */
    int *adj_start, *adj;         /* per node: its branches (CSR) */
    double *ap2, *ap1, *ap0, *aq2, *aq1, *aq0; /* per node: aggregated load coefficients */
    double *ppv;                  /* per node: PV injection */
    double *gp_lo, *gq_lo;        /* per node: the load's constant admittance below V_lo */
    int *has_load;                /* per node: a load or a PV site (nonzero coefficients) */
    double *inj;                  /* per node: sum of the DG Norton currents (2 per node) */
    double gn_y[DIM_N_DG], bn_y[DIM_N_DG];
    double y_scale; /* largest |g|, |b| of Y's entries */
    double *ysum;   /* per node: sum of |Y_ij| over its row (the size of its current sum) */
    double floor_scale; /* rounding level of a nodal mismatch per unit of ysum (this solve) */
    int y_topo;     /* Y was built for the present topology (closed[]) */
    int y_valid, j_valid;
    /* caches of the last solve (valid flags are cleared when what they depend on changes):
     * the topology of sw_topo, the load coefficients of load_key, and the mismatch f_last at
     * x_last for the currents i_last (so that the next solve from x_last starts from
     * f_last - dI instead of evaluating it again) */
    int topo_valid, n_live, sw_topo[ALEN_N_SW];
    int loads_valid;
    double load_key[2 + DIM_N_PV];
    int f_valid;
    double *f_last, *x_last;
    double i_last[2 * DIM_N_DG];
} Net;

#define NET ((Net *)comp->res)

/* ------------------------------------------------------------ the sparse plan */

typedef struct {
    int *v;
    int n, cap;
} IntList;

static int list_add(ModelInstance *comp, IntList *l, int x) {
    if (l->n == l->cap) {
        const int cap = l->cap ? 2 * l->cap : 4;
        int *p = (int *)model_calloc(comp, (size_t)cap, sizeof(int));
        if (!p) return -1;
        if (l->n) memcpy(p, l->v, (size_t)l->n * sizeof(int));
        model_freemem(comp, l->v);
        l->v = p;
        l->cap = cap;
    }
    l->v[l->n++] = x;
    return 0;
}

static void list_remove(IntList *l, int x) {
    int k;
    for (k = 0; k < l->n; k++) {
        if (l->v[k] == x) {
            l->v[k] = l->v[--l->n];
            return;
        }
    }
}

static int cmp_int(const void *a, const void *b) {
    const int x = *(const int *)a, y = *(const int *)b;
    return (x > y) - (x < y);
}

/* Minimum-degree order of the graph of every in-service branch, the filled pattern of the
 * LU factors in that order, the update list of the numeric factorization, and Y's pattern.
 * Returns 0, or nonzero (logged) when out of memory. */
static int plan(ModelInstance *comp) {
    Net *net = NET;
    const NetData *d = &net->d;
    const int n = net->n, nb = net->nb;
    IntList *g = NULL, *u = NULL; /* elimination graph; U pattern (nodes) of each node */
    int *mark = NULL, *done = NULL, *map = NULL;
    int i, k, p, e, st = -1, stamp = 0;

    g = (IntList *)model_calloc(comp, (size_t)n, sizeof *g);
    u = (IntList *)model_calloc(comp, (size_t)n, sizeof *u);
    mark = (int *)model_calloc(comp, (size_t)n * 3, sizeof(int));
    if (!g || !u || !mark) goto out;
    done = mark + n;
    map = mark + 2 * n;
    for (i = 0; i < n; i++) mark[i] = -1;
    /* the graph: one edge per in-service branch (parallel branches once) */
    for (k = 0; k < nb; k++) {
        const NetBranch *b = &d->branch[k];
        int a;
        if (!b->in_service) continue;
        for (a = 0; a < g[b->from].n && g[b->from].v[a] != b->to; a++) {
        }
        if (a < g[b->from].n) continue;
        if (list_add(comp, &g[b->from], b->to) || list_add(comp, &g[b->to], b->from)) goto out;
    }
    /* Y's pattern: the diagonal first, then the graph's edges, columns ascending */
    net->y_start[0] = 0;
    for (i = 0; i < n; i++) net->y_start[i + 1] = net->y_start[i] + 1 + g[i].n;
    net->y_col = (int *)model_calloc(comp, (size_t)net->y_start[n], sizeof(int));
    net->y_val = (double *)model_calloc(comp, 2 * (size_t)net->y_start[n], sizeof(double));
    net->y2lu = (int *)model_calloc(comp, (size_t)net->y_start[n], sizeof(int));
    if (!net->y_col || !net->y_val || !net->y2lu) goto out;
    for (i = 0; i < n; i++) {
        int *c = net->y_col + net->y_start[i];
        c[0] = i;
        if (g[i].n) memcpy(c + 1, g[i].v, (size_t)g[i].n * sizeof(int));
        qsort(c + 1, (size_t)g[i].n, sizeof(int), cmp_int);
        net->y_diag[i] = net->y_start[i];
    }
    for (k = 0; k < nb; k++) {
        const NetBranch *b = &d->branch[k];
        int *bp = net->br_pos + 4 * k;
        bp[0] = bp[1] = bp[2] = bp[3] = -1;
        if (!b->in_service) continue;
        bp[0] = net->y_diag[b->from];
        bp[1] = net->y_diag[b->to];
        for (e = net->y_start[b->from]; e < net->y_start[b->from + 1]; e++)
            if (net->y_col[e] == b->to) bp[2] = e;
        for (e = net->y_start[b->to]; e < net->y_start[b->to + 1]; e++)
            if (net->y_col[e] == b->from) bp[3] = e;
    }
    /* minimum degree (ties: the lowest index); eliminating a node joins its neighbours */
    for (p = 0; p < n; p++) {
        int best = -1, a, c;
        for (i = 0; i < n; i++)
            if (!done[i] && (best < 0 || g[i].n < g[best].n)) best = i;
        done[best] = 1;
        net->perm[p] = best;
        net->pos[best] = p;
        u[best] = g[best]; /* its neighbours now: the U pattern of its row */
        g[best].v = NULL;
        g[best].n = g[best].cap = 0;
        for (a = 0; a < u[best].n; a++) {
            IntList *ga = &g[u[best].v[a]];
            stamp++;
            list_remove(ga, best);
            for (c = 0; c < ga->n; c++) mark[ga->v[c]] = stamp;
            mark[u[best].v[a]] = stamp;
            for (c = 0; c < u[best].n; c++) {
                const int j = u[best].v[c];
                if (mark[j] != stamp) {
                    if (list_add(comp, ga, j)) goto out;
                    mark[j] = stamp;
                }
            }
        }
    }
    /* the filled pattern by rows (positions): L columns ascending, the diagonal, U columns */
    for (p = 0; p <= n; p++) net->l_start[p] = 0;
    for (p = 0; p < n; p++) {
        const IntList *up = &u[net->perm[p]];
        int a;
        net->l_start[p + 1] += 1 + up->n; /* diagonal and U of row p */
        for (a = 0; a < up->n; a++) net->l_start[net->pos[up->v[a]] + 1]++; /* L by symmetry */
    }
    for (p = 0; p < n; p++) net->l_start[p + 1] += net->l_start[p];
    net->nl = net->l_start[n];
    net->l_col = (int *)model_calloc(comp, (size_t)net->nl, sizeof(int));
    net->lu = (double *)model_calloc(comp, 4 * (size_t)net->nl, sizeof(double));
    net->upd_start = (int *)model_calloc(comp, (size_t)net->nl + 1, sizeof(int));
    if (!net->l_col || !net->lu || !net->upd_start) goto out;
    {
        int *fill = map; /* next free entry per row */
        for (p = 0; p < n; p++) fill[p] = net->l_start[p];
        for (p = 0; p < n; p++) { /* rows in order: the L entries of later rows ascend */
            const IntList *up = &u[net->perm[p]];
            int a;
            for (a = 0; a < up->n; a++) net->l_col[fill[net->pos[up->v[a]]]++] = p;
        }
        for (p = 0; p < n; p++) {
            const IntList *up = &u[net->perm[p]];
            int a, e0;
            net->l_diag[p] = fill[p];
            net->l_col[fill[p]++] = p;
            e0 = fill[p];
            for (a = 0; a < up->n; a++) net->l_col[fill[p]++] = net->pos[up->v[a]];
            qsort(net->l_col + e0, (size_t)up->n, sizeof(int), cmp_int);
        }
    }
    /* the update list: for L entry e = (p, q), every U entry r = (q, c) of row q updates the
     * entry (p, c) of row p (it exists: eliminating q joined its later neighbours) */
    for (i = 0; i < n; i++) map[i] = -1;
    for (k = 0; k < 2; k++) { /* count, then fill */
        int nu = 0;
        for (p = 0; p < n; p++) {
            for (e = net->l_start[p]; e < net->l_start[p + 1]; e++) map[net->l_col[e]] = e;
            for (e = net->l_start[p]; e < net->l_diag[p]; e++) {
                const int q = net->l_col[e];
                int r;
                if (k) net->upd_start[e] = nu;
                for (r = net->l_diag[q] + 1; r < net->l_start[q + 1]; r++) {
                    const int dest = map[net->l_col[r]];
                    if (dest < 0) {
                        log_error(comp, "Network: internal error: the fill pattern misses "
                                        "entry (%d, %d)", p, net->l_col[r]);
                        st = -2;
                        goto out;
                    }
                    if (k) {
                        net->upd[2 * nu] = dest;
                        net->upd[2 * nu + 1] = r;
                    }
                    nu++;
                }
                if (k) net->upd_start[e + 1] = nu;
            }
            for (e = net->l_start[p]; e < net->l_start[p + 1]; e++) map[net->l_col[e]] = -1;
        }
        if (!k) {
            net->nupd = nu;
            net->upd = (int *)model_calloc(comp, 2 * (size_t)nu + 2, sizeof(int));
            if (!net->upd) goto out;
        }
    }
    /* each Y entry's place in the factors */
    for (i = 0; i < n; i++) {
        const int pr = net->pos[i];
        for (e = net->l_start[pr]; e < net->l_start[pr + 1]; e++) map[net->l_col[e]] = e;
        for (e = net->y_start[i]; e < net->y_start[i + 1]; e++) {
            net->y2lu[e] = map[net->pos[net->y_col[e]]];
            if (net->y2lu[e] < 0) {
                log_error(comp, "Network: internal error: Y entry (%d, %d) outside the pattern", i,
                          net->y_col[e]);
                st = -2;
                goto out;
            }
        }
        for (e = net->l_start[pr]; e < net->l_start[pr + 1]; e++) map[net->l_col[e]] = -1;
    }
    st = 0;
out:
    if (g)
        for (i = 0; i < n; i++) model_freemem(comp, g[i].v);
    if (u)
        for (i = 0; i < n; i++) model_freemem(comp, u[i].v);
    model_freemem(comp, g);
    model_freemem(comp, u);
    model_freemem(comp, mark);
    if (st == -1) log_error(comp, "Network: out of memory for a network of %d nodes", n);
    return st;
}

/* ------------------------------------------------------------ instantiate */

Status model_instantiate(ModelInstance *comp) {
    char err[MSG];
    Net *net;
    NetExpect ex;
    int k, n, nb;
    net = (Net *)model_calloc(comp, 1, sizeof *net);
    if (!net) {
        log_error(comp, "Network: out of memory");
        return Error;
    }
    comp->res = net;
    if (resource_path(comp, RESOURCE_FILE, net->path, sizeof net->path) != 0) {
        model_free(comp);
        return Error;
    }
    ex.count[0] = DIM_N_NODE;
    ex.count[1] = -1;
    ex.count[2] = DIM_N_SW;
    ex.count[3] = DIM_N_DG;
    ex.count[4] = DIM_N_AREA;
    ex.count[5] = DIM_N_PV;
    if (net_read_file(net->path, &ex, &net->d, err, sizeof err) != 0) {
        log_error(comp, "Network: %s: %s", net->path, err);
        model_free(comp);
        return Error;
    }
    n = net->n = net->d.n_node;
    nb = net->nb = net->d.n_branch;
    net->work = (double *)model_calloc(comp, (size_t)n * 24, sizeof(double));
    net->x = net->work;
    net->gs = (double *)model_calloc(comp, (size_t)nb * 2, sizeof(double));
    net->closed = (int *)model_calloc(comp, (size_t)nb * 2, sizeof(int));
    net->live = (int *)model_calloc(comp, (size_t)n * 3, sizeof(int));
    net->adj_start = (int *)model_calloc(comp, (size_t)n + 1, sizeof(int));
    net->adj = (int *)model_calloc(comp, (size_t)nb * 2, sizeof(int));
    net->ap2 = (double *)model_calloc(comp, (size_t)n * 10, sizeof(double));
    net->y_start = (int *)model_calloc(comp, 2 * (size_t)n + 1, sizeof(int));
    net->br_pos = (int *)model_calloc(comp, 4 * (size_t)nb + 1, sizeof(int));
    net->perm = (int *)model_calloc(comp, 2 * (size_t)n, sizeof(int));
    net->l_start = (int *)model_calloc(comp, 2 * (size_t)n + 1, sizeof(int));
    if (!net->work || !net->gs || !net->closed || !net->live || !net->adj_start || !net->adj ||
        !net->ap2 || !net->y_start || !net->br_pos || !net->perm || !net->l_start) {
        log_error(comp, "Network: out of memory for a network of %d nodes", n);
        model_free(comp);
        return Error;
    }
    net->F = net->x + 2 * n;
    net->dx = net->x + 4 * n;
    net->xt = net->x + 6 * n;
    net->Ft = net->x + 8 * n;
    net->w = net->x + 10 * n;
    net->dinv = net->x + 12 * n;
    net->inj = net->x + 16 * n;
    net->f_last = net->x + 18 * n;
    net->x_last = net->x + 20 * n;
    net->x_fac = net->x + 22 * n;
    net->bs = net->gs + nb;
    net->closed_y = net->closed + nb;
    net->queue = net->live + n;
    net->has_load = net->live + 2 * n;
    net->ap1 = net->ap2 + n;
    net->ap0 = net->ap2 + 2 * n;
    net->aq2 = net->ap2 + 3 * n;
    net->aq1 = net->ap2 + 4 * n;
    net->aq0 = net->ap2 + 5 * n;
    net->ppv = net->ap2 + 6 * n;
    net->gp_lo = net->ap2 + 7 * n;
    net->gq_lo = net->ap2 + 8 * n;
    net->ysum = net->ap2 + 9 * n;
    net->y_diag = net->y_start + n + 1;
    net->pos = net->perm + n;
    net->l_diag = net->l_start + n + 1;
    for (k = 0; k < nb; k++) {
        const NetBranch *b = &net->d.branch[k];
        const double z2 = b->r * b->r + b->x * b->x;
        net->gs[k] = b->r / z2;
        net->bs[k] = -b->x / z2;
        if (!isfinite(net->gs[k]) || !isfinite(net->bs[k])) {
            log_error(comp, "Network: %s: branch %s: the impedance r = %g, x = %g is too small",
                      net->path, b->name, b->r, b->x);
            model_free(comp);
            return Error;
        }
        net->adj_start[b->from + 1]++;
        net->adj_start[b->to + 1]++;
    }
    for (k = 0; k < n; k++) net->adj_start[k + 1] += net->adj_start[k];
    {
        int *fill = net->queue; /* scratch */
        for (k = 0; k < n; k++) fill[k] = net->adj_start[k];
        for (k = 0; k < nb; k++) {
            net->adj[fill[net->d.branch[k].from]++] = k;
            net->adj[fill[net->d.branch[k].to]++] = k;
        }
    }
    if (plan(comp) != 0) {
        model_free(comp);
        return Error;
    }
    return OK;
}

void model_free(ModelInstance *comp) {
    Net *net = NET;
    if (!net) return;
    net_release(&net->d);
    model_freemem(comp, net->work);
    model_freemem(comp, net->gs);
    model_freemem(comp, net->closed);
    model_freemem(comp, net->live);
    model_freemem(comp, net->adj_start);
    model_freemem(comp, net->adj);
    model_freemem(comp, net->ap2);
    model_freemem(comp, net->y_start);
    model_freemem(comp, net->y_col);
    model_freemem(comp, net->y_val);
    model_freemem(comp, net->y2lu);
    model_freemem(comp, net->br_pos);
    model_freemem(comp, net->perm);
    model_freemem(comp, net->l_start);
    model_freemem(comp, net->l_col);
    model_freemem(comp, net->lu);
    model_freemem(comp, net->upd_start);
    model_freemem(comp, net->upd);
    model_freemem(comp, net);
    comp->res = NULL;
}

Status model_validate(ModelInstance *comp) {
    /* the table checks finiteness, G_N >= 0, 0 < V_lo <= 1, 0 < tol <= 1e-4, max_iter */
    (void)comp;
    return OK;
}

Status model_initialize(ModelInstance *comp) {
    DATA.have_solution = 0;
    return OK;
}

Status model_derivatives(ModelInstance *comp) {
    (void)comp;
    return OK;
}

Status model_event(ModelInstance *comp) {
    (void)comp;
    return OK;
}

/* ------------------------------------------------------------ the solve */

/* Topology: conducting branches and energized nodes (BFS from the DG nodes). Returns the
 * number of energized nodes; queue[0 .. count-1] lists them in BFS order. */
static int topology(ModelInstance *comp) {
    Net *net = NET;
    const NetData *d = &net->d;
    int k, head = 0, tail = 0;
    for (k = 0; k < d->n_branch; k++) {
        const NetBranch *b = &d->branch[k];
        net->closed[k] = b->in_service && (b->sw < 0 || (b->sw < DIM_N_SW && BA(sw, b->sw)));
    }
    memset(net->live, 0, (size_t)net->n * sizeof(int));
    for (k = 0; k < d->n_dg; k++) {
        const int i = d->dg[k].node;
        if (!net->live[i]) {
            net->live[i] = 1;
            net->queue[tail++] = i;
        }
    }
    while (head < tail) {
        const int i = net->queue[head++];
        int a;
        for (a = net->adj_start[i]; a < net->adj_start[i + 1]; a++) {
            const int br = net->adj[a];
            const NetBranch *b = &d->branch[br];
            const int j = b->from == i ? b->to : b->from;
            if (net->closed[br] && !net->live[j]) {
                net->live[j] = 1;
                net->queue[tail++] = j;
            }
        }
    }
    return tail;
}

static void add_y(Net *net, int e, double g, double b) {
    net->y_val[2 * e] += g;
    net->y_val[2 * e + 1] += b;
}

/* (Re)build Y when the conducting branches or the Norton admittances changed; 1 if it did. */
static int build_y(ModelInstance *comp) {
    Net *net = NET;
    const NetData *d = &net->d;
    int k, same = net->y_valid;
    for (k = 0; same && !net->y_topo && k < d->n_branch; k++)
        same = net->closed[k] == net->closed_y[k];
    for (k = 0; same && k < DIM_N_DG; k++)
        same = RA(G_N, k) == net->gn_y[k] && RA(B_N, k) == net->bn_y[k];
    if (same) return 0;
    memset(net->y_val, 0, 2 * (size_t)net->y_start[net->n] * sizeof(double));
    for (k = 0; k < d->n_branch; k++) {
        const NetBranch *b = &d->branch[k];
        const int *bp = net->br_pos + 4 * k;
        net->closed_y[k] = net->closed[k];
        if (!net->closed[k]) continue;
        add_y(net, bp[0], net->gs[k], net->bs[k] + 0.5 * b->b);
        add_y(net, bp[1], net->gs[k], net->bs[k] + 0.5 * b->b);
        add_y(net, bp[2], -net->gs[k], -net->bs[k]);
        add_y(net, bp[3], -net->gs[k], -net->bs[k]);
    }
    for (k = 0; k < DIM_N_DG; k++) {
        add_y(net, net->y_diag[d->dg[k].node], RA(G_N, k), RA(B_N, k));
        net->gn_y[k] = RA(G_N, k);
        net->bn_y[k] = RA(B_N, k);
    }
    net->y_topo = 1;
    for (k = 0; k < net->n; k++) {
        int e;
        net->ysum[k] = 0.0;
        for (e = net->y_start[k]; e < net->y_start[k + 1]; e++)
            net->ysum[k] += hypot(net->y_val[2 * e], net->y_val[2 * e + 1]);
    }
    net->y_scale = 0.0;
    for (k = 0; k < 2 * net->y_start[net->n]; k++)
        if (fabs(net->y_val[k]) > net->y_scale) net->y_scale = fabs(net->y_val[k]);
    net->y_valid = 1;
    net->j_valid = 0;
    return 1;
}

/* Load (minus PV) at one node as a voltage-dependent admittance: I = (gp - j gq) V, with
 * gp = P(m)/m^2, gq = Q(m)/m^2 and their derivatives by m (m = |V|, m2 = m^2). */
static void load_adm(const Net *net, int i, double m2, double vlo, double *gp, double *gq,
                     double *dgp, double *dgq) {
    if (m2 >= vlo * vlo) {
        const double r = 1.0 / sqrt(m2);
        *gp = net->ap2[i] + (net->ap1[i] + net->ap0[i] * r) * r;
        *gq = net->aq2[i] + (net->aq1[i] + net->aq0[i] * r) * r;
        *dgp = -(net->ap1[i] + 2.0 * net->ap0[i] * r) * r * r;
        *dgq = -(net->aq1[i] + 2.0 * net->aq0[i] * r) * r * r;
    } else {
        *gp = net->gp_lo[i];
        *gq = net->gq_lo[i];
        *dgp = *dgq = 0.0;
    }
}

/* Mismatch F(x) at energized nodes (F = x at de-energized ones); returns ||F||_2^2, and in
 * *fmax the largest excess of a node's |F| component over the rounding level of its current
 * sum (floor_scale * ysum: a sum of terms of size ysum |V| is not exact to better than that),
 * 0 if none exceeds it, NaN if F has one.  The DG currents are in net->inj. */
static double residual(ModelInstance *comp, const double *x, double *F, double *fmax) {
    Net *net = NET;
    const int *ys = net->y_start, *yc = net->y_col, *live = net->live, *has = net->has_load;
    const double *yv = net->y_val, *inj = net->inj, *ysum = net->ysum;
    const double vlo = R(V_lo), vlo2 = vlo * vlo, fs = net->floor_scale;
    double s2 = 0.0, big = 0.0;
    int i, e;
    for (i = 0; i < net->n; i++) {
        const double vr = x[2 * i], vi = x[2 * i + 1];
        double fr, fi, a;
        if (!live[i]) {
            fr = vr;
            fi = vi;
        } else {
            /* the diagonal entry plus the load's admittance (gp - j gq), then the others */
            double g = yv[2 * ys[i]], b = yv[2 * ys[i] + 1];
            if (has[i]) {
                const double m2 = vr * vr + vi * vi;
                if (m2 >= vlo2) {
                    const double r = 1.0 / sqrt(m2);
                    g += net->ap2[i] + (net->ap1[i] + net->ap0[i] * r) * r;
                    b -= net->aq2[i] + (net->aq1[i] + net->aq0[i] * r) * r;
                } else {
                    g += net->gp_lo[i];
                    b -= net->gq_lo[i];
                }
            }
            fr = g * vr - b * vi - inj[2 * i];
            fi = b * vr + g * vi - inj[2 * i + 1];
            for (e = ys[i] + 1; e < ys[i + 1]; e++) {
                const double ge = yv[2 * e], be = yv[2 * e + 1];
                const double ur = x[2 * yc[e]], ui = x[2 * yc[e] + 1];
                fr += ge * ur - be * ui;
                fi += be * ur + ge * ui;
            }
        }
        F[2 * i] = fr;
        F[2 * i + 1] = fi;
        s2 += fr * fr + fi * fi;
        a = (fabs(fr) > fabs(fi) ? fabs(fr) : fabs(fi)) - fs * ysum[i];
        big = a > big ? a : big;
    }
    *fmax = s2 == s2 ? big : s2;
    return s2;
}

/* Squared norm and largest excess over the rounding level (as residual) of a known
 * mismatch F; with floor = 0, the largest component (NaN if F has one). */
static double norms(const Net *net, const double *F, double floor, double *fmax) {
    double s2 = 0.0, big = 0.0;
    int i;
    for (i = 0; i < net->n; i++) {
        const double fr = F[2 * i], fi = F[2 * i + 1];
        const double a = (fabs(fr) > fabs(fi) ? fabs(fr) : fabs(fi)) - floor * net->ysum[i];
        s2 += fr * fr + fi * fi;
        big = a > big ? a : big;
    }
    *fmax = s2 == s2 ? big : s2;
    return s2;
}

/* The largest mismatch component (NaN if there is one). */
static double raw_max(const Net *net, const double *F) {
    double fm;
    norms(net, F, 0.0, &fm);
    return fm;
}

/* The node of the largest (or a non-finite) mismatch component, for messages. */
static int worst_node(const Net *net, const double *F) {
    double big = -1.0;
    int k, at = 0;
    for (k = 0; k < 2 * net->n; k++) {
        const double a = fabs(F[k]);
        if (a > big || a != a) {
            big = a == a ? a : HUGE_VAL;
            at = k / 2;
        }
    }
    return at;
}

/* 2 x 2 blocks, row-major: c -= a b */
static void blk_mulsub(double *c, const double *a, const double *b) {
    c[0] -= a[0] * b[0] + a[1] * b[2];
    c[1] -= a[0] * b[1] + a[1] * b[3];
    c[2] -= a[2] * b[0] + a[3] * b[2];
    c[3] -= a[2] * b[1] + a[3] * b[3];
}

/* Jacobian at x into the block LU factors.  Returns -1 (node in *bad) if a pivot block is
 * singular. */
static int factor(ModelInstance *comp, const double *x, int *bad) {
    Net *net = NET;
    const int n = net->n;
    const double vlo = R(V_lo);
    double *lu = net->lu;
    double scale = 0.0;
    int i, p, e, k;
    memset(lu, 0, 4 * (size_t)net->nl * sizeof(double));
    memcpy(net->x_fac, x, 2 * (size_t)n * sizeof(double));
    for (i = 0; i < n; i++) {
        double *dg = lu + 4 * net->y2lu[net->y_diag[i]];
        if (!net->live[i]) {
            dg[0] = dg[3] = 1.0;
            continue;
        }
        for (e = net->y_start[i]; e < net->y_start[i + 1]; e++) {
            double *blk = lu + 4 * net->y2lu[e];
            const double g = net->y_val[2 * e], b = net->y_val[2 * e + 1];
            blk[0] = g;
            blk[1] = -b;
            blk[2] = b;
            blk[3] = g;
        }
        if (net->has_load[i]) {
            const double vr = x[2 * i], vi = x[2 * i + 1];
            const double mag = sqrt(vr * vr + vi * vi);
            double gp, gq, dgp, dgq;
            load_adm(net, i, vr * vr + vi * vi, vlo, &gp, &gq, &dgp, &dgq);
            dg[0] += gp;
            dg[1] += gq;
            dg[2] -= gq;
            dg[3] += gp;
            if (dgp != 0.0 || dgq != 0.0) {
                const double ar = (dgp * vr + dgq * vi) / mag; /* d(I_re)/dm */
                const double ai = (dgp * vi - dgq * vr) / mag; /* d(I_im)/dm */
                dg[0] += ar * vr;
                dg[1] += ar * vi;
                dg[2] += ai * vr;
                dg[3] += ai * vi;
            }
        }
    }
    /* the largest entry: Y's, or a diagonal block's with the loads */
    scale = net->y_scale;
    for (i = 0; i < n; i++) {
        const double *dg = lu + 4 * net->y2lu[net->y_diag[i]];
        for (k = 0; k < 4; k++)
            if (fabs(dg[k]) > scale) scale = fabs(dg[k]);
    }
    for (p = 0; p < n; p++) {
        double *dv = net->dinv + 4 * p, *dg;
        double det, fro;
        for (e = net->l_start[p]; e < net->l_diag[p]; e++) {
            double *l = lu + 4 * e;
            const double *di = net->dinv + 4 * net->l_col[e];
            const double l0 = l[0] * di[0] + l[1] * di[2], l1 = l[0] * di[1] + l[1] * di[3];
            const double l2 = l[2] * di[0] + l[3] * di[2], l3 = l[2] * di[1] + l[3] * di[3];
            int q;
            l[0] = l0;
            l[1] = l1;
            l[2] = l2;
            l[3] = l3;
            for (q = net->upd_start[e]; q < net->upd_start[e + 1]; q++)
                blk_mulsub(lu + 4 * net->upd[2 * q], l, lu + 4 * net->upd[2 * q + 1]);
        }
        dg = lu + 4 * net->l_diag[p];
        det = dg[0] * dg[3] - dg[1] * dg[2];
        fro = sqrt(dg[0] * dg[0] + dg[1] * dg[1] + dg[2] * dg[2] + dg[3] * dg[3]);
        /* the smaller singular value det / s_max >= det / ||.||_F */
        if (!(fabs(det) > 1e-13 * scale * fro)) {
            *bad = net->perm[p];
            return -1;
        }
        dv[0] = dg[3] / det;
        dv[1] = -dg[1] / det;
        dv[2] = -dg[2] / det;
        dv[3] = dg[0] / det;
    }
    return 0;
}

/* dx = -J^{-1} F with the stored factors, of the Jacobian at x_fac, used at x.
 *
 * The mismatch is invariant under a rotation of every voltage by one angle (the loads draw
 * I(e^{ja} V) = e^{ja} I(V)), so J(e^{ja} V) = R J(V) R^-1 with R the rotation by a at every
 * node.  While the microgrid runs off f0 its voltages turn in the f0 frame; the factors are
 * used in the frame turned by the angle a that best maps x_fac onto x (the angle of
 * sum_i x_i conj(x_fac,i)): dx = -R J(x_fac)^-1 R^-1 F.  That keeps a factorization good for
 * as long as the voltage magnitudes and relative angles hold, not only the absolute angle. */
static void lu_solve(const Net *net, const double *x, const double *F, double *dx) {
    const int n = net->n;
    const double *lu = net->lu, *xf = net->x_fac;
    double *w = net->w;
    double cr = 0.0, ci = 0.0, c2;
    int p, e, i;
    for (i = 0; i < n; i++) { /* x conj(x_fac) */
        cr += x[2 * i] * xf[2 * i] + x[2 * i + 1] * xf[2 * i + 1];
        ci += x[2 * i + 1] * xf[2 * i] - x[2 * i] * xf[2 * i + 1];
    }
    c2 = sqrt(cr * cr + ci * ci);
    if (c2 > 1e-300 && isfinite(c2)) {
        cr /= c2;
        ci /= c2;
    } else {
        cr = 1.0;
        ci = 0.0;
    }
    for (p = 0; p < n; p++) {
        const int k = net->perm[p];
        /* -R^-1 F: multiply by conj(c) */
        double a = -(cr * F[2 * k] + ci * F[2 * k + 1]);
        double b = -(cr * F[2 * k + 1] - ci * F[2 * k]);
        for (e = net->l_start[p]; e < net->l_diag[p]; e++) {
            const double *l = lu + 4 * e;
            const double *y = w + 2 * net->l_col[e];
            a -= l[0] * y[0] + l[1] * y[1];
            b -= l[2] * y[0] + l[3] * y[1];
        }
        w[2 * p] = a;
        w[2 * p + 1] = b;
    }
    for (p = n - 1; p >= 0; p--) {
        const double *dv = net->dinv + 4 * p;
        double a = w[2 * p], b = w[2 * p + 1];
        const int k = net->perm[p];
        for (e = net->l_diag[p] + 1; e < net->l_start[p + 1]; e++) {
            const double *u = lu + 4 * e;
            const double *y = w + 2 * net->l_col[e];
            a -= u[0] * y[0] + u[1] * y[1];
            b -= u[2] * y[0] + u[3] * y[1];
        }
        w[2 * p] = dv[0] * a + dv[1] * b;
        w[2 * p + 1] = dv[2] * a + dv[3] * b;
        /* R: multiply by c */
        dx[2 * k] = cr * w[2 * p] - ci * w[2 * p + 1];
        dx[2 * k + 1] = ci * w[2 * p] + cr * w[2 * p + 1];
    }
}

/* Initial guess: the last solution where there is one, else the voltage of the node that
 * energized it (BFS parent), else (a DG node) the Norton source's open-circuit voltage. */
static void initial_guess(ModelInstance *comp, int n_live, int use_last) {
    Net *net = NET;
    const NetData *d = &net->d;
    int q, k, same = use_last && DATA.have_solution;
    for (k = 0; same && k < DIM_N_SW; k++) same = DATA.key_int[k] == (BA(sw, k) ? 1 : 0);
    if (same) { /* the last solution's topology: its voltages (0 where de-energized) */
        for (k = 0; k < net->n; k++) {
            net->x[2 * k] = DATA.v_re[k];
            net->x[2 * k + 1] = DATA.v_im[k];
        }
        return;
    }
    for (k = 0; k < 2 * net->n; k++) net->x[k] = 0.0;
    for (q = 0; q < n_live; q++) {
        const int i = net->queue[q];
        double vr = 0.0, vi = 0.0;
        int a, have = 0;
        if (use_last && DATA.have_solution && (DATA.v_re[i] != 0.0 || DATA.v_im[i] != 0.0)) {
            vr = DATA.v_re[i];
            vi = DATA.v_im[i];
            have = 1;
        }
        for (a = net->adj_start[i]; !have && a < net->adj_start[i + 1]; a++) {
            const int br = net->adj[a];
            const int j = d->branch[br].from == i ? d->branch[br].to : d->branch[br].from;
            if (net->closed[br] && (net->x[2 * j] != 0.0 || net->x[2 * j + 1] != 0.0)) {
                vr = net->x[2 * j];
                vi = net->x[2 * j + 1];
                have = 1;
            }
        }
        if (!have) {
            double ir = 0.0, ii = 0.0, g = 0.0, b = 0.0;
            for (k = 0; k < d->n_dg; k++) {
                if (d->dg[k].node != i) continue;
                ir += RA(I_re, k);
                ii += RA(I_im, k);
                g += RA(G_N, k);
                b += RA(B_N, k);
            }
            if (g * g + b * b > 1e-12) { /* E = I_N / Y_N */
                const double y2 = g * g + b * b;
                vr = (ir * g + ii * b) / y2;
                vi = (ii * g - ir * b) / y2;
            } else if (ir * ir + ii * ii > 1e-24) { /* a current source: its angle */
                const double a2 = sqrt(ir * ir + ii * ii);
                vr = ir / a2;
                vi = ii / a2;
            } else {
                vr = 1.0;
                vi = 0.0;
            }
            if (!(vr * vr + vi * vi > 0.01 && vr * vr + vi * vi < 4.0)) {
                const double a2 = sqrt(vr * vr + vi * vi);
                if (a2 > 0.0 && isfinite(a2)) {
                    vr /= a2;
                    vi /= a2;
                } else {
                    vr = 1.0;
                    vi = 0.0;
                }
            }
        }
        net->x[2 * i] = vr;
        net->x[2 * i + 1] = vi;
    }
}

static void make_key(ModelInstance *comp, double *key, int *key_int) {
    int k, p = 0;
    for (k = 0; k < DIM_N_DG; k++) {
        key[p++] = RA(G_N, k);
        key[p++] = RA(B_N, k);
        key[p++] = RA(I_re, k);
        key[p++] = RA(I_im, k);
    }
    key[p++] = R(load_scale);
    for (k = 0; k < DIM_N_PV; k++) key[p++] = RA(P_pv, k);
    key[p++] = R(V_lo);
    key[p++] = R(tol);
    for (k = 0; k < DIM_N_SW; k++) key_int[k] = BA(sw, k) ? 1 : 0;
    key_int[DIM_N_SW] = I(max_iter);
}

static void swap_xf(Net *net);

/* Newton/chord iteration from net->x.  When have_f, net->F holds its mismatch already, with
 * squared norm *s2_in and largest component *fmax_out.  Returns 0 when converged, 1 when
 * the budget of linear solves is used up, 2 when no step reduces the mismatch, 3 when the
 * Jacobian is singular (node in *bad).  *fmax_out: the largest mismatch at the end
 * (net->F holds the mismatch at net->x). */
static int newton(ModelInstance *comp, int budget, int have_f, double s2_in, int *iter,
                  int *nfac, double *fmax_out, int *bad) {
    Net *net = NET;
    const int m = 2 * net->n;
    const double tol = R(tol);
    int k, used = 0, fresh = 0;
    double s2, fm = *fmax_out;
    s2 = have_f ? s2_in : residual(comp, net->x, net->F, &fm);
    *fmax_out = fm;
    while (!(fm <= tol)) {
        double s2t, fmt;
        if (used >= budget) return 1;
        if (!net->j_valid) {
            if (factor(comp, net->x, bad) != 0) return 3;
            net->j_valid = 1;
            fresh = 1;
            (*nfac)++;
        }
        lu_solve(net, net->x, net->F, net->dx);
        used++;
        (*iter)++;
        for (k = 0; k < m; k++) net->xt[k] = net->x[k] + net->dx[k];
        s2t = residual(comp, net->xt, net->Ft, &fmt);
        if (fmt <= tol || s2t < s2) {
            /* a reused (chord) Jacobian that cuts the mismatch by less than 100x is renewed
             * at the new point, so that the next solves reuse a good one */
            if (!fresh && fmt > tol && s2t > 1e-4 * s2) net->j_valid = 0;
            swap_xf(net);
            s2 = s2t;
            fm = fmt;
            fresh = 0;
        } else if (!fresh) { /* the reused Jacobian is too far off: a new one at x */
            net->j_valid = 0;
        } else { /* a fresh Newton step that does not reduce the mismatch: backtrack */
            double alpha = 0.5;
            int ls, ok = 0;
            for (ls = 0; ls < 30 && !ok; ls++, alpha *= 0.5) {
                for (k = 0; k < m; k++) net->xt[k] = net->x[k] + alpha * net->dx[k];
                s2t = residual(comp, net->xt, net->Ft, &fmt);
                ok = s2t < (1.0 - 1e-4 * alpha) * s2;
            }
            if (!ok) return 2;
            swap_xf(net);
            s2 = s2t;
            fm = fmt;
            net->j_valid = 0;
        }
        *fmax_out = fm;
    }
    return 0;
}

/* The trial point and its mismatch become the iterate. */
static void swap_xf(Net *net) {
    double *t = net->x;
    net->x = net->xt;
    net->xt = t;
    t = net->F;
    net->F = net->Ft;
    net->Ft = t;
}

/* Topology, Y and the load coefficients, rebuilt only when what they depend on changed;
 * the DG currents per node.  Clears f_valid when the mismatch function changed. */
static void prepare(ModelInstance *comp) {
    Net *net = NET;
    const NetData *d = &net->d;
    int k, i;
    for (k = 0; net->topo_valid && k < DIM_N_SW; k++)
        if ((BA(sw, k) != 0) != net->sw_topo[k]) net->topo_valid = 0;
    if (!net->topo_valid) {
        net->n_live = topology(comp);
        net->y_topo = 0;
        for (k = 0; k < DIM_N_SW; k++) net->sw_topo[k] = BA(sw, k) != 0;
        net->topo_valid = 1;
        net->f_valid = 0;
    }
    if (build_y(comp)) net->f_valid = 0;
    if (net->loads_valid && net->load_key[0] == R(load_scale) && net->load_key[1] == R(V_lo)) {
        for (k = 0; k < DIM_N_PV && net->loads_valid; k++)
            if (net->load_key[2 + k] != RA(P_pv, k)) net->loads_valid = 0;
    } else {
        net->loads_valid = 0;
    }
    if (!net->loads_valid) {
        /* aggregated load coefficients per node */
        const double s = R(load_scale), r = 1.0 / R(V_lo);
        for (i = 0; i < net->n; i++) {
            const NetNode *nd = &d->node[i];
            net->ppv[i] = 0.0;
            net->ap2[i] = s * nd->p0 * nd->zp;
            net->ap1[i] = s * nd->p0 * nd->ip;
            net->ap0[i] = s * nd->p0 * nd->pp;
            net->aq2[i] = s * nd->q0 * nd->zq;
            net->aq1[i] = s * nd->q0 * nd->iq;
            net->aq0[i] = s * nd->q0 * nd->pq;
        }
        for (k = 0; k < d->n_pv && k < DIM_N_PV; k++) { /* (n_pv is DIM_N_PV, checked) */
            net->ppv[d->pv[k].node] += RA(P_pv, k);
            net->ap0[d->pv[k].node] -= RA(P_pv, k);
        }
        for (i = 0; i < net->n; i++) {
            net->has_load[i] = net->ap2[i] != 0.0 || net->ap1[i] != 0.0 ||
                               net->ap0[i] != 0.0 || net->aq2[i] != 0.0 ||
                               net->aq1[i] != 0.0 || net->aq0[i] != 0.0;
            net->gp_lo[i] = net->ap2[i] + (net->ap1[i] + net->ap0[i] * r) * r;
            net->gq_lo[i] = net->aq2[i] + (net->aq1[i] + net->aq0[i] * r) * r;
        }
        net->load_key[0] = R(load_scale);
        net->load_key[1] = R(V_lo);
        for (k = 0; k < DIM_N_PV; k++) net->load_key[2 + k] = RA(P_pv, k);
        net->loads_valid = 1;
        net->f_valid = 0;
        /* the factorization stays: its loads' part is old, but a chord Jacobian is only
         * renewed when it converges too slowly (a load_scale or P_pv signal changes the
         * loads a little at every step) */
    }
    memset(net->inj, 0, 2 * (size_t)net->n * sizeof(double));
    for (k = 0; k < d->n_dg; k++) {
        net->inj[2 * d->dg[k].node] += RA(I_re, k);
        net->inj[2 * d->dg[k].node + 1] += RA(I_im, k);
    }
}

/* The warm start: the last solution, its mismatch known from the last solve when the
 * mismatch function did not change (minus the change of the DG currents), or the
 * extrapolation of the last solutions (same switch states; quadratic 3 v - 3 v_1 + v_2 from
 * three, linear 2 v - v_1 from two) when that has a smaller mismatch, or when the loads
 * changed (then the last solution's mismatch is not known).  Returns 1 when net->F holds
 * the mismatch at net->x (squared norm in *s2_out, largest excess in *fm_out). */
static int warm_start(ModelInstance *comp, double *s2_out, double *fm_out) {
    Net *net = NET;
    const NetData *d = &net->d;
    const int n = net->n;
    double s2, fm, s2p, fmp;
    int k, i, known;
    if (memcmp(net->x, net->x_last, 2 * (size_t)n * sizeof(double)) != 0) return 0;
    known = net->f_valid;
    if (!known) {
        /* the last solution, but the loads, PV or V_lo changed (a load_scale signal): its
         * mismatch is not known; start from the extrapolation when there is one */
        if (DATA.have_prev < 1) return 0;
        s2 = HUGE_VAL;
        fm = HUGE_VAL;
        goto extrapolate;
    }
    memcpy(net->F, net->f_last, 2 * (size_t)n * sizeof(double));
    for (k = 0; k < d->n_dg; k++) {
        const int i2 = 2 * d->dg[k].node;
        if (!net->live[i2 / 2]) continue;
        net->F[i2] -= RA(I_re, k) - net->i_last[2 * k];
        net->F[i2 + 1] -= RA(I_im, k) - net->i_last[2 * k + 1];
    }
    s2 = norms(net, net->F, net->floor_scale, &fm);
    *s2_out = s2;
    *fm_out = fm;
    if (fm <= R(tol) || DATA.have_prev < 1) return 1;
extrapolate:
    for (i = 0; i < n; i++) {
        const double vr = net->x[2 * i], vi = net->x[2 * i + 1];
        const double ar = DATA.v_prev_re[i], ai = DATA.v_prev_im[i];
        const double br = DATA.v_prev2_re[i], bi = DATA.v_prev2_im[i];
        double pr = vr, pi = vi;
        if (net->live[i] && (ar != 0.0 || ai != 0.0)) {
            if (DATA.have_prev >= 2 && (br != 0.0 || bi != 0.0)) {
                pr = 3.0 * (vr - ar) + br;
                pi = 3.0 * (vi - ai) + bi;
            } else {
                pr = 2.0 * vr - ar;
                pi = 2.0 * vi - ai;
            }
        }
        net->xt[2 * i] = pr;
        net->xt[2 * i + 1] = pi;
    }
    s2p = residual(comp, net->xt, net->Ft, &fmp);
    if (s2p < s2) {
        swap_xf(net);
        *s2_out = s2p;
        *fm_out = fmp;
        return 1;
    }
    return known; /* without the known mismatch, net->F is not that of net->x */
}

/* Solve from up to three start points: the warm start (last solution, neighbours), zero
 * voltage (the first step is the solution with every load at its constant impedance: exact
 * when all voltages end up below V_lo, the case where the ZIP loads' current hump above V_lo
 * can trap Newton on the other side), and the sources' open-circuit voltages. */
static Status solve(ModelInstance *comp) {
    Net *net = NET;
    const NetData *d = &net->d;
    static const char *const start_name[] = {"the last solution", "zero voltage",
                                             "the open-circuit voltages"};
    int k, i, iter = 0, nfac = 0, bad = 0, attempt, st = 1, same_sw;
    double fmax = 0.0;

    prepare(comp);
    {
        /* 8 eps of the voltage scale (at least 1 pu: the last solution's largest |V|) */
        double vmax = 1.0;
        for (i = 0; i < net->n; i++) {
            const double m = hypot(DATA.v_re[i], DATA.v_im[i]);
            if (m > vmax && isfinite(m)) vmax = m;
        }
        net->floor_scale = 8.0 * DBL_EPSILON * vmax;
    }
    for (attempt = 0; attempt < 3 && st != 0; attempt++) {
        int have_f = 0;
        double s2 = 0.0;
        if (attempt > 0) net->j_valid = 0; /* a fresh Jacobian at the new start point */
        if (attempt == 1) {
            for (k = 0; k < 2 * net->n; k++) net->x[k] = 0.0;
        } else {
            initial_guess(comp, net->n_live, attempt == 0);
            if (attempt == 0) have_f = warm_start(comp, &s2, &fmax);
        }
        st = newton(comp, I(max_iter), have_f, s2, &iter, &nfac, &fmax, &bad);
        if (st == 3) {
            log_error(comp,
                      "Network: the network matrix is singular at node %s: its energized "
                      "island has no path to ground (Norton admittance, load or line charging)",
                      d->node[bad].id);
            return Error;
        }
        if (st != 0)
            log_event(comp, "Network: no solution from %s (%s); trying the next start",
                      start_name[attempt], st == 1 ? "iteration limit" : "stalled");
    }
    if (st != 0) {
        log_error(comp,
                  "Network: the network solve did not converge from any start point in %d "
                  "linear solves each (largest current mismatch %g pu at node %s; tol = %g)",
                  I(max_iter), raw_max(net, net->F), d->node[worst_node(net, net->F)].id,
                  R(tol));
        return Error;
    }
    /* the last two solutions (for the extrapolated start) while the switches hold */
    same_sw = DATA.have_solution;
    for (k = 0; same_sw && k < DIM_N_SW; k++) same_sw = DATA.key_int[k] == (BA(sw, k) ? 1 : 0);
    if (same_sw) {
        if (DATA.have_prev >= 1) {
            memcpy(DATA.v_prev2_re, DATA.v_prev_re, sizeof DATA.v_re);
            memcpy(DATA.v_prev2_im, DATA.v_prev_im, sizeof DATA.v_im);
        }
        memcpy(DATA.v_prev_re, DATA.v_re, sizeof DATA.v_re);
        memcpy(DATA.v_prev_im, DATA.v_im, sizeof DATA.v_im);
        DATA.have_prev = DATA.have_prev >= 1 ? 2 : 1;
    } else {
        DATA.have_prev = 0;
    }
    for (i = 0; i < net->n; i++) {
        DATA.v_re[i] = net->x[2 * i];
        DATA.v_im[i] = net->x[2 * i + 1];
    }
    memcpy(net->f_last, net->F, 2 * (size_t)net->n * sizeof(double));
    memcpy(net->x_last, net->x, 2 * (size_t)net->n * sizeof(double));
    for (k = 0; k < d->n_dg; k++) {
        net->i_last[2 * k] = RA(I_re, k);
        net->i_last[2 * k + 1] = RA(I_im, k);
    }
    net->f_valid = 1;
    I(n_energized) = net->n_live;
    I(n_lu) = net->nl;
    I(n_iter) = iter;
    I(n_factor) = nfac;
    R(mismatch) = raw_max(net, net->F);
    return OK;
}

/* Outputs from the stored solution. */
static void outputs(ModelInstance *comp) {
    Net *net = NET;
    const NetData *d = &net->d;
    const double vlo = R(V_lo);
    double pl = 0.0, ql = 0.0, loss = 0.0, ppv = 0.0;
    int i, k, a;
    for (i = 0; i < net->n; i++) {
        const double vr = DATA.v_re[i], vi = DATA.v_im[i];
        const double mag = sqrt(vr * vr + vi * vi);
        RA(Vmag, i) = mag;
        if (net->live[i] && net->has_load[i]) {
            /* the aggregated coefficients: ap0 is the load's constant power minus the PV */
            const double mm = mag >= vlo ? mag : vlo;
            const double f = mag >= vlo ? 1.0 : (mag / vlo) * (mag / vlo);
            pl += ((net->ap2[i] * mm + net->ap1[i]) * mm + (net->ap0[i] + net->ppv[i])) * f;
            ql += ((net->aq2[i] * mm + net->aq1[i]) * mm + net->aq0[i]) * f;
            ppv += net->ppv[i] * f;
        }
    }
    for (k = 0; k < d->n_branch; k++) {
        const NetBranch *b = &d->branch[k];
        if (net->closed[k]) {
            const double dr = DATA.v_re[b->from] - DATA.v_re[b->to];
            const double di = DATA.v_im[b->from] - DATA.v_im[b->to];
            loss += net->gs[k] * (dr * dr + di * di);
        }
    }
    for (k = 0; k < DIM_N_DG; k++) {
        const int i2 = d->dg[k].node;
        const double vr = DATA.v_re[i2], vi = DATA.v_im[i2];
        /* terminal current I_t = I_N - Y_N V (zero when de-energized: V = 0 and no source) */
        double tr = RA(I_re, k) - (RA(G_N, k) * vr - RA(B_N, k) * vi);
        double ti = RA(I_im, k) - (RA(G_N, k) * vi + RA(B_N, k) * vr);
        if (!net->live[i2]) tr = ti = 0.0;
        RA(V_re, k) = vr;
        RA(V_im, k) = vi;
        RA(P_dg, k) = vr * tr + vi * ti;
        RA(Q_dg, k) = vi * tr - vr * ti;
    }
    for (a = 0; a < d->n_area && a < DIM_N_AREA; a++) { /* (n_area is DIM_N_AREA) */
        int all = 1;
        for (k = 0; k < d->area[a].n; k++) all &= net->live[d->area_node[d->area[a].first + k]];
        BA(energized, a) = all;
    }
    R(P_load) = pl;
    R(Q_load) = ql;
    R(P_loss) = loss;
    R(P_pv_inj) = ppv;
}

Status model_outputs(ModelInstance *comp) {
    double key[NET_KEY_REALS];
    int key_int[DIM_N_SW + 1];
    int k, same;
    Status st;
    make_key(comp, key, key_int);
    same = DATA.have_solution;
    for (k = 0; same && k < NET_KEY_REALS; k++) same = key[k] == DATA.key[k];
    for (k = 0; same && k < DIM_N_SW + 1; k++) same = key_int[k] == DATA.key_int[k];
    if (same) return OK; /* the outputs in the state are those of this solution */
    st = solve(comp);
    if (st != OK) {
        DATA.have_solution = 0;
        return st;
    }
    memcpy(DATA.key, key, sizeof key);
    memcpy(DATA.key_int, key_int, sizeof key_int);
    DATA.have_solution = 1;
    outputs(comp);
    return OK;
}

/* A deserialized state: the kept solution and its key are plain numbers (no index or size),
 * so they must be finite and the flags 0 or 1. */
int model_check_state(ModelInstance *comp, const ModelState *s) {
    const ModelData *d = &s->d;
    int k;
    if (d->have_solution != 0 && d->have_solution != 1) {
        log_error(comp, "Network: %s: have_solution = %d is neither 0 nor 1", comp->call,
                  d->have_solution);
        return 0;
    }
    for (k = 0; k < DIM_N_NODE; k++) {
        if (!isfinite(d->v_re[k]) || !isfinite(d->v_im[k])) {
            log_error(comp, "Network: %s: kept voltage of node %d is not "
                      "finite", comp->call, k + 1);
            return 0;
        }
    }
    if (d->have_prev < 0 || d->have_prev > 2) {
        log_error(comp, "Network: %s: have_prev = %d is not 0, 1 or 2", comp->call,
                  d->have_prev);
        return 0;
    }
    for (k = 0; k < DIM_N_NODE; k++) {
        if (!isfinite(d->v_prev_re[k]) || !isfinite(d->v_prev_im[k]) ||
            !isfinite(d->v_prev2_re[k]) || !isfinite(d->v_prev2_im[k])) {
            log_error(comp, "Network: %s: previous voltage of node %d is "
                      "not finite", comp->call, k + 1);
            return 0;
        }
    }
    for (k = 0; k < NET_KEY_REALS; k++) {
        if (!isfinite(d->key[k])) {
            log_error(comp, "Network: %s: solve key %d is not finite", comp->call, k);
            return 0;
        }
    }
    for (k = 0; k < DIM_N_SW; k++) {
        if (d->key_int[k] != 0 && d->key_int[k] != 1) {
            log_error(comp, "Network: %s: switch %d of the solve key is %d", comp->call,
                      k + 1, d->key_int[k]);
            return 0;
        }
    }
    return 1;
}
