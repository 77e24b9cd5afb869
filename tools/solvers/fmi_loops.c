/* The optimizer's hot FMI call loops, run in C instead of one Python/ctypes call per FMI call.
 *
 * Each loop calls the standard FMI 2.0 functions of an instance that fmpy instantiated and
 * owns, through the function pointers of the library fmpy loaded. The arithmetic that places
 * the communication points is the Python expression of fatigue_opt.solvers.shooting, term by
 * term and in the same order (built with -ffp-contract=off), so the points, and with them the
 * results, are bit-identical to the Python loops they replace.
 *
 * Every loop returns the worst FMI status it met (0 OK, 1 Warning, >1 failure) and stops at
 * the first failure. */
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

typedef int (*DoStep)(void *, double, double, int);
typedef int (*GetReal)(void *, const unsigned *, size_t, double *);
typedef int (*SetReal)(void *, const unsigned *, size_t, const double *);
typedef int (*SetTime)(void *, double);
typedef int (*SetStates)(void *, const double *, size_t);
typedef int (*DirectionalDerivative)(void *, const unsigned *, size_t, const unsigned *, size_t, const double *,
                                     double *);

#define WORST(status, call) do { int s_ = (call); if (s_ > status) status = s_; if (status > 1) return status; } while (0)

/* The input held at u[k] on [edges[k], edges[k+1]], k = 0..n-1, one doStep per interval. */
int forward_sweep(void *c, void *do_step_, void *set_real_, unsigned input_ref, int n, const double *edges,
                  const double *u) {
    DoStep do_step = (DoStep)do_step_;
    SetReal set_real = (SetReal)set_real_;
    int k, status = 0;
    for (k = 0; k < n; k++) {
        WORST(status, set_real(c, &input_ref, 1, &u[k]));
        WORST(status, do_step(c, edges[k], edges[k + 1] - edges[k], 1));
    }
    return status;
}

/* As forward_sweep, stopping at the collocation nodes of `panels[k]` equal panels per interval
 * (nodes at start + gauss_c[i] * h) and recording there the time, the states and the input.
 * Without an input (u NULL) nothing is set; end_x (unless NULL) gets the states at each
 * interval's end. */
int node_sweep(void *c, void *do_step_, void *set_real_, void *get_real_, unsigned input_ref, int n,
               const double *edges, const double *u, const int *panels, int stages, const double *gauss_c,
               const unsigned *state_refs, int nx, double *node_t, double *node_x, double *node_u, int *panel_of,
               double *h_of, double *end_x) {
    DoStep do_step = (DoStep)do_step_;
    SetReal set_real = (SetReal)set_real_;
    GetReal get_real = (GetReal)get_real_;
    int k, p, i, status = 0, node = 0, panel = 0;
    double t = edges[0];
    for (k = 0; k < n; k++) {
        int m = panels[k];
        double h = (edges[k + 1] - edges[k]) / m;
        if (u) WORST(status, set_real(c, &input_ref, 1, &u[k]));
        for (p = 0; p < m; p++) {
            double start = edges[k] + (double)p * h, end;
            for (i = 0; i < stages; i++) {
                double at = start + gauss_c[i] * h;
                WORST(status, do_step(c, t, at - t, 1));
                t = at;
                WORST(status, get_real(c, state_refs, (size_t)nx, node_x + (size_t)node * nx));
                node_t[node] = at;
                if (u) node_u[node] = u[k];
                node++;
            }
            end = p == m - 1 ? edges[k + 1] : start + h;
            WORST(status, do_step(c, t, end - t, 1));
            t = end;
            panel_of[panel] = k;
            h_of[panel] = h;
            panel++;
        }
        if (end_x) WORST(status, get_real(c, state_refs, (size_t)nx, end_x + (size_t)k * nx));
    }
    return status;
}

/* out[i, j, :] = d(unknowns)/d(knowns[j]) at (times[i], states[i], inputs[i]), i = 0..points-1:
 * one directional derivative per known (seed 1). */
