/* A model-exchange FMU's communication step in C: CVODE (from fmpy's SUNDIALS libraries) calls the right-hand
   side, root and Jacobian functions below, which call the FMU's FMI 2.0 or 3.0 functions directly; no Python runs
   per right-hand side.

   me_step is a NativeStep (cosim/core/native.py): `state` is the me_t below, filled by cosim/fmi/me_native.py with
   the addresses of the FMU's and CVODE's functions (taken from the libraries fmpy has loaded) and of the arrays
   Python owns. The native kernel calls it directly; MEComponent.do_step calls the same function.

   Events are handled in Python (cosim/fmi/me_events.py, the same code as the Python path): where the
   integrator stops at a time event, a root or a step event, me_step returns ME_TIME / ME_STATE / ME_STEP with
   `pending` set; Python runs the event iteration, restarts CVODE and calls me_step again, which goes on with the
   same step. Events are rare against right-hand sides, so this costs nothing measurable. */
#include <math.h>
#include <stddef.h>
#include <string.h>
#include <stdint.h>

typedef void *N_Vector;
typedef int (*cvode_t)(void *, double, N_Vector, double *, int);
typedef int (*cv_time_t)(void *, double);
typedef int (*cv_clear_t)(void *);
typedef int (*cv_reinit_t)(void *, double, N_Vector);
typedef double *(*nv_data_t)(N_Vector);

typedef int (*set_time_t)(void *, double);
typedef int (*vector_t)(void *, double *, size_t);
typedef int (*completed2_t)(void *, int, int *, int *);
typedef int (*completed3_t)(void *, _Bool, _Bool *, _Bool *);
typedef int (*real2_t)(void *, const uint32_t *, size_t, double *);
typedef int (*real3_t)(void *, const uint32_t *, size_t, double *, size_t);
typedef int (*dir2_t)(void *, const uint32_t *, size_t, const uint32_t *, size_t, const double *, double *);
typedef int (*dir3_t)(void *, const uint32_t *, size_t, const uint32_t *, size_t, const double *, size_t, double *,
                      size_t);

/* What me_step returns (0: the step is done) and the functions whose failure it reports (me_t.fail_fn). */
enum { ME_DONE, ME_TIME, ME_STATE, ME_STEP, ME_TERMINATE, ME_FMU_ERROR, ME_CVODE_ERROR, ME_EARLY };
enum { F_SET_TIME, F_SET_X, F_GET_DX, F_GET_Z, F_COMPLETED, F_GET_X, F_GET_REAL, F_SET_REAL, F_DIRECTIONAL };

/* Every field 8 bytes wide, in the order of me_native.py's MEState. */
typedef struct {
    double t, next_event, stop_time, step_t, step_h, t_end, reached, t0;
    int64_t dirty, pending, inputs_in_fmu, first, fail_fn, fail_status, cvode_flag;
    int64_t fmi3, nx, nz, n_in, n_out, no_restore, jacobian, jacobian_calls, n_slope;
    void *inst, *mem;
    N_Vector y;
    double *x, *jac_data;
    const uint32_t *vr_in, *vr_out, *jac_states, *jac_derivatives;
    double *previous, *u;     /* n_in doubles each: the inputs of the last step, those of this step's start */
    const int64_t *slot, *sloped;   /* linear inputs: the input of each slope; per input, whether it has one */
    const double *slopes;     /* n_slope: what the master gives (input_approximation = "linear") */
    double *u_now;            /* n_in: the inputs at the time of an evaluation */
    void *set_time, *set_x, *get_x, *get_dx, *get_z, *completed, *get_real, *set_real, *directional;
    void *cvode, *set_stop, *clear_stop, *reinit, *nv_data;
} me_t;

size_t me_size(void) { return sizeof(me_t); }

static int fail(me_t *S, int64_t fn, int status) {
    S->fail_fn = fn;
    S->fail_status = status;
    return -1;
}

