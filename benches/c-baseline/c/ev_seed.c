/* The `seed` drive of evsim, written in plain C against SUNDIALS CVODE 6.x: the baseline
 * that evsim's Rust path (safe wrapper + simulation driver) is benchmarked against.
 *
 * It does the same work as `evsim::sim::simulate` with the CVODE backend on the `seed`
 * scenario: the same 9 states (q1 - q10, p11, x and six quadratures), right-hand side and
 * analytic Jacobian; the same segments with frozen modes; BDF with a dense direct solver,
 * rtol = atol; one internal step at a time up to each segment's stop time; the same output
 * grid through CVodeGetDky; the brake's saturation edges as root functions (CVODE's own root
 * finding) with a restart at each, the top speed and peak currents tracked at every step, and
 * the top speed located inside a step where dp11/dt changes sign.
 */
#include <math.h>
#include <stdlib.h>

#include <cvodes/cvodes.h> /* CVODES, the library evsim links: one CVODE in the process */
#include <nvector/nvector_serial.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>

#define NS 9

typedef struct {
  double t0, t1, th0, th1;
  int sign; /* +1, 0, -1 */
} Segment;

typedef struct {
  double cb, q10, r, alpha, b, mass, rt, mmin, mmax, tb, delta;
  Segment seg;
  int connected, brakes;
} Model;

static double seg_angle(const Segment *s, double t) {
  double u = (t - s->t0) / (s->t1 - s->t0);
  if (u < 0) u = 0;
  if (u > 1) u = 1;
  return s->th0 + u * (s->th1 - s->th0);
}

static double ratio(const Model *m, double th) {
  return th <= 0 ? m->mmin : m->mmin + (m->mmax - m->mmin) * th / 45.0;
}

static int rhs(sunrealtype t, N_Vector yv, N_Vector dyv, void *ud) {
  const Model *m = (const Model *)ud;
  const double *y = N_VGetArrayPointer(yv);
  double *dy = N_VGetArrayPointer(dyv);
  double mr = ratio(m, seg_angle(&m->seg, t));
  double ww = y[1] / (m->mass * m->rt), wm = ww / mr;
  double e1 = (m->q10 + y[0]) / m->cb; /* the seed variant: e1 = q1 / C_b */
  double i = m->connected ? (e1 - m->alpha * wm) / m->r : 0.0;
  double phi = 0.0;
  if (m->brakes) {
    double s = ww / m->delta;
    phi = m->tb * (s > 1 ? 1 : (s < -1 ? -1 : s));
  }
  dy[0] = i;
  dy[1] = (m->alpha * i - m->b * wm) / (mr * m->rt) - (m->b * ww + phi) / m->rt;
  dy[2] = y[1] / m->mass;
  dy[3] = i > 0 ? i : 0;
  dy[4] = i < 0 ? -i : 0;
  dy[5] = i * i * m->r;
  dy[6] = m->b * wm * wm;
  dy[7] = m->b * ww * ww;
  dy[8] = phi * ww;
  return 0;
}

static int jac(sunrealtype t, N_Vector yv, N_Vector fy, SUNMatrix J, void *ud, N_Vector t1,
               N_Vector t2, N_Vector t3) {
  (void)fy; (void)t1; (void)t2; (void)t3;
  const Model *m = (const Model *)ud;
  const double *y = N_VGetArrayPointer(yv);
  double mr = ratio(m, seg_angle(&m->seg, t));
  double ww = y[1] / (m->mass * m->rt), wm = ww / mr;
  double dww = 1.0 / (m->mass * m->rt), dwm = dww / mr;
  double e1 = (m->q10 + y[0]) / m->cb;
  double i = m->connected ? (e1 - m->alpha * wm) / m->r : 0.0;
  double didq = m->connected ? 1.0 / (m->cb * m->r) : 0.0;
  double didp = m->connected ? -m->alpha * dwm / m->r : 0.0;
  double phi = 0.0, dphi = 0.0;
  if (m->brakes) {
    double s = ww / m->delta;
    phi = m->tb * (s > 1 ? 1 : (s < -1 ? -1 : s));
    if (fabs(ww) < m->delta) dphi = m->tb / m->delta * dww;
  }
  double pos = i > 0 ? 1 : 0, neg = i < 0 ? 1 : 0;
  SM_ELEMENT_D(J, 0, 0) = didq;
  SM_ELEMENT_D(J, 0, 1) = didp;
  SM_ELEMENT_D(J, 1, 0) = m->alpha * didq / (mr * m->rt);
  SM_ELEMENT_D(J, 1, 1) = (m->alpha * didp - m->b * dwm) / (mr * m->rt) - (m->b * dww + dphi) / m->rt;
  SM_ELEMENT_D(J, 2, 1) = 1.0 / m->mass;
  SM_ELEMENT_D(J, 3, 0) = pos * didq;
  SM_ELEMENT_D(J, 3, 1) = pos * didp;
  SM_ELEMENT_D(J, 4, 0) = -neg * didq;
  SM_ELEMENT_D(J, 4, 1) = -neg * didp;
  SM_ELEMENT_D(J, 5, 0) = 2 * i * m->r * didq;
  SM_ELEMENT_D(J, 5, 1) = 2 * i * m->r * didp;
  SM_ELEMENT_D(J, 6, 1) = 2 * m->b * wm * dwm;
  SM_ELEMENT_D(J, 7, 1) = 2 * m->b * ww * dww;
  SM_ELEMENT_D(J, 8, 1) = dphi * ww + phi * dww;
  return 0;
}

