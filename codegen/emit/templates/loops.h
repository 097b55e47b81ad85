/* {{ plant }}: the library's layout contract and its whole-run loops (generated; do not edit).
   Every vector is a concatenation of named blocks; {{ PREFIX }}_<VARIANT>_<VECTOR>_<BLOCK>
   is a block's offset and ..._LEN its length. */
#ifndef {{ PREFIX }}_LOOPS_H
#define {{ PREFIX }}_LOOPS_H

/* status of a run (info[1] of run_*) */
enum {{ plant }}_status {
{% for name, code in status %}
  {{ PREFIX }}_{{ name }} = {{ code }}{{ "," if not loop.last else "" }}
{% endfor %}
};

{% for vname, sig in signatures %}
/* variant {{ vname }} */
{% for vec, blocks in sig %}
#define {{ PREFIX }}_{{ vname | upper }}_{{ vec | upper }}_LEN {{ blocks | sum(attribute="size") }}
{% for b in blocks %}
#define {{ PREFIX }}_{{ vname | upper }}_{{ vec | upper }}_{{ b.block | upper }} {{ b.offset }}   /* {{ b.names | join(", ") }} */
#define {{ PREFIX }}_{{ vname | upper }}_{{ vec | upper }}_{{ b.block | upper }}_LEN {{ b.size }}
{% endfor %}
{% endfor %}

{% endfor %}
{% for s in steps %}
long long run_{{ s }}({{ args }});
{% endfor %}

/* a standard normal number from the counter-based generator of the sensors */
double actcrc_normal(unsigned long long seed, unsigned long long counter);
#endif