static int reals(me_t *S, void *fn, const uint32_t *vr, int64_t n, double *values) {
    return S->fmi3 ? ((real3_t)fn)(S->inst, vr, (size_t)n, values, (size_t)n) : ((real2_t)fn)(S->inst, vr, (size_t)n,
                                                                                                values);
}

/* Time, interpolated inputs u(t0) + du (t - t0) (linear input approximation) and states into the FMU. */
static int set_point(me_t *S, double t, const double *x) {
    int st = ((set_time_t)S->set_time)(S->inst, t);
    if (st > 1)
        return fail(S, F_SET_TIME, st);
    if (S->n_slope) {
        double dt = t - S->t0;
        memcpy(S->u_now, S->u, (size_t)S->n_in * sizeof(double));
        for (int64_t j = 0; j < S->n_slope; j++)
            S->u_now[S->slot[j]] = S->u[S->slot[j]] + S->slopes[j] * dt;
        if ((st = reals(S, S->set_real, S->vr_in, S->n_in, S->u_now)) > 1)
            return fail(S, F_SET_REAL, st);
    }
    if (S->nx && (st = ((vector_t)S->set_x)(S->inst, (double *)x, (size_t)S->nx)) > 1)
        return fail(S, F_SET_X, st);
    return 0;
}

int me_rhs(double t, N_Vector y, N_Vector ydot, void *user) {
    me_t *S = (me_t *)user;
    double *dx = ((nv_data_t)S->nv_data)(ydot);
    if (!S->nx) {
        dx[0] = 0.0;
        return 0;
    }
    if (set_point(S, t, ((nv_data_t)S->nv_data)(y)))
        return -1;
    int st = ((vector_t)S->get_dx)(S->inst, dx, (size_t)S->nx);
    return st > 1 ? fail(S, F_GET_DX, st) : 0;
}

int me_roots(double t, N_Vector y, double *g, void *user) {
    me_t *S = (me_t *)user;
    if (set_point(S, t, ((nv_data_t)S->nv_data)(y)))
        return -1;
    int st = ((vector_t)S->get_z)(S->inst, g, (size_t)S->nz);
    return st > 1 ? fail(S, F_GET_Z, st) : 0;
}

/* d(der x)/dx, column j the directional derivative along state j, into CVODE's dense (column-major) matrix. */
int me_jacobian(double t, N_Vector y, N_Vector fy, void *J, void *user, N_Vector t1, N_Vector t2, N_Vector t3) {
    (void)fy; (void)J; (void)t1; (void)t2; (void)t3;
    me_t *S = (me_t *)user;
    const double seed = 1.0;
    size_t nx = (size_t)S->nx;
    S->jacobian_calls++;
    if (set_point(S, t, ((nv_data_t)S->nv_data)(y)))
        return -1;
    for (size_t j = 0; j < nx; j++) {
        double *column = S->jac_data + nx * j;
        int st = S->fmi3 ? ((dir3_t)S->directional)(S->inst, S->jac_derivatives, nx, S->jac_states + j, 1, &seed, 1,
                                                    column, nx)
                         : ((dir2_t)S->directional)(S->inst, S->jac_derivatives, nx, S->jac_states + j, 1, &seed,
                                                    column);
        if (st > 1)
            return fail(S, F_DIRECTIONAL, st);
    }
    return 0;
}

static int completed(me_t *S, int *enter, int *terminate) {
    if (S->fmi3) {
        _Bool e = 0, s = 0;
        int st = ((completed3_t)S->completed)(S->inst, S->no_restore != 0, &e, &s);
        *enter = e, *terminate = s;
        return st;
    }
    return ((completed2_t)S->completed)(S->inst, (int)S->no_restore, enter, terminate);
}

/* The step's start: inputs into the FMU (or, where Python's master has set them, read back), a restart where a
   held input jumped or the FMU's values changed from outside. */