int jacobian_sweep(void *c, void *set_time_, void *set_states_, void *set_real_, void *directional_, int points,
                   const double *times, const double *states, int nx, const double *inputs, const unsigned *input_refs,
                   int nu, const unsigned *unknowns, int n_unknown, const unsigned *knowns, int n_known, double *out) {
    SetTime set_time = (SetTime)set_time_;
    SetStates set_states = (SetStates)set_states_;
    SetReal set_real = (SetReal)set_real_;
    DirectionalDerivative directional = (DirectionalDerivative)directional_;
    const double one = 1.0;
    int i, j, status = 0;
    for (i = 0; i < points; i++) {
        WORST(status, set_time(c, times[i]));
        WORST(status, set_states(c, states + (size_t)i * nx, (size_t)nx));
        WORST(status, set_real(c, input_refs, (size_t)nu, inputs + (size_t)i * nu));
        for (j = 0; j < n_known; j++)
            WORST(status, directional(c, unknowns, (size_t)n_unknown, &knowns[j], 1, &one,
                                      out + ((size_t)i * n_known + j) * n_unknown));
    }
    return status;
}

/* Samples of `refs` at t = edges[0] and at `per_interval` equal steps of each interval, with
 * the input set to u[k] on interval k (without an input, u NULL, nothing is set). */
int sample_sweep(void *c, void *do_step_, void *set_real_, void *get_real_, unsigned input_ref, int n,
                 const double *edges, const double *u, int per_interval, const unsigned *refs, int n_refs,
                 double *times, double *rows) {
    DoStep do_step = (DoStep)do_step_;
    SetReal set_real = (SetReal)set_real_;
    GetReal get_real = (GetReal)get_real_;
    int k, j, status = 0, row = 0;
    double t = edges[0];
    times[0] = t;
    WORST(status, get_real(c, refs, (size_t)n_refs, rows));
    for (k = 0; k < n; k++) {
        if (u) WORST(status, set_real(c, &input_ref, 1, &u[k]));
        t = edges[k];
        for (j = 1; j <= per_interval; j++) {
            double end = j == per_interval ? edges[k + 1]
                                           : edges[k] + (edges[k + 1] - edges[k]) * (double)j / (double)per_interval;
            WORST(status, do_step(c, t, end - t, 1));
            t = end;
            row++;
            times[row] = t;
            WORST(status, get_real(c, refs, (size_t)n_refs, rows + (size_t)row * n_refs));
        }
    }
    return status;
}

/* The costate of a Mayer objective, backward over P collocation panels, and the gradient per
 * panel: for each panel p from the last (in backward time, stage i at index i), with lam its
 * end value, solve the collocation system (I - h A (x) N) Lam = 1 (x) lam + h A d for the stage
 * costates Lam by Gaussian elimination with partial pivoting, step
 * lam <- lam + h sum_j b_j (N_j Lam_j + d_j), and integrate, for each of nu controls,
 * h sum_j b_j (Lam_j . fu_j + fq_j). (lam enters linearly: one right-hand side per panel.)
 * N: (P, s, na, na), d: (P, s, na), h: (P); fu: its nonzeros (P, s, nnz), nonzero k in row
 * fu_rows[k] and column fu_cols[k] (ordered by row within a column, so that each sum runs as
 * over the dense column); fq: (P, s, nu) or NULL (zero); lam: (na) in, lam(0) out;
 * per_panel: (P, nu); boundary (unless NULL): (P, na), the costate at the end of each panel.
 * Returns 0, or -1 if a collocation system is singular or memory runs out. */
