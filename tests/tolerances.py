"""Every tolerance the tests use, in one place, each with why it is that value.

Sections may be appended by topic; never change a value without saying why here.
"""

# ---- Core: lighting, rasterization, images -------------------------------------------------

# Kernel lighting vs the numpy twin: both evaluate the same float64 formula; fastmath 'contract'
# (fused multiply-add) and 'afn' (approximate pow) may change the last few ulps, amplified by
# pow() with exponents up to ~1e3.
LIGHTING_RTOL = 1e-9
LIGHTING_ATOL = 1e-12

# The analytic quad (ka*Ia + kd*Il): the image is float32, so half an ulp of float32 at values
# near 1 (6e-8) plus barycentric rounding; 1e-6 leaves room for neither to hide a real error.
ANALYTIC_ATOL = 1e-6

# Gouraud vs Phong with flat normals: identical lighting at every point of a face when the
# normal is constant and the light directional and the viewer far; with a local viewer H varies
# across the face, so the images may differ by the change of the specular term across a face.
# Compared here with ks = 0 so the only difference is interpolation rounding (float32 output).
FLAT_NORMALS_ATOL = 2e-6

# ---- Highlight classification and splitting (gouraud.highlight) ----------------------------

# Dense sampling used by the highlight twins: edge samples (t step 5e-5). Enough to put a
# sampled maximum of f within ~1e-6 of the true one for the normals the tests draw (at most
# ~170 degrees apart).
HL_EDGE_SAMPLES = 20001

# The true edge maximum (kernel) can sit below a sampled value only by rounding in the two
# normalizations and dot products: a few ulps of values <= 1.
HL_PEAK_ROUNDING_ATOL = 1e-12

# Decisions near the threshold are not compared between kernel and twin: within this relative
# band around q (or absolute 1e-6 for q ~ 0), the sampled and exact answers may legitimately
# fall on either side (sampling of t, rounding).
HL_DECISION_BAND = 0.15

# Sum of piece areas vs parent area: each area is a cross product of differences of coordinates
# of magnitude R; rounding gives ~1e-15 R^2 per piece, times a few hundred pieces at most.
HL_AREA_RTOL = 1e-9

# Point-in-piece tests: barycentric coordinates computed in float64 by a least-squares solve in
# the parent's plane; 1e-9 is far above their rounding and far below any real gap or overlap.
HL_BARYCENTRIC_ATOL = 1e-9

# Quality bar (icosphere of 320 faces, shininess 200, q = 0.01, default depth): the largest
# |Gouraud - Phong| of the specular term after the adaptive refinement (unsplit and paper:
# about 0.9); 0.1 fails if the error-driven refinement regresses.
HL_ADAPTIVE_MAX_ERROR = 0.1

# ---- Adaptive method through the renderer (tests/test_adaptive_render.py) -------------------

# Pixels whose coverage may differ between the split and unsplit mesh, as a fraction of the
# covered pixels: new vertices lie exactly on the parent's edges in 3D, but are snapped to the
# 1/256-pixel grid after projection, which can move a silhouette edge by up to 1/512 px and
# flip a pixel centre lying that close to it. Interior edges are split identically from both
# sides, so they cannot open; 0.2% bounds the silhouette effect with margin.
WATERTIGHT_COVERAGE_DIFF = 0.002

# The bar: adaptive recovers at least 90% of Phong's peak where the paper misses it
# (hybrid, lit per pixel on the faces it flags, is held to it too).
PEAK_RECOVERY = 0.9
# "Missed": the method shows less than half of Phong's peak value.
PEAK_MISSED = 0.5

# The bar: adaptive's RMSE against Phong is at most 0.3x plain Gouraud's.
ACCURACY_RMSE_RATIO = 0.3

# "Never worse than plain Gouraud": strict. (Measured at the tests' 320x240 on every case; at
# 1920x1080 the cylinder, where adaptive splits a single rim edge, is 0.13% worse: see the
# issue note.)
NEVER_WORSE_RTOL = 0.0

