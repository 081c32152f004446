/* One communication point and the run: the planned calls, initialization and the step. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mgcore_impl.h"

/* a time signal at t: its knots, linear between them, held outside */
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

/* one planned call */
static int act(mgc_system *s, Action *a) {
    Unit *un = &s->units[a->unit];
    fmi2Status st;
    int i;
    if (a->kind == A_GET) {
        ALLOWED(s, a->unit, UC_GET, a->label);
        if (a->fast) {
            TIMED(s, un, K_GET, st, un->get_real(un->c, a->vr, (size_t)a->n, s->bus + a->slot0));
            CHECK(s, a->unit, st, a->label);
        } else if (core_calls_get(s, a->unit, &a->calls, s->bus + a->slot0, K_GET, s->t)) {
            return -1;
        }
        for (i = 0; i < a->nsend && !s->inner; i++) {
            Line *l = &s->lines[a->send[i]];
            if (core_line_send(s, l, s->t, s->bus[l->src_slot])) return -1;
        }
    } else if (a->kind == A_SET) {
        ALLOWED(s, a->unit, UC_SET, a->label);
        for (i = 0; i < a->n; i++) {
            if (a->src_kind[i] == S_BUS) a->buf[i] = s->bus[a->src[i]];
            else if (a->src_kind[i] == S_LINE)
                a->buf[i] = core_line_receive(s, &s->lines[a->src[i]], s->t);
            else a->buf[i] = signal_at(&s->signals[a->src[i]], s->t);
        }
        if (a->fast) {
            TIMED(s, un, K_SET, st, un->set_real(un->c, a->vr, (size_t)a->n, a->buf));
            CHECK(s, a->unit, st, a->label);
        } else if (core_calls_set(s, a->unit, &a->calls, a->buf, K_SET, s->t)) {
            return -1;
        }
    } else {
        core_extrapolation(s, a);
        if (un->version == 3) return 0; /* set in the unit's Intermediate Update */
        ALLOWED(s, a->unit, UC_DER, a->label);
        TIMED(s, un, K_DER, st,
              un->set_derivatives(un->c, a->vr, (size_t)a->n, a->order, a->du));
        CHECK(s, a->unit, st, a->label);
    }
    return 0;
}

/* the present point: the calls before the plan's split (Jacobi: the reads of the link
 * sources), the events due, the other calls */
static int evaluate(mgc_system *s, int events) {
    int i, before;
    for (i = 0; i < s->split; i++)
        if (act(s, &s->plan[i])) return -1;
    before = s->epoch;
    if (events && core_apply_due(s, s->t)) return -1;
    if (s->epoch != before) s->split_due = 1;
    /* the values the extrapolation differences show this point's events in the feedthrough
     * ordering (the link sources are read after them), not in Jacobi */
    s->read_epoch = s->jacobi ? before : s->epoch;
    for (i = s->split; i < s->nplan; i++)
        if (act(s, &s->plan[i])) return -1;
    return 0;
}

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
    s->split_due = s->sub_on = s->sub_j = s->inner = 0;
    core_extrapolation_reset(s);
    core_grid_reset(s);
    core_next_point(s, 0); /* the first point is t0 itself */
}

