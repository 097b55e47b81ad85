/* {{ P }}: defaults from {{ source }} at export time. */
#include <math.h>
#include "controller.h"
#include "plant.h"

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
