"""The scene model and the CPU scanline reference, one module per pipeline stage.

The modules that define numba kernels import numba through :mod:`.jit_cache`,
which settles the cache folder first; the others load without numba.
"""
