"""float32's facts, one home: the numbers both renderers' rounding is reasoned in.

The GLSL programs compute in float32, and so does the CPU reference with
``precision = "float32"``; the scene loader, the float32 refusals
(:mod:`.representable`) and the float32 rounding bounds
(:mod:`.rounding`, :mod:`phongref.validate.bounds`) are derived from these constants.  Plain
numbers, no numpy, so that anything may import them (the command line's
``--help`` included).
"""

# The unit roundoff u = 2^-24: the largest relative error of one correctly
# rounded float32 operation (round to nearest), half the gap between float32
# numbers at 1; 1 ULP is at most 2u relative.  The GLSL precision rules and the
# bounds derived from them count in units of it.
U = 2.0 ** -24

# A float32 step: the gap between float32 numbers in [1, 2), 2^-23 = 2u (the
# machine epsilon); between numbers of magnitude d the gap is at most 2^-23 d.
FLOAT32_STEP = 2 * U

# float32's largest finite value, (2 - 2^-23) 2^127: the GPU takes every value
# as float32, and beyond this it would be inf.
FLOAT32_MAX = 3.4028234663852886e38