int costate_sweep(int P, int s, int na, int nu, const double *gauss_a, const double *gauss_b, const double *N,
                  const double *d, const double *fu, int nnz, const int *fu_rows, const int *fu_cols,
                  const double *fq, const double *h, double *lam, double *per_panel, double *boundary) {
    int m = s * na, w = m + 1, p, i, j, a, b, r, col, k;
    double *K = malloc(sizeof(double) * ((size_t)m * w + (size_t)m + (size_t)nu)); /* [K | rhs], row-major */
    double *stage, *dot;
    if (!K) return -1;
    stage = K + (size_t)m * w;
    dot = stage + m;
    for (p = P - 1; p >= 0; p--) {
        const double *Np = N + (size_t)p * s * na * na, *dp = d + (size_t)p * s * na;
        const double *fup = fu + (size_t)p * s * nnz, *fqp = fq ? fq + (size_t)p * s * nu : NULL;
        double *out = per_panel + (size_t)p * nu, hp = h[p];
        if (boundary) memcpy(boundary + (size_t)p * na, lam, sizeof(double) * na);
        for (i = 0; i < s; i++)
            for (a = 0; a < na; a++) {
                double *row = K + (size_t)(i * na + a) * w, v = 0.0;
                for (j = 0; j < s; j++)
                    for (b = 0; b < na; b++)
                        row[j * na + b] = (i == j && a == b ? 1.0 : 0.0) - hp * (gauss_a[i * s + j] * Np[(j * na + a) * na + b]);
                for (j = 0; j < s; j++) v += gauss_a[i * s + j] * dp[j * na + a];
                row[m] = lam[a] + hp * v;
            }
        for (col = 0; col < m; col++) {
            int pivot = col;
            for (r = col + 1; r < m; r++)
                if (fabs(K[(size_t)r * w + col]) > fabs(K[(size_t)pivot * w + col])) pivot = r;
            if (K[(size_t)pivot * w + col] == 0.0) { free(K); return -1; }
            if (pivot != col)
                for (j = col; j < w; j++) {
                    double t = K[(size_t)col * w + j];
                    K[(size_t)col * w + j] = K[(size_t)pivot * w + j];
                    K[(size_t)pivot * w + j] = t;
                }
            for (r = col + 1; r < m; r++) {
                double f = K[(size_t)r * w + col] / K[(size_t)col * w + col];
                if (f != 0.0)
                    for (j = col; j < w; j++) K[(size_t)r * w + j] -= f * K[(size_t)col * w + j];
            }
        }
        for (r = m - 1; r >= 0; r--) {
            double v = K[(size_t)r * w + m];
            for (col = r + 1; col < m; col++) v -= K[(size_t)r * w + col] * stage[col];
            stage[r] = v / K[(size_t)r * w + r];
        }
        for (k = 0; k < nu; k++) out[k] = 0.0;
        for (j = 0; j < s; j++) {
            for (k = 0; k < nu; k++) dot[k] = 0.0;
            for (k = 0; k < nnz; k++) dot[fu_cols[k]] += stage[j * na + fu_rows[k]] * fup[j * nnz + k];
            for (k = 0; k < nu; k++) out[k] += gauss_b[j] * (dot[k] + (fqp ? fqp[j * nu + k] : 0.0));
        }
        for (k = 0; k < nu; k++) out[k] *= hp;
        for (a = 0; a < na; a++) {
            double v = 0.0;
            for (j = 0; j < s; j++) {
                double t = dp[j * na + a];
                for (b = 0; b < na; b++) t += Np[(j * na + a) * na + b] * stage[j * na + b];
                v += gauss_b[j] * t;
            }
            lam[a] += hp * v;
        }
    }
    free(K);
    return 0;
}

/* Bounds on the spectral radii of P matrices J_p (n, n), given transposed, M_p = J_p' at
 * M + first + p * stride: out[p] = ||D^-1 J_p D||_inf, D = diag(d), d the largest |x| of each
 * state over the `points` rows of x (1 where that is 0 or NaN). Where that exceeds `limit`, the
 * bound of J_p's diagonal blocks instead: ordered by the strongly connected components of its
 * nonzeros, J_p is block triangular, and its eigenvalues are those of the blocks (n <= 32).
 * NaN where a sum of the whole J_p is. */
