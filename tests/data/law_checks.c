/* tests/test_prediction_laws.py: the exported controller's checks of the prediction laws' gains
   (@P@ the export's prefix, @M@ in capitals). Prints init's status for the defaults, a filter
   bandwidth beyond half the sample rate, a negative forgetting rate and k_0 below |diag(Gamma)|_F. */
#include <stdio.h>
#include "controller.h"

int main(void) {
  @P@_params p;
  @P@_state s;
  double q[@M@_NQ] = {0}, qd[@M@_NQ] = {0}, h = 1e-3;
  @P@_default_params(&p);
  printf("%d %d\n", @P@_init(&p, &s, h, 0.0, q, qd), @M@_BAD_PARAMETER);
  p.lambda_f_lambda_f = 3.2 / h;
  printf("%d\n", @P@_init(&p, &s, h, 0.0, q, qd));
  @P@_default_params(&p);
  p.lambda_0_lambda_0 = -1.0;
  printf("%d\n", @P@_init(&p, &s, h, 0.0, q, qd));
  @P@_default_params(&p);
  p.k_0_k_0 = 0.5 * p.Gamma_m1;
  printf("%d\n", @P@_init(&p, &s, h, 0.0, q, qd));
  return 0;
}
