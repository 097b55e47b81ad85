// A C++ translation unit that includes the exported headers and links the C library
// (compiled by tests/test_export.py with -DPFX=<prefix> -DMFX=<PREFIX> [-DEXACT]).
#include <cstdio>
#include "controller.h"
#include "plant.h"

#define CAT2(a, b) a##b
#define CAT(a, b) CAT2(a, b)
#define F(x) CAT(PFX, x)
#define C(x) CAT(MFX, x)

int main() {
  F(_params) p;
  F(_plant_params) pp;
  F(_state) s;
  double q[C(_NQ)] = {0}, qd[C(_NQ)] = {0}, u[C(_NU)];
  F(_default_params)(&p);
  F(_plant_default_params)(&pp);
  if (F(_init)(&p, &s, 1e-3, 0.0, q, qd) != C(_OK)) return 1;
#ifdef EXACT
  double qdd_l[C(_NL)], q3_l[C(_NL)];
  if (F(_plant_sense)(&pp, &p, &s, 0.0, q, qd, qdd_l, q3_l)) return 1;
  int rc = F(_step)(&p, &s, 0.0, q, qd, qdd_l, q3_l, u);
#else
  int rc = F(_step)(&p, &s, 0.0, q, qd, u);
#endif
  std::printf("%s %.17g\n", F(_status_message)(rc), u[0]);
  return rc;
}