/* one read of all the unit's slots (before the initial values propagate) */
static int read_unit(mgc_system *s, int u) {
    Unit *un = &s->units[u];
    fmi2ValueReference vr[256], *vrs = vr;
    int vars[256], *vv = vars, n = 0, first = -1, k, rc = 0, all_real = un->version == 2;
    fmi2Status st;
    for (k = 0; k < s->nslots; k++)
        if (s->slot_unit[k] == u) {
            if (first < 0) first = k;
            n++;
        }
    if (!n) return 0;
    if (n > 256) {
        vrs = malloc((size_t)n * sizeof *vrs);
        vv = malloc((size_t)n * sizeof *vv);
        if (!vrs || !vv) {
            free(vrs == vr ? NULL : vrs);
            free(vv == vars ? NULL : vv);
            return core_invalid(s, "out of memory");
        }
    }
    for (k = 0; k < n; k++) {
        vv[k] = s->slot_var[first + k];
        vrs[k] = un->vars[vv[k]].vr;
        if (un->vars[vv[k]].type != T_REAL) all_real = 0;
    }
    if (!core_unit_allows(un, UC_GET)) {
        rc = core_out_of_order(s, u, all_real ? "fmi2GetReal" : "get");
    } else if (all_real) {
        TIMED(s, un, K_GET, st, un->get_real(un->c, vrs, (size_t)n, s->bus + first));
        if (st > fmi2Warning) {
            char *label = core_names_label("fmi2GetReal", un, vv, n);
            rc = core_fmu_failed(s, u, st, label ? label : "fmi2GetReal");
            free(label);
        }
    } else {
        Calls calls;
        rc = core_calls_build(s, u, vv, n, 0, &calls) ||
             core_calls_get(s, u, &calls, s->bus + first, K_GET, s->t);
        core_calls_free(&calls);
    }
    if (vrs != vr) free(vrs);
    if (vv != vars) free(vv);
    return rc ? -1 : 0;
}

int core_enter_init(mgc_system *s) {
    int u, i;
    fmi2Status st;
    core_reset_run(s);
    for (u = 0; u < s->nunits; u++) {
        Unit *un = &s->units[u];
        const int v3 = un->version == 3;
        if (!v3) {
            ALLOWED(s, u, UC_SETUP, "fmi2SetupExperiment");
            TIMED(s, un, K_SETUP, st,
                  un->setup_experiment(un->c, fmi2False, 0.0, s->t0, fmi2False, 0.0));
            CHECK(s, u, st, "fmi2SetupExperiment");
        }
        /* the start values (FMI 3.0: in the Instantiated state, an array element by a set of
         * its whole array) */
        for (i = 0; i < s->nstarts; i++)
            if (s->starts[i].unit == u && core_apply_setop(s, &s->starts[i])) return -1;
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
        if (v3) {
            ALLOWED(s, u, UC_ENTER_INIT, "fmi3EnterInitializationMode");
            TIMED(s, un, K_SETUP, st,
                  (fmi2Status)un->f3.enter_init(un->c, fmi3False, 0.0, s->t0, fmi3False, 0.0));
            CHECK(s, u, st, "fmi3EnterInitializationMode");
        } else {
            ALLOWED(s, u, UC_ENTER_INIT, "fmi2EnterInitializationMode");
            TIMED(s, un, K_SETUP, st, un->enter_init(un->c));
            CHECK(s, u, st, "fmi2EnterInitializationMode");
        }
        core_unit_after(s, u, UC_ENTER_INIT, st);
    }
    s->state = 3;
    /* the events at t0, then a plain read of everything (it sends nothing) */
    if (core_apply_due(s, s->t0)) return -1;
    for (u = 0; u < s->nunits; u++)
        if (read_unit(s, u)) return -1;
    return 0;
}

/* a failure the unit did not report (its status st, the message given) */
static int failed(mgc_system *s, int u, int st, const char *call, double t, const char *msg) {
    return core_fmu_failed_at(s, u, st, call, t, msg);
}

/* FMI 3.0 Event Mode at t: fmi3UpdateDiscreteStates until no discrete state needs an update
 * (at most MAX_EVENT_ITERATIONS calls), then fmi3EnterStepMode */
