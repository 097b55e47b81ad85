/* Timing driver of the benchmark (make bench): controller calls and whole runs in C. */
#include <stdlib.h>
#include <time.h>
#include "{{ plant }}.h"
#include "{{ plant }}_loops.h"

static double now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec * 1e9 + t.tv_nsec;
}

/* ns per call of {{ fn }}, over reps calls (the state is nudged so nothing is cached) */
double bench_{{ fn }}(long long reps, double t, double* x, const double* z, const double* th,
                   double h, double* out) {
  const casadi_real* arg[{{ sz_arg }}]; casadi_real* res[{{ sz_res }}];
  casadi_int iw[{{ sz_iw }}]; casadi_real w[{{ sz_w }}];
  double y[{{ ny }}], zn[{{ nz }}];
  long long r; double t0;
  arg[0] = &t; arg[1] = x; arg[2] = z; arg[3] = th; arg[4] = &h;
  res[0] = out; res[1] = y; res[2] = zn;
  t0 = now();
  for (r = 0; r < reps; ++r) { {{ fn }}(arg, res, iw, w, 0); x[0] += 1e-15 * out[0]; }
  return (now() - t0) / reps;
}

/* ns for one whole run of the compiled loop, into the caller's buffers X, U, Y, or
   (fresh != 0) into buffers allocated and freed inside the timing, as a program that
   keeps each run's result must do (the first touch of every page is then counted) */
double bench_run_{{ step }}(long long N, double h, const double* x0, const double* z0,
                         const double* th, double* X, double* U, double* Y, int fresh) {
  long long info[3]; double t0 = now(), t1;
  if (fresh) {
    X = malloc(sizeof(double) * (size_t)(N + 1) * {{ nx }});
    U = malloc(sizeof(double) * (size_t)(N + 1) * {{ nu }});
    Y = malloc(sizeof(double) * (size_t)(N + 1) * {{ ny_run }});
    if (!X || !U || !Y) { free(X); free(U); free(Y); return -1.0; }
  }
  run_{{ step }}(N, h, x0, z0, th, 1e300, 1e300, X, U, Y, info, 0, 0, 0);
  t1 = now();
  if (fresh) { free(X); free(U); free(Y); }
  return t1 - t0;
}