static int roots(sunrealtype t, N_Vector yv, sunrealtype *g, void *ud) {
  (void)t;
  const Model *m = (const Model *)ud;
  double ww = N_VGetArrayPointer(yv)[1] / (m->mass * m->rt);
  g[0] = ww - m->delta;
  g[1] = ww + m->delta;
  return 0;
}

/* dp11/dt at (t, y), from the right-hand side (as evsim's driver does at every step end). */
static double acceleration(Model *m, double t, N_Vector y, N_Vector scratch) {
  rhs(t, y, scratch, m);
  return N_VGetArrayPointer(scratch)[1];
}

/* dp11/dt turned negative in the last step: bisect on the interpolant's derivative for the
 * speed maximum and observe it there (evsim's `locate_top_speed`). */
static void observe(const Model *m, double t, const double *y, double *peaks);
static int locate_top_speed(void *mem, Model *m, N_Vector scratch, double *peaks) {
  double tcur, hlast;
  if (CVodeGetCurrentTime(mem, &tcur) || CVodeGetLastStep(mem, &hlast)) return -1;
  double a = tcur - hlast, b = tcur;
  double *d = N_VGetArrayPointer(scratch);
  if (CVodeGetDky(mem, a, 1, scratch)) return -1;
  if (d[1] <= 0) return 0;
  while (b - a > 4 * 2.220446049250313e-16 * (fabs(b) > 1 ? fabs(b) : 1)) {
    double mid = 0.5 * (a + b);
    if (mid <= a || mid >= b) break;
    if (CVodeGetDky(mem, mid, 1, scratch)) return -1;
    if (d[1] > 0) a = mid; else b = mid;
  }
  double t = 0.5 * (a + b);
  if (CVodeGetDky(mem, t, 0, scratch)) return -1;
  observe(m, t, d, peaks);
  return 0;
}

static void observe(const Model *m, double t, const double *y, double *peaks) {
  double mr = ratio(m, seg_angle(&m->seg, t));
  double v = y[1] / m->mass, wm = y[1] / (m->mass * m->rt) / mr;
  double i = m->connected ? ((m->q10 + y[0]) / m->cb - m->alpha * wm) / m->r : 0.0;
  if (v > peaks[0]) peaks[0] = v;
  if (i > peaks[1]) peaks[1] = i;
  if (-i > peaks[2]) peaks[2] = -i;
}

/* Store one sample (t and the state) into the growing buffer. */
static int store(double **buf, long *n, long *cap, double t, const double *y) {
  if (*n == *cap) {
    long cap2 = *cap ? 2 * *cap : 1024;
    double *nb = realloc(*buf, (size_t)cap2 * (NS + 1) * sizeof(double));
    if (!nb) return -1;
    *buf = nb;
    *cap = cap2;
  }
  double *row = *buf + *n * (NS + 1);
  row[0] = t;
  for (int k = 0; k < NS; k++) row[k + 1] = y[k];
  (*n)++;
  return 0;
}

