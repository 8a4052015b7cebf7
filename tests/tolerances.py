"""Every tolerance the tests use, with where its bound comes from."""

# The expected images are stored as float32: half an ULP of values below 2 is
# 1.2e-7; the float64 reference adds nothing visible at that scale.
VECTOR_TOL = 2e-7

# A pixel centre within snapping distance (1/512 px) of an edge between two
# triangles may be given to the neighbour by the 8-bit sub-pixel grid while the
# ray caster uses exact geometry; its value then comes from the neighbour's
# plane, off by |grad I| * 1/256 px.  Measured: one pixel of 10125 at 8.7e-6
# (tilted_two_lights).  Such pixels must stay rare and small.
SNAP_TOL = 1e-4
SNAP_PIXELS_MAX_FRACTION = 1e-3

# Hand-worked interpolation values on a single triangle: only float64 rounding.
EXACT_TOL = 1e-12

# float32 pipeline against float64: the GLSL rules allow a few ULP per
# operation (6e-8 relative each); (R.V)^n with n = 100 multiplies the relative
# error of R.V by n.  Measured at 256x256: 1.4e-5 (Phong, n = 100), 1.2e-7
# (Gouraud).
FLOAT32_TOL = 5e-5

# Incremental evaluation (x += 1/slope, I += dI) against direct, float64:
# rounding walks with the number of steps (<= 1024 here) times an ULP of the
# values (2.2e-16), times n = 100 through the specular power: ~1e-11 at worst.
# Measured: 7e-14 at 1024x1024.
INCREMENTAL_TOL_F64 = 1e-10
# The same in float32: sqrt(1024 steps) * 6e-8 * n = 1.9e-4 for a random walk.
# Measured: 4.1e-5 at 1024x1024 (Phong, n = 100).
INCREMENTAL_TOL_F32 = 2e-4

# A light 1e6 away along +z stands in for a directional light: over a unit
# cube L turns by at most |P_xy| / 1e6 < 1e-6 rad, which moves Kd (N.L) with
# Kd = 0.5 by < 5e-7.  Each face lit with its plane normal is then one value.
FAR_LIGHT_TOL = 1e-6

# Depth and distance at the extremes (tests/test_depth_distance.py).  A check
# that a mode matters must see the failure it removes, by a wide margin:
# - standard depth at near/far = 1e-7 puts every depth within a few float32
#   steps of 1 (window z = 1 - n/d: 2e-7 here, 6e-8 per step), so two squares
#   1e-4 apart tie or invert on nearly every pixel: measured 6400 of 6400 on
#   the GPU, 5941 on the float32 CPU.  At least half must be wrong.
DEPTH_ORDER_MIN_WRONG_FRACTION = 0.5
# - absolute coordinates at 1e6: float32 steps there are 0.0625, a sixteenth
#   of the unit-sized model; measured max |GPU - float64| 0.44 (Phong) and 279
#   coverage mismatches at 128x128.  The failure must stay above 0.1.
FAR_FROM_ORIGIN_MIN_DIFF = 0.1
# Camera-relative coordinates near the origin change only float64 rounding
# in the CPU reference (eye - P against (eye - o) - (P - o)), ~1e-16 per
# operation times n = 100 through the specular power: measured 0.
RELATIVE_F64_TOL = 1e-12
# The float64 reference in absolute coordinates at 1e4 to 1e8 from the origin
# against the same scene at the origin: float64 rounding at d (d * 1.1e-16,
# 1.1e-8 at 1e8, against distances of 6) through n = 100, and the float32
# output's rounding step (6e-8 at 0.5).  Measured 0 at 1e4, 1.5e-8 at 1e6 and
# 1.2e-7 at 1e8 (Phong): two output steps at 1 bound it.
FAR_F64_TOL = 2.4e-7
# The stable specular form on the zoomed highlight (fov 0.016 deg), float32
# (GPU and CPU) against the CPU reference in float64: Ks Ip times
# validate.bounds.specular_bound(n) = (sqrt(3) 16 e^-1/2 sqrt(n) + 7) u,
# derived there from the GLSL precision rules, plus the diffuse and ambient
# terms' float32 rounding (16 u of Kd Ip + Ka Ia <= 1.2: 1.2e-6).  Measured at
# 128x128: GPU 9.5e-7 / 1.1e-5 / 5.0e-5 and CPU float32 2.7e-6 / 7.7e-5 /
# 4.4e-4 at n = 1e4 / 1e6 / 1e8, against bounds 5e-5 / 5e-4 / 5e-3.
DIFFUSE_F32_TOL = 1.2e-6
# The lighting matrix's CPU reference against its hand-worked values: ANALYTIC_REL and
# ANALYTIC_ABS, with its cases (scripts/study/extremes/lighting.py).

# Extreme scenes, geometry (tests/test_extremes_geometry.py).
# Scaling model, camera and light by k (1e-6, 1e6) changes no angle and no
# window position: the float64 reference differs only by float64 rounding
# (~1e-16 relative), which the float32 output can turn into one ULP of values
# below 2 at most: 1.2e-7.  Measured: 0.
SCALE_INVARIANCE_TOL = 1.2e-7
# Incremental float32 evaluation along 8192-pixel spans against direct (float32
# and float64): each step I += dI rounds once, u = 2^-24 of the value, and the
# errors add at worst linearly: 8192 u max|I| = 8192 u (Ka Ia + Ip (Kd + Ks))
# = 5.9e-4 for Gouraud's interpolated intensity; Phong's interpolated normal
# and position take the random walk of INCREMENTAL_TOL_F32, sqrt(8192) u n =
# 5.4e-4 at n = 100.  Measured: 2.7e-5 (Gouraud), 2.9e-6 (Phong), 0 (flat).
EXTREME_INCREMENTAL_F32_TOL = 8192 * 2.0 ** -24 * 1.2
