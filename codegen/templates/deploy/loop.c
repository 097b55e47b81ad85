/* The deployed loop of ${P} (runtime mode "deployed"): the exported controller's init and
   step against the plant (RK4, input held), ideal measurements from the plant at t_n.
   Same signature and status codes as the other whole-run loops (../../loop.c). */
#include <math.h>
#include "controller.h"
#include "plant.h"
#include "../../${plant}_loops.h"

long long run_deployed_${variant}(long long N, double h, const double* x0, const double* z0,
                     const double* theta, double bound_x, double bound_u,
                     double* X, double* U, double* Y, long long* info) {
  ${P}_params p;
  ${P}_plant_params pp;
  ${P}_state s;
  double q[${M}_NQ], qd[${M}_NQ], ys[${M}_NY + 1]${meas_decl};
  long long n;
  int i, rc;
  (void)z0;
${from_theta}
${state_from_x0}
  s.h = h;
  for (i = 0; i < ${nx}; ++i) X[i] = x0[i];
  for (i = 0; i < ${M}_NQ; ++i) { q[i] = x0[i]; qd[i] = x0[${M}_NQ + i]; }
  for (n = 0; n <= N; ++n) {
    double t = (double)n * h;
${sense_call}
    rc = ${P}_step_y(&p, &s, t, q, qd${meas_call}, U + n * ${M}_NU, ${ny} ? Y + n * ${ny} : ys);
    if (rc == ${M}_NON_FINITE_INPUT) { info[0] = n; info[1] = ${PREFIX}_NON_FINITE; info[2] = -1; return n; }
    if (rc) { info[0] = n; info[1] = ${PREFIX}_EVAL_ERROR; info[2] = -1; return n; }
    for (i = 0; i < ${M}_NU; ++i) {
      double v = U[n * ${M}_NU + i];
      if (!isfinite(v)) { info[0] = n; info[1] = ${PREFIX}_NON_FINITE; info[2] = ${nx} + i; return n; }
      if (fabs(v) > bound_u) { info[0] = n; info[1] = ${PREFIX}_BOUND; info[2] = ${nx} + i; return n; }
    }
    if (n == N) break;
    if (${P}_plant_rk4(&pp, t, h, q, qd, U + n * ${M}_NU)) {
      info[0] = n; info[1] = ${PREFIX}_EVAL_ERROR; info[2] = -1; return n;
    }
    {
      double* x = X + (n + 1) * ${nx};
      for (i = 0; i < ${M}_NQ; ++i) { x[i] = q[i]; x[${M}_NQ + i] = qd[i]; }
${x_from_state}
      for (i = 0; i < ${nx}; ++i) {
        if (!isfinite(x[i])) { info[0] = n + 1; info[1] = ${PREFIX}_NON_FINITE; info[2] = i; return n + 1; }
        if (fabs(x[i]) > bound_x) { info[0] = n + 1; info[1] = ${PREFIX}_BOUND; info[2] = i; return n + 1; }
      }
    }
  }
  info[0] = N + 1; info[1] = ${PREFIX}_OK; info[2] = -1;
  return N + 1;
}