/* Returns 0 on success; writes the final state and (steps, rhs evals, samples, events). */
int evsim_c_seed_drive(double rtol, double dt, double *final_state, long *counts) {
  static const double T[9] = {0, 2, 12, 40, 50, 52, 54, 60, 62};
  static const double TH[9] = {0, 0, 45, 45, 0, 0, -45, -45, 0};
  Model m = {0};
  m.cb = 180.0 * 3600.0 / 48.0;
  m.q10 = m.cb * 48.0;
  m.r = 0.0001 + 1.5;
  m.alpha = 10.0;
  m.b = 0.1;
  m.mass = 200.0;
  m.rt = 0.3;
  m.mmin = 0.1;
  m.mmax = 10.0;
  m.tb = 200.0;
  m.delta = 1e-3;

  SUNContext ctx = NULL;
  N_Vector y = NULL, dky = NULL;
  SUNMatrix A = NULL;
  SUNLinearSolver LS = NULL;
  void *mem = NULL;
  double *samples = NULL;
  long nsamples = 0, cap = 0, steps = 0, nfe = 0, nevents = 0;
  double peaks[3] = {-1e300, -1e300, -1e300};
  int ret = -1;

  if (SUNContext_Create(NULL, &ctx)) goto done;
  y = N_VNew_Serial(NS, ctx);
  dky = N_VNew_Serial(NS, ctx);
  A = SUNDenseMatrix(NS, NS, ctx);
  if (!y || !dky || !A) goto done;
  LS = SUNLinSol_Dense(y, A, ctx);
  mem = CVodeCreate(CV_BDF, ctx);
  if (!LS || !mem) goto done;
  N_VConst(0.0, y);
  double *yd = N_VGetArrayPointer(y), *kd = N_VGetArrayPointer(dky);
  if (CVodeInit(mem, rhs, 0.0, y) || CVodeSetUserData(mem, &m) || CVodeSStolerances(mem, rtol, rtol) ||
      CVodeSetLinearSolver(mem, LS, A) || CVodeSetJacFn(mem, jac))
    goto done;

  long next = 0; /* next grid index */
  for (int k = 0; k < 8; k++) {
    Segment s = {T[k], T[k + 1], TH[k], TH[k + 1], 0};
    double probe = TH[k] != 0 ? TH[k] : TH[k + 1];
    s.sign = probe > 0 ? 1 : (probe < 0 ? -1 : 0);
    m.seg = s;
    m.connected = s.sign != 0; /* cutoff `zero` */
    m.brakes = s.sign < 0;
    if (k > 0) {
      long ns, nf;
      CVodeGetNumSteps(mem, &ns);
      CVodeGetNumRhsEvals(mem, &nf);
      steps += ns;
      nfe += nf;
      if (CVodeReInit(mem, s.t0, y)) goto done;
    }
    if (CVodeRootInit(mem, m.brakes ? 2 : 0, m.brakes ? roots : NULL)) goto done;
    if (CVodeSetStopTime(mem, s.t1)) goto done;
    if (store(&samples, &nsamples, &cap, s.t0, yd)) goto done;
    double accel_prev = acceleration(&m, s.t0, y, dky);
    double v_prev = yd[1] / m.mass;
    for (;;) {
      double t;
      int flag = CVode(mem, s.t1, y, &t, CV_ONE_STEP);
      if (flag < 0) goto done;
      for (;;) { /* grid samples up to t, skipping boundaries */
        double g = dt * (double)next;
        if (g > t) break;
        next++;
        if (fabs(g - s.t0) <= 1e-9 * dt || fabs(g - s.t1) <= 1e-9 * dt) continue;
        if (CVodeGetDky(mem, g, 0, dky)) goto done;
        if (store(&samples, &nsamples, &cap, g, kd)) goto done;
      }
      if (flag == CV_ROOT_RETURN) {
        nevents++;
        if (store(&samples, &nsamples, &cap, t, yd)) goto done;
        if (t < s.t1) {
          long ns, nf;
          CVodeGetNumSteps(mem, &ns);
          CVodeGetNumRhsEvals(mem, &nf);
          steps += ns;
          nfe += nf;
          if (CVodeReInit(mem, t, y) || CVodeSetStopTime(mem, s.t1)) goto done;
          accel_prev = acceleration(&m, t, y, dky);
          v_prev = yd[1] / m.mass;
          continue;
        }
      }
      observe(&m, t, yd, peaks);
      double accel = acceleration(&m, t, y, dky);
      double v = yd[1] / m.mass;
      if (accel_prev > 0 && accel <= 0) {
        double tcur, hlast;
        CVodeGetCurrentTime(mem, &tcur);
        CVodeGetLastStep(mem, &hlast);
        double bound = (v > v_prev ? v : v_prev) + hlast * fabs(accel_prev) / m.mass;
        if (bound > peaks[0] && locate_top_speed(mem, &m, dky, peaks)) goto done;
      }
      accel_prev = accel;
      v_prev = v;
      if (flag == CV_TSTOP_RETURN) break;
    }
    if (store(&samples, &nsamples, &cap, s.t1, yd)) goto done;
  }
  {
    long ns, nf;
    CVodeGetNumSteps(mem, &ns);
    CVodeGetNumRhsEvals(mem, &nf);
    steps += ns;
    nfe += nf;
  }
  for (int k = 0; k < NS; k++) final_state[k] = yd[k];
  counts[0] = steps;
  counts[1] = nfe;
  counts[2] = nsamples;
  counts[3] = nevents;
  ret = 0;
done:
  free(samples);
  CVodeFree(&mem);
  if (LS) SUNLinSolFree(LS);
  if (A) SUNMatDestroy(A);
  if (dky) N_VDestroy(dky);
  if (y) N_VDestroy(y);
  if (ctx) SUNContext_Free(&ctx);
  return ret;
}
