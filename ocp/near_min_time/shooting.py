"""Compiled shooting of a bang-bang control: phases of constant torque, fixed-step DOP853 in C.

The planner's rollouts reuse the ZNW engine's generated one-step function ``znw_step``
(:func:`znw_pin.compiled.compiled_dynamics`: 12-stage DOP853 on the CasADi ABA, compiled to C and
cached on disk) with every joint driven (``w = 1``). A small model-independent C driver (compiled
once, < 0.2 s, cached next to the engine libraries in :func:`znw_pin.compiled.cache_dir`) loops over
the phases and steps; it receives the address of ``znw_step`` of the arm's library, so no symbol is
shared between models. Without a C compiler (or with the VM engine) the same loop runs in Python
on :attr:`znw_pin.compiled.CompiledDynamics.step`. The driver also shoots batches of plans with
plain switches from their unknowns alone (:meth:`Shooter.plain_batch`: the phases built in C with
the arithmetic of the Python path, so the results are the same to the bit; only the end state and
the extrema the NLP needs are returned), and batches of plans with locked arcs (:meth:`Shooter.locked_batch`:
cruise entries, extrema and the locked joints' largest torques as well; a batch restarts from a base
rollout's state where its phases first differ). A batch of at least ``2 · BATCH_PER_THREAD`` plans with
locked arcs is shared out over :attr:`Shooter.threads` POSIX threads (``ZNW_PIN_THREADS``, default the
CPUs the process may use, at most 2; 1 in a worker of a process pool): each thread takes the next plan
when it is done with one, and every plan is shot with the same arithmetic as in one thread, so the
results are the same to the bit.

Units: times s, states ``x = (q, v)`` rad or m and rad/s or m/s, torques N·m or N.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import logging
import multiprocessing
import os
import shutil
import subprocess
import tempfile
import threading
from dataclasses import dataclass, field

import numpy as np

import pinocchio as pin

from znw_pin.compiled import CompiledDynamics, cache_dir, compiled_dynamics

from .mixed_step import MixedStep, mixed_step

__all__ = ["PhaseRollout", "Shooter", "LockedLayout", "DRIVER_SOURCE"]

logger = logging.getLogger(__name__)

#: C source of the phase driver: ``nmt_rollout_p(step, work, n, npar, P, dur, par, nsteps, x0, xs, taus, tstart)``
#: and the batches below.
DRIVER_SOURCE = r"""/* near-minimum-time planner: fixed-step rollout of constant-torque phases; joints with w = 0 are
   locked (cruise arcs); taus receives the applied torque at every step's new state. */
#include <stdlib.h>
#include <string.h>
#include <math.h>
#include <pthread.h>
typedef long long int casadi_int;
typedef int (*step_fn)(const double**, double**, casadi_int*, double*, int);
typedef int (*work_fn)(casadi_int*, casadi_int*, casadi_int*, casadi_int*);
/* CasADi's work vectors of the step function, sized by its work function. */
typedef struct { const double** arg; double** res; casadi_int* iw; double* w; } step_work;
static step_work work_new(void* workv) {
  work_fn work = (work_fn)workv;
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  step_work ws;
  ws.arg = (const double**)calloc(sz_arg > 3 ? sz_arg : 3, sizeof(double*));
  ws.res = (double**)calloc(sz_res > 3 ? sz_res : 3, sizeof(double*));
  ws.iw = (casadi_int*)calloc(sz_iw > 1 ? sz_iw : 1, sizeof(casadi_int));
  ws.w = (double*)calloc(sz_w > 1 ? sz_w : 1, sizeof(double));
  return ws;
}
static void work_free(step_work* ws) { free((void*)ws->arg); free(ws->res); free(ws->iw); free(ws->w); }
/* Fixed-step rollout of P phases with a block of npar step parameters per phase (the engine's step: (tau, w);
   the mixed step: (tau, w, P)); xs receives the states, taus the applied torque at every step's new state,
   tstart the torque at every phase's first state under the phase's control (a zero-length step). */
int nmt_rollout_p(void* stepv, void* workv, int n, int npar, int P, const double* dur, const double* par,
                  const int* nst, const double* x0, double* xs, double* taus, double* tstart) {
  step_fn step = (step_fn)stepv;
  step_work ws = work_new(workv);
  int nx = 2 * n, p, k, rc = 0;
  double* dx = (double*)calloc(nx, sizeof(double));
  double* xtmp = (double*)calloc(nx, sizeof(double));
  double h0 = 0.0, h;
  memcpy(xs, x0, nx * sizeof(double));
  double* x = xs;
  double* tn = taus;
  for (p = 0; p < P && !rc; ++p) {
    const double* pp = par + (size_t)p * npar;
    h = nst[p] > 0 ? dur[p] / nst[p] : 0.0;
    ws.arg[0] = x; ws.arg[1] = &h0; ws.arg[2] = pp;
    ws.res[0] = xtmp; ws.res[1] = dx; ws.res[2] = tstart + p * n;
    if (step(ws.arg, ws.res, ws.iw, ws.w, 0)) { rc = 1; break; }
    for (k = 0; k < nst[p]; ++k) {
      ws.arg[0] = x; ws.arg[1] = &h; ws.arg[2] = pp;
      ws.res[0] = x + nx; ws.res[1] = dx; ws.res[2] = tn;
      if (step(ws.arg, ws.res, ws.iw, ws.w, 0)) { rc = 1; break; }
      x += nx; tn += n;
    }
  }
  work_free(&ws); free(dx); free(xtmp);
  return rc;
}

/* A batch of plain bang-bang plans (switches only, every joint driven), each given by its unknowns
   z = (instants of joint 0 | ... | joint n-1 | t_f) (sizes[i] instants of joint i, m = sum + 1).
   Per plan, with the arithmetic of BangBangPlan.with_vector / phases_masked and Shooter.steps /
   rollout: each joint's instants sorted, the phase boundaries the sorted distinct values of all of
   them clipped to [0, t_f] with 0 and t_f, ceil(d/h - 1e-9) steps per phase, the torque of joint i
   su[i] * (1 - 2 (k % 2)) with k its instants below the phase middle. Outputs per plan: status
   (0 ok, 1 a step failed or a runaway iterate, 2 the runaway test is too close to call here), the
   end state (2n), max |v_i|, max q_i and min q_i over all step states (n each). */
static int cmp_dbl(const void* a, const void* b) {
  double x = *(const double*)a, y = *(const double*)b;
  return (x > y) - (x < y);
}
/* The phase boundaries of the unknowns z (m of them, t_f last): each joint's instants sorted into
   seg (joint-major, off[i] the start of joint i's), then all of them with 0 and t_f, clipped to
   [0, t_f], sorted and without repeats into bnd (room for m + 1). Returns their number. */
