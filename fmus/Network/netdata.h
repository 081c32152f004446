/* Network resource file (format "mgcosim-network 1"): data and a strict reader.
 *
 * The format is documented in README.md of this folder (and in
 * orchestrator/microgrid/network/resource.py, which writes it).  The reader checks everything
 * and never trusts the input: every violation gives a message naming the line and the field,
 * and the reader returns nonzero; it does not abort, does not read past the buffer and frees
 * what it allocated.  It does not depend on FMI.
 */
#ifndef NETDATA_H
#define NETDATA_H

#include <stddef.h>

#define NET_FORMAT "mgcosim-network"
#define NET_VERSION 1
#define NET_NAME_LEN 32       /* names: 1..31 characters */
#define NET_MAX_LINE 4095     /* bytes per line, without the line end */
#define NET_MAX_COUNT 10000   /* largest count of any record kind (and of an area's nodes) */
#define NET_MAX_FILE (16L << 20)

typedef struct {
    char id[NET_NAME_LEN];
    double p0, q0;     /* nominal load at |V| = 1 pu (system pu) */
    double zp, ip, pp; /* ZIP shares of P */
    double zq, iq, pq; /* ZIP shares of Q */
} NetNode;

typedef struct {
    char name[NET_NAME_LEN];
    int from, to; /* node indices */
    double r, x, b;
    int in_service;
    int sw; /* index of its switch, -1 if none */
} NetBranch;

typedef struct {
    char name[NET_NAME_LEN];
    int branch;
    int tie; /* 1 tie, 0 sectionalizing */
    int normal_closed, initial_closed;
} NetSwitch;

typedef struct {
    char name[NET_NAME_LEN];
    int node;
    int synchronous;
    double s_rated;
} NetDg;

typedef struct {
    char name[NET_NAME_LEN];
    int critical;
    int first, n; /* its nodes are area_node[first .. first + n - 1] */
} NetArea;

typedef struct {
    char name[NET_NAME_LEN];
    int node;
} NetPv;

typedef struct {
    char name[NET_NAME_LEN];
    double s_base, v_base, f_hz;
    int counts_line; /* line of the counts record (for messages) */
    int n_node, n_branch, n_sw, n_dg, n_area, n_pv, n_area_node;
    NetNode *node;
    NetBranch *branch;
    NetSwitch *sw;
    NetDg *dg;
    NetArea *area;
    int *area_node;
    NetPv *pv;
} NetData;

/* Required counts; a negative entry accepts any value. Order: nodes, branches, switches,
 * dgs, areas, pv. */
typedef struct {
    int count[6];
} NetExpect;

/* Parse len bytes of buf into net (zeroed first).  Returns 0 on success; otherwise writes
 * "line L, field F: message" into err, releases everything and returns nonzero. */
int net_parse(const char *buf, size_t len, const NetExpect *expect, NetData *net, char *err,
              size_t errlen);

/* Read the file at path and parse it.  Returns 0 on success; on failure err holds the
 * message (for a file that cannot be read: the reason). */
int net_read_file(const char *path, const NetExpect *expect, NetData *net, char *err,
                  size_t errlen);

/* Release what net_parse allocated (safe on a zeroed or released NetData). */
void net_release(NetData *net);

#endif /* NETDATA_H */
