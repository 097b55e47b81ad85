/* Variable-step loop of {{ variant }} (mode "variable"): Dormand-Prince 5(4) with step-size
   control and dense output on the grid t_g = g h, g = 0..N (X, U, Y as in the fixed-step
   loops). The controller is evaluated in every stage (x', the clipped u, y, z_next).
   Its memory z (the approximated algorithm's) changes only at accepted steps: at an accepted
   point t_n the law is evaluated with the memory of t_n-1 and the divisor t_n - t_n-1 (the
   major output, {{ rhs }}, whose z_next becomes the memory). In the stages of the step from t_n
   the differences are, by opt[5]:
     held (opt[5] = 0, default): those of the major output at t_n, held through the step
       ({{ rhsh }}; a sampled memory block: the right-hand side is smooth inside a step);
     per stage (opt[5] = 1): formed anew in every stage, dividing by its time since t_n
       ({{ rhs }}; first same as last: the step's last stage is the next major output).
   A rejected step changes nothing.
   opt = [rtol, atol, max step, first step, max steps, per-stage]; out[0..4] = accepted steps,
   rejected steps, right-hand-side evaluations, smallest and largest accepted step;
   out[5..nout-1]: the accepted step sizes, as many as fit. info as in the other loops. */
static int stage_{{ variant }}(int held, double t, const double* x, const double* z, const double* theta,
                          double hdiv, double* xdot, double* u, double* y, double* zn) {
  const casadi_real* arg[{{ sz_arg }}];
  casadi_real* res[{{ sz_res }}];
  casadi_int iw[{{ sz_iw }}];
  casadi_real w[{{ sz_w }}];
  arg[0] = &t; arg[1] = x; arg[2] = z; arg[3] = theta; arg[4] = &hdiv;
  res[0] = xdot; res[1] = u; res[2] = y; res[3] = zn;
  return held ? {{ rhsh }}(arg, res, iw, w, 0) : {{ rhs }}(arg, res, iw, w, 0);
}

static int clip_{{ variant }}(double* x, const double* theta) {
  const casadi_real* arg[{{ p_sz_arg }}];
  casadi_real* res[{{ p_sz_res }}];
  casadi_int iw[{{ p_sz_iw }}];
  casadi_real w[{{ p_sz_w }}];
  double xi[{{ nx }}];
  int i;
  for (i = 0; i < {{ nx }}; ++i) xi[i] = x[i];
  arg[0] = xi; arg[1] = theta; res[0] = x;
  return {{ project }}(arg, res, iw, w, 0);
}

static int bad_{{ variant }}(const double* v, int n, double bound, int first, long long row,
                          int status_bound, long long* info) {
  int i;
  for (i = 0; i < n; ++i) {
    if (!isfinite(v[i])) { info[0] = row; info[1] = {{ PREFIX }}_NON_FINITE; info[2] = first + i; return 1; }
    if (fabs(v[i]) > bound) { info[0] = row; info[1] = status_bound; info[2] = first + i; return 1; }
  }
  return 0;
}

