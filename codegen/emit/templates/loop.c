/* Fixed-step loop over the generated step function {{ step }}. Rows of X, U, Y are
   time samples t_n = n h, n = 0..N; U[n], Y[n] are the controller output held
   over [t_n, t_n+1). X holds N + 1 rows of {{ nx }}, U of {{ nu }}, Y of {{ ny }} doubles;
   the loop writes no further. Stops at the first non-finite or out-of-bound
   value: info = [valid rows, status (enum {{ plant }}_status), signal index].
   opt[0] = m > 1: m RK4 substeps of h / m per sample (runtime.simulation.substeps){{ ":" }}
{% if continuous %}
   the step itself m times, the controller in every stage, the first one's u, y recorded. */
{% else %}
   the controller {{ ctrl }} once at t_n, its input clipped and held, then m RK4 steps of
   {{ dyn }}{{ " (each projected by " ~ proj ~ ")" if proj else "" }}. m <= 1: the step {{ step }}. */
{% endif %}
{% if not continuous %}
static int sub_{{ step }}(double t, double h, long long m, const double* x, const double* z,
                          const double* theta, double* xn, double* u, double* y, double* zn,
                          const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w) {
  double k[4][{{ nx }}], xs[{{ nx }}], hs = h / (double)m, ts;
  const double c[4] = {0.0, 0.5, 0.5, 1.0};
  const double* umax = theta + {{ nth - nu }};
  long long j;
  int s, i;
  arg[0] = &t; arg[1] = x; arg[2] = z; arg[3] = theta; arg[4] = &h;
  res[0] = u; res[1] = y; res[2] = zn;
  if ({{ ctrl }}(arg, res, iw, w, 0)) return 1;
  for (i = 0; i < {{ nu }}; ++i) u[i] = fmin(fmax(u[i], -umax[i]), umax[i]);
  for (i = 0; i < {{ nx }}; ++i) xn[i] = x[i];
  for (j = 0; j < m; ++j) {
    for (s = 0; s < 4; ++s) {
      for (i = 0; i < {{ nx }}; ++i) xs[i] = s ? xn[i] + c[s] * hs * k[s - 1][i] : xn[i];
      ts = t + (double)j * hs + c[s] * hs;
      arg[0] = &ts; arg[1] = xs; arg[2] = u; arg[3] = theta;
      res[0] = k[s];
      if ({{ dyn }}(arg, res, iw, w, 0)) return 1;
    }
    for (i = 0; i < {{ nx }}; ++i) xn[i] += hs / 6 * (k[0][i] + 2 * k[1][i] + 2 * k[2][i] + k[3][i]);
{% if proj %}
    for (i = 0; i < {{ nx }}; ++i) xs[i] = xn[i];
    arg[0] = xs; arg[1] = theta; res[0] = xn;
    if ({{ proj }}(arg, res, iw, w, 0)) return 1;
{% endif %}
  }
{% if rows %}
  /* the states whose rate is the controller's (held over the sample: an Euler step) */
  for (i = 0; i < {{ rows[2] }}; ++i) xn[{{ rows[0] }} + i] = x[{{ rows[0] }} + i] + h * y[{{ rows[1] }} + i];
{% endif %}
  return 0;
}
{% else %}
static int sub_{{ step }}(double t, double h, long long m, const double* x, const double* z,
                          const double* theta, double* xn, double* u, double* y, double* zn,
                          const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w) {
  double xs[{{ nx }}], us[{{ nu1 }}], ys[{{ ny1 }}], zs[{{ nz1 }}], hs = h / (double)m, ts;
  long long j;
  int i;
  for (i = 0; i < {{ nx }}; ++i) xs[i] = x[i];
  for (j = 0; j < m; ++j) {
    ts = t + (double)j * hs;
    arg[0] = &ts; arg[1] = xs; arg[2] = z; arg[3] = theta; arg[4] = &hs;
    res[0] = xn; res[1] = j ? us : u; res[2] = j ? ys : y; res[3] = j ? zs : zn;
    if ({{ step }}(arg, res, iw, w, 0)) return 1;
    for (i = 0; i < {{ nx }}; ++i) xs[i] = xn[i];
  }
  return 0;
}
{% endif %}

long long run_{{ step }}({{ args }}) {
  const casadi_real* arg[{{ sz_arg }}];
  casadi_real* res[{{ sz_res }}];
  casadi_int iw[{{ sz_iw }}];
  casadi_real w[{{ sz_w }}];
  double z[{{ nz1 }}], zn[{{ nz1 }}], xs[{{ nx }}], ys[{{ ny1 }}], t;
  long long n, m = (opt && opt[0] > 1.0) ? (long long)opt[0] : 1;   /* (opt NULL: one) */
  int i, rc;
  (void)out; (void)nout;
  for (i = 0; i < {{ nx }}; ++i) X[i] = x0[i];
  for (i = 0; i < {{ nz }}; ++i) z[i] = z0[i];
  for (n = 0; n <= N; ++n) {
    t = (double)n * h;
    arg[0] = &t; arg[1] = X + n * {{ nx }}; arg[2] = z; arg[3] = theta; arg[4] = &h;
    res[0] = (n < N) ? X + (n + 1) * {{ nx }} : xs;
    res[1] = U + n * {{ nu }}; res[2] = {{ ny }} ? Y + n * {{ ny }} : ys; res[3] = zn;
    rc = m > 1 ? sub_{{ step }}(t, h, m, X + n * {{ nx }}, z, theta, res[0], res[1], res[2], zn, arg, res, iw, w)
               : {{ step }}(arg, res, iw, w, 0);
    if (rc) {
      info[0] = n; info[1] = {{ PREFIX }}_EVAL_ERROR; info[2] = -1; return n;
    }
    for (i = 0; i < {{ nz }}; ++i) z[i] = zn[i];
    for (i = 0; i < {{ nu }}; ++i) {
      double v = U[n * {{ nu }} + i];
      if (!isfinite(v)) { info[0] = n; info[1] = {{ PREFIX }}_NON_FINITE; info[2] = {{ nx }} + i; return n; }
      if (fabs(v) > bound_u) { info[0] = n; info[1] = {{ PREFIX }}_BOUND; info[2] = {{ nx }} + i; return n; }
    }
    if (n == N) break;
    for (i = 0; i < {{ nx }}; ++i) {
      double v = X[(n + 1) * {{ nx }} + i];
      if (!isfinite(v)) { info[0] = n + 1; info[1] = {{ PREFIX }}_NON_FINITE; info[2] = i; return n + 1; }
      if (fabs(v) > bound_x) { info[0] = n + 1; info[1] = {{ PREFIX }}_BOUND; info[2] = i; return n + 1; }
    }
  }
  info[0] = N + 1; info[1] = {{ PREFIX }}_OK; info[2] = -1;
  return N + 1;
}
