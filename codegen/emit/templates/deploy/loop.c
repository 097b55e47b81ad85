/* The deployed loop of {{ P }} (runtime mode "deployed"): the exported controller's init and
   step against the plant (RK4, input held), measurements from the plant at t_n.
   Same signature and status codes as the other whole-run loops (../../loop.c).
   Sensors: opt = [on, seed, delay k, sigma[{{ nm }}], quantum[{{ nm }}]] over the measured signals
   m = [q, qd{{ ", qdd_l, q3_l" if exact else "" }}]: each is rounded to its quantum (if > 0), gets Gaussian noise of
   its sigma (if > 0; counter seed, n {{ nm }} + j) and reaches the controller k samples late
   (the first reading before that). out: the delay line, (k + 1) {{ nm }} doubles. With on = 0
   the controller reads the plant's values themselves. opt[3 + 2 NM]: the params' update
   (0: the own states by Euler, 1: by Adams-Bashforth 2); opt[4 + 2 NM] = m: the model plant's
   RK4 in m substeps of h / m (runtime.simulation.substeps; an engine takes its own). */
#include <math.h>
#include "controller.h"
#include "plant.h"
{% if observer %}
#include "observer.h"
#include "sensors.h"
{% endif %}
#include "../../{{ plant }}_loops.h"

#define NM {{ nm }}

/* The plant step of an engine instead of the model's RK4 (runtime.engine): set by
   set_engine_deployed_{{ variant }} before a run, cleared after it. One run at a time. */
typedef int (*actcrc_engine_fn)(void* ctx, double t, double h, double* q, double* qd, const double* u);
static actcrc_engine_fn engine_fn = 0;
static void* engine_ctx = 0;

void set_engine_deployed_{{ variant }}(actcrc_engine_fn fn, void* ctx) {
  engine_fn = fn;
  engine_ctx = ctx;
}

/* The sensors' degradation of the nm values m at sample n: quantum, noise (counter seed,
   n nm + j), and k samples of delay through the ring. */
static void sensed_{{ variant }}(const double* sigma, const double* quantum, unsigned long long seed,
                                 long long k, double* ring, long long n, double* m, int nm) {
  double* slot = ring + (n % (k + 1)) * nm;
  int j;
  for (j = 0; j < nm; ++j) {
    double v = m[j];
    if (quantum[j] > 0.0) v = quantum[j] * floor(v / quantum[j] + 0.5);
    if (sigma[j] > 0.0) v += sigma[j] * actcrc_normal(seed, (unsigned long long)n * nm + (unsigned long long)j);
    slot[j] = v;
  }
  slot = ring + (n >= k ? ((n - k) % (k + 1)) * nm : 0);
  for (j = 0; j < nm; ++j) m[j] = slot[j];
}