static int phase_bounds(const double* z, int m, int n, const int* sizes, const int* off, double* seg,
                        double* bnd) {
  int i, j, na = 0, nbd = 0;
  double tf = z[m - 1];
  memcpy(seg, z, (m - 1) * sizeof(double));
  for (i = 0; i < n; ++i) qsort(seg + off[i], sizes[i], sizeof(double), cmp_dbl);
  for (j = 0; j < m - 1; ++j) bnd[na++] = seg[j];
  bnd[na++] = 0.0;
  bnd[na++] = tf;
  for (j = 0; j < na; ++j) {
    double v = bnd[j];
    v = v < 0.0 ? 0.0 : v;
    v = v > tf ? tf : v;
    bnd[j] = v;
  }
  qsort(bnd, na, sizeof(double), cmp_dbl);
  for (j = 0; j < na; ++j)
    if (nbd == 0 || bnd[j] != bnd[nbd - 1]) bnd[nbd++] = bnd[j];
  return nbd;
}
int nmt_plain_batch(void* stepv, void* workv, int n, int m, int nb, const double* zs, const int* sizes,
                    const double* su, double hnom, const double* x0, double* xend, double* vabs,
                    double* qmax, double* qmin, int* status) {
  step_fn step = (step_fn)stepv;
  step_work ws = work_new(workv);
  const double** arg = ws.arg;
  double** res = ws.res;
  casadi_int* iw = ws.iw;
  double* w = ws.w;
  int nx = 2 * n, b, i, j, p, k;
  double* seg = (double*)calloc(m + 2, sizeof(double));
  double* allt = (double*)calloc(m + 2, sizeof(double));
  double* p_buf = (double*)calloc(nx, sizeof(double));
  double* dx = (double*)calloc(nx, sizeof(double));
  double* tq = (double*)calloc(n, sizeof(double));
  double* xa = (double*)calloc(nx, sizeof(double));
  double* xb = (double*)calloc(nx, sizeof(double));
  int* off = (int*)calloc(n + 1, sizeof(int));
  for (i = 0; i < n; ++i) off[i + 1] = off[i] + sizes[i];
  for (b = 0; b < nb; ++b) {
    const double* z = zs + (size_t)b * m;
    int rc = 0;
    int nbd = phase_bounds(z, m, n, sizes, off, seg, allt);
    /* the runaway test of Shooter.rollout (sum of the durations <= 1e4 h) */
    double tot = 0.0, lim = 1e4 * hnom;
    for (p = 0; p + 1 < nbd; ++p) {
      double d = allt[p + 1] - allt[p];
      tot += d > 0.0 ? d : 0.0;
    }
    if (!(tot <= lim)) { status[b] = 1; continue; }
    if (tot > lim * (1.0 - 1e-9)) { status[b] = 2; continue; }
    memcpy(xa, x0, nx * sizeof(double));
    for (i = 0; i < n; ++i) {
      double v = xa[n + i] < 0 ? -xa[n + i] : xa[n + i];
      vabs[(size_t)b * n + i] = v;
      qmax[(size_t)b * n + i] = xa[i];
      qmin[(size_t)b * n + i] = xa[i];
    }
    for (p = 0; p + 1 < nbd && !rc; ++p) {
      double d = allt[p + 1] - allt[p];
      d = d > 0.0 ? d : 0.0;
      if (!(d > 0.0)) continue;
      double c = ceil(d / hnom - 1e-9);
      int nst = (int)(c > 1.0 ? c : 1.0);
      double h = d / nst;
      double mid = 0.5 * (allt[p] + allt[p + 1]);
      for (i = 0; i < n; ++i) {
        int cnt = 0;
        for (j = off[i]; j < off[i + 1]; ++j) cnt += seg[j] < mid;
        p_buf[i] = su[i] * (1.0 - 2.0 * (cnt % 2));
        p_buf[n + i] = 1.0;
      }
      for (k = 0; k < nst; ++k) {
        arg[0] = xa; arg[1] = &h; arg[2] = p_buf;
        res[0] = xb; res[1] = dx; res[2] = tq;
        if (step(arg, res, iw, w, 0)) { rc = 1; break; }
        double* t = xa; xa = xb; xb = t;
        for (i = 0; i < n; ++i) {
          double v = xa[n + i] < 0 ? -xa[n + i] : xa[n + i];
          double* pv = vabs + (size_t)b * n + i;
          double* ph = qmax + (size_t)b * n + i;
          double* pl = qmin + (size_t)b * n + i;
          /* as numpy's max/min: a NaN propagates */
          if (v > *pv || v != v) *pv = v;
          if (xa[i] > *ph || xa[i] != xa[i]) *ph = xa[i];
          if (xa[i] < *pl || xa[i] != xa[i]) *pl = xa[i];
        }
      }
    }
    memcpy(xend + (size_t)b * nx, xa, nx * sizeof(double));
    status[b] = rc;
  }
  work_free(&ws); free(seg); free(allt); free(p_buf); free(dx); free(tq);
  free(xa); free(xb); free(off);
  return 0;
}

/* A batch of plans with locked arcs (cruise, coast, hold), each given by its unknowns z as above,
   with the arithmetic of the planner's locked evaluator (_Evaluator._locked_values) and
   Shooter.rollout: per joint its sorted instants; the phase boundaries as for plain plans; per
   phase middle, the torque sign of joint i from the count of its flip instants below it (plain
   joints: all its instants; others: the instants at the indices jfl, -1 standing for t_f; that list
   must be sorted, else status 2) and w = 0 where the middle lies strictly inside one of its locks
   (ja, jb) (jb = -1: to infinity). A base rollout (pb >= 0: its boundaries, torques, masks, first
   steps, states, step torques, phase-start torques) lends its leading phases that are the same
   (Shooter.rollout's restart; same states to the bit). Outputs per plan: status (0 ok, 1 a step
   failed, a runaway iterate or a non-finite end state, 2 not decidable here: use the reference
   path), the end state, the velocity at the boundary nearest each cruise entry (ent: joint,
   index), max |v|, max q, min q over the step states, and per lock (lk: joint, start index, end
   index or -1 for t_f) max |tau| over its steps and phase starts (and 0). keep != 0: point 0's
   phases, steps and states are also written out (pk = (P, K)), for use as a later base. */
