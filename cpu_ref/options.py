"""The CPU reference's switches by name, importable without numba (the command line's --help)."""

PRIMITIVES = ("triangles", "polygons")  # fan triangles, as the GPU draws | the seed's polygon fill
PRECISIONS = ("float64", "float32")  # every stage computes in this type
EVALUATIONS = ("direct", "incremental")  # plane equations | the seed's x += 1/slope, I += dI
