/* ./example T h{% if table %} [TABLE]{% endif %}: the closed loop of the exported controller {{ P }} against the exported plant,
   from rest at {% if table %}the path's first pose{% else %}q = 0{% endif %}, for T seconds with sample period h; CSV on stdout: a header, then one
   row per sample t_n = n h, n = 0..N: t, the state in the runtime's layout, the input u.{% if table %}
   The desired path is read from TABLE (default reference.txt: the {{ M }}_TABLE_SIZE numbers of
   the reference table, one per line, as actcrc export writes them) into static storage.{% endif %}
   ./example --bench [N]: the same loop, N samples (default 100000, at most 1000000) at h = 1 ms,
   timing each call of step{% if obs %} with the observer's (and the model's measurements) before it{% endif %}; prints the median and the maximum per step [ns] instead of the CSV.{% if real == "float" %}
   The controller computes in float, the plant in double: the example converts at the interface.{% endif %}
   The plant advances each sample in PLANT_SUBSTEPS RK4 substeps of h / PLANT_SUBSTEPS (actcrc's rule
   at the plant file's step: its fastest linearized mode resolved, h_sub |lambda| <= 0.2). */
#define PLANT_SUBSTEPS {{ substeps }}
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "controller.h"
#include "plant.h"
{% if obs %}
#include "observer.h"
#include "sensors.h"

/* defaults.c: the observer's defaults, the true plant as a vector */
void {{ P }}_default_obs_params({{ obs.plant }}_obs_params* op, {{ real }} x0[], {{ real }} P0[]);
void {{ P }}_plant_vector(double pp[]);
{% endif %}

static int number(const char* s, double* v) {
  char* end;
  *v = strtod(s, &end);
  return end != s && *end == '\0' && isfinite(*v) && *v > 0.0;
}

{% if table %}
static {{ real }} table[{{ M }}_TABLE_SIZE];      /* the reference table, static: no heap */

/* Read the table from ``path``; 0, or 1 after a message. */
static int read_table(const char* path) {
  FILE* f = fopen(path, "r");
  int i, rc;
  if (!f) {
    fprintf(stderr, "error: cannot open the reference table %s\n", path);
    return 1;
  }
  for (i = 0; i < {{ M }}_TABLE_SIZE; ++i) {
    double v;
    if (fscanf(f, "%lf", &v) != 1) {
      fprintf(stderr, "error: %s: %d numbers, a reference table has {{ tsize }}\n", path, i);
      fclose(f);
      return 1;
    }
    table[i] = ({{ real }})v;
  }
  fclose(f);
  rc = {{ P }}_reference_check(table);
  if (rc) fprintf(stderr, "error: %s is not a reference table: %s\n", path, {{ P }}_status_message(rc));
  return rc != 0;
}

