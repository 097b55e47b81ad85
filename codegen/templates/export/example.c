/* ./example T h: the closed loop of the exported controller {{ P }} against the exported plant,
   from rest at q = 0, for T seconds with sample period h; CSV on stdout: a header, then one
   row per sample t_n = n h, n = 0..N: t, the state in the runtime's layout, the input u. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include "controller.h"
#include "plant.h"

static int number(const char* s, double* v) {
  char* end;
  *v = strtod(s, &end);
  return end != s && *end == '\0' && isfinite(*v) && *v > 0.0;
}

int main(int argc, char** argv) {
  {{ P }}_params p;
  {{ P }}_plant_params pp;
  {{ P }}_state s;
  double T, h, t, q[{{ M }}_NQ] = {0}, qd[{{ M }}_NQ] = {0}, u[{{ M }}_NU]{% if exact %}, qdd_l[{{ nl }}], q3_l[{{ nl }}]{% endif %};
  long long n, N;
  int i, rc;
  if (argc != 3 || !number(argv[1], &T) || !number(argv[2], &h)) {
    fprintf(stderr, "usage: %s T h   (run length and sample period [s], positive numbers)\n", argv[0]);
    return 2;
  }
  N = llround(T / h);
  if (N < 1 || fabs((double)N * h - T) > 1e-9 * fmax(T, 1.0) || N > 1000000000LL) {
    fprintf(stderr, "error: T = %g s is not a whole number (1 to 1e9) of steps h = %g s\n", T, h);
    return 2;
  }
  {{ P }}_default_params(&p);
  {{ P }}_plant_default_params(&pp);
  rc = {{ P }}_init(&p, &s, h, 0.0, q, qd);
  if (rc) {
    fprintf(stderr, "error: init: %s\n", {{ P }}_status_message(rc));
    return 1;
  }
  printf("{{ header | join(",") }}\n");
  for (n = 0; n <= N; ++n) {
    t = (double)n * h;
    double row[{{ nx }}];
    for (i = 0; i < {{ nq }}; ++i) { row[i] = q[i]; row[{{ nq }} + i] = qd[i]; }
{% for n, off in own %}
    row[{{ off }}] = s.{{ n }};
{% endfor %}
{% if exact %}
    rc = {{ P }}_plant_sense(&pp, &p, &s, t, q, qd, qdd_l, q3_l);
    if (rc) {
      fprintf(stderr, "error: sensor at t = %.17g s: %s\n", t, {{ P }}_status_message(rc));
      return 1;
    }
{% else %}

{% endif %}
    rc = {{ P }}_step(&p, &s, t, q, qd{{ ", qdd_l, q3_l" if exact else "" }}, u);
    if (rc) {
      fprintf(stderr, "error: step at t = %.17g s: %s\n", t, {{ P }}_status_message(rc));
      return 1;
    }
    printf("%.17g", t);
    for (i = 0; i < {{ nx }}; ++i) printf(",%.17g", row[i]);
    for (i = 0; i < {{ M }}_NU; ++i) printf(",%.17g", u[i]);
    printf("\n");
    if (n == N) break;
    rc = {{ P }}_plant_rk4(&pp, t, h, q, qd, u);
    if (rc) {
      fprintf(stderr, "error: plant step at t = %.17g s: %s\n", t, {{ P }}_status_message(rc));
      return 1;
    }
  }
  return 0;
}
