"""The benchmarks: each a program run as ``python -P scripts bench NAME``, timed by :mod:`bench.harness`."""
