"""Gouraud's specular error over a whole face, estimated for the refinement (refine.py).

Conventions
-----------
- A face is three vertices with positions p_k and *Phong normals* nt_k: the unnormalised normal
  Phong interpolates at that point of the original (input) face. Input vertices have their unit
  normals; a vertex at the midpoint of a and b has nt = (nt_a + nt_b) / 2, so the interpolation
  of nt over any piece is exactly the interpolation over its input face, and a vertex's
  shading normal is unit(nt).
- For light j and material m: scale s = ks * max_rgb(radiance_j * specular_color_m). At
  barycentric b, Phong's value is s * max(0, unit(N(b)).H(p(b)))^n (0 where N.L <= 0) with
  N(b) = sum b_k nt_k, Gouraud's the b-mix of the three vertex values (each with its own H),
  error = |Phong - Gouraud|, summed over the lights; two-sided materials also with -N (the
  back side), the larger side counting.
- The estimate is the largest error over fixed samples: the highlight's peak inside the face
  (where unit(N(b)) is parallel to H(p(b)): the closed-form solution for H at the centroid,
  then for H at that point; for a flat face the mirror point of its plane, which is where H
  varying across the face puts a point light's or a local viewer's highlight), the peak
  along each edge (closed form likewise), and the barycentric lattice of thirds (the six
  edge points and the centroid).
- Before any sampling, a conservative bound rejects (light, side) pairs where no highlight can
  be: N.H over the face is at most cos(theta - alpha - beta), theta the angle from the
  normals' mean axis to H at the centroid, alpha the normals' cone half-angle, beta a bound on
  how far H turns over the face (its radius against the distances to the eye and a point
  light); below c_thr = (q / s)^(1/n) the error cannot exceed q. Every unbounded case
  (wide cones, grazing L + V, the eye or a light near the face) counts as a candidate.
"""
import numpy as np

from ..jit import njit, njit_inline, njit_no_nrt
from ..kernels.lighting import (LIGHT_DIRECTIONAL, LIGHT_KIND, LIGHT_RADIANCE, LIGHT_VECTOR,
                                MAT_KS, MAT_SHININESS, MAT_SPECULAR, MAT_TWO_SIDED, halfway,
                                specular_power_squaring, unit3)
from .refine_bound import MASK_LIGHTS, face_bound

LATTICE = 3
# The lattice's points inside the face or on its edges (not its vertices), and the centroid.
N_LATTICE = (LATTICE + 1) * (LATTICE + 2) // 2 - 3 + 1
# Peak searches: the closed-form peak for H at a first guess, then once more with H where
# that put it (H turns little across a face that is a candidate at all).
PEAK_ITERATIONS = 2
# ... and where it has not settled by then, up to PEAK_ITERATIONS_MAX in all while the point
# still moves by CONVERGED_MOVE or more (the iteration converges where H turns more slowly
# across the face than the normals do, as on nearly every face that is a candidate at all).
PEAK_ITERATIONS_MAX = 8
CONVERGED_MOVE = 1e-4
# ... settled when the second iteration moved it by less than SETTLED_MOVE (barycentric, |du| +
# |dv|); else (H turning about as fast across the face as the normals) Gauss-Newton
# (GN_ITERATIONS steps, finite differences of FD_STEP in barycentric units) takes over.
SETTLED_MOVE = 0.02
# An edge whose Phong normals are this close to parallel (sin^2 of their angle) has its peak
# set by H varying along it: a 1D search instead of the closed form.
FLAT_EDGE = 1e-6
# A face whose three Phong normals are this close to its plane's normal (sin^2 of the largest
# angle: 1e-6 rad, the rounding of normals written with 6 decimals) is flat-shaded: its mirror
# point is its peak, with no search (a search cost some 50 H evaluations per face).
PLANE_NORMALS = 1e-12
GN_ITERATIONS = 5
FD_STEP = 1e-6
# _edge_search starts from the best of t = i / EDGE_SEARCH_STEPS: a point light close to a
# flat face makes a peak narrower than quarters of an edge (the test's seed 1329692).
EDGE_SEARCH_STEPS = 8
# |unit(N) - H|^2 below which Gauss-Newton has reached the peak (N and H agree to ~1e-5 rad).
PEAK_MISMATCH2 = 1e-10


# ---------------------------------------------------------------------------------------------
# The lighting layout, in one place (kernels.lighting's material and light tables)
# ---------------------------------------------------------------------------------------------

def lighting_arrays(materials, lights, q):
    """The arrays the refinement kernels take, from the material and light tables
    (kernels.lighting MAT_* / LIGHT_* columns): (light_kind (L,) int32, light_vector (L, 3)
    float64, shininess (M,) float64, two_sided (M,) bool, scale (M, L) float64, cos_threshold
    (M, L) float64). cos_threshold: N.H below it keeps the light's error under q; +inf where
    scale <= q (the error is at most scale), -inf where n < 1e-6. (Jitted: numpy's per-call
    overhead on these few-element tables was ~50 us a frame; tests/naive_refine has the numpy
    twin.)"""
    return _lighting_tables(np.ascontiguousarray(materials, np.float64),
                            np.ascontiguousarray(lights, np.float64), float(q))