# The 0.3x bar is about highlights Gouraud loses. Where Gouraud's specular RMSE against Phong is
# below this (linear units; about half an 8-bit step at mid-grey) it has lost none: the cube
# (flat normals, 0.00016) and the cylinder (highlight on its vertex columns, 0.0012), and the
# ratio of two near-zero errors says nothing. Every other case is 0.005 or more.
VISIBLE_SPECULAR_RMSE = 0.002

# ---- OpenGL peer (benchmarks/peer_gl.py, tests/test_peer_gl.py) -----------------------------

# Ours (float64 lighting, float32 image) vs GLSL on llvmpipe (float32 throughout), same scene,
# over pixels covered in both and on no silhouette. Measured (Mesa 22.3.6 llvmpipe): 105.8-106.5
# dB on the test's sphere and two-sided point-lit bowl, Phong and Gouraud alike (RMSE ~5e-6,
# max abs 8.5e-5), 101-112 dB on the benchmark's torus and 1.3M-triangle sphere. 80 dB is an
# RMSE of 1e-4, 1/40 of an 8-bit step: it passes any difference an 8-bit image could show and
# leaves room for a rewrite that interpolates in float32, while a shininess of 60 for 64 (the
# smallest wrong scene the test tries) measures 54 dB, 48 for 64 measures 40 dB and a one-sided
# back 9 dB.
PEER_GL_PSNR_DB = 80.0

# Pixels whose coverage differs between ours and GL, as a fraction of our covered pixels. Both
# snap vertices to 1/256 pixel and use a top-left-style fill rule; GL's is defined in its
# bottom-up window, so a pixel centre exactly on a silhouette edge may go either way. Measured
# 0 on every test and benchmark scene; 0.2% (as WATERTIGHT_COVERAGE_DIFF) bounds the silhouette
# effect. Off silhouettes no pixel may differ at all.
PEER_GL_COVERAGE_DIFF = 0.002

# Tile renderer against numpy references built from the visibility buffer (test_tiles.py):
# the buffer stores barycentrics as float32 (relative rounding 6e-8) and the image is float32;
# with colours below ~4 that bounds the difference near 1e-6, so 1e-5 leaves room without
# hiding a wrong vertex, side or light (those move pixels by > 1e-2).
TILE_COLOUR_ATOL = 1e-5

# ---- Float64 arithmetic, meshes, metrics ----------------------------------------------------

# A float64 result of order 1 against the same value computed another way (a normalized vector's
# norm, a normal, a midpoint, barycentrics summing to 1, a hand-computed decimal, one sum in
# another order): each operation rounds at ~1e-16 and tens of them stay below 1e-14; any real
# error (a wrong weight, term or index) is far above 1e-12.
FLOAT64_ATOL = 1e-12

# Sum of the four pieces' areas vs the parent's (uniform subdivision): cross products of
# coordinate differences of magnitude ~1, rounded at ~1e-16 each, summed over a few thousand
# faces.
SUBDIVIDE_AREA_RTOL = 1e-12

# Normals read from a file (text with about 6 significant digits, or float32 PLY) and normalized
# in float64: within ~1e-7 of the file's direction.
FILE_NORMAL_ATOL = 1e-6

# PSNR in dB (values 10-20) of hand-made images: float64 MSE through log10 rounds at ~1e-14 dB.
PSNR_DB_ATOL = 1e-9

# metrics.image_errors shares one difference image between the metrics; its means and maxima
# group the same float64 terms in another order than the single functions: ~1e-14 relative.
SHARED_WORK_RTOL = 1e-12

# ---- Images read back, the visibility buffer ------------------------------------------------

# A value read back from an 8-bit sRGB PNG: half a code step (the encode rounds to the nearest
# of 255), plus float32 rounding of the decode.
EIGHT_BIT_ATOL = 0.5 / 255 + 1e-6

# A value near 0.8 stored as half float (11-bit significand): rounded by at most 2.4e-4.
HALF_FLOAT_ATOL = 1e-3
# The norm of a unit normal stored as three half floats: each rounds by up to 2^-11 of itself,
# the norm by up to ~1e-3.
HALF_FLOAT_NORM_ATOL = 2e-3

