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

# Values worked exactly (by hand, in mpmath, or the same linear function computed two
# ways) against the float64 pipeline: interpolation on a single triangle, the lighting
# equation at a point, the exact sphere's and ellipsoid's pixels, the stable specular form,
# polygon fill against triangles on a triangle mesh.  Only float64 rounding: ~1e-16
# relative per operation over some tens of operations, times n = 100 at most through the
# specular power, ~1e-13.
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
# cpu_ref.rounding.specular_bound(n) = (sqrt(3) 16 e^-1/2 sqrt(n) + 7) u,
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

# GPU (llvmpipe, float32) against the CPU reference (float64) on ordinary scenes, as
# check, render and compare give it (the vectors, the seed's scene, the lights at the
# limit, ...): the bound the README's "Agreement, measured" gives, over measured maxima
# of 5.5e-6 on the agreement suite (scripts/agreement.py, 126 cases at 128x128) and 5.5e-5
# on three models at n = 400 with the naive specular form.  Ten times below check's own
# DEFAULT_THRESHOLD (1e-3), so these tests catch a drift that check would still pass.
# Measured in these tests: 2.2e-6 (check of the four vectors; 1.6e-6 Phong only, EGL and
# OSMesa alike), 1.1e-6 (the light limit, Phong), 1.1e-6 (render's EXR files), 8.3e-7 and
# 4.8e-7 (the API at 96x64 and 96x96), 2.4e-7 (check --threshold's scene).
GPU_AGREEMENT_TOL = 1e-4

# The seed's naive pow(R.V, n) in float64 against mpmath at 50 digits: R.V carries a few
# float64 roundings (1.1e-16 relative each, four counted), whose relative error the power
# multiplies by n, so the specular term (<= Ks = 0.5) is off by n * 4e-16 at most.
# Measured 2.9e-13, 2.4e-12 and 8.0e-10 at n = 1e4, 1e6, 1e8 (n * 3e-17 at most); the
# stable form, held to EXACT_TOL in the same test, measured 0.
NAIVE_F64_PER_N = 4 * 1e-16

# Two frames whose float64 values agree to float64 rounding, each stored as float32 (the
# float64 reference with the naive and the stable specular form), or a float32 sum of
# float32 constants that is 1.2 (Ka + Kd + Ks, every factor 1): they round to the same
# float32 or to neighbours, one float32 step of values below 2 (2^-23 = 1.2e-7) apart.
# Measured 6.0e-8 (n = 1e6) and 1.2e-7 (n = 1e8); 0 for the sum (1.2 on both renderers).
OUTPUT_STEP_TOL = 2e-7

# The float32 lighting kernel at one point against the value worked by hand in float64:
# 16 float32 unit roundoffs (u = 2^-24, 6e-8) of a value near 1, room for the few
# operations that round once each.  Measured 2.5e-9 (a light at 1e20, scaled first).
POINT_F32_TOL = 16 * 6e-8

# A light 8 TINY (1.9e-6) beyond the shaded point along its normal, float64: L, R and V
# are all +z, so the value is Ka + Kd + Ks = 1.2 up to float64 rounding (measured: exactly
# 1.2); the TINY rule, if it wrongly dropped the light, would take Kd + Ks = 1 off.
LIGHT_BEYOND_TINY_TOL = 1e-9

# A frame that must be ambient alone (every vertex sees the light at N.L <= 0, or the
# interpolated normal cancels to zero): Ka Ia = 0.2 on both renderers, stored as float32;
# light leaking in would add Kd Ip N.L, which is below 1e-6 only for N.L < 2e-6.
# Measured: exactly float32(0.2) on both.
AMBIENT_ONLY_TOL = 1e-6

# A value the test writes out to six decimals (a hand working in a comment) lies within
# half a unit of the sixth decimal, 5e-7, of the value.  Measured 3.9e-7.
SIX_DECIMALS_TOL = 1e-6