@njit
def _lighting_tables(materials, lights, q):
    """lighting_arrays' tables."""
    n_m, n_l = materials.shape[0], lights.shape[0]
    kind = np.empty(n_l, np.int32)
    vector = np.empty((n_l, 3))
    shininess = np.empty(n_m)
    two_sided = np.empty(n_m, np.bool_)
    scale = np.empty((n_m, n_l))
    cos_thr = np.empty((n_m, n_l))
    for j in range(lights.shape[0]):
        kind[j] = np.int32(lights[j, LIGHT_KIND])
        for c in range(3):
            vector[j, c] = lights[j, LIGHT_VECTOR + c]
    for m in range(materials.shape[0]):
        n = materials[m, MAT_SHININESS]
        shininess[m] = n
        two_sided[m] = materials[m, MAT_TWO_SIDED] != 0.0
        for j in range(lights.shape[0]):
            s = 0.0
            for c in range(3):
                s = max(s, lights[j, LIGHT_RADIANCE + c] * materials[m, MAT_SPECULAR + c])
            s *= materials[m, MAT_KS]
            scale[m, j] = s
            if not (s > q):
                cos_thr[m, j] = np.inf
            elif n < 1e-6:
                cos_thr[m, j] = -np.inf
            else:
                cos_thr[m, j] = (q / s) ** (1.0 / n) * (1.0 - 1e-9)
    return kind, vector, shininess, two_sided, scale, cos_thr


@njit_inline
def _halfway(S, E, px, py, pz):
    """(H, L) at p, as blinn_phong forms them."""
    if S[0] == LIGHT_DIRECTIONAL:
        lx, ly, lz = S[1], S[2], S[3]
    else:
        lx, ly, lz = unit3(S[1] - px, S[2] - py, S[3] - pz)
    vx, vy, vz = unit3(E[0] - px, E[1] - py, E[2] - pz)
    hx, hy, hz = halfway(lx, ly, lz, vx, vy, vz)
    return hx, hy, hz, lx, ly, lz


@njit
def _spec(scale, n_exp, nx, ny, nz, hx, hy, hz, lx, ly, lz):
    """S for unit normal n (0 where N.L <= 0), as blinn_phong lights it."""
    if nx * lx + ny * ly + nz * lz <= 0.0:
        return 0.0
    return scale * specular_power_squaring(nx * hx + ny * hy + nz * hz, n_exp)


# ---------------------------------------------------------------------------------------------
# Sampling
# ---------------------------------------------------------------------------------------------

# The face, the eye and a light travel as tuples of floats (values: no reference counting on
# the many small calls): P = (p0, p1, p2) and T = (nt0, nt1, nt2) flattened to 9 floats,
# E = the eye (3), S = (kind, vector) of one light (4).

@njit
def _point(P, T, u, v):
    """Position and unnormalised Phong normal at barycentric (1 - u - v, u, v)."""
    w = 1.0 - u - v
    return (w * P[0] + u * P[3] + v * P[6], w * P[1] + u * P[4] + v * P[7],
            w * P[2] + u * P[5] + v * P[8], w * T[0] + u * T[3] + v * T[6],
            w * T[1] + u * T[4] + v * T[7], w * T[2] + u * T[5] + v * T[8])


@njit
def _solve_peak(T, hx, hy, hz):
    """(u, v, ok): barycentrics, inside the face or not, where the interpolated Phong normal is
    parallel to H (Cramer: H = sum beta_k nt_k, b = beta / sum beta); ok is False where the
    normals are too close to coplanar to say, or for the minimum (-H)."""
    c12x = T[4] * T[8] - T[5] * T[7]
    c12y = T[5] * T[6] - T[3] * T[8]
    c12z = T[3] * T[7] - T[4] * T[6]
    c20x = T[7] * T[2] - T[8] * T[1]
    c20y = T[8] * T[0] - T[6] * T[2]
    c20z = T[6] * T[1] - T[7] * T[0]
    c01x = T[1] * T[5] - T[2] * T[4]
    c01y = T[2] * T[3] - T[0] * T[5]
    c01z = T[0] * T[4] - T[1] * T[3]
    det = T[0] * c12x + T[1] * c12y + T[2] * c12z
    size = (np.sqrt(T[0] * T[0] + T[1] * T[1] + T[2] * T[2])
            * np.sqrt(T[3] * T[3] + T[4] * T[4] + T[5] * T[5])
            * np.sqrt(T[6] * T[6] + T[7] * T[7] + T[8] * T[8]))
    if not (abs(det) > 1e-9 * size):
        return -1.0, -1.0, False
    b0 = (hx * c12x + hy * c12y + hz * c12z) / det
    b1 = (hx * c20x + hy * c20y + hz * c20z) / det
    b2 = (hx * c01x + hy * c01y + hz * c01z) / det
    total = b0 + b1 + b2
    if not (total > 0.0 and total < np.inf):
        return -1.0, -1.0, False
    return b1 / total, b2 / total, True


@njit_inline
def _plane_normal(P):
    """Unit normal of face P's plane (right-handed in its vertex order; 0 if degenerate)."""
    ux, uy, uz = P[3] - P[0], P[4] - P[1], P[5] - P[2]
    vx, vy, vz = P[6] - P[0], P[7] - P[1], P[8] - P[2]
    return unit3(uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx)