long long run_{{ step }}({{ args }}) {
  double K[7][{{ nx }}], Kn[{{ nx }}], x[{{ nx }}], xs[{{ nx }}], xn[{{ nx }}], z[{{ nz1 }}], zm[{{ nz1 }}], zs[{{ nz1 }}];
  double us[{{ nu }}], ys[{{ ny1 }}], tn = 0.0, dt, T = (double)N * h;
  double rtol = opt[0], atol = opt[1], hmax = opt[2], maxsteps = opt[4];
  long long g = 0, acc = 0, rej = 0, evals = 0;
  int i, j, s, rejected = 0, held = {{ nz }} > 0 && opt[5] == 0.0;
  for (i = 0; i < 5; ++i) out[i] = 0.0;
  out[3] = HUGE_VAL;
  for (i = 0; i < {{ nx }}; ++i) x[i] = x0[i];
  for (i = 0; i < {{ nz }}; ++i) z[i] = z0[i];
  /* the major output at t = 0: a memory that has not started, so any divisor */
  if (clip_{{ variant }}(x, theta) || stage_{{ variant }}(0, 0.0, x, z, theta, h, K[0], U, {{ ny }} ? Y : ys, zm)) {
    info[0] = 0; info[1] = {{ PREFIX }}_EVAL_ERROR; info[2] = -1; return 0;
  }
  evals = 1;
  for (i = 0; i < {{ nx }}; ++i) X[i] = x[i];
  if (bad_{{ variant }}(U, {{ nu }}, bound_u, {{ nx }}, 0, {{ PREFIX }}_BOUND, info)) return 0;
  for (i = 0; i < {{ nz }}; ++i) z[i] = zm[i];
  g = 1;
  dt = opt[3] < hmax ? opt[3] : hmax;
  while (g <= N) {
    double err = 0.0, fac;
    out[0] = (double)acc; out[1] = (double)rej; out[2] = (double)evals;
    if (acc + rej >= maxsteps) { info[0] = g; info[1] = {{ PREFIX }}_MAX_STEPS; info[2] = -1; return g; }
    if (tn + dt >= T || T - (tn + dt) < 1e-12 * dt) dt = T - tn;
    if (!(dt > 16.0 * DBL_EPSILON * (tn > 1.0 ? tn : 1.0))) {
      info[0] = g; info[1] = {{ PREFIX }}_STEP_SIZE; info[2] = -1; return g;
    }
    for (s = 1; s < 7; ++s) {
      for (i = 0; i < {{ nx }}; ++i) {
        double a = 0.0;
        for (j = 0; j < s; ++j) a += DP_A[s][j] * K[j][i];
        xs[i] = x[i] + dt * a;
      }
      if (stage_{{ variant }}(held, tn + DP_C[s] * dt, xs, z, theta, DP_C[s] * dt, K[s], us, ys, zs)) {
        info[0] = g; info[1] = {{ PREFIX }}_EVAL_ERROR; info[2] = -1; return g;
      }
    }
    evals += 6;
    for (i = 0; i < {{ nx }}; ++i) {         /* x_n+1 is the last stage's point (A[6] = B) */
      double e = 0.0, sc;
      xn[i] = xs[i];
      for (j = 0; j < 7; ++j) e += DP_E[j] * K[j][i];
      sc = atol + rtol * (fabs(x[i]) > fabs(xn[i]) ? fabs(x[i]) : fabs(xn[i]));
      e *= dt / sc;
      err += e * e;
    }
    err = sqrt(err / {{ nx }});
    if (!(err <= 1.0)) {                   /* rejected (or not finite): a smaller step */
      fac = isfinite(err) ? 0.9 * pow(err, -0.2) : 0.2;
      dt *= fac > 0.2 ? fac : 0.2;
      rejected = 1;
      ++rej;
      continue;
    }
    /* accepted: per stage, the last stage is the major output at t_n+1 (first same as last),
       unless the projection moves the estimates; held, the major output is evaluated (its
       slope is the held right-hand side at t_n+1 with the new memory). The dense output
       keeps the stages' K[6] */
    {
      double tnew = (dt == T - tn) ? T : tn + dt;
      int moved = 0;
      for (i = 0; i < {{ nx }}; ++i) { xs[i] = xn[i]; Kn[i] = K[6][i]; }
      if (clip_{{ variant }}(xn, theta)) { info[0] = g; info[1] = {{ PREFIX }}_EVAL_ERROR; info[2] = -1; return g; }
      for (i = 0; i < {{ nx }}; ++i) moved |= (xs[i] != xn[i]);
      if (moved || held) {
        if (stage_{{ variant }}(0, tnew, xn, z, theta, dt, Kn, us, ys, zs)) {
          info[0] = g; info[1] = {{ PREFIX }}_EVAL_ERROR; info[2] = -1; return g;
        }
        ++evals;
      }
      /* the grid points in (t_n, t_n+1]: dense output, the law evaluated there as in a stage */
      while (g <= N && (double)g * h <= tnew) {
        double tg = (double)g * h, th = (tg - tn) / dt, *xg = X + g * {{ nx }};
        if (tg == tnew) {
          for (i = 0; i < {{ nx }}; ++i) xg[i] = xn[i];
          for (i = 0; i < {{ nu }}; ++i) U[g * {{ nu }} + i] = us[i];
          for (i = 0; i < {{ ny }}; ++i) Y[g * {{ ny }} + i] = ys[i];
        } else {
          double b[7];
          for (j = 0; j < 7; ++j)
            b[j] = th * (DP_P[j][0] + th * (DP_P[j][1] + th * (DP_P[j][2] + th * DP_P[j][3])));
          for (i = 0; i < {{ nx }}; ++i) {
            double a = 0.0;
            for (j = 0; j < 7; ++j) a += b[j] * K[j][i];
            xg[i] = x[i] + dt * a;
          }
          if (clip_{{ variant }}(xg, theta) ||
              stage_{{ variant }}(held, tg, xg, z, theta, tg - tn, xs, U + g * {{ nu }}, {{ ny }} ? Y + g * {{ ny }} : ys, zm)) {
            info[0] = g; info[1] = {{ PREFIX }}_EVAL_ERROR; info[2] = -1; return g;
          }
          ++evals;
        }
        if (bad_{{ variant }}(xg, {{ nx }}, bound_x, 0, g, {{ PREFIX }}_BOUND, info)) return g;
        if (bad_{{ variant }}(U + g * {{ nu }}, {{ nu }}, bound_u, {{ nx }}, g, {{ PREFIX }}_BOUND, info)) return g;
        ++g;
      }
      if (acc + 5 < nout) out[5 + acc] = dt;
      ++acc;
      if (dt < out[3]) out[3] = dt;
      if (dt > out[4]) out[4] = dt;
      for (i = 0; i < {{ nx }}; ++i) { x[i] = xn[i]; K[0][i] = Kn[i]; }
      for (i = 0; i < {{ nz }}; ++i) z[i] = zs[i];
      tn = tnew;
      fac = err == 0.0 ? 10.0 : 0.9 * pow(err, -0.2);
      if (fac > 10.0) fac = 10.0;
      if (rejected && fac > 1.0) fac = 1.0;
      rejected = 0;
      dt *= fac;
      if (dt > hmax) dt = hmax;
    }
  }
  out[0] = (double)acc; out[1] = (double)rej; out[2] = (double)evals;
  info[0] = N + 1; info[1] = {{ PREFIX }}_OK; info[2] = -1;
  return N + 1;
}
