"""The scene model and the CPU scanline reference, one module per pipeline stage.

The modules that define numba kernels import numba through :mod:`.jit_cache`,
which imports it when a kernel first runs (its cache folder settled first);
the others load without numba, and so does a GPU frame.
"""