@njit
def _mirror_peak(P, T, E, S, sg):
    """Barycentric (u, v) of a flat face's mirror point (H parallel to the plane's normal:
    the eye reflected in the plane, joined to a point light; for a directional light the
    point whose view direction mirrors L), or (-1, -1) outside the face or where the light and
    the eye are not both on the lit side."""
    nx, ny, nz = _plane_normal(P)
    if sg * (nx * (T[0] + T[3] + T[6]) + ny * (T[1] + T[4] + T[7])
             + nz * (T[2] + T[5] + T[8])) < 0.0:
        nx, ny, nz = -nx, -ny, -nz
    d_eye = (E[0] - P[0]) * nx + (E[1] - P[1]) * ny + (E[2] - P[2]) * nz
    if S[0] == LIGHT_DIRECTIONAL:
        d_l = S[1] * nx + S[2] * ny + S[3] * nz
        if not (d_l > 0.0 and d_eye > 0.0):
            return -1.0, -1.0
        k = d_eye / d_l
        qx = E[0] - k * (2.0 * d_l * nx - S[1])
        qy = E[1] - k * (2.0 * d_l * ny - S[2])
        qz = E[2] - k * (2.0 * d_l * nz - S[3])
    else:
        d_l = (S[1] - P[0]) * nx + (S[2] - P[1]) * ny + (S[3] - P[2]) * nz
        if not (d_l > 0.0 and d_eye > 0.0):
            return -1.0, -1.0
        k = d_l / (d_l + d_eye)
        qx = S[1] + k * (E[0] - 2.0 * d_eye * nx - S[1])
        qy = S[2] + k * (E[1] - 2.0 * d_eye * ny - S[2])
        qz = S[3] + k * (E[2] - 2.0 * d_eye * nz - S[3])
    u, v, ok = _plane_barycentrics(P, qx, qy, qz)
    if ok and u >= 0.0 and v >= 0.0 and u + v <= 1.0:
        return u, v
    return -1.0, -1.0


@njit
def _plane_normals(P, T):
    """Whether all three Phong normals are parallel (either way) to the face's plane normal
    within PLANE_NORMALS (a degenerate face counts as such: it has no interior)."""
    nx, ny, nz = _plane_normal(P)
    for k in range(3):
        tx, ty, tz = unit3(T[3 * k], T[3 * k + 1], T[3 * k + 2])
        cx = ty * nz - tz * ny
        cy = tz * nx - tx * nz
        cz = tx * ny - ty * nx
        if not (cx * cx + cy * cy + cz * cz < PLANE_NORMALS):
            return False
    return True


@njit
def _mismatch(P, T, E, S, sg, u, v):
    """unit(N(b)) - sg H(p(b)): zero at the highlight's peak."""
    px, py, pz, nx, ny, nz = _point(P, T, u, v)
    hx, hy, hz, _, _, _ = _halfway(S, E, px, py, pz)
    nx, ny, nz = unit3(nx, ny, nz)
    return nx - sg * hx, ny - sg * hy, nz - sg * hz


@njit
def _gauss_newton_peak(P, T, E, S, sg):
    """The peak as the zero of _mismatch, by Gauss-Newton on finite differences, steps limited
    to the face's size: for faces where H turns about as fast across the face as the normals
    do, and the closed form alone does not settle. A close point light or eye can give
    _mismatch several stationary points, and the iteration from the centroid can leave the
    face although the peak is inside (a large face near a light: the test's seed 960187):
    unless it ends on a zero of the mismatch, it also starts from the middle of each corner's
    third and, for a point light, from its foot on the face (a light close to the face makes a
    spike there: the test's seed 1329692), and keeps the point where N.H is largest."""
    best_u, best_v, best_c = -1.0, -1.0, -np.inf
    for start in range(5):
        u0 = 1.0 / 3.0 if start == 0 else (2.0 / 3.0 if start == 2 else 1.0 / 6.0)
        v0 = 1.0 / 3.0 if start == 0 else (2.0 / 3.0 if start == 3 else 1.0 / 6.0)
        if start == 4:
            if S[0] == LIGHT_DIRECTIONAL:
                break
            u0, v0 = _foot(P, S[1], S[2], S[3])
        u, v = _gauss_newton_from(P, T, E, S, sg, u0, v0)
        if u >= 0.0:
            fx, fy, fz = _mismatch(P, T, E, S, sg, u, v)
            if start == 0 and fx * fx + fy * fy + fz * fz < PEAK_MISMATCH2:
                return u, v  # a zero of the mismatch: the peak
            c = _cos_nh(P, T, E, S, sg, u, v)
            if c > best_c:
                best_u, best_v, best_c = u, v, c
    return best_u, best_v


@njit
def _foot(P, x, y, z):
    """Barycentric (u, v) of the point of face P nearest to (x, y, z)'s projection on its plane,
    clamped into the face (the centroid for a degenerate face)."""
    u, v, ok = _plane_barycentrics(P, x, y, z)
    if not ok:
        return 1.0 / 3.0, 1.0 / 3.0
    u = min(max(u, 0.0), 1.0)
    return u, min(max(v, 0.0), 1.0 - u)


@njit
def _plane_barycentrics(P, x, y, z):
    """(u, v, ok): barycentrics of (x, y, z)'s projection on the plane of face P (the 2 x 2 Gram
    system); ok is False for a degenerate face."""
    ux, uy, uz = P[3] - P[0], P[4] - P[1], P[5] - P[2]
    vx, vy, vz = P[6] - P[0], P[7] - P[1], P[8] - P[2]
    wx, wy, wz = x - P[0], y - P[1], z - P[2]
    g11 = ux * ux + uy * uy + uz * uz
    g12 = ux * vx + uy * vy + uz * vz
    g22 = vx * vx + vy * vy + vz * vz
    r1 = wx * ux + wy * uy + wz * uz
    r2 = wx * vx + wy * vy + wz * vz
    det = g11 * g22 - g12 * g12
    if not (det > 0.0):
        return -1.0, -1.0, False
    return (g22 * r1 - g12 * r2) / det, (g11 * r2 - g12 * r1) / det, True