#define MAX_BLOCK_STATES 32
static double scaled_row_sums(const double *Mp, int n, const double *d, const unsigned char *same) {
    double best = 0.0;
    int a, b;
    for (b = 0; b < n; b++) {
        double sum = 0.0;
        for (a = 0; a < n; a++)
            if (!same || same[b * n + a]) sum += fabs(Mp[a * n + b]) * d[a];
        sum /= d[b];
        if (sum != sum) return sum;
        if (sum > best) best = sum;
    }
    return best;
}

int scaled_bounds(int P, int stride, int first, int n, const double *M, int points, const double *x, double limit,
                  double *out) {
    double *d = malloc(sizeof(double) * (size_t)(n > 0 ? n : 1));
    unsigned char reach[MAX_BLOCK_STATES * MAX_BLOCK_STATES], same[MAX_BLOCK_STATES * MAX_BLOCK_STATES];
    int p, i, a, b, k;
    if (!d) return -1;
    for (a = 0; a < n; a++) {
        double largest = 0.0;
        int nan = 0;
        for (i = 0; i < points; i++) {
            double v = fabs(x[(size_t)i * n + a]);
            if (v != v) nan = 1;
            else if (v > largest) largest = v;
        }
        d[a] = nan || !(largest > 0.0) ? 1.0 : largest;
    }
    for (p = 0; p < P; p++) {
        const double *Mp = M + first + (size_t)p * stride;
        out[p] = scaled_row_sums(Mp, n, d, NULL);
        if (out[p] <= limit || out[p] != out[p] || n > MAX_BLOCK_STATES) continue; /* a NaN stays */
        /* reach[b * n + a]: state b's derivative depends on state a, through any chain */
        for (b = 0; b < n; b++)
            for (a = 0; a < n; a++) reach[b * n + a] = a == b || Mp[a * n + b] != 0.0;
        for (k = 0; k < n; k++)
            for (b = 0; b < n; b++)
                if (reach[b * n + k])
                    for (a = 0; a < n; a++) reach[b * n + a] |= reach[k * n + a];
        for (b = 0; b < n; b++)
            for (a = 0; a < n; a++) same[b * n + a] = reach[b * n + a] && reach[a * n + b];
        out[p] = scaled_row_sums(Mp, n, d, same);
    }
    free(d);
    return 0;
}

/* A CasADi-generated function f(arg, res, iw, w, mem) of (time, states, parameters, relations)
 * at each of `points` nodes, its inputs and outputs strided per node; sz: its work sizes
 * (arg, res, iw, w). Returns f's status, or -1 if memory runs out. */
typedef long long casadi_int;
typedef int (*CasadiFunction)(const double **, double **, casadi_int *, double *, int);

/* The work of CasADi-generated functions: their argument and result pointers and work arrays. */
typedef struct {
    const double **arg;
    double **res;
    casadi_int *iw;
    double *w;
} CasadiWork;

static void work_close(CasadiWork *work) {
    free((void *)work->arg); free(work->res); free(work->iw); free(work->w);
}

/* Work enough for two functions of work sizes sz_a and sz_b (arg, res, iw, w), given at least
 * `inputs` inputs and two outputs. Returns 0, or -1 (nothing left allocated) if memory runs out. */
static int work_open(CasadiWork *work, const casadi_int *sz_a, const casadi_int *sz_b, casadi_int inputs) {
    casadi_int n[4];
    int k;
    for (k = 0; k < 4; k++) n[k] = sz_a[k] > sz_b[k] ? sz_a[k] : sz_b[k];
    work->arg = malloc(sizeof(double *) * (size_t)(n[0] > inputs ? n[0] : inputs));
    work->res = malloc(sizeof(double *) * (size_t)(n[1] > 2 ? n[1] : 2));
    work->iw = malloc(sizeof(casadi_int) * (size_t)(n[2] + 1));
    work->w = malloc(sizeof(double) * (size_t)(n[3] + 1));
    if (work->arg && work->res && work->iw && work->w) return 0;
    work_close(work);
    return -1;
}