static int update_discrete_states(mgc_system *s, int u, double t) {
    Unit *un = &s->units[u];
    fmi3Boolean need = fmi3False, term = fmi3False, nominals, values, defined;
    fmi3Float64 next;
    fmi2Status st;
    int k;
    char msg[128];
    for (k = 0; k < MAX_EVENT_ITERATIONS; k++) {
        ALLOWED(s, u, UC_UPDATE, "fmi3UpdateDiscreteStates");
        TIMED(s, un, K_EVENT, st,
              (fmi2Status)un->f3.update_discrete_states(un->c, &need, &term, &nominals, &values,
                                                        &defined, &next));
        if (st > fmi2Warning) return failed(s, u, st, "fmi3UpdateDiscreteStates", t, NULL);
        if (term)
            return failed(s, u, 0, "fmi3UpdateDiscreteStates", t,
                          "the unit asked to terminate the simulation");
        if (!need) break;
    }
    if (k == MAX_EVENT_ITERATIONS) {
        snprintf(msg, sizeof msg, "discreteStatesNeedUpdate still true after %d calls",
                 MAX_EVENT_ITERATIONS);
        return failed(s, u, 0, "fmi3UpdateDiscreteStates", t, msg);
    }
    ALLOWED(s, u, UC_ENTER_STEP, "fmi3EnterStepMode");
    TIMED(s, un, K_EVENT, st, (fmi2Status)un->f3.enter_step_mode(un->c));
    core_unit_after(s, u, UC_ENTER_STEP, st);
    if (st > fmi2Warning) return failed(s, u, st, "fmi3EnterStepMode", t, NULL);
    un->n_event_mode++;
    return 0;
}

int core_exit_init(mgc_system *s) {
    int u, i;
    fmi2Status st;
    if (s->nfw) {
        /* values an importer set in initialization mode */
        if (core_apply_due(s, s->t0)) return -1;
    }
    for (i = 0; i < s->nlines; i++) core_line_reset(&s->lines[i], s->bus[s->lines[i].src_slot]);
    /* the initial values propagate through the links (twice: feedthrough chains) */
    for (i = 0; i < 2; i++)
        if (evaluate(s, 0)) return -1;
    for (u = 0; u < s->nunits; u++) {
        Unit *un = &s->units[u];
        if (un->version == 3) {
            ALLOWED(s, u, UC_EXIT_INIT, "fmi3ExitInitializationMode");
            TIMED(s, un, K_SETUP, st, (fmi2Status)un->f3.exit_init(un->c));
            CHECK(s, u, st, "fmi3ExitInitializationMode");
            core_unit_after(s, u, UC_EXIT_INIT, st);
            /* with event mode the unit is in Event Mode now */
            if (un->event_mode && update_discrete_states(s, u, s->t0)) return -1;
        } else {
            ALLOWED(s, u, UC_EXIT_INIT, "fmi2ExitInitializationMode");
            TIMED(s, un, K_SETUP, st, un->exit_init(un->c));
            CHECK(s, u, st, "fmi2ExitInitializationMode");
            core_unit_after(s, u, UC_EXIT_INIT, st);
        }
    }
    s->state = 4;
    if (evaluate(s, 1)) return -1;
    return core_record(s);
}

int core_evaluate_now(mgc_system *s) { return evaluate(s, 1); }

/* An FMI 3.0 unit's step from t to t + h (orchestrator.cosim.fmi.Unit3.step): through its
 * events (Event Mode at eventHandlingNeeded) and early returns (the step goes on from
 * lastSuccessfulTime with the inputs unchanged) until it reaches t + h */
