/* A test of an exported controller (compiled by tests/test_export.py with -DPFX=<prefix>
   -DMFX=<PREFIX> [-DEXACT] -DUMAX=<umax field> -DGAIN=<a gain field>): a refused sample or
   parameter leaves the state exactly as it was, so the run goes on as a clean run would.
   Prints "ok" or the first difference. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "controller.h"
#include "plant.h"

#define CAT2(a, b) a##b
#define CAT(a, b) CAT2(a, b)
#define F(x) CAT(PFX, x)
#define C(x) CAT(MFX, x)

#define N 400
#define H 1e-3

static int step(const F(_params)* p, F(_state)* s, const F(_plant_params)* pp, double t,
                const double* q, const double* qd, double* u) {
#ifdef EXACT
  double qdd_l[C(_NL)], q3_l[C(_NL)];
  int rc = F(_plant_sense)(pp, p, s, t, q, qd, qdd_l, q3_l);
  if (rc) return 100 + rc;
  return F(_step)(p, s, t, q, qd, qdd_l, q3_l, u);
#else
  (void)pp;
  return F(_step)(p, s, t, q, qd, u);
#endif
}

/* the run's inputs into U; with a fault at sample k: one refused call there first */
static int run(double U[N + 1][C(_NU)], int k, int fault) {
  F(_params) p, bad;
  F(_plant_params) pp;
  F(_state) s, before;
  double q[C(_NQ)] = {0}, qd[C(_NQ)] = {0}, qq[C(_NQ)];
  volatile double zero = 0.0;
  int n, rc;
  F(_default_params)(&p);
  F(_plant_default_params)(&pp);
  if (F(_init)(&p, &s, H, 0.0, q, qd)) return 1;
  for (n = 0; n <= N; ++n) {
    double t = n * H;
    if (n == k) {
      memcpy(&before, &s, sizeof s);
      memcpy(qq, q, sizeof q);
      bad = p;
      if (fault == 0) { qq[0] = zero / zero; rc = step(&p, &s, &pp, t, qq, qd, U[n]); }
      else if (fault == 1) { qq[0] = 1.0 / zero; rc = step(&p, &s, &pp, t, qq, qd, U[n]); }
      else if (fault == 2) { bad.UMAX = -1.0; rc = step(&bad, &s, &pp, t, q, qd, U[n]); }
      else { bad.GAIN = 1.0 / zero; rc = step(&bad, &s, &pp, t, q, qd, U[n]); }
      if (rc != (fault < 2 ? C(_NON_FINITE_INPUT) : C(_BAD_PARAMETER))) {
        printf("fault %d at sample %d: status %d\n", fault, k, rc);
        return 1;
      }
      if (memcmp(&before, &s, sizeof s)) { printf("fault %d changed the state\n", fault); return 1; }
      if (fault >= 2 && F(_init)(&bad, &before, H, 0.0, q, qd) != C(_BAD_PARAMETER)) {
        printf("init took the bad parameter of fault %d\n", fault);
        return 1;
      }
    }
    rc = step(&p, &s, &pp, t, q, qd, U[n]);
    if (rc) { printf("step %d: status %d\n", n, rc); return 1; }
    if (n < N && F(_plant_rk4)(&pp, t, H, q, qd, U[n])) return 1;
  }
  return 0;
}

int main(void) {
  static double clean[N + 1][C(_NU)], faulty[N + 1][C(_NU)];
  int fault;
  if (run(clean, -1, 0)) return 1;
  for (fault = 0; fault < 4; ++fault) {
    if (run(faulty, N / 2, fault)) return 1;
    if (memcmp(clean, faulty, sizeof clean)) { printf("fault %d: the run differs\n", fault); return 1; }
  }
  printf("ok\n");
  return 0;
}
