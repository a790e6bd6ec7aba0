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

# ---- Highlight classification and splitting (renderer/highlight.py) -------------------------

# Dense sampling used by the highlight twins: edge samples (t step 5e-5) and the barycentric
# grid for interior peaks (step 1/300). Enough to put a sampled maximum of f within ~1e-6 of
# the true one for the normals the tests draw (at most ~170 degrees apart).
HL_EDGE_SAMPLES = 20001
HL_INTERIOR_GRID = 300

# The true edge maximum (kernel) can sit below a sampled value only by rounding in the two
# normalizations and dot products: a few ulps of values <= 1.
HL_PEAK_ROUNDING_ATOL = 1e-12

# Kernel peak value vs METHOD.md's closed form sqrt(1 - (H.m)^2): the square root amplifies a
# rounding of (H.m)^2 near 1 to ~sqrt(eps) ~ 1.5e-8; 1e-7 keeps a margin over that.
HL_PEAK_CLOSED_FORM_ATOL = 1e-7

# Sampled maximum vs true maximum from above: f near its peak is quadratic, so the gap is
# <= |f''| dt^2 / 8 with dt = 5e-5, |f''| <= ~1e2 for normals <= 170 degrees apart: ~3e-8.
HL_PEAK_SAMPLING_ATOL = 1e-6

# The kernel finds Gouraud's worst edge error on 16 samples uniform in t, 16 uniform in arc
# angle and the lit side of the N.L = 0 cut, refined twice by 8 points (plus the exact peak); a
# narrow lobe between samples can be missed by a little. Measured worst over 3200 random edges
# drawn like the twin test's (shininess 1..1e4, point lights, two-sided, up to 169 degrees
# apart): 0.92 of the dense maximum; 0.85 leaves a margin.
HL_EDGE_SEARCH_RATIO = 0.85

# Decisions near the threshold are not compared between kernel and twin: within this relative
# band around q (or absolute 1e-6 for q ~ 0), the sampled and exact answers may legitimately
# fall on either side (the ratio above, sampling of t, rounding).
HL_DECISION_BAND = 0.15

# The kernel's reported error vs the twin's error evaluated at the kernel's own t: the same
# float64 formula, up to fastmath contraction and the pow() approximation (relative 1e-9 of
# the specular scale, amplified by shininess <= 1e4 through pow).
HL_ERROR_AT_T_ATOL = 1e-7

# Sum of piece areas vs parent area: each area is a cross product of differences of coordinates
# of magnitude R; rounding gives ~1e-15 R^2 per piece, times a few hundred pieces at most.
HL_AREA_RTOL = 1e-9

# Point-in-piece tests: barycentric coordinates computed in float64 by a least-squares solve in
# the parent's plane; 1e-9 is far above their rounding and far below any real gap or overlap.
HL_BARYCENTRIC_ATOL = 1e-9

# Quality bar (icosphere of 320 faces, shininess 200, q = 0.01, default depth): the largest
# |Gouraud - Phong| of the specular term after adaptive splitting. Measured 0.03 (unsplit:
# 0.9, paper: 0.9); 0.1 fails if any of the error-driven refinements regresses.
HL_ADAPTIVE_MAX_ERROR = 0.1

# ---- Adaptive method through the renderer (tests/test_adaptive_render.py) -------------------

# Pixels whose coverage may differ between the split and unsplit mesh, as a fraction of the
# covered pixels: new vertices lie exactly on the parent's edges in 3D, but are snapped to the
# 1/256-pixel grid after projection, which can move a silhouette edge by up to 1/512 px and
# flip a pixel centre lying that close to it. Interior edges are split identically from both
# sides, so they cannot open; 0.2% bounds the silhouette effect with margin.
WATERTIGHT_COVERAGE_DIFF = 0.002

# The bar: adaptive recovers at least 90% of Phong's peak where the paper misses it.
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
