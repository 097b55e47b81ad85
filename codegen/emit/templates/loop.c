/* Fixed-step loop over the generated step function {{ step }}. Rows of X, U, Y are
   time samples t_n = n h, n = 0..N; U[n], Y[n] are the controller output held
   over [t_n, t_n+1). X holds N + 1 rows of {{ nx }}, U of {{ nu }}, Y of {{ ny }} doubles;
   the loop writes no further. Stops at the first non-finite or out-of-bound
   value: info = [valid rows, status (enum {{ plant }}_status), signal index]. */
long long run_{{ step }}({{ args }}) {
  const casadi_real* arg[{{ sz_arg }}];
  casadi_real* res[{{ sz_res }}];
  casadi_int iw[{{ sz_iw }}];
  casadi_real w[{{ sz_w }}];
  double z[{{ nz1 }}], zn[{{ nz1 }}], xs[{{ nx }}], ys[{{ ny1 }}], t;
  long long n;
  int i;
  (void)opt; (void)out; (void)nout;
  for (i = 0; i < {{ nx }}; ++i) X[i] = x0[i];
  for (i = 0; i < {{ nz }}; ++i) z[i] = z0[i];
  for (n = 0; n <= N; ++n) {
    t = (double)n * h;
    arg[0] = &t; arg[1] = X + n * {{ nx }}; arg[2] = z; arg[3] = theta; arg[4] = &h;
    res[0] = (n < N) ? X + (n + 1) * {{ nx }} : xs;
    res[1] = U + n * {{ nu }}; res[2] = {{ ny }} ? Y + n * {{ ny }} : ys; res[3] = zn;
    if ({{ step }}(arg, res, iw, w, 0)) {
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
