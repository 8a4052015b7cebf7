"""Process plumbing, beneath the pipeline: it imports nothing else of phongref's.

errors (the one input-error type), options (the CPU reference's switches and
numeric options), limits (file sizes, image sizes, frame memory, search
folders), threads (how many the CPU reference uses), signals (SIGTERM and
SIGINT as exceptions), tempfiles (temporaries a killed run cannot leave
mistaken for results), jit_cache (numba, imported when a kernel first runs,
and its cache folder), allocator (giving freed memory back).
"""