int casadi_sweep(void *function, const casadi_int *sz, int points, const double *t, const double *x, int nx,
                 const double *p, const double *r, int nr, double *out0, int n0, double *out1, int n1) {
    CasadiFunction f = (CasadiFunction)function;
    CasadiWork work;
    int i, status = 0;
    if (work_open(&work, sz, sz, 4)) return -1;
    for (i = 0; i < points && !status; i++) {
        work.arg[0] = t + i;
        work.arg[1] = x + (size_t)i * nx;
        work.arg[2] = p;
        work.arg[3] = r + (size_t)i * nr;
        work.res[0] = out0 + (size_t)i * n0;
        work.res[1] = out1 + (size_t)i * n1;
        status = f(work.arg, work.res, work.iw, work.w, 0);
    }
    work_close(&work);
    return status;
}

/* df/dx transposed (N: points, nx, nx, dense) and the nonzeros keep[] of df/dp (fu: points,
 * nkeep) at the nodes t (rising, none on an event; x: points, nx) of panels of `stages` nodes
 * each, written with each panel's stages in reverse order (costate_sweep's). The derivatives
 * function d(t, x, p, r, fz) gives df/dx's nonzeros (nnz0, at rows0, cols0) and df/dp's (nnz1);
 * it reads the frozen work fz of frozen(te, x, p, r) -> (fz, rate), computed once per group
 * of nodes: a group starts where the relations r = (t >= tau) change, or where |t - te| * rate
 * would exceed 1 (te its first node), so that the shared exponential stays within
 * exp(+-FOLD_HORIZON) (fmu_build/frozen.py). groups[0]: how many groups there were.
 * Returns the functions' first nonzero status, or -1 if memory runs out. */
int model_jacobians(void *frozen_, const casadi_int *frozen_sz, void *derivatives_, const casadi_int *derivatives_sz,
                    int points, int stages, const double *t, const double *x, int nx, const double *p,
                    const double *tau, int nr, int nfz, int nnz0, const int *rows0, const int *cols0, int nnz1,
                    int nkeep, const int *keep, double *N, double *fu, int *groups) {
    CasadiFunction frozen = (CasadiFunction)frozen_, derivatives = (CasadiFunction)derivatives_;
    CasadiWork work;
    const double **arg;
    double **res;
    double *scratch = malloc(sizeof(double) * (size_t)(2 * nr + nfz + nx + nnz0 + nnz1 + 2));
    double *r, *r_group, *fz, *zeros, *nz0, *nz1, rate = 0.0, te = 0.0;
    int i, j, k, status = 0, count = 0;
    if (!scratch || work_open(&work, frozen_sz, derivatives_sz, 5)) {
        free(scratch);
        return -1;
    }
    arg = work.arg;
    res = work.res;
    r = scratch; r_group = r + nr; fz = r_group + nr; zeros = fz + nfz; nz0 = zeros + nx; nz1 = nz0 + nnz0;
    for (j = 0; j < nx; j++) zeros[j] = 0.0;
    for (j = 0; j < nr; j++) r_group[j] = 0.0;
    memset(N, 0, sizeof(double) * (size_t)points * nx * nx);
    for (i = 0; i < points && !status; i++) {
        int out = (i / stages) * stages + (stages - 1 - i % stages), changed = count == 0;
        for (j = 0; j < nr; j++) {
            r[j] = t[i] >= tau[j] ? 1.0 : 0.0;
            if (r[j] != r_group[j]) changed = 1;
        }
        if (changed || !(fabs(t[i] - te) * rate <= 1.0)) {
            memcpy(r_group, r, sizeof(double) * (size_t)nr);
            te = t[i];
            arg[0] = &te; arg[1] = zeros; arg[2] = p; arg[3] = r_group;
            res[0] = fz; res[1] = &rate;
            status = frozen(arg, res, work.iw, work.w, 0);
            count++;
            if (status) break;
        }
        arg[0] = t + i; arg[1] = x + (size_t)i * nx; arg[2] = p; arg[3] = r_group; arg[4] = fz;
        res[0] = nz0; res[1] = nz1;
        status = derivatives(arg, res, work.iw, work.w, 0);
        for (k = 0; k < nnz0; k++) N[(size_t)out * nx * nx + (size_t)cols0[k] * nx + rows0[k]] = nz0[k];
        for (k = 0; k < nkeep; k++) fu[(size_t)out * nkeep + k] = nz1[keep[k]];
    }
    groups[0] = count;
    work_close(&work);
    free(scratch);
    return status;
}

