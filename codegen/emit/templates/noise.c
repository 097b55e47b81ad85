/* Sensor noise: a counter-based generator (SplitMix64's stream read at a counter), so a
   sample's noise depends only on (seed, counter), never on the order of calls. */
static unsigned long long actcrc_mix64(unsigned long long z) {
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

static double actcrc_uniform(unsigned long long seed, unsigned long long counter) {
  unsigned long long r = actcrc_mix64(actcrc_mix64(seed) + (counter + 1ULL) * 0x9e3779b97f4a7c15ULL);
  return ((double)(r >> 11) + 0.5) * (1.0 / 9007199254740992.0);     /* in (0, 1) */
}

/* Box-Muller on the uniforms of counters 2c and 2c + 1 */
double actcrc_normal(unsigned long long seed, unsigned long long counter) {
  double u1 = actcrc_uniform(seed, 2ULL * counter), u2 = actcrc_uniform(seed, 2ULL * counter + 1ULL);
  return sqrt(-2.0 * log(u1)) * cos(6.283185307179586 * u2);
}

