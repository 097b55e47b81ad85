/* {{ P }}: defaults from {{ source }} at export time. */
#include <math.h>
#include "controller.h"
#include "plant.h"
{% if obs %}
#include "observer.h"
{% endif %}

void {{ P }}_default_params({{ P }}_params* p) {
{% for f, v in params %}
  p->{{ f }} = {{ v }};
{% endfor %}
}

void {{ P }}_plant_default_params({{ P }}_plant_params* pp) {
{% for f, v in plant_params %}
  pp->{{ f }} = {{ v }};
{% endfor %}
}
{% if obs %}

/* The observer's defaults (observer.h): sensors measured {{ obs.measured | join(", ") }}; R, Q from
   the sensor models; x0 the start state; the nominal plant pp from the plant file. */
void {{ P }}_default_obs_params({{ obs.plant }}_obs_params* op, {{ real }} x0[], {{ real }} P0[]) {
  int i;
{% for v in obs.mask %}
  op->mask[{{ loop.index0 }}] = {{ v }};
{% endfor %}
{% for v in obs.R %}
  op->R[{{ loop.index0 }}] = {{ v }};
{% endfor %}
{% for v in obs.Q %}
  op->Q[{{ loop.index0 }}] = {{ v }};
{% endfor %}
{% for v in obs.pp %}
  op->pp[{{ loop.index0 }}] = {{ v }};
{% endfor %}
  op->algebraic = {{ obs.algebraic }};
  op->gain[0] = {{ obs.gain[0] }};
  op->gain[1] = {{ obs.gain[1] }};
  op->substeps = {{ obs.substeps }};
  {
    static const {{ real }} x[] = { {{ obs.x0 | join(", ") }} }, p[] = { {{ obs.P0 | join(", ") }} };
    for (i = 0; i < {{ obs.x0 | length }}; ++i) { x0[i] = x[i]; P0[i] = p[i]; }
  }
}

/* The true plant's parameters as a vector (sensors.h reads them), in plant.h's order. */
void {{ P }}_plant_vector(double pp[]) {
{% for v in obs.pp_double %}
  pp[{{ loop.index0 }}] = {{ v }};
{% endfor %}
}
{% endif %}
