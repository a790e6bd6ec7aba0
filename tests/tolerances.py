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
