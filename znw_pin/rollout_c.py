"""C source of the event-located fixed-step ZNW rollout driver (compiled with the generated dynamics).

It is the loop of :func:`znw_pin.fast_rollout.fast_rollout` (the Python reference, used when no C
compiler is found) in C, so that one rollout is one ctypes call. Kept as a string so that it ships
with the package without package-data configuration.
"""

SOURCE = r"""/* Event-located fixed-step ZNW rollout in C: the loop of znw_pin/fast_rollout.py (the reference
 * implementation, used with CasADi's VM), calling the generated one-step function znw_step
 * (x, h, p) -> (x+, xdot+, tau+). Compiled into the same shared library as the generated code.
 *
 * Modes: 0 ACCEL, 1 DECEL, 2 HELD, 3 CRUISE. Events (each crossing 0 from below):
 * switch s(q - qsw) (ACCEL, CRUISE), cruise s v - vmax (ACCEL), stop -s v (DECEL).
 *
 * Output layout (doubles): [status, tf, n_steps] then n-blocks: stop_time, stop_pos, switch_time,
 * cruise_t0, cruise_t1, peak_ratio, peak_time, peak_kind (1 hold, 2 cruise), q_min, t_q_min,
 * q_max, t_q_max, v_peak, then the final state x (2n).
 * Status 2 (step failure) also when the state stops being finite (a too coarse step) or the step
 * calls exceed their bound; znw_rollout_batch runs N rollouts in one call.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

typedef long long int casadi_int;
int znw_step(const double** arg, double** res, casadi_int* iw, double* w, int mem);
int znw_step_work(casadi_int* sz_arg, casadi_int* sz_res, casadi_int* sz_iw, casadi_int* sz_w);

#define NB 13

typedef struct {
  const double** arg;
  double** res;
  casadi_int* iw;
  double* w;
  double hbuf;
} stepper;

static int do_step(stepper* st, const double* x, double h, const double* p, double* xn, double* dxn, double* taun) {
  st->hbuf = h;
  st->arg[0] = x;
  st->arg[1] = &st->hbuf;
  st->arg[2] = p;
  st->res[0] = xn;
  st->res[1] = dxn;
  st->res[2] = taun;
  return znw_step(st->arg, st->res, st->iw, st->w, 0);
}

static double ev_val(int e, int n, const int* modes, const double* s, const double* qsw, const double* vmax, const double* x) {
  int i = e / 3, kind = e % 3;
  int m = modes[i];
  if (kind == 0 && (m == 0 || m == 3)) return s[i] * (x[i] - qsw[i]);
  if (kind == 1 && m == 0 && isfinite(vmax[i])) return s[i] * x[n + i] - vmax[i];
  if (kind == 2 && m == 1) return -s[i] * x[n + i];
  return -INFINITY;
}

static double ev_der(int e, int n, const double* s, const double* dx) {
  int i = e / 3, kind = e % 3;
  if (kind == 0) return s[i] * dx[i];
  if (kind == 1) return s[i] * dx[n + i];
  return -s[i] * dx[n + i];
}

/* p = (tau, w) of the modes: full torque s taumax (ACCEL), -s taumax (DECEL); held and cruising joints locked */
static void set_controls(int n, const int* modes, const double* s, const double* taumax, double* p) {
  int i;
  for (i = 0; i < n; ++i) {
    double tau = 0.0, w = 0.0;
    if (modes[i] == 0) { tau = s[i] * taumax[i]; w = 1.0; }
    else if (modes[i] == 1) { tau = -s[i] * taumax[i]; w = 1.0; }
    p[i] = tau;
    p[n + i] = w;
  }
}

int znw_rollout(int n, const double* q0, const double* v0, const double* qf, const double* s, const double* qsw,
                const double* taumax, const double* vmax, const int* modes_in, double h, double t0, double tmax,
                double* out) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  znw_step_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  stepper st;
  st.arg = (const double**)calloc(sz_arg > 3 ? sz_arg : 3, sizeof(double*));
  st.res = (double**)calloc(sz_res > 3 ? sz_res : 3, sizeof(double*));
  st.iw = (casadi_int*)calloc(sz_iw > 1 ? sz_iw : 1, sizeof(casadi_int));
  st.w = (double*)calloc(sz_w > 1 ? sz_w : 1, sizeof(double));
  int nx = 2 * n;
  double* buf = (double*)calloc(12 * nx + 4 * n, sizeof(double));
  double *x = buf, *xn = buf + nx, *dxn = buf + 2 * nx, *xe = buf + 3 * nx, *dxe = buf + 4 * nx;
  double *taun = buf + 5 * nx, *taue = taun + n, *p = taue + n;  /* p: 2n */
  double *ga = p + nx, *gb = ga + 3 * n;                           /* 3n each */
  int* modes = (int*)calloc(n, sizeof(int));
  double* blk = out + 3; /* the NB n-blocks of the output layout, in its order, then x */
  double *stop_time = blk, *stop_pos = blk + n, *switch_time = blk + 2 * n, *cr0 = blk + 3 * n, *cr1 = blk + 4 * n;
  double *peak = blk + 5 * n, *peak_t = blk + 6 * n, *peak_k = blk + 7 * n, *qmin = blk + 8 * n;
  double *tqmin = blk + 9 * n, *qmax = blk + 10 * n, *tqmax = blk + 11 * n, *vpeak = blk + 12 * n;
  double* xout = blk + NB * n;
  int i, e;
  double t = t0;
  long nsteps = 0;
  /* bound on the step calls: tmax/h plain steps plus event locations (<= 11 calls per event, 3n events) */
  double max_steps_d = (tmax - t0) / h + 2.0 + 40.0 * (3.0 * n + 1.0);
  long max_steps = isfinite(max_steps_d) && max_steps_d < 1e9 ? (long)max_steps_d : 1000000000L;
  int status = 0; /* 0 arrived, 1 timeout, 2 step failure */
  for (i = 0; i < n; ++i) {
    x[i] = q0[i];
    x[n + i] = v0[i];
    stop_time[i] = stop_pos[i] = switch_time[i] = cr0[i] = cr1[i] = peak_t[i] = NAN;
    peak[i] = 0.0;
    peak_k[i] = 0.0;
    qmin[i] = qmax[i] = q0[i];
    tqmin[i] = tqmax[i] = t0;
    vpeak[i] = fabs(v0[i]);
    if (modes_in) {
      modes[i] = modes_in[i];
    } else if (s[i] == 0.0) {
      modes[i] = 2;
    } else if (s[i] * (q0[i] - qsw[i]) >= 0.0) {
      modes[i] = 1;
      switch_time[i] = t0;
    } else if (isfinite(vmax[i]) && s[i] * v0[i] >= vmax[i]) {
      modes[i] = 3;
    } else {
      modes[i] = 0;
    }
    if (modes[i] == 2) {
      stop_time[i] = t0;
      stop_pos[i] = q0[i];
    }
    if (modes[i] == 3) cr0[i] = t0;
  }
  for (;;) {
    int active = 0;
    for (i = 0; i < n; ++i) active |= modes[i] != 2;
    if (!active) break;
    if (!(t < tmax)) { status = isfinite(t) ? 1 : 2; break; }
    if (nsteps > max_steps) { status = 2; break; }
    set_controls(n, modes, s, taumax, p);
    /* events already satisfied at the current state */
    int e_now = -1;
    for (e = 0; e < 3 * n; ++e) {
      ga[e] = ev_val(e, n, modes, s, qsw, vmax, x);
      if (ga[e] >= 0.0 && e_now < 0) e_now = e;
    }
    double tnew;
    double* xacc;
    double* tauacc;
    int e_first = -1;
    if (e_now < 0) {
      if (do_step(&st, x, h, p, xn, dxn, taun)) { status = 2; break; }
      ++nsteps;
      double best = INFINITY;
      for (e = 0; e < 3 * n; ++e) {
        gb[e] = ev_val(e, n, modes, s, qsw, vmax, xn);
        if (gb[e] >= 0.0 && ga[e] < 0.0) {
          double est = h * (-ga[e]) / (gb[e] - ga[e]);
          if (est < best) { best = est; e_first = e; }
        }
      }
      if (e_first < 0) {
        for (i = 0; i < nx; ++i) {
          if (!isfinite(xn[i])) { status = 2; break; }
        }
        if (status) break;
        tnew = t + h;
        xacc = xn;
        tauacc = taun;
      } else {
        double theta = best < 0.0 ? 0.0 : (best > h ? h : best);
        int it, fresh = 0;
        for (it = 0; it < 10; ++it) {
          if (do_step(&st, x, theta, p, xe, dxe, taue)) { status = 2; break; }
          ++nsteps;
          fresh = 1;
          double g = ev_val(e_first, n, modes, s, qsw, vmax, xe);
          double dg = ev_der(e_first, n, s, dxe);
          if (dg == 0.0) break;
          double th2 = theta - g / dg;
          if (th2 < 0.0) th2 = 0.0;
          if (th2 > h) th2 = h;
          double d = fabs(th2 - theta);
          if (d <= 1e-14 * (t > 1.0 ? t : 1.0)) break; /* xe at theta: within ~1e-14 s of the root */
          theta = th2;
          fresh = 0;
        }
        if (status) break;
        if (!isfinite(theta)) { status = 2; break; } /* a non-finite state: t would become nan and never reach tmax */
        if (!fresh) { do_step(&st, x, theta, p, xe, dxe, taue); ++nsteps; }
        tnew = t + theta;
        xacc = xe;
        tauacc = taue;
      }
      /* bookkeeping at the accepted state */
      for (i = 0; i < n; ++i) {
        if (xacc[i] < qmin[i]) { qmin[i] = xacc[i]; tqmin[i] = tnew; }
        if (xacc[i] > qmax[i]) { qmax[i] = xacc[i]; tqmax[i] = tnew; }
        if (fabs(xacc[n + i]) > vpeak[i]) vpeak[i] = fabs(xacc[n + i]);
        if (modes[i] == 2 || modes[i] == 3) {
          double r = fabs(tauacc[i]) / taumax[i];
          if (r > peak[i]) { peak[i] = r; peak_t[i] = tnew; peak_k[i] = modes[i] == 2 ? 1.0 : 2.0; }
        }
      }
      memcpy(x, xacc, nx * sizeof(double));
      t = tnew;
      if (e_first < 0) continue;
    }
    /* apply every event satisfied at x (the located one included) */
    for (e = 0; e < 3 * n; ++e) {
      double g = ev_val(e, n, modes, s, qsw, vmax, x);
      if (!(g >= 0.0 || e == e_first || e == e_now)) continue;
      i = e / 3;
      int kind = e % 3;
      if (kind == 0 && (modes[i] == 0 || modes[i] == 3)) {
        if (modes[i] == 3) cr1[i] = t;
        modes[i] = 1;
        switch_time[i] = t;
      } else if (kind == 1 && modes[i] == 0) {
        modes[i] = 3;
        cr0[i] = t;
        x[n + i] = s[i] * vmax[i];
      } else if (kind == 2 && modes[i] == 1) {
        modes[i] = 2;
        stop_time[i] = t;
        x[n + i] = 0.0;
        stop_pos[i] = x[i];
      }
    }
    /* the locking torques right after the events (a joint just held or cruising: its torque jumps
       here, and the next sample is a step later) -- a zero-length step gives tau at x, new modes */
    {
      int locked = 0;
      set_controls(n, modes, s, taumax, p);
      for (i = 0; i < n; ++i) locked |= modes[i] == 2 || modes[i] == 3;
      if (locked) {
        if (do_step(&st, x, 0.0, p, xe, dxe, taue)) { status = 2; break; }
        for (i = 0; i < n; ++i) {
          if (modes[i] == 2 || modes[i] == 3) {
            double r = fabs(taue[i]) / taumax[i];
            if (r > peak[i]) { peak[i] = r; peak_t[i] = t; peak_k[i] = modes[i] == 2 ? 1.0 : 2.0; }
          }
        }
      }
    }
  }
  double tf = -INFINITY;
  for (i = 0; i < n; ++i) {
    if (isfinite(stop_time[i]) && stop_time[i] > tf) tf = stop_time[i];
  }
  out[0] = status;
  out[1] = status == 0 ? (isfinite(tf) ? tf : t0) : NAN;
  out[2] = (double)nsteps;
  memcpy(xout, x, nx * sizeof(double));
  free(modes);
  free(buf);
  free(st.arg);
  free(st.res);
  free(st.iw);
  free(st.w);
  return status;
}

/* N rollouts that differ in the switching positions only (qsw: N x n, row-major); out: N x (3 + 15 n). */
int znw_rollout_batch(int n, int N, const double* q0, const double* v0, const double* qf, const double* s,
                      const double* qsw, const double* taumax, const double* vmax, const int* modes_in, double h,
                      double t0, double tmax, double* out) {
  int k, bad = 0;
  for (k = 0; k < N; ++k) {
    bad |= znw_rollout(n, q0, v0, qf, s, qsw + (long)k * n, taumax, vmax, modes_in, h, t0, tmax, out + (long)k * (3 + 15 * n));
  }
  return bad;
}
"""