static int count_below(const double* arr, int len, double key) {
  int c = 0, j;
  for (j = 0; j < len; ++j) c += arr[j] < key;
  return c;
}
static int nearest(const double* bnd, int nb, double t) {
  int j, best = 0;
  double d = fabs(bnd[0] - t);
  for (j = 1; j < nb; ++j) {
    double e = fabs(bnd[j] - t);
    if (e < d) { d = e; best = j; }
  }
  return best;
}
/* nmt_locked_batch's arguments; next: the batch's next plan to shoot, shared by its threads. */
typedef struct {
  void* stepv; void* workv; int n, m, nbatch; const double* zs; const int* sizes; const double* su; const int* jplain;
  const int* jfl_off; const int* jfl; const int* jlk_off; const int* jlk; int ne; const int* ent; int nl; const int* lk;
  int nv; const int* lv; double hnom; const double* x0; int kmax, pb; const double* bb; const double* taub; const double* wb; const int* fsb;
  const double* xsb; const double* tsb; const double* tstb; int* status; double* xend; double* vent; double* vabs;
  double* qmax; double* qmin; double* tmax; int keep; int* pk; double* bk; double* tauk; double* wk; int* fsk;
  double* xsk; double* tsk; double* tstk; int* next;
} locked_args;
static void* locked_range(void* argp) {
  const locked_args* A = (const locked_args*)argp;
  void* stepv = A->stepv; void* workv = A->workv; int n = A->n, m = A->m; const double* zs = A->zs;
  const int* sizes = A->sizes; const double* su = A->su; const int* jplain = A->jplain; const int* jfl_off = A->jfl_off;
  const int* jfl = A->jfl; const int* jlk_off = A->jlk_off; const int* jlk = A->jlk; int ne = A->ne;
  const int* ent = A->ent; int nl = A->nl; const int* lk = A->lk; int nv = A->nv; const int* lv = A->lv;
  double hnom = A->hnom; const double* x0 = A->x0;
  int kmax = A->kmax, pb = A->pb; const double* bb = A->bb; const double* taub = A->taub; const double* wb = A->wb;
  const int* fsb = A->fsb; const double* xsb = A->xsb; const double* tsb = A->tsb; const double* tstb = A->tstb;
  int* status = A->status; double* xend = A->xend; double* vent = A->vent; double* vabs = A->vabs;
  double* qmax = A->qmax; double* qmin = A->qmin; double* tmax = A->tmax; int keep = A->keep; int* pk = A->pk;
  double* bk = A->bk; double* tauk = A->tauk; double* wk = A->wk; int* fsk = A->fsk; double* xsk = A->xsk;
  double* tsk = A->tsk; double* tstk = A->tstk;
  step_fn step = (step_fn)stepv;
  step_work ws = work_new(workv);  /* the step's work vectors: ws.arg, ws.res, ws.iw, ws.w */
  int nx = 2 * n, b, i, j, p, k;
  int pmax = m + 2;
  double* seg = (double*)calloc(m + 2, sizeof(double));
  double* bnd = (double*)calloc(m + 2, sizeof(double));
  double* fl = (double*)calloc(m + 2, sizeof(double));
  double* mids = (double*)calloc(pmax, sizeof(double));
  double* dur = (double*)calloc(pmax, sizeof(double));
  int* nst = (int*)calloc(pmax, sizeof(int));
  int* fs = (int*)calloc(pmax + 1, sizeof(int));
  double* tau = (double*)calloc((size_t)pmax * n, sizeof(double));
  double* wm = (double*)calloc((size_t)pmax * n, sizeof(double));
  size_t cap = 0;  /* rows of xs and ts, grown as the plans need */
  double* xs = NULL;
  double* ts = NULL;
  double* tst = (double*)calloc((size_t)pmax * n, sizeof(double));
  double* p_buf = (double*)calloc(nx, sizeof(double));
  double* dx = (double*)calloc(nx, sizeof(double));
  double* xtmp = (double*)calloc(nx, sizeof(double));
  int* off = (int*)calloc(n + 1, sizeof(int));
  double h0 = 0.0;
  for (i = 0; i < n; ++i) off[i + 1] = off[i] + sizes[i];
  for (;;) {
    b = __atomic_fetch_add(A->next, 1, __ATOMIC_RELAXED);
    if (b >= A->nbatch) break;
    const double* z = zs + (size_t)b * m;
    double tf = z[m - 1];
    int rc = 0, P, K, s0 = 0, bad = 0;
    int nbd = phase_bounds(z, m, n, sizes, off, seg, bnd);
    status[b] = 0;
    P = nbd - 1;
    for (p = 0; p < P; ++p) mids[p] = 0.5 * (bnd[p] + bnd[p + 1]);
    for (i = 0; i < n && !bad; ++i) {
      const double* arr = seg + off[i];
      int len = sizes[i];
      if (!jplain[i]) {
        len = jfl_off[i + 1] - jfl_off[i];
        for (j = 0; j < len; ++j) {
          int idx = jfl[jfl_off[i] + j];
          fl[j] = idx < 0 ? tf : seg[off[i] + idx];
          if (j > 0 && fl[j] < fl[j - 1]) bad = 1;  /* searchsorted on an unsorted list: not here */
        }
        arr = fl;
      }
      for (p = 0; p < P; ++p) {
        int c = count_below(arr, len, mids[p]);
        tau[(size_t)p * n + i] = su[i] * (1.0 - 2.0 * (c % 2));
        wm[(size_t)p * n + i] = 1.0;
      }
      if (!jplain[i]) {
        for (j = jlk_off[i]; j < jlk_off[i + 1]; ++j) {
          double a = seg[off[i] + jlk[2 * j]];
          double e = jlk[2 * j + 1] < 0 ? INFINITY : seg[off[i] + jlk[2 * j + 1]];
          for (p = 0; p < P; ++p)
            if (mids[p] > a && mids[p] < e) wm[(size_t)p * n + i] = 0.0;
        }
      }
    }
    for (j = 0; j < nv && !bad; ++j) {  /* level arcs: the arithmetic of BangBangPlan.level_arcs */
      int ii = lv[4 * j];
      double a = seg[off[ii] + lv[4 * j + 1]], mm = seg[off[ii] + lv[4 * j + 2]], e = seg[off[ii] + lv[4 * j + 3]];
      double al = 0.0;
      if (e > a) {
        al = 2.0 * (mm - a) / (e - a) - 1.0;
        if (al > 1.0) al = 1.0;
        if (al < -1.0) al = -1.0;
      }
      for (p = 0; p < P; ++p)
        if (mids[p] > a && mids[p] < e) tau[(size_t)p * n + ii] = al * fabs(su[ii]);
    }
    if (bad) { status[b] = 2; continue; }
    /* the runaway test of Shooter.rollout (sum of the durations <= 1e4 h) */
    double tot = 0.0, lim = 1e4 * hnom;
    for (p = 0; p < P; ++p) {
      double d = bnd[p + 1] - bnd[p];
      dur[p] = d > 0.0 ? d : 0.0;
      tot += dur[p];
    }
    if (!(tot <= lim)) { status[b] = 1; continue; }
    if (tot > lim * (1.0 - 1e-9)) { status[b] = 2; continue; }
    K = 0;
    fs[0] = 0;
    for (p = 0; p < P; ++p) {
      double c = ceil(dur[p] / hnom - 1e-9);
      nst[p] = dur[p] > 0.0 ? (int)(c > 1.0 ? c : 1.0) : 0;
      K += nst[p];
      fs[p + 1] = K;
    }
    if (keep && b == 0 && K + 1 > kmax) { status[b] = 2; continue; }  /* point 0 does not fit the caller's arrays */
    if ((size_t)K + 1 > cap) {
      double *nxs, *nts;
      cap = (size_t)K + 65;
      nxs = (double*)realloc(xs, cap * nx * sizeof(double));
      nts = (double*)realloc(ts, cap * n * sizeof(double));
      if (nxs) xs = nxs;
      if (nts) ts = nts;
      if (!nxs || !nts) { cap = 0; status[b] = 2; continue; }
    }
    /* leading phases shared with the base (as _common_phases) */
    if (pb >= 0) {
      int PP = (P < pb ? P : pb), sq;
      if (PP > 1) {
        sq = PP + 1;
        for (j = 0; j <= PP; ++j) if (bnd[j] != bb[j]) { sq = j; break; }
        sq = (sq - 1 < PP - 1) ? sq - 1 : PP - 1;
        if (sq > 0) {
          for (p = 0; p < sq; ++p) {
            int same = 1;
            for (i = 0; i < n; ++i)
              if (tau[(size_t)p * n + i] != taub[(size_t)p * n + i] || wm[(size_t)p * n + i] != wb[(size_t)p * n + i]) same = 0;
            if (!same) { sq = p; break; }
          }
          s0 = sq > 0 ? sq : 0;
        }
      }
    }
    if (s0 > 0) {
      int k0 = fsb[s0];
      memcpy(xs, xsb, (size_t)(k0 + 1) * nx * sizeof(double));
      memcpy(ts, tsb, (size_t)k0 * n * sizeof(double));
      memcpy(tst, tstb, (size_t)s0 * n * sizeof(double));
    } else {
      memcpy(xs, x0, nx * sizeof(double));
    }
    for (p = s0; p < P && !rc; ++p) {
      double h = nst[p] > 0 ? dur[p] / nst[p] : 0.0;
      double* x = xs + (size_t)fs[p] * nx;
      for (i = 0; i < n; ++i) { p_buf[i] = tau[(size_t)p * n + i]; p_buf[n + i] = wm[(size_t)p * n + i]; }
      ws.arg[0] = x; ws.arg[1] = &h0; ws.arg[2] = p_buf;
      ws.res[0] = xtmp; ws.res[1] = dx; ws.res[2] = tst + (size_t)p * n;
      if (step(ws.arg, ws.res, ws.iw, ws.w, 0)) { rc = 1; break; }
      for (k = 0; k < nst[p]; ++k) {
        ws.arg[0] = x; ws.arg[1] = &h; ws.arg[2] = p_buf;
        ws.res[0] = x + nx; ws.res[1] = dx; ws.res[2] = ts + (size_t)(fs[p] + k) * n;
        if (step(ws.arg, ws.res, ws.iw, ws.w, 0)) { rc = 1; break; }
        x += nx;
      }
    }
    if (!rc)
      for (i = 0; i < nx; ++i) if (!isfinite(xs[(size_t)K * nx + i])) rc = 1;
    if (rc) { status[b] = 1; continue; }
    memcpy(xend + (size_t)b * nx, xs + (size_t)K * nx, nx * sizeof(double));
    for (j = 0; j < ne; ++j) {
      int ii = ent[2 * j];
      double t = seg[off[ii] + ent[2 * j + 1]];
      vent[(size_t)b * ne + j] = xs[(size_t)fs[nearest(bnd, nbd, t)] * nx + n + ii];
    }
    for (i = 0; i < n; ++i) {
      double va = fabs(xs[n + i]), hi = xs[i], lo = xs[i];
      for (k = 1; k <= K; ++k) {
        double v = fabs(xs[(size_t)k * nx + n + i]), q = xs[(size_t)k * nx + i];
        if (v > va || v != v) va = v;
        if (q > hi || q != q) hi = q;
        if (q < lo || q != q) lo = q;
      }
      vabs[(size_t)b * n + i] = va;
      qmax[(size_t)b * n + i] = hi;
      qmin[(size_t)b * n + i] = lo;
    }
    for (j = 0; j < nl; ++j) {
      int ii = lk[3 * j];
      double a = seg[off[ii] + lk[3 * j + 1]];
      double e = lk[3 * j + 2] < 0 ? tf : seg[off[ii] + lk[3 * j + 2]];
      int j0 = nearest(bnd, nbd, a), j1 = nearest(bnd, nbd, e);
      double mx = 0.0;
      int nan = 0;
      for (k = fs[j0]; k < fs[j1]; ++k) {
        double v = fabs(ts[(size_t)k * n + ii]);
        if (v != v) nan = 1; else if (v > mx) mx = v;
      }
      for (p = j0; p < j1; ++p) {
        double v = fabs(tst[(size_t)p * n + ii]);
        if (v != v) nan = 1; else if (v > mx) mx = v;
      }
      tmax[(size_t)b * nl + j] = nan ? NAN : mx;
    }
    if (keep && b == 0) {
      pk[0] = P; pk[1] = K;
      memcpy(bk, bnd, (size_t)(P + 1) * sizeof(double));
      memcpy(fsk, fs, (size_t)(P + 1) * sizeof(int));
      memcpy(tauk, tau, (size_t)P * n * sizeof(double));
      memcpy(wk, wm, (size_t)P * n * sizeof(double));
      memcpy(xsk, xs, (size_t)(K + 1) * nx * sizeof(double));
      memcpy(tsk, ts, (size_t)K * n * sizeof(double));
      memcpy(tstk, tst, (size_t)P * n * sizeof(double));
    }
  }
  work_free(&ws); free(seg); free(bnd); free(fl); free(mids); free(dur); free(nst); free(fs); free(tau);
  free(wm); free(xs); free(ts); free(tst); free(p_buf); free(dx); free(xtmp); free(off);
  return NULL;
}
/* Shoot a batch of plans with locked arcs (the per-plan results: see Shooter.locked_batch); nthreads > 1: the
   plans shared out over that many threads (at most NMT_MAX_THREADS), each plan shot with the same arithmetic as
   in one thread, into its own rows of the results. */