# A difference d put into a frame, measured back by compare, which works in float32 (as
# OpenImageIO does): d comes back off by the float32 rounding of the two values it lies
# between, at most one float32 step of values below 2 (1.2e-7): relative to d, 2.4e-4 at
# d = 5e-4 (values up to 1 + d), 2e-4 at d = 3e-4 on values of 0.5 (step 6e-8), 1.2e-5 for a
# shader that adds 0.01 to a channel, against its stored reference.
# Measured at most 3.3e-5 (d = 3e-4 on 0.5).
MEASURED_DIFF_REL = 1e-3
# The same for d = 0.1 between a frame and its stored reference: 1.2e-7 is 1.2e-6 of d.
# Measured 2.4e-7.
STORED_DIFF_REL = 1e-5
# A shader that adds 0.01 to a channel is measured at least 0.01 off (every covered
# pixel is off by 0.01 plus llvmpipe's own error, and some pixels carry none), less the
# float32 rounding of the sum, 1.2e-7 below 2.  Measured 0.0100001 (G) and 0.0100005 (B).
SHIFT_SLACK = 1e-6

# A frame's metrics computed alone and inside a larger empty frame: the same pixels with
# zeros around them; float64 reductions over 64 to 1920 pixels may round differently, by
# ~1.1e-16 relative per addition: 2e-13 at most.
METRICS_F64_REL = 1e-12

# Polygon fill against its fan triangles where an attribute is affine over each face (the
# dodecahedron's unit vertex normals, perspective-correct): the same function in float64,
# measured 8.9e-16 (seed_phong, 256x256).  1e-9 is a ceiling, not a derived bound: far
# below the float32 output's own step (6e-8 at 0.5), well above float64 rounding.
AFFINE_FAN_F64_TOL = 1e-9
# Where Gouraud intensities are not linear over a pentagon, the seed's scanline
# interpolation and the fan must differ, and by about as much as measured on
# seed_gouraud at 256x256: max 0.099, mean 0.023 over the covered pixels.
PENTAGON_FAN_MAX_DIFF = (0.05, 0.15)
PENTAGON_FAN_MEAN_DIFF = (1e-3, 3e-2)

# Wrong normals must show, by a wide margin: the ellipsoid (1.4, 0.6, 0.9) shaded with
# radial normals instead of its gradient, measured max 0.37 on the pixels both cover;
# the face-lit cube with averaged normals instead of face normals, measured max 0.34 off
# the single face value (Phong and Gouraud), where face normals are within FAR_LIGHT_TOL.
WRONG_NORMALS_MIN_DIFF = 0.1
BENT_NORMALS_MIN_DIFF = 0.05

# User shading models (tests/test_shading_models.py).  The tint model (a normal, three
# uniforms and a define, no lighting) on the GPU against its CPU twin, as
# np.allclose(..., atol=TINT_GPU_TOL) with allclose's default rtol of 1e-5 on top:
# float32 rounding of a normalize and three products, a few 6e-8 of values below 1.
# Measured 1.2e-7.
TINT_GPU_TOL = 1e-6
# The README's toon walk-through: a pixel on one of its levels k / u_bands is that exactly
# in float32 (k and u_bands = 4 small integers); the smoothstep between two levels spans
# a tenth of each band and puts its pixels up to half a level off.  Measured at 128x128:
# 88.1% of the covered pixels exactly on a level, 88.5% within 1e-3 (the test asks 75%).
ON_A_LEVEL_TOL = 1e-3

# The conformant-GPU emulator correctly rounded against the float32 pipeline, the same
# program: they differ where the pipeline's numba float32 exp, log and 1/sqrt round
# differently from the emulator's correctly rounded ones (an ULP or two, 1.2e-7 at 1),
# which the specular power multiplies.  Measured (24x24, the demos, blinn, two_lights and
# the colour cases, every model): 3.3e-7.
EMULATOR_NEAREST_TOL = 1e-6