{% endif %}
static double now_ns(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static int by_value(const void* a, const void* b) {
  double x = *(const double*)a, y = *(const double*)b;
  return (x > y) - (x < y);
}

/* The closed loop over N + 1 samples; prints the CSV unless ``times`` is given, where it
   stores the duration of each step [ns] instead. Returns 0, or 1 after a message. */
static int closed_loop(double h, long long N, double* times) {
  {{ P }}_params p;
  {{ P }}_plant_params pp;
  {{ P }}_state s;
  double q[{{ M }}_NQ] = {{ "{" }}{{ q0 | join(", ") }}{{ "}" }}, qd[{{ M }}_NQ] = {0}, u[{{ M }}_NU]{% if exact and not (obs and real == "float") %}, qdd_l[{{ nl }}], q3_l[{{ nl }}]{% endif %};
{% set refd = table and real == "float" and exact and not obs %}{# the double copy the plant's sensor reads #}
{% if table %}
  {{ real }} ref[{{ M }}_NREF];
{% endif %}
{% if refd %}
  double refd[{{ M }}_NREF];
{% endif %}
{% if real == "float" %}
  float qc[{{ M }}_NQ], qdc[{{ M }}_NQ], uc[{{ M }}_NU]{% if exact %}, qdd_lc[{{ nl }}], q3_lc[{{ nl }}]{% endif %};
{% endif %}
{% if obs %}
  /* the observer: the controller reads its estimate of what the sensors ({{ obs.measured | join(", ") }}) see */
  {{ obs.plant }}_obs_params op;
  {{ obs.plant }}_observer o;
  {{ real }} x0[{{ 2 * nq }}], P0[{{ 2 * nq }}], qo[{{ M }}_NQ], qdo[{{ M }}_NQ], yo[{{ obs.mask | length }}];
  double ppv[{{ npp }}], ys[{{ obs.mask | length }}];
{% endif %}
  long long n;
  int i, j, rc;
  {{ P }}_default_params(&p);
  {{ P }}_plant_default_params(&pp);
{% if obs %}
  {{ P }}_default_obs_params(&op, x0, P0);
  for (i = 0; i < {{ M }}_NQ; ++i) { x0[i] = ({{ real }})q[i]; x0[{{ M }}_NQ + i] = ({{ real }})qd[i]; }   /* its start */
  {{ P }}_plant_vector(ppv);
  rc = {{ obs.plant }}_observer_init(&op, &o, x0, P0);
  if (rc) {
    fprintf(stderr, "error: observer init: status %d\n", rc);
    return 1;
  }
{% endif %}
{% if real == "float" %}
  for (i = 0; i < {{ M }}_NQ; ++i) { qc[i] = (float)q[i]; qdc[i] = (float)qd[i]; }
{% if table %}
  rc = {{ P }}_reference(table, 0.0f, ref);
  if (!rc)
{% endif %}
  rc = {{ P }}_init(&p, &s, (float)h, 0.0f, qc, qdc{{ ", ref" if table }});
{% else %}
{% if table %}
  rc = {{ P }}_reference(table, 0.0, ref);
  if (!rc)
{% endif %}
  rc = {{ P }}_init(&p, &s, h, 0.0, q, qd{{ ", ref" if table }});
{% endif %}
  if (rc) {
    fprintf(stderr, "error: init: %s\n", {{ P }}_status_message(rc));
    return 1;
  }
  if (!times) printf("{{ header | join(",") }}\n");
  for (n = 0; n <= N; ++n) {
    double row[{{ nx }}], t0, t = (double)n * h;
    for (i = 0; i < {{ nq }}; ++i) { row[i] = q[i]; row[{{ nq }} + i] = qd[i]; }
{% for n, off in own %}
    row[{{ off }}] = s.{{ n }};
{% endfor %}
{% if table %}
    rc = {{ P }}_reference(table, {{ "(float)" if real == "float" }}t, ref);
    if (rc) {
      fprintf(stderr, "error: reference at t = %.17g s: %s\n", t, {{ P }}_status_message(rc));
      return 1;
    }
{% if refd %}
    for (i = 0; i < {{ M }}_NREF; ++i) refd[i] = (double)ref[i];
{% endif %}
{% endif %}
{% if obs %}
    /* the sensors, then the observer's estimate in place of the state */
    rc = {{ obs.plant }}_sensors_read(ppv, q, qd, ys);
    for (i = 0; i < {{ obs.mask | length }}; ++i) yo[i] = ({{ real }})ys[i];
    t0 = times ? now_ns() : 0.0;       /* --bench: the observer's and the step's time together */
    if (!rc) rc = {{ obs.plant }}_observe(&op, &o, ({{ real }})t, ({{ real }})h, yo, qo, qdo);
    if (rc) {
      fprintf(stderr, "error: observer at t = %.17g s: status %d\n", t, rc);
      return 1;
    }
{% if exact %}
    rc = {{ P }}_observed_measurements(op.pp, &p, &s, ({{ real }})t, qo, qdo{{ ", ref" if table }}, {{ "qdd_lc, q3_lc" if real == "float" else "qdd_l, q3_l" }});
    if (rc) {
      fprintf(stderr, "error: model measurements at t = %.17g s: %s\n", t, {{ P }}_status_message(rc));
      return 1;
    }
{% endif %}
{% elif exact %}
    rc = {{ P }}_plant_sense(&pp, &p, &s, t, q, qd{{ (", refd" if real == "float" else ", ref") if table }}, qdd_l, q3_l);
    if (rc) {
      fprintf(stderr, "error: sensor at t = %.17g s: %s\n", t, {{ P }}_status_message(rc));
      return 1;
    }
{% else %}

{% endif %}
{% if real == "float" %}
{% if obs %}
    for (i = 0; i < {{ M }}_NQ; ++i) { qc[i] = qo[i]; qdc[i] = qdo[i]; }
{% else %}
    for (i = 0; i < {{ M }}_NQ; ++i) { qc[i] = (float)q[i]; qdc[i] = (float)qd[i]; }
{% if exact %}
    for (i = 0; i < {{ nl }}; ++i) { qdd_lc[i] = (float)qdd_l[i]; q3_lc[i] = (float)q3_l[i]; }
{% endif %}
{% endif %}
{% if not obs %}
    t0 = times ? now_ns() : 0.0;
{% endif %}
    rc = {{ P }}_step(&p, &s, (float)t, qc, qdc{{ ", ref" if table }}{{ ", qdd_lc, q3_lc" if exact else "" }}, uc);
    if (times) times[n] = now_ns() - t0;
    for (i = 0; i < {{ M }}_NU; ++i) u[i] = (double)uc[i];
{% else %}
{% if not obs %}
    t0 = times ? now_ns() : 0.0;
{% endif %}
    rc = {{ P }}_step(&p, &s, t, {{ "qo, qdo" if obs else "q, qd" }}{{ ", ref" if table }}{{ ", qdd_l, q3_l" if exact else "" }}, u);
    if (times) times[n] = now_ns() - t0;
{% endif %}
{% if obs %}
    {{ obs.plant }}_observer_input(&o, {{ "uc" if real == "float" else "u" }});
{% endif %}
    if (rc) {
      fprintf(stderr, "error: step at t = %.17g s: %s\n", t, {{ P }}_status_message(rc));
      return 1;
    }
    if (!times) {
      printf("%.17g", t);
      for (i = 0; i < {{ nx }}; ++i) printf(",%.17g", row[i]);
      for (i = 0; i < {{ M }}_NU; ++i) printf(",%.17g", u[i]);
      printf("\n");
    }
    if (n == N) break;
    for (j = 0, rc = 0; !rc && j < PLANT_SUBSTEPS; ++j)      /* the plant: RK4 in substeps of h / m */
      rc = {{ P }}_plant_rk4(&pp, PLANT_SUBSTEPS > 1 ? t + j * (h / PLANT_SUBSTEPS) : t,
                           PLANT_SUBSTEPS > 1 ? h / PLANT_SUBSTEPS : h, q, qd, u);
    if (rc) {
      fprintf(stderr, "error: plant step at t = %.17g s: %s\n", t, {{ P }}_status_message(rc));
      return 1;
    }
  }
  return 0;
}

#define BENCH_MAX 1000000LL
static double step_ns[BENCH_MAX + 1];   /* static, as everything here: no heap */

static int bench(long long N) {
  int rc = closed_loop(1e-3, N, step_ns);
  if (!rc) {
    double worst = 0.0;
    long long n;
    for (n = 0; n <= N; ++n) worst = step_ns[n] > worst ? step_ns[n] : worst;
    qsort(step_ns, (size_t)(N + 1), sizeof *step_ns, by_value);
    printf("step of {{ P }}: median %.0f ns, max %.0f ns over %lld samples (h = 1 ms)\n",
           step_ns[(N + 1) / 2], worst, N + 1);
  }
  return rc;
}

int main(int argc, char** argv) {
  double T, h, n_bench = 100000.0;
  long long N;
  if (argc >= 2 && strcmp(argv[1], "--bench") == 0) {
    if (argc > 3 || (argc == 3 && (!number(argv[2], &n_bench) || n_bench != floor(n_bench)
                                   || n_bench > (double)BENCH_MAX))) {
      fprintf(stderr, "usage: %s --bench [N]   (N samples, a whole number up to %lld)\n", argv[0], BENCH_MAX);
      return 2;
    }
{% if table %}
    if (read_table("reference.txt")) return 1;
{% endif %}
    return bench((long long)n_bench);
  }
  if ({% if table %}(argc != 3 && argc != 4){% else %}argc != 3{% endif %} || !number(argv[1], &T) || !number(argv[2], &h)) {
    fprintf(stderr, "usage: %s T h{{ " [TABLE]" if table }}   (run length and sample period [s], positive numbers)\n"
                    "       %s --bench [N]\n", argv[0], argv[0]);
    return 2;
  }
  N = llround(T / h);
  if (N < 1 || fabs((double)N * h - T) > 1e-9 * fmax(T, 1.0) || N > 1000000000LL) {
    fprintf(stderr, "error: T = %g s is not a whole number (1 to 1e9) of steps h = %g s\n", T, h);
    return 2;
  }
{% if table %}
  if (read_table(argc == 4 ? argv[3] : "reference.txt")) return 1;
{% endif %}
  return closed_loop(h, N, NULL);
}