#define NMT_MAX_THREADS 8
int nmt_locked_batch(void* stepv, void* workv, int n, int m, int nbatch, const double* zs, const int* sizes,
                     const double* su, const int* jplain, const int* jfl_off, const int* jfl, const int* jlk_off,
                     const int* jlk, int ne, const int* ent, int nl, const int* lk, int nv, const int* lv,
                     double hnom, const double* x0,
                     int kmax, int pb, const double* bb, const double* taub, const double* wb, const int* fsb,
                     const double* xsb, const double* tsb, const double* tstb, int* status, double* xend,
                     double* vent, double* vabs, double* qmax, double* qmin, double* tmax, int keep, int* pk,
                     double* bk, double* tauk, double* wk, int* fsk, double* xsk, double* tsk, double* tstk,
                     int nthreads) {
  int next = 0;
  locked_args a = {stepv, workv, n, m, nbatch, zs, sizes, su, jplain, jfl_off, jfl, jlk_off, jlk, ne, ent, nl, lk,
                   nv, lv, hnom, x0, kmax, pb, bb, taub, wb, fsb, xsb, tsb, tstb, status, xend, vent, vabs, qmax, qmin, tmax,
                   keep, pk, bk, tauk, wk, fsk, xsk, tsk, tstk, &next};
  int T = nthreads < nbatch ? nthreads : nbatch, t;
  if (T > NMT_MAX_THREADS) T = NMT_MAX_THREADS;
  if (T < 2) { locked_range(&a); return 0; }
  /* each thread takes the next plan when it is done with one (a finite-difference batch's plans differ in how
     much of the base rollout they reshoot) */
  pthread_t th[NMT_MAX_THREADS];
  int started[NMT_MAX_THREADS];
  for (t = 1; t < T; ++t) started[t] = pthread_create(&th[t], NULL, locked_range, &a) == 0;
  locked_range(&a);  /* (where no thread started, this one shoots its share) */
  for (t = 1; t < T; ++t)
    if (started[t]) pthread_join(th[t], NULL);
  return 0;
}

/* The ramp stage's transfer (ocp.near_min_time.ramps): fixed steps of h (> 0 forward, < 0 backward in time) of the
   mixed step (parameters (tau, w, P)) from x0, every helper k (k != b) driven toward its speed vc[k] (mode[k] 0: a
   bang with the sign toward it, tested at every step; 1: mixed, partner part[k] at psign[k] times its bound) until a
   step crosses it (the crossing cut linearly: tsw[k], qsw[k]; the speed set to vc[k]), then locked, as b. *spent
   counts the steps; past budget (when budget >= 0) the status is 3. Status: 0 every helper done, 1 one not within
   tmax (s of |h| steps), 2 diverged (|x| >= 1e6 or not finite), 3 budget, 4 a step failed. */
