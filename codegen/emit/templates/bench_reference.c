/* The timing driver of bench/references.py: the reference table's C evaluator {{ fn }},
   called N times over the path's duration. Usage: bench_ref TABLE N. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
int {{ fn }}(const double* table, double t, double* ref);
int main(int argc, char** argv) {
  static double table[{{ size }}], ref[{{ nref }}];
  long n, N = atol(argv[2]);
  double sink = 0.0, t0, t1, T;
  struct timespec a, b;
  FILE* f = fopen(argv[1], "r");
  for (n = 0; n < {{ size }}; ++n) if (fscanf(f, "%lf", &table[n]) != 1) return 1;
  fclose(f);
  T = table[2] - table[1];
  clock_gettime(CLOCK_MONOTONIC, &a);
  for (n = 0; n < N; ++n) {
    if ({{ fn }}(table, table[1] + T * (double)n / (double)N, ref)) return 1;
    sink += ref[n % {{ nref }}];
  }
  clock_gettime(CLOCK_MONOTONIC, &b);
  t0 = (double)a.tv_sec * 1e9 + (double)a.tv_nsec;
  t1 = (double)b.tv_sec * 1e9 + (double)b.tv_nsec;
  printf("%.3f %g\n", (t1 - t0) / (double)N, sink);
  return 0;
}
