
int {{ P }}_plant_sense(const {{ P }}_plant_params* pp, const {{ P }}_params* p, const {{ P }}_state* s,
                     double t, const double q[{{ M }}_NQ], const double qd[{{ M }}_NQ],{% if table %} const double ref[{{ M }}_NREF],{% endif %}
                     double qdd_l[{{ M }}_NL], double q3_l[{{ M }}_NL]) {
  const casadi_real* arg[{{ s_sz_arg }}];
  casadi_real* res[{{ s_sz_res }}];
  casadi_int iw[{{ s_sz_iw }}];
  casadi_real w[{{ s_sz_w }}];
  double th[{{ sense_theta | length }}], x[{{ nx }}], z[1], meas[2 * {{ M }}_NL] = {0}, h = s->h;
  int i;
  for (i = 0; i < {{ M }}_NQ; ++i) { x[i] = q[i]; x[{{ M }}_NQ + i] = qd[i]; }
{% for n, off in own %}
  x[{{ off }}] = s->{{ n }};
{% endfor %}
{% for e in sense_theta %}
  th[{{ loop.index0 }}] = {{ e }};
{% endfor %}
  z[0] = 0.0;
  arg[0] = &t; arg[1] = x; arg[2] = z; arg[3] = th; arg[4] = &h;
  res[0] = meas;
  if ({{ P }}_sense(arg, res, iw, w, 0)) return {{ M }}_NON_FINITE_RESULT;
  for (i = 0; i < {{ M }}_NL; ++i) { qdd_l[i] = meas[i]; q3_l[i] = meas[{{ M }}_NL + i]; }
  return {{ M }}_OK;
}