@njit
def _gauss_newton_from(P, T, E, S, sg, u, v):
    """_gauss_newton_peak's iteration from (u, v): the point inside the face or (-1, -1)."""
    for _ in range(GN_ITERATIONS):
        fx, fy, fz = _mismatch(P, T, E, S, sg, u, v)
        ax, ay, az = _mismatch(P, T, E, S, sg, u + FD_STEP, v)
        bx, by, bz = _mismatch(P, T, E, S, sg, u, v + FD_STEP)
        ax, ay, az = (ax - fx) / FD_STEP, (ay - fy) / FD_STEP, (az - fz) / FD_STEP
        bx, by, bz = (bx - fx) / FD_STEP, (by - fy) / FD_STEP, (bz - fz) / FD_STEP
        j11 = ax * ax + ay * ay + az * az
        j12 = ax * bx + ay * by + az * bz
        j22 = bx * bx + by * by + bz * bz
        g1 = ax * fx + ay * fy + az * fz
        g2 = bx * fx + by * fy + bz * fz
        det = j11 * j22 - j12 * j12
        if not (det > 1e-24 * (j11 + j22) * (j11 + j22) and det < np.inf):
            break
        du = -(j22 * g1 - j12 * g2) / det
        dv = -(j11 * g2 - j12 * g1) / det
        step = abs(du) + abs(dv)
        if step > 1.0:
            du, dv = du / step, dv / step
        u += du
        v += dv
        if not (abs(u) + abs(v) < 4.0):
            break
    if u >= 0.0 and v >= 0.0 and u + v <= 1.0:
        return u, v
    return -1.0, -1.0


@njit_inline
def _clamped(u, v):
    """(u, v) moved into the face: negative barycentrics to 0, then scaled onto u + v <= 1."""
    u = max(u, 0.0)
    v = max(v, 0.0)
    total = u + v
    if total > 1.0:
        return u / total, v / total
    return u, v


@njit
def _interior_peak(P, T, E, S, sg):
    """(u, v) of the highlight's peak inside the face for one light and side sg, or (-1, -1):
    the Cramer solution with H at the centroid, then with H at that point (clamped into the
    face), iterated while it moves; where that does not settle (H turning about as fast
    across the face as the normals), Gauss-Newton; where the normals are (nearly) coplanar,
    the mirror point of the face's plane."""
    u = 1.0 / 3.0
    v = 1.0 / 3.0
    moved = 0.0
    for it in range(PEAK_ITERATIONS_MAX):
        # H where the face is nearest the last solution: a peak far outside the face then
        # settles at once (H beyond the face's extrapolated positions would keep it moving).
        cu, cv = _clamped(u, v)
        px, py, pz, _, _, _ = _point(P, T, cu, cv)
        hx, hy, hz, _, _, _ = _halfway(S, E, px, py, pz)
        u_new, v_new, ok = _solve_peak(T, sg * hx, sg * hy, sg * hz)
        if not ok:
            # (Nearly) equal normals: H varying makes the peak. The mirror point is exact where
            # the normal is the plane's; Gauss-Newton covers normals tilted from it.
            # Where the shading normal is not the plane's, the mirror point is only a start:
            # keep whichever of it and Gauss-Newton's point has the larger N.H.
            u, v = _mirror_peak(P, T, E, S, sg)
            if _plane_normals(P, T):
                # N is the plane's all over the face: N.H is largest where H is N, the mirror
                # point; where that lies outside, on the edges (searched there).
                return u, v
            gu, gv = _gauss_newton_peak(P, T, E, S, sg)
            if u < 0.0 or (gu >= 0.0 and _cos_nh(P, T, E, S, sg, gu, gv)
                           > _cos_nh(P, T, E, S, sg, u, v)):
                return gu, gv
            return u, v
        nu, nv = _clamped(u_new, v_new)
        moved = abs(nu - cu) + abs(nv - cv)
        u = u_new
        v = v_new
        if it + 1 == PEAK_ITERATIONS and moved < SETTLED_MOVE:
            # H changes too little across the face to move the peak much: where the closed
            # form put it is the answer (outside, the edges and the lattice cover the face).
            return (u, v) if (u >= 0.0 and v >= 0.0 and u + v <= 1.0) else (-1.0, -1.0)
        if it + 1 > PEAK_ITERATIONS and moved < CONVERGED_MOVE:
            break
    if moved < CONVERGED_MOVE and u >= 0.0 and v >= 0.0 and u + v <= 1.0:
        # The iteration settled on a zero of the mismatch inside the face: the peak, which
        # Gauss-Newton's first start would also reach (at some 15 times the cost).
        return u, v
    return _gauss_newton_peak(P, T, E, S, sg)


@njit
def _edge_peak(P, T, E, S, sg, k):
    """Parameter t in (0, 1) of the largest N.H along edge k (v_k -> v_{k+1}) for one light and
    side, or -1: the projection of H on the plane of the two Phong normals A, B lies between
    them (x, y > 0 in H ~ x A + y B), t = y / (x + y), else at the end it passes; H at the
    midpoint, then twice at the point found."""
    k1 = (k + 1) % 3
    ax, ay, az = T[3 * k], T[3 * k + 1], T[3 * k + 2]
    bx, by, bz = T[3 * k1], T[3 * k1 + 1], T[3 * k1 + 2]
    aa = ax * ax + ay * ay + az * az
    bb = bx * bx + by * by + bz * bz
    ab = ax * bx + ay * by + az * bz
    t = 0.5
    t_old = 0.5
    for _ in range(PEAK_ITERATIONS + 1):
        px = P[3 * k] + t * (P[3 * k1] - P[3 * k])
        py = P[3 * k + 1] + t * (P[3 * k1 + 1] - P[3 * k + 1])
        pz = P[3 * k + 2] + t * (P[3 * k1 + 2] - P[3 * k + 2])
        hx, hy, hz, _, _, _ = _halfway(S, E, px, py, pz)
        h_a = sg * (ax * hx + ay * hy + az * hz)
        h_b = sg * (bx * hx + by * hy + bz * hz)
        x = bb * h_a - ab * h_b
        y = aa * h_b - ab * h_a
        if aa * bb - ab * ab < FLAT_EDGE * aa * bb:
            return _edge_search(P, T, E, S, sg, k)
        # Beyond an end (x or y <= 0) the peak for this H is that end; H there may move it
        # back inside.
        t_old = t
        t = 1.0 if not (x > 0.0) else (0.0 if not (y > 0.0) else y / (x + y))
    if abs(t - t_old) > 1e-2:
        return _edge_search(P, T, E, S, sg, k)  # H turns too fast along the edge to settle
    return t if 0.0 < t < 1.0 else -1.0