static int begin(me_t *S, const double *inputs) {
    int st;
    if (S->n_in) {
        if (S->inputs_in_fmu) {
            if ((st = reals(S, S->get_real, S->vr_in, S->n_in, S->u)) > 1)
                return fail(S, F_GET_REAL, st);
        } else if ((st = reals(S, S->set_real, S->vr_in, S->n_in, (double *)inputs)) > 1) {
            return fail(S, F_SET_REAL, st);
        } else {
            memcpy(S->u, inputs, (size_t)S->n_in * sizeof(double));
        }
        for (int64_t i = 0; i < S->n_in; i++) {   /* a held input that jumped: the integrator starts again */
            if (!S->first && !S->sloped[i] && S->u[i] != S->previous[i])
                S->dirty = 1;
            S->previous[i] = S->u[i];
        }
        S->first = 0;
        S->t0 = S->t;
    }
    if (S->dirty) {
        S->dirty = 0;
        if (S->nx && (st = ((set_time_t)S->set_time)(S->inst, S->t)) > 1)
            return fail(S, F_SET_TIME, st);
        if (S->nx && (st = ((vector_t)S->get_x)(S->inst, S->x, (size_t)S->nx)) > 1)
            return fail(S, F_GET_X, st);
        if ((S->cvode_flag = ((cv_reinit_t)S->reinit)(S->mem, S->t, S->y)) < 0)
            return -2;
    }
    return 0;
}

/* The outputs at the end of the step; ME_DONE. */
static int32_t done(me_t *S, double *outputs) {
    S->t = S->step_t + S->step_h;
    int st = S->n_out ? reals(S, S->get_real, S->vr_out, S->n_out, outputs) : 0;
    if (st > 1) {
        fail(S, F_GET_REAL, st);
        return ME_FMU_ERROR;
    }
    return ME_DONE;
}

int32_t me_step(double t, double h, double *state, const double *inputs, double *outputs) {
    me_t *S = (me_t *)state;
    if (!S->pending) {
        S->step_t = t, S->step_h = h, S->t = t;
        double t_end = t + h, eps = 1e-13 * fmax(1.0, fabs(t_end));
        int r = begin(S, inputs);
        if (r)
            return r == -2 ? ME_CVODE_ERROR : ME_FMU_ERROR;
        if (fabs(S->next_event - t_end) <= eps)
            t_end = S->next_event;    /* the event is the communication point: handled there */
        S->t_end = t_end;
    } else {
        S->pending = 0;
        if (S->reached >= S->t_end)   /* the event Python has handled ended the step */
            return done(S, outputs);
    }
    double t_end = S->t_end, horizon = S->n_in ? t_end : S->stop_time;
    double t_stop = fmin(S->next_event, fmax(horizon, t_end)), reached;
    int flag = isfinite(t_stop) ? ((cv_time_t)S->set_stop)(S->mem, t_stop) : ((cv_clear_t)S->clear_stop)(S->mem);
    if (flag >= 0)
        flag = ((cvode_t)S->cvode)(S->mem, t_end, S->y, &reached, 1);   /* CV_NORMAL: to t_end, interpolated */
    if (flag < 0) {
        S->cvode_flag = flag;
        return S->fail_fn >= 0 ? ME_FMU_ERROR : ME_CVODE_ERROR;
    }
    S->t = S->reached = reached;
    int enter = 0, terminate = 0, st;
    if (set_point(S, reached, S->x))
        return ME_FMU_ERROR;
    if ((st = completed(S, &enter, &terminate)) > 1) {
        fail(S, F_COMPLETED, st);
        return ME_FMU_ERROR;
    }
    if (terminate)
        return ME_TERMINATE;
    int event = reached >= S->next_event ? ME_TIME : flag == 2 ? ME_STATE : enter ? ME_STEP : ME_DONE;
    if (event) {
        S->pending = 1;
        return event;
    }
    return reached < t_end ? ME_EARLY : done(S, outputs);
}
