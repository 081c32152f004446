/* Small shared helpers: rounding without libm, the clock, strings, growing arrays, errors. */
#define _POSIX_C_SOURCE 200809L

#include <limits.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "mgcore_impl.h"

const char *const CORE_TYPE_NAMES[4] = {"Real", "Integer", "Boolean", "String"};

const char *core_status_name(const char *call, int status) {
    static const char *const names[2][6] = {
        {"fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending"},
        {"fmi3OK", "fmi3Warning", "fmi3Discard", "fmi3Error", "fmi3Fatal", "?"}};
    int v3 = call && !strncmp(call, "fmi3", 4);
    return status >= 0 && status <= 5 ? names[v3][status] : "?";
}

/* Python's repr of a float: the shortest digits that read back to x, in fixed notation for
 * decimal exponents -4 .. 15 (with ".0" when there is no fraction), else d.ddde+XX */
void core_repr(double x, char *out, size_t n) {
    char e[40], digits[20];
    int p, nd = 0, exp10, k;
    size_t len = 0;
    const char *c;
    if (x != x) {
        snprintf(out, n, "nan");
        return;
    }
    if (!core_finite(x)) {
        snprintf(out, n, x > 0 ? "inf" : "-inf");
        return;
    }
    if (x == 0) {
        snprintf(out, n, (1.0 / x) < 0 ? "-0.0" : "0.0");
        return;
    }
    for (p = 1; p <= 17; p++) {
        snprintf(e, sizeof e, "%.*e", p - 1, x);
        if (strtod(e, NULL) == x) break;
    }
    for (c = e; *c && *c != 'e'; c++)
        if (*c >= '0' && *c <= '9') digits[nd++] = *c;
    while (nd > 1 && digits[nd - 1] == '0') nd--;
    digits[nd] = 0;
    exp10 = atoi(c + 1);
    if (x < 0 && len + 1 < n) out[len++] = '-';
#define PUT(ch) do { if (len + 1 < n) out[len++] = (ch); } while (0)
    if (exp10 >= -4 && exp10 <= 15) {
        int decpt = exp10 + 1;
        if (decpt <= 0) {
            PUT('0');
            PUT('.');
            for (k = 0; k < -decpt; k++) PUT('0');
            for (k = 0; k < nd; k++) PUT(digits[k]);
        } else if (decpt >= nd) {
            for (k = 0; k < nd; k++) PUT(digits[k]);
            for (k = nd; k < decpt; k++) PUT('0');
            PUT('.');
            PUT('0');
        } else {
            for (k = 0; k < nd; k++) {
                if (k == decpt) PUT('.');
                PUT(digits[k]);
            }
        }
        out[len] = 0;
    } else {
        PUT(digits[0]);
        if (nd > 1) PUT('.');
        for (k = 1; k < nd; k++) PUT(digits[k]);
        out[len] = 0;
        snprintf(out + len, n - len, "e%c%02d", exp10 < 0 ? '-' : '+', exp10 < 0 ? -exp10 : exp10);
    }
#undef PUT
}

double core_floor(double x) {
    double i;
    if (!(core_abs(x) < 4503599627370496.0)) return x;
    i = (double)(long long)x;
    return i > x ? i - 1.0 : i;
}

double core_ceil(double x) {
    double i;
    if (!(core_abs(x) < 4503599627370496.0)) return x;
    i = (double)(long long)x;
    return i < x ? i + 1.0 : i;
}

double core_round(double x) {
    double f, d;
    if (!(core_abs(x) < 4503599627370496.0)) return x;
    f = core_floor(x);
    d = x - f;
    if (d > 0.5) return f + 1.0;
    if (d < 0.5) return f;
    return ((long long)f % 2 == 0) ? f : f + 1.0;
}

double core_quantize(double t, double q) {
    double k;
    if (!(q > 0)) return t;
    k = core_ceil((t - 1e-9 * q) / q);
    return k * q;
}

double core_now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

char *core_strdup(const char *s) {
    size_t n = strlen(s) + 1;
    char *p = malloc(n);
    if (p) memcpy(p, s, n);
    return p;
}

int core_grow(void **p, int n, int *cap, size_t sz) {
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

int core_invalid(mgc_system *s, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(s->message, sizeof s->message, fmt, ap);
    va_end(ap);
    return -1;
}
