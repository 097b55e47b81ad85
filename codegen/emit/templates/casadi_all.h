/* {{ plant }}: every CasADi function of the library (generated; do not edit). One C file per
   group (the plant's functions, each controller variant's), compiled in parallel. */
#ifndef {{ PREFIX }}_CASADI_ALL_H
#define {{ PREFIX }}_CASADI_ALL_H
{% for h in headers %}
#include "{{ h }}"
{% endfor %}
#endif