@njit
def _cos_nh(P, T, E, S, sg, u, v):
    """sg unit(N).H at (u, v): what the peak searches maximise."""
    px, py, pz, nx, ny, nz = _point(P, T, u, v)
    hx, hy, hz, _, _, _ = _halfway(S, E, px, py, pz)
    nx, ny, nz = unit3(nx, ny, nz)
    return sg * (nx * hx + ny * hy + nz * hz)


@njit
def _edge_search(P, T, E, S, sg, k):
    """t of the largest N.H along edge k where H varying along it makes the peak (normals
    (nearly) equal, or H turning faster than they do): the best of t = i / EDGE_SEARCH_STEPS, then Newton steps on finite
    differences."""
    k1 = (k + 1) % 3
    ua = 1.0 if k == 1 else 0.0
    va = 1.0 if k == 2 else 0.0
    ub = 1.0 if k1 == 1 else 0.0
    vb = 1.0 if k1 == 2 else 0.0
    t = 0.5
    best = -np.inf
    for i in range(1, EDGE_SEARCH_STEPS):
        s = i / EDGE_SEARCH_STEPS
        f = _cos_nh(P, T, E, S, sg, ua + s * (ub - ua), va + s * (vb - va))
        if f > best:
            best = f
            t = s
    h = 1e-4
    for _ in range(3):
        f0 = _cos_nh(P, T, E, S, sg, ua + t * (ub - ua), va + t * (vb - va))
        fp = _cos_nh(P, T, E, S, sg, ua + (t + h) * (ub - ua), va + (t + h) * (vb - va))
        fm = _cos_nh(P, T, E, S, sg, ua + (t - h) * (ub - ua), va + (t - h) * (vb - va))
        d2 = (fp - 2.0 * f0 + fm) / (h * h)
        if not (d2 < 0.0):
            break
        t = min(max(t - (fp - fm) / (2.0 * h) / d2, 0.0), 1.0)
    return t


@njit_no_nrt
def face_error(p, nt, i0, i1, i2, m, light_kind, light_vector, shininess, two_sided, scale,
               cos_thr, eye, stop, model, work):
    """Estimated largest |Phong - Gouraud| of the specular term over face (i0, i1, i2) of
    material m (module docstring); returns as soon as the estimate exceeds `stop` (inf: the
    full estimate). 0 where the rejection test rules every light out. model: a
    (1, model_width(L)) scratch row for the quick form; work: estimate_work(L) floats of
    scratch for the full one."""
    mask, _, quadratic = face_bound(p, nt, i0, i1, i2, m, light_kind, light_vector, shininess,
                                    two_sided, scale, cos_thr, eye)
    if mask == 0 and light_kind.shape[0] <= MASK_LIGHTS:
        return 0.0
    if quadratic:
        return _quick_estimate(p, nt, i0, i1, i2, m, mask, light_kind, light_vector, shininess,
                               two_sided, scale, eye, model, 0)
    return _estimate(p, nt, i0, i1, i2, m, mask, light_kind, light_vector, shininess,
                     two_sided, scale, eye, stop, work)


@njit_no_nrt
def face_over(p, nt, i0, i1, i2, m, light_kind, light_vector, shininess, two_sided, scale,
              cos_thr, eye, q, model, row, work):
    """(over, state): whether face (i0, i1, i2)'s estimated error exceeds q, the refinement's
    decision (never where refine_bound's bound is <= q, else estimate_over), and what that
    says of its pieces (MODEL_*: QUADRATIC where model[row] now holds its quadratic model).
    (A call without the runtime, not inlined at Numba's IR level: inlined, the bound and the
    estimates were typed again at every call site, and the decision loop alone took 25 s of a
    cold adaptive start.)"""
    mask, bound, quadratic = face_bound(p, nt, i0, i1, i2, m, light_kind, light_vector,
                                        shininess, two_sided, scale, cos_thr, eye)
    if not bound > q:
        return False, MODEL_QUIET
    over = estimate_over(p, nt, i0, i1, i2, m, mask, quadratic, light_kind, light_vector,
                         shininess, two_sided, scale, eye, q, model, row, work)
    return over, MODEL_QUADRATIC if quadratic else MODEL_NONE


@njit_no_nrt
def estimate_over(p, nt, i0, i1, i2, m, mask, quadratic, light_kind, light_vector, shininess,
                  two_sided, scale, eye, q, model, row, work):
    """Whether face_error's estimate exceeds q, given face_bound's mask and quadratic (then
    also writing the face's quadratic model to model[row]); work: estimate_work(L) floats."""
    if quadratic:
        return _quick_estimate(p, nt, i0, i1, i2, m, mask, light_kind, light_vector, shininess,
                               two_sided, scale, eye, model, row) > q
    return _estimate(p, nt, i0, i1, i2, m, mask, light_kind, light_vector, shininess,
                     two_sided, scale, eye, q, work) > q


@njit_inline
def _face_values(p, nt, i0, i1, i2, eye):
    """The face and the eye as tuples of floats (the sampling's P, T, E)."""
    return ((p[i0, 0], p[i0, 1], p[i0, 2], p[i1, 0], p[i1, 1], p[i1, 2], p[i2, 0], p[i2, 1],
             p[i2, 2]),
            (nt[i0, 0], nt[i0, 1], nt[i0, 2], nt[i1, 0], nt[i1, 1], nt[i1, 2], nt[i2, 0],
             nt[i2, 1], nt[i2, 2]),
            (eye[0], eye[1], eye[2]))