int nmt_transfer(void* stepv, void* workv, int n, int b, const double* x0, double h, double tmax, const double* vc,
                 const int* mode, const int* part, const double* psign, const double* u, int budget, int* spent,
                 double* tsw, double* qsw) {
  step_fn step = (step_fn)stepv;
  step_work ws = work_new(workv);
  int nx = 2 * n, np_ = 3 * n + n * n, j, k, rc = 0, left = 0;
  double* x = (double*)malloc(nx * sizeof(double));
  double* xn = (double*)malloc(nx * sizeof(double));
  double* dx = (double*)malloc(nx * sizeof(double));
  double* tq = (double*)malloc(n * sizeof(double));
  double* p = (double*)malloc(np_ * sizeof(double));
  int* done = (int*)calloc(n, sizeof(int));
  double t = 0.0, ha = fabs(h);
  memcpy(x, x0, nx * sizeof(double));
  for (k = 0; k < n; ++k) { if (k == b) done[k] = 1; else ++left; }
  while (left > 0) {
    if (t > tmax) { rc = 1; break; }
    for (j = 0; j < np_; ++j) p[j] = 0.0;
    for (j = 0; j < n; ++j) p[n + j] = 1.0;
    for (k = 0; k < n; ++k) {
      if (done[k]) { p[n + k] = 0.0; continue; }
      if (mode[k] == 1) continue;
      int up = h > 0.0 ? (vc[k] > x[n + k]) : (x[n + k] > vc[k]);
      p[k] = up ? u[k] : -u[k];
    }
    for (k = 0; k < n; ++k)
      if (!done[k] && mode[k] == 1) { p[2 * n + k * n + part[k]] = 1.0; p[part[k]] = psign[k] * u[part[k]]; }
    ws.arg[0] = x; ws.arg[1] = &h; ws.arg[2] = p;
    ws.res[0] = xn; ws.res[1] = dx; ws.res[2] = tq;
    if (step(ws.arg, ws.res, ws.iw, ws.w, 0)) { rc = 4; break; }
    ++*spent;
    if (budget >= 0 && *spent > budget) { rc = 3; break; }
    for (k = 0; k < n; ++k) {
      if (done[k]) continue;
      double a = x[n + k] - vc[k], c = xn[n + k] - vc[k];
      if (a * c <= 0.0) {
        double fr = xn[n + k] != x[n + k] ? (vc[k] - x[n + k]) / (xn[n + k] - x[n + k]) : 0.0;
        tsw[k] = t + fr * ha;
        qsw[k] = x[k] + fr * (xn[k] - x[k]);
        done[k] = 1; --left;
        xn[n + k] = vc[k];
      }
    }
    for (j = 0; j < nx; ++j) if (!(fabs(xn[j]) < 1e6)) { rc = 2; break; }
    if (rc) break;
    memcpy(x, xn, nx * sizeof(double));
    t = t + ha;
  }
  work_free(&ws); free(x); free(xn); free(dx); free(tq); free(p); free(done);
  return rc;
}
"""

_CHAR = ctypes.c_char


def _addr(a: np.ndarray) -> int:
    """The address of ``a``'s first element, for the C driver (``a`` contiguous). By a ctypes view
    of its buffer: 0.6 µs against 1.9 µs for ``a.ctypes.data``, which builds an object each time
    (the plain batch passes 9 addresses per call, the locked batch 36); ``a.ctypes.data`` where
    the buffer is read-only or empty."""
    try:
        return ctypes.addressof(_CHAR.from_buffer(a))
    except (TypeError, ValueError):
        return a.ctypes.data


#: The driver's compiler flags (``-pthread``: :meth:`Shooter.locked_batch` splits its batches over threads).
_DRIVER_FLAGS = ("-O2", "-fPIC", "-shared", "-pthread")


@functools.lru_cache(maxsize=4)
def _threads_from_env(env: str) -> int:
    """``ZNW_PIN_THREADS`` as a thread count (at least 1; not an integer: 1, said once)."""
    try:
        return max(1, int(env))
    except ValueError:
        logger.warning("ZNW_PIN_THREADS=%r is not an integer; the planner's batches use 1 thread", env)
        return 1


def _default_threads() -> int:
    """Threads of :meth:`Shooter.locked_batch`: ``ZNW_PIN_THREADS`` when set (1: none); else 1 in a worker of a
    process pool (``multiprocessing``: the pool spreads the work over the CPUs already), and otherwise the CPUs
    this process may run on, at most 2."""
    env = os.environ.get("ZNW_PIN_THREADS")
    if env:
        return _threads_from_env(env)
    if multiprocessing.parent_process() is not None:
        return 1
    return max(1, min(2, _cpus()))


@functools.lru_cache(maxsize=1)
def _cpus() -> int:
    """The CPUs this process may run on (read once)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


#: Plans per thread below which :meth:`Shooter.locked_batch` stays in one thread (UR5-3, 9 plans: 0.36 ms in one
#: thread, 0.25 ms in two; Panda-7, 16 plans: 14 and 7 ms).
BATCH_PER_THREAD = 4

_LOCK = threading.Lock()
_DRIVER: ctypes.CDLL | None = None
_DRIVER_TRIED = False


def _driver() -> ctypes.CDLL | None:
    """The compiled phase driver (None without a C compiler)."""
    global _DRIVER, _DRIVER_TRIED
    with _LOCK:
        if _DRIVER_TRIED:
            return _DRIVER
        _DRIVER_TRIED = True
        if os.environ.get("ZNW_PIN_NO_COMPILE"):
            return None
        key = hashlib.sha256((DRIVER_SOURCE + " ".join(_DRIVER_FLAGS)).encode()).hexdigest()[:16]
        lib = cache_dir() / f"nmt_driver_{key}.so"
        if not lib.exists():
            cc = next((shutil.which(c) for c in (os.environ.get("CC"), "cc", "gcc", "clang") if c and shutil.which(c)), None)
            if cc is None:
                return None
            lib.parent.mkdir(parents=True, exist_ok=True)
            try:
                with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
                    src = os.path.join(tmp, "nmt.c")
                    out = os.path.join(tmp, "nmt.so")
                    with open(src, "w") as fh:
                        fh.write(DRIVER_SOURCE)
                    subprocess.run([cc, *_DRIVER_FLAGS, src, "-o", out, "-lm"], check=True, capture_output=True,
                                   timeout=120)
                    os.replace(out, lib)
            except (OSError, subprocess.SubprocessError) as exc:
                logger.warning("near-min-time driver: C compilation failed (%s); using Python", exc)
                return None
        cdll = ctypes.CDLL(str(lib))
        vp = ctypes.c_void_p
        fp = cdll.nmt_rollout_p
        fp.argtypes = [vp, vp, ctypes.c_int, ctypes.c_int, ctypes.c_int, vp, vp, vp, vp, vp, vp, vp]
        fp.restype = ctypes.c_int
        fb = cdll.nmt_plain_batch
        fb.argtypes = [vp, vp, ctypes.c_int, ctypes.c_int, ctypes.c_int, vp, vp, vp, ctypes.c_double, vp, vp, vp,
                       vp, vp, vp]
        fb.restype = ctypes.c_int
        fl = cdll.nmt_locked_batch
        ci, cd = ctypes.c_int, ctypes.c_double
        fl.argtypes = [vp, vp, ci, ci, ci, vp, vp, vp, vp, vp, vp, vp, vp, ci, vp, ci, vp, ci, vp, cd, vp, ci, ci, vp, vp,
                       vp, vp, vp, vp, vp, vp, vp, vp, vp, vp, vp, vp, ci, vp, vp, vp, vp, vp, vp, vp, vp, ci]
        fl.restype = ctypes.c_int
        ft = cdll.nmt_transfer
        ft.argtypes = [vp, vp, ci, ci, vp, cd, cd, vp, vp, vp, vp, vp, ci, vp, vp, vp]
        ft.restype = ctypes.c_int
        _DRIVER = cdll
        return cdll


