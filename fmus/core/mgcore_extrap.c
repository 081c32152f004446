/* Input extrapolation of rotating phasor inputs, in one place: (u_k, du_k) at a communication
 * point, sent to an FMI 2.0 unit through fmi2SetRealInputDerivatives, and the input inside
 * the step, set in an FMI 3.0 unit's Intermediate Update (orchestrator.cosim.master._Rotate
 * and orchestrator.cosim.fmi compute the same). */
#include "mgcore_impl.h"

/* The phasor (re, im) turning at w = omega_b * rate rad/s: u_k = (re, im) as just read and
 * set, du_k = (-w im, w re).  This is the method of the extrapolation: another one (a higher
 * order, from the values of earlier points kept in the action) replaces this function. */
void core_extrapolation(const mgc_system *s, Action *a) {
    double w = a->omega_b * s->bus[a->rate];
    a->t_k = s->t;
    a->u[0] = s->bus[a->re];
    a->u[1] = s->bus[a->im];
    a->du[0] = -w * s->bus[a->im];
    a->du[1] = w * s->bus[a->re];
}

void core_extrapolate(const Action *a, double t, double v[2]) {
    v[0] = a->u[0] + a->du[0] * (t - a->t_k);
    v[1] = a->u[1] + a->du[1] * (t - a->t_k);
}
