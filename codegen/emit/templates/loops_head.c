#include <float.h>
#include <math.h>
#include "{{ plant }}.h"
#include "{{ plant }}_loops.h"

{% include "noise.c" %}
{% if tables %}
static const double DP_C[7] = {{ "{" }}{{ tables.C | join(", ") }}{{ "}" }};
static const double DP_A[7][6] = {{ "{" }}{% for r in tables.A %}{{ "{" }}{{ r | join(", ") }}{{ "}" }}{{ ",\n  " if not loop.last else "" }}{% endfor %}{{ "};" }}
static const double DP_B[7] = {{ "{" }}{{ tables.B | join(", ") }}{{ "}" }};
static const double DP_E[7] = {{ "{" }}{{ tables.E | join(", ") }}{{ "}" }};
static const double DP_P[7][4] = {{ "{" }}{% for r in tables.P %}{{ "{" }}{{ r | join(", ") }}{{ "}" }}{{ ",\n  " if not loop.last else "" }}{% endfor %}{{ "};" }}

{% endif %}
{{ loops | join("\n") }}