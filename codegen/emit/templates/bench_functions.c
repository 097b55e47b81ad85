/* The timing driver of bench/recursive.py: each generated function called {{ reps }} times per
   round, the functions interleaved over {{ rounds }} rounds; prints each one's median ns per call. */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <time.h>
{% for f in funcs %}#include "{{ f.name }}.h"
{% endfor %}
static double now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}
{% for f in funcs %}{% set k = loop.index0 %}{% for v in f.inputs %}static const double in{{ k }}_{{ loop.index0 }}[] = { {{ v }} };
{% endfor %}static const double* arg{{ k }}[] = { {% for v in f.inputs %}in{{ k }}_{{ loop.index0 }}{{ ", " if not loop.last }}{% endfor %} };
static double* res{{ k }}[{{ f.n_out }}];
{% endfor %}
int main(void) {
  static double w[{{ nw }}], out[{{ nout }}];
  static casadi_int iw[{{ niw }}];
  static double ns[{{ funcs | length }}][{{ rounds }}];
  int r, f, i, j, o;
  long n;
  for (r = 0; r < {{ rounds }}; ++r) {
{% for f in funcs %}{% set k = loop.index0 %}    {
      double t0;
      for (o = 0; o < {{ f.n_out }}; ++o) res{{ k }}[o] = out;
      t0 = now();
      for (n = 0; n < {{ reps }}; ++n) {{ f.name }}(arg{{ k }}, res{{ k }}, iw, w, 0);
      ns[{{ k }}][r] = 1e9 * (now() - t0) / {{ reps }};
    }
{% endfor %}  }
  for (f = 0; f < {{ funcs | length }}; ++f) {          /* the median of the rounds */
    for (i = 1; i < {{ rounds }}; ++i)
      for (j = i; j > 0 && ns[f][j - 1] > ns[f][j]; --j) {
        double s = ns[f][j];
        ns[f][j] = ns[f][j - 1];
        ns[f][j - 1] = s;
      }
    printf("%.1f\n", ns[f][{{ rounds }} / 2]);
  }
  return 0;
}