@njit
def estimate_work(n_lights):
    """Length of _estimate's scratch for n_lights lights: the vertex values, then the sample
    points' u and v."""
    return 6 * n_lights + 2 * (8 * n_lights + N_LATTICE)


# The estimates run once per face decision, taking a dozen arrays: without Numba's reference
# counting (no allocation inside, scratch from the caller), as counting every argument on
# entry and exit cost about a fifth of the whole split.
@njit_no_nrt
def _estimate(p, nt, i0, i1, i2, m, mask, light_kind, light_vector, shininess, two_sided,
              scale, eye, stop, work):
    """face_error's samples, for the (light, side) pairs in mask: the peaks first (where the
    error is likeliest to exceed stop), then the lattice. work: estimate_work(L) floats."""
    n_l = light_kind.shape[0]
    n_sides = 2 if two_sided[m] else 1
    P, T, E = _face_values(p, nt, i0, i1, i2, eye)
    n_exp = shininess[m]

    # Vertex values, as Gouraud lights them (unit normals, H at each vertex).
    n_points = 8 * n_l + N_LATTICE  # 4 peaks per (light, side)
    vertex_s = work[:6 * n_l]
    su = work[6 * n_l:6 * n_l + n_points]
    sv = work[6 * n_l + n_points:6 * n_l + 2 * n_points]
    vertex_s[:] = 0.0
    for k in range(3):
        nx, ny, nz = unit3(T[3 * k], T[3 * k + 1], T[3 * k + 2])
        for j in range(n_l):
            S = (float(light_kind[j]), light_vector[j, 0], light_vector[j, 1],
                 light_vector[j, 2])
            hx, hy, hz, lx, ly, lz = _halfway(S, E, P[3 * k], P[3 * k + 1], P[3 * k + 2])
            for side in range(n_sides):
                sg = 1.0 if side == 0 else -1.0
                vertex_s[6 * j + 3 * side + k] = _spec(scale[m, j], n_exp, sg * nx, sg * ny,
                                                       sg * nz, hx, hy, hz, lx, ly, lz)

    # Sample points: per candidate (light, side) its interior peak and three edge peaks, then
    # the lattice (vertices excluded: the error is 0 there) and the centroid.
    n_s = 0
    for j in range(n_l):
        S = (float(light_kind[j]), light_vector[j, 0], light_vector[j, 1], light_vector[j, 2])
        for side in range(n_sides):
            if j < MASK_LIGHTS and not (mask >> (2 * j + side)) & 1:
                continue
            sg = 1.0 if side == 0 else -1.0
            u, v = _interior_peak(P, T, E, S, sg)
            if u >= 0.0:
                su[n_s] = u
                sv[n_s] = v
                n_s += 1
            for k in range(3):
                t = _edge_peak(P, T, E, S, sg, k)
                if t >= 0.0:
                    # Vertex k at (u, v) = (0, 0), (1, 0), (0, 1) for k = 0, 1, 2.
                    k1 = (k + 1) % 3
                    su[n_s] = (1.0 - t) * (k == 1) + t * (k1 == 1)
                    sv[n_s] = (1.0 - t) * (k == 2) + t * (k1 == 2)
                    n_s += 1
    for a in range(LATTICE + 1):
        for b in range(LATTICE + 1 - a):
            if not ((a == 0 and b == 0) or a == LATTICE or b == LATTICE):
                su[n_s] = a / LATTICE
                sv[n_s] = b / LATTICE
                n_s += 1
    if LATTICE % 3 != 0:
        su[n_s] = 1.0 / 3.0
        sv[n_s] = 1.0 / 3.0
        n_s += 1

    # The error at each: per side the sum over candidate lights of |Phong - Gouraud|.
    best = 0.0
    for i in range(n_s):
        u = su[i]
        v = sv[i]
        w = 1.0 - u - v
        px, py, pz, nx, ny, nz = _point(P, T, u, v)
        nx, ny, nz = unit3(nx, ny, nz)
        for side in range(n_sides):
            sg = 1.0 if side == 0 else -1.0
            total = 0.0
            for j in range(n_l):
                if j < MASK_LIGHTS and not (mask >> (2 * j + side)) & 1:
                    continue
                S = (float(light_kind[j]), light_vector[j, 0], light_vector[j, 1],
                     light_vector[j, 2])
                hx, hy, hz, lx, ly, lz = _halfway(S, E, px, py, pz)
                phong = _spec(scale[m, j], n_exp, sg * nx, sg * ny, sg * nz, hx, hy, hz, lx,
                              ly, lz)
                o = 6 * j + 3 * side
                total += abs(phong - (w * vertex_s[o] + u * vertex_s[o + 1]
                                      + v * vertex_s[o + 2]))
            best = max(best, total)
        if best > stop:
            return best
    return best


# What a decided face says of its pieces (refine.py keeps one per face record):
# NONE: nothing, each piece is estimated afresh; QUIET: its bound is <= q, and a piece's error
# is below its parent's bound (a piece's normals lie in the parent's cone and its points in
# the parent's ball, so every term of the bound is at most the parent's), so no piece requests
# a split; QUADRATIC: the pieces are decided from the face's quadratic model.
MODEL_NONE = 0
MODEL_QUADRATIC = 1
MODEL_QUIET = 2