/* J and dJ/dp of a pulse train in one call (pulse_gradient.PulseAdjoint._run): the states
 * at the s Gauss nodes of P panels (node_sweep on panel_edges, one panel per interval), the
 * running reward L = -w (x_k - c0 - c1 t)^2 of a tracking term (segments: (P, 3) of w, c0, c1
 * per panel, and k = tracked; NULL without one), df/dx and df/dp (model_jacobians), the costate
 * and the gradient per panel (costate_sweep), summed in panel order, and at each of the n_inside
 * events inside (0, T), tau[inside[j]] on the segment edge nearest to it among edges[1 ..
 * n_edges - 2] (edge k ends panel ends[k - 1]), the jump lam' (f before - f after) dtau_j/dp:
 * f from rhs with the relations of the events before at + resolution, without and with the
 * event j's (merged events fire together). dtau: (n_inside, nsel). value[0]: J; N: df/dx
 * transposed at the nodes (P, s, nx, nx, each panel's stages reversed) and bound: (P) the
 * stiffness bounds of scaled_bounds at the middle nodes, for the caller's eigenvalues. With N
 * NULL, J alone.
 * Returns 0; -1 if memory runs out; -2 if an FMI call failed (fmi_status[0]: node_sweep's worst
 * status, also on success); -3 if the model's derivatives failed; -4 if a collocation system is
 * singular; -5 if the model's right-hand side failed. */
