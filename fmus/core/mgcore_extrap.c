/* Input extrapolation, in one place: (u_k, du_k) at a communication point, sent to an FMI 2.0
 * unit through fmi2SetRealInputDerivatives, and the inputs inside the step, set in an FMI 3.0
 * unit's Intermediate Update.  The methods and the restart are those of
 * orchestrator/cosim/extrapolation.py (the Python engine), in the same arithmetic, so both
 * engines give the same lines to the last bit. */
#include "mgcore_impl.h"

/* j of the sample instant t0 + j T at or before t */
static double sample_index(double t, double t0, double period) {
    return core_floor((t - t0) / period + 1e-9);
}

/* (cos x, sin x) without libm (the source-code FMU is built without -lm), in the operations
 * of orchestrator.cosim.extrapolation._turn: x halved to |y| <= 1/32, Taylor polynomials to
 * y^8 and y^9 (truncation below 1e-20 there), then doubled back by squaring e^{jy} */
static void turn(double x, double *c, double *s) {
    double y = x, y2, cy, sy;
    int m = 0, k;
    while ((y > 0.03125 || y < -0.03125) && m < 64) {
        y = y * 0.5;
        m++;
    }
    y2 = y * y;
    cy = 1.0 + y2 * (-1.0 / 2.0 + y2 * (1.0 / 24.0 + y2 * (-1.0 / 720.0 + y2 * (1.0 / 40320.0))));
    sy = y * (1.0 + y2 * (-1.0 / 6.0 + y2 * (1.0 / 120.0 + y2 * (-1.0 / 5040.0 +
                                                                 y2 * (1.0 / 362880.0)))));
    for (k = 0; k < m; k++) {
        const double c2 = cy * cy - sy * sy;
        sy = 2.0 * cy * sy;
        cy = c2;
    }
    *c = cy;
    *s = sy;
}

/* a pair (re, im) with rate r: the rotation du = j omega_b r u; and, from the point before
 * it (same epoch), "difference": du = (u - u_prev) / dt; "derotated": the rotation plus
 * (u - u_prev e^{j dphi}) / dt, dphi = omega_b (r + r_prev) dt / 2.  A scalar: held, or
 * (u - u_prev) / dt, held again when its sampled source has jumped in between. */
void core_extrapolation(const mgc_system *s, Action *a) {
    const int n = a->n, npair = a->npair;
    History *now, *prev;
    double dt;
    int i;
    if (!a->last.set) {
        a->prev.set = 0;
    } else if (s->t != a->last.t) {
        /* the latest point becomes the one before it (a second call at the same point, as
         * when the initial values propagate, replaces that point's values) */
        History tmp = a->prev;
        a->prev = a->last;
        a->last = tmp;
    }
    now = &a->last;
    prev = &a->prev;
    now->set = 1;
    now->t = s->t;
    now->epoch = s->read_epoch;
    for (i = 0; i < n; i++) now->u[i] = s->bus[a->xsrc[i]];
    for (i = 0; i < npair; i++) now->rate[i] = s->bus[a->xrate[i]];
    for (i = 2 * npair; i < n; i++)
        if (a->xperiod[i - 2 * npair] > 0.0)
            now->j[i - 2 * npair] = sample_index(s->t, s->t0, a->xperiod[i - 2 * npair]);
    a->t_k = s->t;
    for (i = 0; i < n; i++) {
        a->u[i] = now->u[i];
        a->du[i] = 0.0;
    }
    for (i = 0; i < npair; i++) {
        double w = a->xomega[i] * now->rate[i];
        a->du[2 * i] = -(w * now->u[2 * i + 1]);
        a->du[2 * i + 1] = w * now->u[2 * i];
    }
    if (!prev->set || prev->epoch != now->epoch || s->xmethod == X_ROTATION) return;
    dt = s->t - prev->t;
    for (i = 0; i < npair; i++) {
        const double re = now->u[2 * i], im = now->u[2 * i + 1];
        const double p_re = prev->u[2 * i], p_im = prev->u[2 * i + 1];
        if (s->xmethod == X_DIFFERENCE) {
            a->du[2 * i] = (re - p_re) / dt;
            a->du[2 * i + 1] = (im - p_im) / dt;
        } else {
            const double dphi = a->xomega[i] * (0.5 * dt) * (now->rate[i] + prev->rate[i]);
            double c, sn;
            turn(dphi, &c, &sn);
            a->du[2 * i] += (re - (p_re * c - p_im * sn)) / dt;
            a->du[2 * i + 1] += (im - (p_re * sn + p_im * c)) / dt;
        }
    }
    for (i = 2 * npair; i < n; i++) {
        const int k = i - 2 * npair;
        a->du[i] = (now->u[i] - prev->u[i]) / dt;
        if (a->xperiod[k] > 0.0 && now->j[k] != prev->j[k]) a->du[i] = 0.0;
    }
}

void core_extrapolate(const Action *a, double t, double *v) {
    int i;
    for (i = 0; i < a->n; i++) v[i] = a->u[i] + a->du[i] * (t - a->t_k);
}

void core_extrapolation_reset(mgc_system *s) {
    int i;
    s->epoch = s->read_epoch = 0;
    for (i = 0; i < s->nplan; i++) {
        s->plan[i].last.set = 0;
        s->plan[i].prev.set = 0;
    }
}