# A face's quadratic model: per (light j, side) the bump's values at its edge midpoints
# (e01, e12, e20) at columns 6 j + 3 side + (0, 1, 2); zeros for pairs the mask rules out.
# Phong's value being nearly quadratic over such a face, the model also gives Gouraud's error
# over any piece of it (piece_model_error, from the piece's corners in the face's barycentrics):
# the refinement decides a modelled face's pieces from it, with no new samples, as deciding
# the depth a face needs in one go. The pieces keep their corners, not models of their own: a
# row is 6 floats per light, and with many lights copying rows to every piece (memory written
# afresh in every split) cost more than the decisions.

@njit
def model_width(n_lights):
    """Columns of a model row for n_lights lights (at least 1)."""
    return max(1, 6 * min(n_lights, MASK_LIGHTS))


@njit_no_nrt
def _quick_estimate(p, nt, i0, i1, i2, m, mask, light_kind, light_vector, shininess,
                    two_sided, scale, eye, model, row):
    """face_error for a face small against its highlight (refine_bound's `quadratic`): Phong's
    value is nearly quadratic over it, so Gouraud's error is the quadratic bump that vanishes at
    the vertices, fixed by its values e_k at the edge midpoints; its largest magnitude over the
    face (_bump_max), summed over the candidate lights, the larger side counting
    (model_error). Writes the face's model to model[row]."""
    n_l = light_kind.shape[0]
    n_sides = 2 if two_sided[m] else 1
    P, T, E = _face_values(p, nt, i0, i1, i2, eye)
    n_exp = shininess[m]
    for c in range(model.shape[1]):
        model[row, c] = 0.0
    for side in range(n_sides):
        sg = 1.0 if side == 0 else -1.0
        for j in range(n_l):
            if not (mask >> (2 * j + side)) & 1:
                continue
            S = (float(light_kind[j]), light_vector[j, 0], light_vector[j, 1],
                 light_vector[j, 2])
            s = scale[m, j]
            f0 = _value(P, T, E, S, s, n_exp, sg, 0.0, 0.0)
            f1 = _value(P, T, E, S, s, n_exp, sg, 1.0, 0.0)
            f2 = _value(P, T, E, S, s, n_exp, sg, 0.0, 1.0)
            o = 6 * j + 3 * side
            model[row, o] = _value(P, T, E, S, s, n_exp, sg, 0.5, 0.0) - 0.5 * (f0 + f1)
            model[row, o + 1] = _value(P, T, E, S, s, n_exp, sg, 0.5, 0.5) - 0.5 * (f1 + f2)
            model[row, o + 2] = _value(P, T, E, S, s, n_exp, sg, 0.0, 0.5) - 0.5 * (f2 + f0)
    return model_error(model, row, n_sides)


@njit_inline
def model_error(model, row, n_sides):
    """The error a model row gives: per side the sum over lights of _bump_max, the larger
    side."""
    best = 0.0
    for side in range(n_sides):
        total = 0.0
        for o in range(3 * side, model.shape[1] - 2, 6):
            total += _bump_max(model[row, o], model[row, o + 1], model[row, o + 2])
        best = max(best, total)
    return best


@njit_inline
def _model_at(e01, e12, e20, d0, d2):
    """The bump's midpoint value on a segment of barycentric direction d = (d0, -d0 - d2, d2)
    of the face: -(1/8) d^T A d for the quadratic's form A, which e01, e12, e20 (d = v1 - v0,
    v2 - v1, v0 - v2) fix. With d = a (v1 - v0) + b (v2 - v1): a = -d0, b = d2."""
    a = -d0
    b = d2
    return a * a * e01 + b * b * e12 + a * b * (e20 - e01 - e12)


@njit_inline
def piece_model_error(model, row, corners, piece, n_sides):
    """model_error of the piece of model row `row`'s face whose corners a, b, c lie at
    barycentrics corners[piece] = (a0, a2, b0, b2, c0, c2) of that face (components 0 and 2;
    piece edges a-b, b-c, c-a): the bump's values at the piece's edge midpoints are
    _model_at of the face's along the edges' directions."""
    a0, a2 = corners[piece, 0], corners[piece, 1]
    b0, b2 = corners[piece, 2], corners[piece, 3]
    c0, c2 = corners[piece, 4], corners[piece, 5]
    best = 0.0
    for side in range(n_sides):
        total = 0.0
        for o in range(3 * side, model.shape[1] - 2, 6):
            e01 = model[row, o]
            e12 = model[row, o + 1]
            e20 = model[row, o + 2]
            if e01 == 0.0 and e12 == 0.0 and e20 == 0.0:
                continue  # a pair the face's mask ruled out
            total += _bump_max(_model_at(e01, e12, e20, b0 - a0, b2 - a2),
                               _model_at(e01, e12, e20, c0 - b0, c2 - b2),
                               _model_at(e01, e12, e20, a0 - c0, a2 - c2))
        best = max(best, total)
    return best


@njit_inline
def own_corners(corners, piece):
    """corners[piece] = a face's own corners in its barycentrics (b0, b2): (1, 0), (0, 0),
    (0, 1)."""
    corners[piece, 0] = 1.0
    corners[piece, 1] = 0.0
    corners[piece, 2] = 0.0
    corners[piece, 3] = 0.0
    corners[piece, 4] = 0.0
    corners[piece, 5] = 1.0


@njit_inline
def piece_corners(corners, parent, piece, a0, a2, b0, b2, c0, c2):
    """corners[piece] = the corners of parent's piece with corners at barycentrics a, b, c of
    the parent (components 0 and 2), in the frame of corners[parent] (the modelled face's):
    each a mix of the parent's corners by its barycentrics (multiples of 1/2: exact)."""
    p0, p2 = corners[parent, 0], corners[parent, 1]
    q0, q2 = corners[parent, 2], corners[parent, 3]
    r0, r2 = corners[parent, 4], corners[parent, 5]
    for k in range(3):
        w0 = a0 if k == 0 else (b0 if k == 1 else c0)
        w2 = a2 if k == 0 else (b2 if k == 1 else c2)
        w1 = 1.0 - w0 - w2
        corners[piece, 2 * k] = w0 * p0 + w1 * q0 + w2 * r0
        corners[piece, 2 * k + 1] = w0 * p2 + w1 * q2 + w2 * r2