# Error-map colours against their stops: float32 image values through the float64 sRGB curve
# (slope up to 12.92 times the 6e-8 float32 rounding).
ERROR_MAP_STOP_ATOL = 1e-6

# Depth and barycentrics are float32 in the visibility buffer: values on the edge of their range
# ([-1, 1], >= 0) overshoot it by rounding only (~6e-8).
VIS_FLOAT32_ATOL = 1e-6

# The rasterizer's barycentrics (corners snapped to 1/256 pixel) against the unsnapped
# triangle's: snapping moves a corner by up to 1/512 px, ~1e-4 of the test's 20-pixel triangle,
# amplified up to 4x by the perspective division (corner w 1 to 4).
SNAPPED_BARYCENTRIC_ATOL = 2e-3

# Coverage of a mesh mirrored by its transform (winding flipped with it) vs the mesh itself: the
# low-poly sphere is not mirror-symmetric, so its silhouette pixels differ; 2% of the covered
# pixels bounds that while a lost front side (culling the wrong faces) changes far more.
MIRROR_COVERAGE_RTOL = 0.02

# ---- Highlight twins: more float64 bounds (tests/test_highlight.py) -------------------------

# Absolute floor of the piece-area check, in units of R^2 (R the largest coordinate): pieces of
# near-zero area round at ~1e-16 R^2, so the relative HL_AREA_RTOL alone would be too tight.
HL_AREA_ATOL = 1e-15

# A piece with area below this times R^2 is a sliver (a split at t near 0 or 1): the
# least-squares barycentrics in its plane are ill-conditioned, so coverage is not sampled in it.
HL_DEGENERATE_AREA = 1e-12

# An output vertex on an input boundary edge (a split point at parameter t) lies within rounding
# (~1e-16 R) of the segment; 1e-9 tells on from off.
HL_ON_SEGMENT_ATOL = 1e-9

# HL_DECISION_BAND's absolute floor, for q ~ 0.
HL_DECISION_BAND_ABS = 1e-6

# Paper-mode edges whose sampled peak lies within this of a vertex (in t) are not compared: so
# close to a vertex the twin's grid (step 5e-5) and the kernel's T_EPS window may put the peak
# at the vertex (no split) or just inside the edge; 1e-3 is 20 grid steps.
HL_NEAR_VERTEX_T = 1e-3

# The specular kernel vs the twin where pow() underflows towards 0 and the relative test
# (LIGHTING_RTOL) says nothing: S <= 0.7 here, so 1e-15 is a few ulps.
HL_SPECULAR_ATOL = 1e-15

# Split points keep T_EPS = 1e-6 of the edge parameter from the corners: on the test triangle
# (edges >= 1.8) at least 1.8e-6 in space; 1e-7 leaves a margin and is far from 0.
HL_CORNER_GAP = 1e-7

# Splitting a copy scaled by 1e-6 or 1e6 and scaling back: the same faces (asserted exactly)
# and points equal up to rounding of the interpolation at the other scale.
HL_SCALE_INVARIANCE_ATOL = 1e-9

# ---- Conforming highlight refinement (renderer/highlight/refine.py, tests/test_refine.py) ---

# The estimate is a sample of the error function, so it may exceed the dense twin's maximum
# (a 200-step lattice, then 20x finer around its best point) only by what lies between the
# twin's points: at shininess <= 1000 on normals up to ~150 degrees apart, a few percent.
RF_ESTIMATE_ATOL = 0.05
# The estimate samples about a dozen points (peaks and the lattice of thirds); it must find at
# least this share of the dense maximum wherever the rejection test lets a face through.
RF_ESTIMATE_RATIO = 0.4
# The bar: the largest specular error against Phong over covered pixels away from
# silhouettes is at most 2 q.
RF_MAX_ERROR_IN_Q = 2.0
# ... with fewer than 8x the input triangles, or at most a few hundred for tiny inputs.
RF_TRIANGLE_FACTOR = 8
RF_TINY_INPUT_TRIANGLES = 400
# The bar for a flat floor under a point light: 90% of Phong's peak, <= 2,000 triangles.
RF_FLOOR_PEAK = 0.9
RF_FLOOR_TRIANGLES = 2000
