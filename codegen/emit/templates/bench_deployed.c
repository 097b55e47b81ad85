{% macro start() %}
  {{ P }}_default_params(&p); {{ P }}_plant_default_params(&pp);
  {{ P }}_init(&p, &s, 1e-3, 0.0, q, qd);
{% if exact %}
  {{ P }}_plant_sense(&pp, &p, &s, 0.3, q, qd, qdd_l, q3_l);
{% endif %}
{% endmacro %}
/* Timing driver of make bench for an exported controller {{ P }} (compiled with its folder). */
#include <time.h>
#include "controller.c"      /* its static packing helpers, to time the law at the same inputs */
#include "plant.h"

static double now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec * 1e9 + t.tv_nsec;
}

/* ns per {{ P }}_step from a state reached after a short closed-loop start (measurements held) */
double bench_step(long long reps) {
  {{ P }}_params p; {{ P }}_plant_params pp; {{ P }}_state s, s0;
  double q[{{ M }}_NQ] = {0}, qd[{{ M }}_NQ] = {0}, u[{{ M }}_NU]{% if exact %}, qdd_l[16] = {0}, q3_l[16] = {0}{% endif %}, t0;
  long long r;
{{ start() }}  s0 = s;
  t0 = now();
  for (r = 0; r < reps; ++r) {
    s = s0;
    {{ P }}_step(&p, &s, 0.3, q, qd{{ ", qdd_l, q3_l" if exact else "" }}, u);
    q[0] += 1e-15 * u[0];
  }
  return (now() - t0) / reps;
}

/* ns per call of the generated law {{ P }}_dctrl alone (what step wraps), at the same inputs */
double bench_law(long long reps) {
  const casadi_real* arg[{{ sz_arg }}]; casadi_real* res[{{ sz_res }}];
  casadi_int iw[{{ sz_iw }}]; casadi_real w[{{ sz_w }}];
  {{ P }}_params p; {{ P }}_plant_params pp; {{ P }}_state s;
  double t = 0.3, h = 1e-3, x[{{ nx }}], z[{{ nz1 }}] = {0}, meas[{{ nmeas1 }}] = {0}, th[{{ nth }}],
         q[{{ M }}_NQ] = {0}, qd[{{ M }}_NQ] = {0}, u[{{ M }}_NU], y[{{ ny1 }}], zn[{{ nz1 }}], xc[{{ nxc1 }}], t0{% if exact %}, qdd_l[16] = {0}, q3_l[16] = {0}{% endif %};
  long long r;
{{ start() }}{% if exact %}
  { int i; for (i = 0; i < {{ nl }}; ++i) { meas[i] = qdd_l[i]; meas[{{ nl }} + i] = q3_l[i]; } }
{% else %}

{% endif %}
  theta_of(&p, th);
  x_of(&s, q, qd, x);
  arg[0] = &t; arg[1] = x; arg[2] = z; arg[3] = meas; arg[4] = th; arg[5] = &h;
  res[0] = u; res[1] = y; res[2] = zn; res[3] = xc;
  t0 = now();
  for (r = 0; r < reps; ++r) { {{ P }}_dctrl(arg, res, iw, w, 0); x[0] += 1e-15 * u[0]; }
  return (now() - t0) / reps;
}

/* ns of the example's closed loop over N steps of h (ideal sensor, step, plant RK4), no output */
double bench_closed_loop(long long N, double h, double* last_q) {
  {{ P }}_params p; {{ P }}_plant_params pp; {{ P }}_state s;
  double q[{{ M }}_NQ] = {0}, qd[{{ M }}_NQ] = {0}, u[{{ M }}_NU]{% if exact %}, qdd_l[16] = {0}, q3_l[16] = {0}{% endif %}, t0;
  long long n;
  int i;
  {{ P }}_default_params(&p); {{ P }}_plant_default_params(&pp);
  t0 = now();
  {{ P }}_init(&p, &s, h, 0.0, q, qd);
  for (n = 0; n <= N; ++n) {
    double t = (double)n * h;
{% if exact %}
    {{ P }}_plant_sense(&pp, &p, &s, t, q, qd, qdd_l, q3_l);
{% else %}

{% endif %}
    {{ P }}_step(&p, &s, t, q, qd{{ ", qdd_l, q3_l" if exact else "" }}, u);
    if (n == N) break;
    {{ P }}_plant_rk4(&pp, t, h, q, qd, u);
  }
  t0 = now() - t0;
  for (i = 0; i < {{ M }}_NQ; ++i) last_q[i] = q[i];
  return t0;
}