@dataclass
class PhaseRollout:
    """A shot bang-bang motion.

    Attributes:
        bounds: Phase boundaries, s, shape (P+1,).
        tau: Torque per phase, shape (P, n) (the bang-bang value; see ``w``).
        t: Step instants, s, shape (K+1,).
        x: States at the step instants, shape (K+1, 2n).
        ok: False when a step failed (non-finite state).
        w: Drive mask per phase, shape (P, n): 0 where the joint is locked (cruise arc).
        tau_steps: Torque applied at the step instants ``t[1:]``, shape (K, n) (for a locked joint
            the torque that keeps q̈_i = 0, from the engine's RNEA).
        first_step: Index into ``t``/``x`` of every phase boundary, shape (P+1,).
        tau_start: Torque applied at every phase's first state under that phase's control, shape (P, n)
            (where a locked joint's torque jumps, when another joint switches).
    """

    bounds: np.ndarray
    tau: np.ndarray
    t_given: np.ndarray | None
    x: np.ndarray
    ok: bool
    w: np.ndarray | None = None
    tau_steps: np.ndarray | None = None
    first_step: np.ndarray | None = None
    tau_start: np.ndarray | None = None

    @functools.cached_property
    def t(self) -> np.ndarray:
        """Step instants, s, shape (K+1,) (computed on first use)."""
        if self.t_given is not None:
            return self.t_given
        dur = np.diff(self.bounds)
        nst = np.diff(self.first_step)
        pidx = np.repeat(np.arange(len(dur)), nst)
        local = np.arange(1, int(nst.sum()) + 1) - self.first_step[pidx]
        hstep = np.where(nst > 0, dur / np.maximum(nst, 1), 0.0)
        return np.concatenate([[self.bounds[0]], self.bounds[pidx] + local * hstep[pidx]])

    def step_at(self, t: float) -> int:
        """Index into ``t``/``x`` of the phase boundary nearest to ``t`` (s)."""
        return int(self.first_step[int(np.argmin(np.abs(self.bounds - t)))])

    def arc_steps(self, a: float, b: float) -> tuple[int, int, int, int]:
        """``(j0, j1, k0, k1)`` of the interval ``[a, b]`` (s): the phase boundaries nearest to its ends
        and their indices into ``t``/``x``, so that ``tau_steps[k0:k1]`` and ``tau_start[j0:j1]`` are the
        torques applied over it (a locked arc's: :meth:`StructureProblem.cruise_torque`)."""
        j0, j1 = int(np.argmin(np.abs(self.bounds - a))), int(np.argmin(np.abs(self.bounds - b)))
        return j0, j1, int(self.first_step[j0]), int(self.first_step[j1])

    @property
    def end_state(self) -> np.ndarray:
        """(q, v) at t_f."""
        return self.x[-1]


@dataclass(frozen=True)
class LockedLayout:
    """The index bookkeeping of a structure with locked arcs, for :meth:`Shooter.locked_batch` (int32
    arrays; instants indexed within each joint's sorted instants, -1 standing for t_f).

    Attributes:
        plain: Per joint 1 when it has plain switches only (its torque flips at every instant).
        flip_offsets: Per joint the start of its flip indices in ``flips`` (n + 1).
        flips: The instants where each joint's torque sign flips.
        lock_offsets: Per joint the start of its locks in ``joint_locks`` (n + 1, in pairs).
        joint_locks: ``(start, end)`` index pairs of each joint's locked arcs (end -1: to the end).
        entries: ``(joint, index)`` pairs of the cruise entries (velocity equations).
        locks: ``(joint, start, end)`` triples of the locked arcs whose torque is bounded.
        levels: ``(joint, start, level instant, end)`` quadruples of the level arcs.
    """

    plain: np.ndarray
    flip_offsets: np.ndarray
    flips: np.ndarray
    lock_offsets: np.ndarray
    joint_locks: np.ndarray
    entries: np.ndarray
    locks: np.ndarray
    levels: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))