static int step3(mgc_system *s, int u, double t, double h) {
    Unit *un = &s->units[u];
    const double t_end = t + h, tol = 1e-12 * core_max(1.0, core_abs(t_end));
    fmi3Boolean ehn, term, early;
    fmi3Float64 last;
    fmi2Status st;
    char msg[160], when[40];
    for (;;) {
        double t_reached;
        ehn = term = early = fmi3False;
        last = t;
        ALLOWED(s, u, UC_STEP, "fmi3DoStep");
        TIMED(s, un, K_STEP, st,
              (fmi2Status)un->f3.do_step(un->c, t, t_end - t, fmi3True, &ehn, &term, &early,
                                         &last));
        core_unit_after(s, u, UC_STEP, st); /* Discard: the step failed */
        if (s->err_set) return -1;          /* a set in its Intermediate Update failed */
        if (st > fmi2Warning) return failed(s, u, st, "fmi3DoStep", t, NULL);
        if (term)
            return failed(s, u, st, "fmi3DoStep", t, "the unit asked to terminate the simulation");
        t_reached = early ? last : t_end;
        if (ehn) {
            if (!un->event_mode)
                return failed(s, u, st, "fmi3DoStep", t, "eventHandlingNeeded without event mode");
            ALLOWED(s, u, UC_ENTER_EVENT, "fmi3EnterEventMode");
            TIMED(s, un, K_EVENT, st, (fmi2Status)un->f3.enter_event_mode(un->c));
            core_unit_after(s, u, UC_ENTER_EVENT, st);
            if (st > fmi2Warning) return failed(s, u, st, "fmi3EnterEventMode", t_reached, NULL);
            if (update_discrete_states(s, u, t_reached)) return -1;
        }
        if (!early || t_reached >= t_end - tol) return 0;
        if (!(t_reached > t) && !ehn) {
            core_repr(t_reached, when, sizeof when);
            snprintf(msg, sizeof msg, "returned early at %s without an event", when);
            return failed(s, u, st, "fmi3DoStep", t, msg);
        }
        t = t_reached;
    }
}

/* the next communication point: an inner point of a split step (*inner = 1), or the
 * grid's next point */
static double next_point(mgc_system *s, int *inner) {
    *inner = 0;
    if (s->split_due) {
        s->split_due = 0;
        if (s->event_substeps > 1) {
            double g = core_next_point(s, 1);
            if (g == g) {
                s->sub_a = s->t;
                s->sub_b = g;
                s->sub_j = 0;
                s->sub_on = 1;
            }
        }
    }
    if (s->sub_on) {
        if (++s->sub_j < s->event_substeps) {
            *inner = 1;
            /* the same operations as Master._run_python's */
            return s->sub_a + (s->sub_b - s->sub_a) * s->sub_j / s->event_substeps;
        }
        s->sub_on = 0;
    }
    return core_next_point(s, 0);
}

int core_step(mgc_system *s) {
    int u, inner;
    double t_next = next_point(s, &inner), h;
    fmi2Status st;
    if (t_next != t_next) return MGC_FINISHED;
    h = t_next - s->t;
    for (u = 0; u < s->nunits; u++) {
        Unit *un = &s->units[u];
        if (un->version == 3) {
            if (step3(s, u, s->t, h)) return -1;
            continue;
        }
        ALLOWED(s, u, UC_STEP, "fmi2DoStep");
        TIMED(s, un, K_STEP, st, un->do_step(un->c, s->t, h, fmi2True));
        core_unit_after(s, u, UC_STEP, st); /* fmi2Discard: the step failed */
        CHECK(s, u, st, "fmi2DoStep");
    }
    s->steps++;
    s->t = t_next;
    if (inner) {
        s->inner = 1;
        u = evaluate(s, 0);
        s->inner = 0;
        return u ? -1 : MGC_OK;
    }
    s->gi++;
    if (evaluate(s, 1) || core_record(s)) return -1;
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
    if (core_setop_label(s, &op)) return -1;
    rc = core_apply_setop(s, &op);
    free(op.label);
    return rc;
}

/* set a unit's variable at the next communication point's events */
int core_forward(mgc_system *s, int unit, int var, int type, double real, int integer) {
    SetOp *op;
    if (GROW(s->fw, s->nfw, s->capfw)) return core_invalid(s, "out of memory");
    op = &s->fw[s->nfw];
    memset(op, 0, sizeof *op);
    op->unit = unit;
    op->type = type;
    op->n = 1;
    op->var = malloc(sizeof(int));
    op->real = malloc(sizeof(double));
    op->integer = malloc(sizeof(int));
    if (!op->var || !op->real || !op->integer) {
        core_free_setop(op);
        return core_invalid(s, "out of memory");
    }
    op->var[0] = var;
    op->real[0] = real;
    op->integer[0] = integer;
    s->nfw++;
    return core_setop_label(s, op);
}
