/* Timing driver of the benchmark (make bench): controller calls and whole runs in C. */
#include <time.h>
#include "${plant}.h"
#include "${plant}_loops.h"

static double now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec * 1e9 + t.tv_nsec;
}

/* ns per call of ${fn}, over reps calls (the state is nudged so nothing is cached) */
double bench_${fn}(long long reps, double t, double* x, const double* z, const double* th,
                   double h, double* out) {
  const casadi_real* arg[${sz_arg}]; casadi_real* res[${sz_res}];
  casadi_int iw[${sz_iw}]; casadi_real w[${sz_w}];
  double y[${ny}], zn[${nz}];
  long long r; double t0;
  arg[0] = &t; arg[1] = x; arg[2] = z; arg[3] = th; arg[4] = &h;
  res[0] = out; res[1] = y; res[2] = zn;
  t0 = now();
  for (r = 0; r < reps; ++r) { ${fn}(arg, res, iw, w, 0); x[0] += 1e-15 * out[0]; }
  return (now() - t0) / reps;
}

/* ns for one whole run of the compiled loop */
double bench_run_${step}(long long N, double h, const double* x0, const double* z0,
                         const double* th, double* X, double* U, double* Y) {
  long long info[3]; double t0 = now();
  run_${step}(N, h, x0, z0, th, 1e300, 1e300, X, U, Y, info);
  return now() - t0;
}