class Shooter:
    """Rollouts of constant-torque phases on the compiled ZNW step (see module docstring).

    Args:
        model: Pinocchio model of the arm.
        step_size: Nominal fixed step, s (each phase gets ``ceil(d/step_size)`` equal steps).
    """

    def __init__(self, eng: CompiledDynamics, step_size: float, model: pin.Model | None = None):
        self.eng = eng
        self.n = eng.n
        self.h = float(step_size)
        self.model = model  # for the mixed step (plans with mixed arcs), built on first use
        #: Threads of :meth:`locked_batch` (None: :func:`_default_threads` at every call; the answers do not
        #: depend on it).
        self.threads: int | None = None
        self._mixed: MixedStep | None = None
        self._c = None
        self._step_addr: int | None = None
        self._work_addr: int | None = None
        self._plain_c = None
        self._locked_c = None
        self._transfer_c = None
        if eng.backend == "c" and eng.library is not None:
            drv = _driver()
            if drv is not None:
                lib = ctypes.CDLL(eng.library)
                self._lib = lib  # keep the library loaded
                self._step_addr = ctypes.cast(lib.znw_step, ctypes.c_void_p).value
                self._work_addr = ctypes.cast(lib.znw_step_work, ctypes.c_void_p).value
                self._c = drv.nmt_rollout_p
                self._plain_c = drv.nmt_plain_batch
                self._locked_c = drv.nmt_locked_batch
                self._transfer_c = drv.nmt_transfer
        self.backend = "c" if self._c is not None else "python"

    @classmethod
    def for_model(cls, model, step_size: float) -> Shooter:
        """A shooter on the (cached) compiled engine of ``model``."""
        return cls(compiled_dynamics(model), step_size, model)

    def with_step(self, step_size: float) -> Shooter:
        """A shooter on the same engine (and arm) with another nominal step, s."""
        out = Shooter(self.eng, step_size, self.model)
        out._mixed = self._mixed
        out.threads = self.threads
        return out

    @property
    def mixed(self) -> MixedStep:
        """The arm's mixed step (:func:`~ocp.near_min_time.mixed_step.mixed_step`; needs ``model``)."""
        if self._mixed is None:
            if self.model is None:
                raise ValueError("a plan with mixed arcs needs the shooter's model (Shooter.for_model)")
            self._mixed = mixed_step(self.eng, self.model)
        return self._mixed

    def shoot_mixed(self, x0: np.ndarray, dur: np.ndarray, tau: np.ndarray, w: np.ndarray, mix: np.ndarray,
                    nst: np.ndarray, acc: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """:meth:`shoot` with mixed arcs: ``mix`` (P, n), per phase the partner map (``b + 1`` or 0, see
        :meth:`~ocp.near_min_time.plan.BangBangPlan.phases_mixed`), on the mixed step; ``acc`` (P, n): the
        locked joints' prescribed accelerations (:meth:`~ocp.near_min_time.plan.BangBangPlan.phase_accelerations`;
        None: zero)."""
        ms = self.mixed
        return self._shoot_par(ms.step, ms.step_address, ms.work_address, x0, dur, ms.parameters(tau, w, mix, acc),
                               nst)

    @property
    def has_transfer(self) -> bool:
        """True when :meth:`transfer` is available (the compiled driver and a compiled mixed step)."""
        return self._transfer_c is not None and self.mixed.step_address is not None

    def transfer(self, x0: np.ndarray, h: float, t_max: float, b: int, vc: np.ndarray, mixed: np.ndarray,
                 partner: np.ndarray, partner_sign: np.ndarray, u_max: np.ndarray, budget: int,
                 spent: int) -> tuple[int, np.ndarray, np.ndarray, int]:
        """The ramp stage's transfer simulation in one call into C (``nmt_transfer`` of :data:`DRIVER_SOURCE`;
        only with :attr:`has_transfer`; the loop of :func:`ocp.near_min_time.ramps._transfer`, its values to
        the bit): fixed steps of ``h`` (s; negative: backward in time) of the mixed step from ``x0``, every
        joint but ``b`` driven toward its speed ``vc`` (a bang toward it, or where ``mixed`` is 1 a mixed arc
        with ``partner`` at ``partner_sign`` times its bound) until a step crosses it, then locked.

        Returns:
            ``(status, crossing times (s from the start), crossing positions, steps counted)``: status 0
            done, 1 a joint not at its speed within ``t_max``, 2 diverged, 3 past ``budget`` steps counted
            from ``spent`` (``budget < 0``: none), 4 a step failed.
        """
        n = self.n
        ms = self.mixed
        x0 = np.ascontiguousarray(x0, dtype=float)
        vc = np.ascontiguousarray(vc, dtype=float)
        mode = np.ascontiguousarray(mixed, dtype=np.int32)
        part = np.ascontiguousarray(partner, dtype=np.int32)
        psg = np.ascontiguousarray(partner_sign, dtype=float)
        u = np.ascontiguousarray(u_max, dtype=float)
        cnt = np.array([spent], dtype=np.int32)
        tsw, qsw = np.full(n, np.nan), np.full(n, np.nan)
        rc = self._transfer_c(ms.step_address, ms.work_address, n, int(b), _addr(x0), float(h), float(t_max),
                              _addr(vc), _addr(mode), _addr(part), _addr(psg), _addr(u), int(budget), _addr(cnt),
                              _addr(tsw), _addr(qsw))
        return int(rc), tsw, qsw, int(cnt[0])

    def _shoot_par(self, step, step_address: int | None, work_address: int | None, x0: np.ndarray, dur: np.ndarray,
                   par: np.ndarray, nst: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """The phases with step parameters ``par`` (P, npar) on ``step``: in C (``nmt_rollout_p``) where the
        driver and the step's addresses are there, else in Python (:func:`_shoot_python`)."""
        n = self.n
        K = int(nst.sum())
        xs = np.zeros((K + 1, 2 * n))
        taus = np.zeros((max(K, 1), n))
        tstart = np.zeros((max(len(dur), 1), n))
        if self._c is not None and step_address is not None:
            rc = self._c(step_address, work_address, n, par.shape[1], len(dur), _addr(dur), _addr(par), _addr(nst),
                         _addr(x0), _addr(xs), _addr(taus), _addr(tstart))
            return xs, taus, tstart, rc == 0
        _shoot_python(step, x0, dur, par, nst, xs, taus, tstart)
        return xs, taus, tstart, True

    def steps(self, durations: np.ndarray) -> np.ndarray:
        """Fixed steps per phase: ``ceil(d / h)`` (0 for an empty phase)."""
        d = np.maximum(np.asarray(durations, float), 0.0)
        return np.where(d > 0, np.maximum(1, np.ceil(d / self.h - 1e-9)), 0).astype(np.int32)

    def shoot(self, x0: np.ndarray, dur: np.ndarray, tau: np.ndarray, w: np.ndarray,
              nst: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """The bare integration behind :meth:`rollout` (no checks, no :class:`PhaseRollout`).

        Args:
            x0: Start state (q, v), contiguous float, shape (2n,).
            dur: Phase durations, s, contiguous float, shape (P,).
            tau: Torques per phase, contiguous float, shape (P, n).
            w: Drive mask per phase, contiguous float, shape (P, n).
            nst: Steps per phase (:meth:`steps`), contiguous int32, shape (P,).

        Returns:
            ``(xs, taus, tstart, ok)``: the states at the K+1 step instants (K = ``nst.sum()``), the
            torque at every step's new state (shape (max(K, 1), n)), the torque at every phase start
            (shape (max(P, 1), n)), and False when a step failed (the end state is not checked here).
        """
        par = np.ascontiguousarray(np.concatenate([tau, w], axis=1))
        return self._shoot_par(self.eng.step, self._step_addr, self._work_addr, x0, dur, par, nst)

    @property
    def has_plain_batch(self) -> bool:
        """True when :meth:`plain_batch` is available (the compiled driver)."""
        return self._plain_c is not None

    def plain_batch(self, zs: np.ndarray, sizes: np.ndarray, signed_u: np.ndarray,
                    x0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Shoot a batch of plans with plain switches in one call into C (``nmt_plain_batch`` of
        :data:`DRIVER_SOURCE`; only with :attr:`has_plain_batch`).

        The phases are built in C with the arithmetic of :meth:`BangBangPlan.with_vector`,
        :meth:`BangBangPlan.phases_masked` and :meth:`steps`, and integrated like :meth:`rollout`,
        so the end states and extrema are those of ``rollout`` on the same plan.

        Args:
            zs: Unknowns of the plans (:meth:`BangBangPlan.to_vector`), s, shape (B, m), finite.
            sizes: Instants per joint, int, shape (n,) (``sum + 1 == m``).
            signed_u: First sign times torque bound per joint, N·m or N, shape (n,).
            x0: Start state (q, v), shape (2n,).

        Returns:
            ``(status, x_end, max|v|, max q, min q)``: per plan 0 when shot, 1 when a step failed or
            the iterate ran away (the test of :meth:`rollout`), 2 when that test is too close to
            call in C (shoot it with :meth:`rollout`); the end state (B, 2n); the extrema over the
            step states (B, n) each.
        """
        n = self.n
        zs = np.ascontiguousarray(zs, dtype=float)
        B, m = zs.shape
        sizes = np.ascontiguousarray(sizes, dtype=np.int32)
        su = np.ascontiguousarray(signed_u, dtype=float)
        x0 = np.ascontiguousarray(x0, dtype=float)
        xend = np.empty((B, 2 * n))
        vabs, qmax, qmin = np.empty((B, n)), np.empty((B, n)), np.empty((B, n))
        status = np.empty(B, dtype=np.int32)
        self._plain_c(self._step_addr, self._work_addr, n, m, B, _addr(zs), _addr(sizes), _addr(su),
                      self.h, _addr(x0), _addr(xend), _addr(vabs), _addr(qmax), _addr(qmin),
                      _addr(status))
        return status, xend, vabs, qmax, qmin

    @property
    def has_locked_batch(self) -> bool:
        """True when :meth:`locked_batch` is available (the compiled driver)."""
        return self._locked_c is not None

    def locked_batch(self, zs: np.ndarray, sizes: np.ndarray, signed_u: np.ndarray, layout: LockedLayout,
                     x0: np.ndarray, base: PhaseRollout | None = None,
                     keep: bool = False) -> tuple[np.ndarray, ...]:
        """Shoot a batch of plans with locked arcs in one call into C (``nmt_locked_batch`` of
        :data:`DRIVER_SOURCE`; only with :attr:`has_locked_batch`): the phases built from the unknowns
        with the arithmetic of the planner's locked evaluator, integrated like :meth:`rollout` (the
        leading phases of ``base`` that are the same reused), and only what the NLP needs returned.

        Args:
            zs: Unknowns of the plans, s, shape (B, m), finite.
            sizes: Instants per joint, int, shape (n,).
            signed_u: First sign times torque bound per joint, N·m or N, shape (n,).
            layout: The structure's index bookkeeping (:class:`LockedLayout`).
            x0: Start state (q, v), shape (2n,).
            base: A successful rollout of the same structure from ``x0`` (None: none).
            keep: Also return the whole rollout of ``zs[0]`` (a :class:`PhaseRollout`, for a later ``base``).

        Returns:
            ``(status, x_end, v_entry, max|v|, max q, min q, max|τ| per lock, kept)``: per plan 0 when
            shot, 1 when a step failed, the iterate ran away or the end state is not finite, 2 when
            the plan is not decidable in C (shoot it with :meth:`rollout`); the end state (B, 2n);
            the velocity at each cruise entry (B, len(layout.entries)); the extrema over the step
            states (B, n) each; per lock the largest |τ| of its joint over its steps and phase starts
            (B, len(layout.locks)); the rollout of ``zs[0]`` when ``keep`` and it was shot, else None.
        """
        n = self.n
        zs = np.ascontiguousarray(zs, dtype=float)
        B, m = zs.shape
        ne, nl = len(layout.entries) // 2, len(layout.locks) // 3
        nv = len(layout.levels) // 4
        levels = np.ascontiguousarray(layout.levels if nv else np.zeros(4), dtype=np.int32)  # (a valid pointer)
        xend = np.empty((B, 2 * n))
        vent, tmax = np.empty((B, ne)), np.empty((B, nl))
        vabs, qmax, qmin = np.empty((B, n)), np.empty((B, n)), np.empty((B, n))
        status = np.empty(B, dtype=np.int32)
        # steps of point 0 (the kept one): at most t_f/h + its phases (<= m + 1); the runaway test bounds t_f/h by 1e4
        kmax = int(min(max(float(zs[0, -1]), 0.0) / self.h, 1e4)) + m + 4
        if keep:
            pk = np.zeros(2, dtype=np.int32)
            kb, kf = np.empty(m + 2), np.empty(m + 2, dtype=np.int32)
            ktau, kw, ktst = np.empty((m + 2, n)), np.empty((m + 2, n)), np.empty((m + 2, n))
            kxs, kts = np.empty((kmax + 1, 2 * n)), np.empty((kmax + 1, n))
        else:
            pk = kb = kf = ktau = kw = ktst = kxs = kts = np.empty(1)
        if base is not None:
            pb = len(base.bounds) - 1
            b_arrays = [np.ascontiguousarray(base.bounds, dtype=float), np.ascontiguousarray(base.tau, dtype=float),
                        np.ascontiguousarray(base.w, dtype=float), np.ascontiguousarray(base.first_step, dtype=np.int32),
                        np.ascontiguousarray(base.x, dtype=float), np.ascontiguousarray(base.tau_steps, dtype=float),
                        np.ascontiguousarray(base.tau_start, dtype=float)]
        else:
            pb = -1
            b_arrays = [np.empty(1)] * 7
        ptr = [_addr(a) for a in (zs, sizes, signed_u, layout.plain, layout.flip_offsets, layout.flips,
                                       layout.lock_offsets, layout.joint_locks, layout.entries, layout.locks, x0)]
        self._locked_c(self._step_addr, self._work_addr, n, m, B, ptr[0], ptr[1], ptr[2], ptr[3], ptr[4], ptr[5],
                       ptr[6], ptr[7], ne, ptr[8], nl, ptr[9], nv, _addr(levels), self.h, ptr[10], kmax, pb,
                       *[_addr(a) for a in b_arrays], _addr(status), _addr(xend), _addr(vent),
                       _addr(vabs), _addr(qmax), _addr(qmin), _addr(tmax), int(keep),
                       _addr(pk), _addr(kb), _addr(ktau), _addr(kw), _addr(kf),
                       _addr(kxs), _addr(kts), _addr(ktst),
                       (self.threads or _default_threads()) if B >= 2 * BATCH_PER_THREAD else 1)
        kept = None
        if keep and status[0] == 0:
            P, K = int(pk[0]), int(pk[1])
            # views of this call's own buffers; first_step stays int32, as a later base passes it back
            kept = PhaseRollout(kb[:P + 1], ktau[:P], None, kxs[:K + 1], True, kw[:P], kts[:K], kf[:P + 1], ktst[:P])
        return status, xend, vent, vabs, qmax, qmin, tmax, kept

    def rollout(self, x0: np.ndarray, bounds: np.ndarray, tau: np.ndarray, w: np.ndarray | None = None,
                base: PhaseRollout | None = None, mix: np.ndarray | None = None,
                acc: np.ndarray | None = None) -> PhaseRollout:
        """Integrate from ``x0`` through the phases ``[bounds[p], bounds[p+1]]`` with torques ``tau[p]``
        (joints with ``w[p, i] = 0`` locked: q̈_i = 0).

        ``base``: an earlier rollout from the same ``x0`` (e.g. the point of a finite-difference
        Jacobian); its leading phases that are the same here (boundaries, torques and masks) are
        not integrated again: the integration restarts from its state at the first boundary that
        differs. The steps of those phases are the same, so the result is the same to the bit.

        ``mix``: per phase the partner map of the mixed arcs (:meth:`shoot_mixed`; ``base`` is then not used);
        ``acc``: per phase the locked joints' prescribed accelerations (the same)."""
        n = self.n
        bounds = np.asarray(bounds, float)
        dur = np.ascontiguousarray(np.maximum(np.diff(bounds), 0.0))
        if not (np.all(np.isfinite(dur)) and dur.sum() <= 1e4 * self.h):  # a runaway iterate: no rollout
            P = len(dur)
            return PhaseRollout(bounds, np.zeros((P, n)), bounds[:1], np.full((1, 2 * n), np.nan), False,
                                np.ones((P, n)), np.zeros((0, n)), np.zeros(P + 1, int), np.zeros((P, n)))
        nst = np.ascontiguousarray(self.steps(dur))
        tau = np.ascontiguousarray(np.asarray(tau, float).reshape(len(dur), n))
        w = np.ones_like(tau) if w is None else np.ascontiguousarray(np.asarray(w, float).reshape(len(dur), n))
        K = int(nst.sum())
        mixed = (mix is not None and bool(np.any(mix))) or (acc is not None and bool(np.any(acc)))
        s = 0 if base is None or mixed else _common_phases(base, bounds, tau, w)
        if mixed:
            xs, taus, tstart, ok = self.shoot_mixed(np.ascontiguousarray(np.asarray(x0, float)), dur, tau, w,
                                                    np.zeros_like(tau) if mix is None else np.asarray(mix, float), nst,
                                                    None if acc is None else np.asarray(acc, float).reshape(len(dur), n))
        elif s > 0:
            # phases 0..s-1 as in base: restart from its state at boundary s
            k0 = int(base.first_step[s])
            xs1, taus1, tstart1, ok = self.shoot(np.ascontiguousarray(base.x[k0]), dur[s:], tau[s:], w[s:], nst[s:])
            xs = np.concatenate([base.x[:k0], xs1])
            taus = np.concatenate([base.tau_steps[:k0], taus1[:K - k0]])
            tstart = np.concatenate([base.tau_start[:s], tstart1[:len(dur) - s]])
        else:
            xs, taus, tstart, ok = self.shoot(np.ascontiguousarray(np.asarray(x0, float)), dur, tau, w, nst)
        start = np.zeros(len(dur) + 1, int)
        np.cumsum(nst, out=start[1:])
        ok = ok and bool(np.isfinite(xs[-1]).all())
        return PhaseRollout(bounds, tau, None, xs, ok, w, taus[:K], start, tstart[:len(dur)])


def _shoot_python(step, x0: np.ndarray, dur: np.ndarray, par: np.ndarray, nst: np.ndarray, xs: np.ndarray,
                  taus: np.ndarray, tstart: np.ndarray) -> None:
    """The phase loop of the C driver in Python: ``step(x, h, p)`` with ``par[p]`` on ``nst[p]`` equal steps
    of every phase, states into ``xs``, step torques into ``taus``, phase-start torques into ``tstart``."""
    xs[0] = x0
    k = 0
    for p in range(len(dur)):
        if nst[p] == 0:
            continue
        h = dur[p] / nst[p]
        tstart[p] = np.asarray(step(xs[k], 0.0, par[p])[2]).reshape(-1)
        for _ in range(nst[p]):
            res = step(xs[k], h, par[p])
            xs[k + 1] = np.asarray(res[0]).reshape(-1)
            taus[k] = np.asarray(res[2]).reshape(-1)
            k += 1


def _common_phases(base: PhaseRollout, bounds: np.ndarray, tau: np.ndarray, w: np.ndarray) -> int:
    """The number of leading phases of ``(bounds, tau, w)`` that are those of the rollout ``base``
    (same boundaries, torques and masks; 0 when base failed), at most all but the last."""
    if not base.ok or base.w is None or base.first_step is None:
        return 0
    P = min(len(bounds), len(base.bounds)) - 1
    if P <= 1:
        return 0
    eq = bounds[:P + 1] == base.bounds[:P + 1]
    s = int(np.argmin(eq)) if not eq.all() else P + 1  # boundaries 0..s-1 equal
    s = min(s - 1, P - 1)  # phases 0..s-1 have both ends equal
    if s <= 0:
        return 0
    same = np.all(tau[:s] == base.tau[:s], axis=1) & np.all(w[:s] == base.w[:s], axis=1)
    if not same.all():
        s = int(np.argmin(same))
    return max(s, 0)