long long run_deployed_{{ variant }}({{ args }}) {
  {{ P }}_params p;
  {{ P }}_plant_params pp;
  {{ P }}_state s;
  double q[{{ M }}_NQ], qd[{{ M }}_NQ], ys[{{ M }}_NY + 1]{% if exact %}, qdd_l[{{ nl }}], q3_l[{{ nl }}]{% endif %};
  double m[NM], *qm = m, *qdm = m + {{ M }}_NQ;
  long long n;
  int i, rc, on = opt[0] != 0.0;
  unsigned long long seed = (unsigned long long)opt[1];
  long long k = (long long)opt[2], sub = opt[4 + 2 * NM] > 1.0 ? (long long)opt[4 + 2 * NM] : 1, j;
{% if observer %}
  /* the observer (opt past the update): [on, algebraic, mask, sigma, quantum, R (NYS each),
     Q, x0, P0 (NO each), the nominal plant parameters ({{ npp }}), feed (0: the controller reads
     the plant's state, the observer runs beside it, open loop), Tomei's gains L1, L2]; out past the ring: its
     estimate, then its covariance's diagonal, (N + 1) NO each */
  const double* ob = opt + 5 + 2 * NM;
  int obs = ob[0] != 0.0, feed = ob[2 + 4 * {{ PREFIX }}_OBS_NYS + 3 * {{ PREFIX }}_OBS_NO + {{ npp }}] != 0.0;
  double yo[{{ PREFIX }}_OBS_NYS], qo[{{ M }}_NQ], qdo[{{ M }}_NQ];
  const double *qin, *qdin;
  long long ring = (k + 1) * (NM > {{ PREFIX }}_OBS_NYS ? NM : {{ PREFIX }}_OBS_NYS);
  {{ plant }}_obs_params op;
  {{ plant }}_observer o;
  double ppv[{{ npp }} + 1];      /* the true plant's parameters, for its sensors */
{% endif %}
{% if table %}
  double ref[{{ M }}_NREF];
  const double* table = theta + {{ table_at }};     /* the reference table block of theta */
  if ({{ P }}_reference_check(table)) { info[0] = 0; info[1] = {{ PREFIX }}_EVAL_ERROR; info[2] = -1; return 0; }
{% endif %}
  (void)z0; (void)nout;
{% for target, f, i in from_theta %}
  {{ target }}.{{ f }} = theta[{{ i }}];
{% endfor %}
{% for e in p_hat0 %}
  p.p_hat0_{{ e }} = 0.0;   /* unused: the state starts from x0 */
{% endfor %}
  p.update = opt[3 + 2 * NM];
{% for n, off in own %}
  s.{{ n }} = x0[{{ off }}];
{% endfor %}
{% for n in memory %}
  s.{{ n }} = 0.0;
{% endfor %}
{% for n, off in own %}
  s.{{ n }}_rate = 0.0;
{% endfor %}
  s.rates = 0.0;
  s.h = h;
{% if observer %}
  if (obs) {
    if (nout < ring + 2 * (N + 1) * {{ PREFIX }}_OBS_NO) { info[0] = 0; info[1] = {{ PREFIX }}_EVAL_ERROR; info[2] = -2; return 0; }
    for (i = 0; i < {{ PREFIX }}_OBS_NYS; ++i) { op.mask[i] = ob[2 + i]; op.R[i] = ob[2 + 3 * {{ PREFIX }}_OBS_NYS + i]; }
    for (i = 0; i < {{ PREFIX }}_OBS_NO; ++i) op.Q[i] = ob[2 + 4 * {{ PREFIX }}_OBS_NYS + i];
    op.algebraic = ob[1];
    op.substeps = (double)sub;           /* the observer's model stepped as the model plant is */
    op.gain[0] = ob[3 + 4 * {{ PREFIX }}_OBS_NYS + 3 * {{ PREFIX }}_OBS_NO + {{ npp }}];
    op.gain[1] = ob[4 + 4 * {{ PREFIX }}_OBS_NYS + 3 * {{ PREFIX }}_OBS_NO + {{ npp }}];
    for (i = 0; i < {{ npp }}; ++i) op.pp[i] = ob[2 + 4 * {{ PREFIX }}_OBS_NYS + 3 * {{ PREFIX }}_OBS_NO + i];
{% for i in pp_theta %}
    ppv[{{ loop.index0 }}] = theta[{{ i }}];
{% endfor %}
    if ({{ plant }}_observer_init(&op, &o, ob + 2 + 4 * {{ PREFIX }}_OBS_NYS + {{ PREFIX }}_OBS_NO, ob + 2 + 4 * {{ PREFIX }}_OBS_NYS + 2 * {{ PREFIX }}_OBS_NO)) {
      info[0] = 0; info[1] = {{ PREFIX }}_EVAL_ERROR; info[2] = -3; return 0;
    }
  }
{% endif %}
  for (i = 0; i < {{ nx }}; ++i) X[i] = x0[i];
  for (i = 0; i < {{ M }}_NQ; ++i) { q[i] = x0[i]; qd[i] = x0[{{ M }}_NQ + i]; }
  for (n = 0; n <= N; ++n) {
    double t = (double)n * h;
{% if table %}
    if ({{ P }}_reference(table, t, ref)) { info[0] = n; info[1] = {{ PREFIX }}_EVAL_ERROR; info[2] = -1; return n; }
{% endif %}
{% if exact %}
    if ({{ P }}_plant_sense(&pp, &p, &s, t, q, qd{{ ", ref" if table }}, qdd_l, q3_l)) {
      info[0] = n; info[1] = {{ PREFIX }}_EVAL_ERROR; info[2] = -1; return n;
    }
{% else %}

{% endif %}
    for (i = 0; i < {{ M }}_NQ; ++i) { m[i] = q[i]; m[{{ M }}_NQ + i] = qd[i]; }
{% if exact %}
    for (i = 0; i < {{ nl }}; ++i) { m[{{ 2 * nq }} + i] = qdd_l[i]; m[{{ 2 * nq + nl }} + i] = q3_l[i]; }
{% else %}

{% endif %}
{% if observer %}
    qin = on ? qm : q;
    qdin = on ? qdm : qd;
    if (on && !obs) sensed_{{ variant }}(opt + 3, opt + 3 + NM, seed, k, out, n, m, NM);
    if (obs) {       /* what the robot measures, degraded, and the observer's state from it */
      if ({{ plant }}_sensors_read(ppv, q, qd, yo)) { info[0] = n; info[1] = {{ PREFIX }}_EVAL_ERROR; info[2] = -1; return n; }
      sensed_{{ variant }}(ob + 2 + {{ PREFIX }}_OBS_NYS, ob + 2 + 2 * {{ PREFIX }}_OBS_NYS, seed, k, out, n, yo, {{ PREFIX }}_OBS_NYS);
      rc = {{ plant }}_observe(&op, &o, t, h, yo, qo, qdo);
      if (rc) { info[0] = n; info[1] = {{ PREFIX }}_EVAL_ERROR; info[2] = -4; return n; }
      for (i = 0; i < {{ PREFIX }}_OBS_NO; ++i) {
        out[ring + n * {{ PREFIX }}_OBS_NO + i] = o.x[i];
        out[ring + (N + 1 + n) * {{ PREFIX }}_OBS_NO + i] = o.P[i * {{ PREFIX }}_OBS_NO + i];
      }
      if (feed) {
        qin = qo;
        qdin = qdo;
      }
{% if exact %}
      /* the exact algorithm's link accelerations and jerks: the model's at the observed state */
      if (feed && {{ P }}_observed_measurements(op.pp, &p, &s, t, qo, qdo{{ ", ref" if table }}, qdd_l, q3_l)) {
        info[0] = n; info[1] = {{ PREFIX }}_EVAL_ERROR; info[2] = -1; return n;
      }
{% endif %}
    }
{% else %}
    if (on) sensed_{{ variant }}(opt + 3, opt + 3 + NM, seed, k, out, n, m, NM);
{% endif %}
    rc = {{ P }}_step_y(&p, &s, t, {{ "qin" if observer else "on ? qm : q" }}, {{ "qdin" if observer else "on ? qdm : qd" }}{{ ", ref" if table }}{% if exact %}, {{ "on && !obs" if observer else "on" }} ? m + {{ 2 * nq }} : qdd_l, {{ "on && !obs" if observer else "on" }} ? m + {{ 2 * nq + nl }} : q3_l{% endif %}, U + n * {{ M }}_NU, {{ ny }} ? Y + n * {{ ny }} : ys);
    if (rc == {{ M }}_NON_FINITE_INPUT) { info[0] = n; info[1] = {{ PREFIX }}_NON_FINITE; info[2] = -1; return n; }
    if (rc) { info[0] = n; info[1] = {{ PREFIX }}_EVAL_ERROR; info[2] = -1; return n; }
    for (i = 0; i < {{ M }}_NU; ++i) {
      double v = U[n * {{ M }}_NU + i];
      if (!isfinite(v)) { info[0] = n; info[1] = {{ PREFIX }}_NON_FINITE; info[2] = {{ nx }} + i; return n; }
      if (fabs(v) > bound_u) { info[0] = n; info[1] = {{ PREFIX }}_BOUND; info[2] = {{ nx }} + i; return n; }
    }
{% if observer %}
    if (obs) {{ plant }}_observer_input(&o, U + n * {{ M }}_NU);
{% endif %}
    if (n == N) break;
    rc = engine_fn ? engine_fn(engine_ctx, t, h, q, qd, U + n * {{ M }}_NU) : 0;
    for (j = 0; !engine_fn && !rc && j < sub; ++j)
      rc = {{ P }}_plant_rk4(&pp, sub > 1 ? t + (double)j * (h / (double)sub) : t, sub > 1 ? h / (double)sub : h,
                           q, qd, U + n * {{ M }}_NU);
    if (rc) {
      info[0] = n; info[1] = {{ PREFIX }}_EVAL_ERROR; info[2] = -1; return n;
    }
    {
      double* x = X + (n + 1) * {{ nx }};
      for (i = 0; i < {{ M }}_NQ; ++i) { x[i] = q[i]; x[{{ M }}_NQ + i] = qd[i]; }
{% for n, off in own %}
      x[{{ off }}] = s.{{ n }};
{% endfor %}
      for (i = 0; i < {{ nx }}; ++i) {
        if (!isfinite(x[i])) { info[0] = n + 1; info[1] = {{ PREFIX }}_NON_FINITE; info[2] = i; return n + 1; }
        if (fabs(x[i]) > bound_x) { info[0] = n + 1; info[1] = {{ PREFIX }}_BOUND; info[2] = i; return n + 1; }
      }
    }
  }
  info[0] = N + 1; info[1] = {{ PREFIX }}_OK; info[2] = -1;
  return N + 1;
}