int train_gradient(void *c, void *do_step, void *set_real, void *get_real, const unsigned *state_refs, int nx,
                   int P, const double *panel_edges, int s, const double *gauss_a, const double *gauss_b,
                   const double *gauss_c, const double *weights, int tracked, const double *segments,
                   const double *p, const double *tau,
                   void *frozen, const casadi_int *frozen_sz, void *derivatives, const casadi_int *derivatives_sz,
                   void *rhs, const casadi_int *rhs_sz, int nr, int nfz,
                   int nnz0, const int *rows0, const int *cols0, int nnz1, int nkeep, const int *keep,
                   const int *fu_rows, const int *fu_cols, int nsel, int n_inside, const int *inside,
                   const double *dtau, int n_edges, const double *edges, const int *ends, double resolution,
                   double limit, double *N, double *bound, double *gradient, double *value, int *groups,
                   int *fmi_status) {
    size_t nodes = (size_t)P * s;
    double *node_t = malloc(sizeof(double) * (nodes + nodes * nx + (size_t)P + (size_t)P * nx + nodes * nx
                                              + nodes * (nkeep > 0 ? nkeep : 1) + (size_t)P * nsel
                                              + (size_t)P * nx + nx + 2 * (size_t)nr + 2 * (size_t)nx));
    int *ints = malloc(sizeof(int) * 2 * (size_t)(P > 0 ? P : 1));
    double *node_x, *h, *end_x, *d, *fu, *per_panel, *boundary, *lam, *r, *f;
    int i, j, k, a, q, status = 0;
    if (!node_t || !ints) { free(node_t); free(ints); return -1; }
    node_x = node_t + nodes; h = node_x + nodes * nx; end_x = h + P; d = end_x + (size_t)P * nx;
    fu = d + nodes * nx; per_panel = fu + nodes * (nkeep > 0 ? nkeep : 1); boundary = per_panel + (size_t)P * nsel;
    lam = boundary + (size_t)P * nx; r = lam + nx; f = r + 2 * (size_t)nr;
    for (i = 0; i < P; i++) ints[i] = 1;

    fmi_status[0] = node_sweep(c, do_step, set_real, get_real, 0, P, panel_edges, NULL, ints, s, gauss_c, state_refs,
                               nx, node_t, node_x, NULL, ints + P, h, end_x);
    if (fmi_status[0] > 1) { status = -2; goto done; }

    /* J = w . x(T) + sum_p h_p sum_i b_i L_pi, and dL/dx at the nodes, each panel's stages reversed */
    value[0] = 0.0;
    for (a = 0; a < nx; a++) value[0] += weights[a] * end_x[(size_t)(P - 1) * nx + a];
    memset(d, 0, sizeof(double) * nodes * nx);
    if (segments) {
        double running = 0.0;
        for (i = 0; i < P; i++) {
            const double *sg = segments + (size_t)3 * i;
            double panel = 0.0;
            for (j = 0; j < s; j++) {
                size_t node = (size_t)i * s + j;
                double error = node_x[node * nx + tracked] - sg[1] - sg[2] * node_t[node];
                panel += -sg[0] * (error * error) * gauss_b[j];
                d[((size_t)i * s + (s - 1 - j)) * nx + tracked] = -2.0 * sg[0] * error;
            }
            running += h[i] * panel;
        }
        value[0] += running;
    }
    if (!N) goto done;

    if (model_jacobians(frozen, frozen_sz, derivatives, derivatives_sz, (int)nodes, s, node_t, node_x, nx, p, tau, nr,
                        nfz, nnz0, rows0, cols0, nnz1, nkeep, keep, N, fu, groups)) { status = -3; goto done; }
    memcpy(lam, weights, sizeof(double) * nx);
    if (costate_sweep(P, s, nx, nsel, gauss_a, gauss_b, N, d, fu, nkeep, fu_rows, fu_cols, NULL, h, lam, per_panel,
                      boundary)) { status = -4; goto done; }
    for (k = 0; k < nsel; k++) gradient[k] = 0.0;
    for (i = 0; i < P; i++)
        for (k = 0; k < nsel; k++) gradient[k] += per_panel[(size_t)i * nsel + k];

    if (n_inside) {
        CasadiWork work;
        double *terms = malloc(sizeof(double) * (size_t)(nsel > 0 ? nsel : 1)); /* summed over the events */
        if (!terms || work_open(&work, rhs_sz, rhs_sz, 4)) { free(terms); status = -1; goto done; }
        for (k = 0; k < nsel; k++) terms[k] = 0.0;
        for (j = 0; j < n_inside && !status; j++) {
            double event = tau[inside[j]], at, dot = 0.0;
            int nearest = 1, last;
            for (k = 2; k < n_edges - 1; k++)
                if (fabs(edges[k] - event) < fabs(edges[nearest] - event)) nearest = k;
            last = ends[nearest - 1];
            at = panel_edges[last + 1];
            for (q = 0; q < nr; q++) r[nr + q] = r[q] = tau[q] < at + resolution ? 1.0 : 0.0;
            r[inside[j]] = 0.0;
            for (k = 0; k < 2 && !status; k++) {
                work.arg[0] = &at; work.arg[1] = end_x + (size_t)last * nx; work.arg[2] = p; work.arg[3] = r + (size_t)k * nr;
                work.res[0] = f + (size_t)k * nx; work.res[1] = NULL;
                status = ((CasadiFunction)rhs)(work.arg, work.res, work.iw, work.w, 0) ? -5 : 0;
            }
            for (a = 0; a < nx; a++) dot += boundary[(size_t)last * nx + a] * (f[a] - f[nx + a]);
            for (k = 0; k < nsel; k++) terms[k] += dot * dtau[(size_t)j * nsel + k];
        }
        for (k = 0; k < nsel; k++) gradient[k] += terms[k];
        work_close(&work);
        free(terms);
        if (status) goto done;
    }
    if (scaled_bounds(P, s * nx * nx, (s / 2) * nx * nx, nx, N, (int)nodes, node_x, limit, bound)) status = -1;
done:
    free(node_t);
    free(ints);
    return status;
}
