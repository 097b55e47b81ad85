"""``make bench``: the project's benchmarks (see :mod:`bench.benchmark`)."""