@njit_inline
def _value(P, T, E, S, s, n_exp, sg, u, v):
    """Phong's specular value at barycentric (1 - u - v, u, v) for one light and side (at a
    vertex: Gouraud's value there)."""
    px, py, pz, nx, ny, nz = _point(P, T, u, v)
    nx, ny, nz = unit3(nx, ny, nz)
    hx, hy, hz, lx, ly, lz = _halfway(S, E, px, py, pz)
    return _spec(s, n_exp, sg * nx, sg * ny, sg * nz, hx, hy, hz, lx, ly, lz)


@njit_inline
def _bump_max(e01, e12, e20):
    """max |Q| over the face of Q(b) = 4 (e01 b0 b1 + e12 b1 b2 + e20 b2 b0), the quadratic
    that vanishes at the vertices and is e_k at edge k's midpoint: the largest |e_k|, or the
    stationary point of Q on the face where it lies inside (Q = b^T A b, A b = mu 1 there,
    b_k = w_k / W and Q = D / W with x, y, z = 2 e01, 2 e12, 2 e20, D = 2 x y z)."""
    x = 2.0 * e01
    y = 2.0 * e12
    z = 2.0 * e20
    best = max(abs(e01), max(abs(e12), abs(e20)))
    w0 = y * (x + z - y)
    w1 = z * (x + y - z)
    w2 = x * (y + z - x)
    total = w0 + w1 + w2
    if total != 0.0 and w0 * total > 0.0 and w1 * total > 0.0 and w2 * total > 0.0:
        best = max(best, abs(2.0 * x * y * z / total))
    return best


@njit
def face_errors(p, nt, faces, face_material, light_kind, light_vector, shininess, two_sided,
                scale, cos_thr, eye, stop, out):
    """out (F,) float64: face_error of every face (the tests' entry point)."""
    model = np.empty((1, model_width(light_kind.shape[0])))
    work = np.empty(estimate_work(light_kind.shape[0]))
    for f in range(faces.shape[0]):
        out[f] = face_error(p, nt, faces[f, 0], faces[f, 1], faces[f, 2], face_material[f],
                            light_kind, light_vector, shininess, two_sided, scale, cos_thr, eye,
                            stop, model, work)


@njit
def face_bounds(p, nt, faces, face_material, light_kind, light_vector, shininess, two_sided,
                scale, cos_thr, eye, masks, bounds, quadratic, over, q):
    """Per face: refine_bound.face_bound (mask, bound, quadratic) and face_over (the tests'
    entry point)."""
    model = np.empty((1, model_width(light_kind.shape[0])))
    work = np.empty(estimate_work(light_kind.shape[0]))
    for f in range(faces.shape[0]):
        masks[f], bounds[f], quadratic[f] = face_bound(
            p, nt, faces[f, 0], faces[f, 1], faces[f, 2], face_material[f], light_kind,
            light_vector, shininess, two_sided, scale, cos_thr, eye)
        over[f], _ = face_over(p, nt, faces[f, 0], faces[f, 1], faces[f, 2], face_material[f],
                               light_kind, light_vector, shininess, two_sided, scale, cos_thr,
                               eye, q, model, 0, work)


@njit
def face_models(p, nt, faces, face_material, light_kind, light_vector, shininess, two_sided,
                scale, cos_thr, eye, q, over, state, model):
    """Per face: face_over's (over, state) and its model row in model (F, model_width(L))
    (the tests' entry point)."""
    work = np.empty(estimate_work(light_kind.shape[0]))
    for f in range(faces.shape[0]):
        over[f], state[f] = face_over(p, nt, faces[f, 0], faces[f, 1], faces[f, 2],
                                      face_material[f], light_kind, light_vector, shininess,
                                      two_sided, scale, cos_thr, eye, q, model, f, work)


@njit
def face_masks(p, nt, faces, face_material, light_kind, light_vector, two_sided, cos_thr, eye,
               out):
    """out (F,) int64: face_bound's candidate mask of every face (the tests' entry point)."""
    shininess = np.ones(cos_thr.shape[0])
    scale = np.ones(cos_thr.shape)
    for f in range(faces.shape[0]):
        out[f] = face_bound(p, nt, faces[f, 0], faces[f, 1], faces[f, 2], face_material[f],
                            light_kind, light_vector, shininess, two_sided, scale, cos_thr,
                            eye)[0]


@njit
def piece_model_errors(model, rows, corners, n_sides, out):
    """out[i] = piece_model_error of model row rows[i] for the piece with corners[i] (the
    tests' entry point)."""
    for i in range(rows.shape[0]):
        out[i] = piece_model_error(model, rows[i], corners, i, n_sides)


@njit
def nested_corners(steps, out):
    """out[k]: the corners, in a face's barycentrics, of the piece reached by the steps
    0..k (step k: the piece's corners (a0, a2, b0, b2, c0, c2) in the previous piece), composed
    by piece_corners from the face's own (the tests' entry point)."""
    frame = np.empty((2, 6))
    own_corners(frame, 0)
    for k in range(steps.shape[0]):
        piece_corners(frame, 0, 1, steps[k, 0], steps[k, 1], steps[k, 2], steps[k, 3],
                      steps[k, 4], steps[k, 5])
        for c in range(6):
            frame[0, c] = frame[1, c]
            out[k, c] = frame[1, c]
