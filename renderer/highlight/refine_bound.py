"""A cheap upper bound on Gouraud's specular error over a face, for the refinement (refine.py).

Conventions as in refine_error.py (Phong normals nt, scale s, shininess n, H = unit(L + V)).

Two bounds per (light, side), from the face's geometry alone (no sampling):
- Range: Phong's and Gouraud's values both lie in [0, s c_hi^n], c_hi the largest N.H the face
  can reach: cos of psi_lo = max(0, psi_c - alpha - beta), psi_c the angle from the normals'
  mean axis to H at the centroid, alpha the normals' cone half-angle, beta how far H turns
  over the face (its radius against the distances to the eye and a point light). Where
  s c_hi^n <= q, (light, side) is no candidate (its bit in the mask is clear).
- Curvature: Gouraud interpolates the vertex values linearly in the barycentrics, so
  |error(b)| <= 1/2 sum_k b_k max |g_k''|, g_k the value along the segment from b to vertex k
  (Taylor at b; the first-order terms cancel). With psi the angle between unit(N) and H and
  phi = s cos^n psi, |g''| <= s h Theta_k^2, h = max over the face's psi range of
  n (n - 1) cos^(n-2) psi sin^2 psi + n cos^(n-1) psi, Theta_k the angle N and H turn from b
  to vertex k. sum_k b_k Theta_k^2 <= (sqrt(A) + eta)^2: A bounds sum_k b_k angle(N(b), n_k)^2
  by the cone's chords (N(b) is the normalised mean of the unit normals with weights b_k |nt_k|:
  A = rho (2 (1 - cos alpha) + (1 - cos alpha)^2), rho = max |nt| / min |nt|, and the chord
  to angle factor), eta how far H turns between two points of the face. CURVATURE_SLACK
  covers what this leaves out (angular speeds that vary along a segment, H's own curvature);
  tests/test_refine.py checks the bound against the dense twin on random and adversarial faces.
  It holds only where N.L > 0 over the whole face (Phong's specular jumps to 0 where N.L <= 0)
  and n >= 2; elsewhere a candidate's bound is its range bound.
A face whose summed bound is <= q needs no split. Where the face is small against every
candidate's highlight (n Theta^2 <= QUADRATIC, `quadratic`), Phong's value is nearly quadratic
over it, Gouraud's error nearly the quadratic bump that vanishes at the vertices, and a few
samples see its maximum (refine_error._estimate's quick form).
"""
import numpy as np

from ..jit import njit_inline, njit_no_nrt
from ..kernels.lighting import LIGHT_DIRECTIONAL, unit3

# Lights whose (light, side) rejection fits a bit mask; any further light is always sampled.
MASK_LIGHTS = 31
# The curvature bound is used on faces up to this cone half-angle (cos) and H turning up to
# this chord: within them the angle/chord factors below hold.
CURVATURE_MAX_COS_ALPHA = 0.8775825618903728  # cos(0.5)
CURVATURE_MAX_EPS = 0.25
# (angle / chord)^2 for angles up to 2 * 0.5 rad; asin(x) / x up to x = 0.25, doubled.
ANGLE_PER_CHORD2 = 1.09
ETA_PER_EPS = 2.03
CURVATURE_SLACK = 1.5
# n Theta^2 at or below which the face is small against its highlight (refine_error samples it
# at its edge midpoints and centroid only).
QUADRATIC = 4.0
# cone_bound admits a (light, side) whose c_hi is this close below the threshold cosine
# (rounding of the unit vectors).
RANGE_MARGIN = 1e-9


@njit_inline
def _curvature(n, c_lo, c_hi):
    """h = max over cos psi in [c_lo, c_hi] (c_hi > 0) of n (n - 1) c^(n-2) (1 - c^2) +
    n c^(n-1), for n >= 2 (module docstring)."""
    c_lo = max(c_lo, 0.0)
    c_hi = min(c_hi, 1.0)
    # c^(n-2) (1 - c^2) rises as c falls from 1 to c_star, then falls.
    c_star = np.sqrt((n - 2.0) / n)
    c = c_star if c_lo <= c_star <= c_hi else (c_hi if c_hi < c_star else c_lo)
    spread = c ** (n - 2.0) * (1.0 - c * c) if c > 0.0 else (1.0 if n == 2.0 else 0.0)
    return n * (n - 1.0) * spread + n * c_hi ** (n - 1.0)


# A face's cone: the view-independent part of the bound, one row per face (refine_tables keeps
# the input faces' rows, built at load): the normals' mean axis, cos and sin of the cone's
# half-angle alpha about it, the centroid, the radius about it, and the curvature bound's
# sqrt(A) (module docstring; -1 where the cone is too wide for it).
CONE_AXIS = 0
CONE_COS = 3
CONE_SIN = 4
CONE_CENTRE = 5
CONE_RADIUS = 8
CONE_CURVE = 9
CONE_COLUMNS = 10


@njit_inline
def face_cone(p, nt, i0, i1, i2):
    """The CONE_* row of face (i0, i1, i2) as a tuple of floats."""
    l0 = np.sqrt(nt[i0, 0] * nt[i0, 0] + nt[i0, 1] * nt[i0, 1] + nt[i0, 2] * nt[i0, 2])
    l1 = np.sqrt(nt[i1, 0] * nt[i1, 0] + nt[i1, 1] * nt[i1, 1] + nt[i1, 2] * nt[i1, 2])
    l2 = np.sqrt(nt[i2, 0] * nt[i2, 0] + nt[i2, 1] * nt[i2, 1] + nt[i2, 2] * nt[i2, 2])
    u0x, u0y, u0z = unit3(nt[i0, 0], nt[i0, 1], nt[i0, 2])
    u1x, u1y, u1z = unit3(nt[i1, 0], nt[i1, 1], nt[i1, 2])
    u2x, u2y, u2z = unit3(nt[i2, 0], nt[i2, 1], nt[i2, 2])
    ax, ay, az = unit3(u0x + u1x + u2x, u0y + u1y + u2y, u0z + u1z + u2z)
    cos_a = min(u0x * ax + u0y * ay + u0z * az,
                min(u1x * ax + u1y * ay + u1z * az, u2x * ax + u2y * ay + u2z * az))
    # Cone half-angle alpha (rounding of the unit vectors: 1e-12 widens it).
    cos_a = cos_a - 1e-12
    sin_a = np.sqrt(max(0.0, 1.0 - cos_a * cos_a))
    cx = (p[i0, 0] + p[i1, 0] + p[i2, 0]) / 3.0
    cy = (p[i0, 1] + p[i1, 1] + p[i2, 1]) / 3.0
    cz = (p[i0, 2] + p[i1, 2] + p[i2, 2]) / 3.0
    r2 = 0.0
    for i in (i0, i1, i2):
        dx = p[i, 0] - cx
        dy = p[i, 1] - cy
        dz = p[i, 2] - cz
        r2 = max(r2, dx * dx + dy * dy + dz * dz)
    r = np.sqrt(r2) * (1.0 + 1e-9) + 1e-300
    # sum_k b_k angle(N(b), n_k)^2 <= curve^2 (module docstring), where the curvature bound
    # applies at all.
    l_min = min(l0, min(l1, l2))
    curve = -1.0
    if cos_a >= CURVATURE_MAX_COS_ALPHA and l_min > 0.0:
        one_c = 1.0 - cos_a
        curve = np.sqrt(max(l0, max(l1, l2)) / l_min * ANGLE_PER_CHORD2
                        * (2.0 * one_c + one_c * one_c))
    return ax, ay, az, cos_a, sin_a, cx, cy, cz, r, curve


@njit_no_nrt
def face_bound(p, nt, i0, i1, i2, m, light_kind, light_vector, shininess, two_sided, scale,
               cos_thr, eye):
    """(mask, bound, quadratic) for face (i0, i1, i2) of material m: cone_bound of its cone."""
    ax, ay, az, cos_a, sin_a, cx, cy, cz, r, curve = face_cone(p, nt, i0, i1, i2)
    return cone_bound(ax, ay, az, cos_a, sin_a, cx, cy, cz, r, curve, m, light_kind,
                      light_vector, shininess, two_sided, scale, cos_thr, eye)


@njit_no_nrt
def cone_bound(ax, ay, az, cos_a, sin_a, cx, cy, cz, r, curve, m, light_kind, light_vector,
               shininess, two_sided, scale, cos_thr, eye):
    """(mask, bound, quadratic) for a face of material m with cone (ax, ..., curve) (module
    docstring): bit 2 j + side of mask set where (light j, side) may hold an error above q
    (side 1: the back of a two-sided material; lights j >= MASK_LIGHTS are always candidates
    and make the bound inf); bound >= the error summed over the mask's candidates (inf where
    not bounded); quadratic: the face is small against every candidate's highlight."""
    n_l = light_kind.shape[0]
    n_sides = 2 if two_sided[m] else 1
    vx = eye[0] - cx
    vy = eye[1] - cy
    vz = eye[2] - cz
    de = np.sqrt(vx * vx + vy * vy + vz * vz)
    everything = (1 << (2 * min(n_l, MASK_LIGHTS))) - 1
    if not (cos_a > 0.05 and de > 2.0 * r and de < np.inf):
        return everything, np.inf if n_l > 0 else 0.0, False
    vx, vy, vz = vx / de, vy / de, vz / de
    dv = 2.0 * r / de  # |unit(eye - p) - unit(eye - c)| <= 2 |p - c| / |eye - c|
    mask = 0
    bound = 0.0 if n_l <= MASK_LIGHTS else np.inf
    quadratic = n_l <= MASK_LIGHTS
    for j in range(min(n_l, MASK_LIGHTS)):
        if cos_thr[m, j] == np.inf:
            continue  # scale <= q: never above q
        bits = 3 if n_sides == 2 else 1
        lx, ly, lz, dl, lit_ok = _towards_light(light_kind, light_vector, j, cx, cy, cz, r)
        sx = lx + vx
        sy = ly + vy
        sz = lz + vz
        ds = np.sqrt(sx * sx + sy * sy + sz * sz)
        eps, cos_g, sin_g, turn_ok = _turn(cos_a, sin_a, ds, dl, dv)
        if not (lit_ok and turn_ok):
            mask |= bits << (2 * j)
            bound = np.inf
            quadratic = False
            continue
        theta = (ax * sx + ay * sy + az * sz) / ds
        # The angle H turns between two points of the face, and L likewise (chord dl).
        eta = ETA_PER_EPS * eps
        cos_l = 1.0 - 0.5 * dl * dl
        sin_l = dl * np.sqrt(max(0.0, 1.0 - 0.25 * dl * dl))
        n_exp = shininess[m]
        s = scale[m, j]
        for side in range(n_sides):
            ct = theta if side == 0 else -theta
            c_hi, st = _reach(ct, cos_g, sin_g)
            if c_hi + RANGE_MARGIN < cos_thr[m, j]:
                continue  # range bound <= q
            mask |= 1 << (2 * j + side)
            # N.L > 0 over the face: the axis is more than alpha + (L's turn) from the
            # terminator.
            cl = (ax * lx + ay * ly + az * lz) * (1.0 if side == 0 else -1.0)
            lit = cl > sin_a * cos_l + cos_a * sin_l
            theta2 = (curve + eta) * (curve + eta)
            if curve >= 0.0 and lit and n_exp >= 2.0 and eps <= CURVATURE_MAX_EPS:
                c_lo = ct * cos_g - st * sin_g
                h = _curvature(n_exp, c_lo, c_hi)
                bound += min(0.5 * CURVATURE_SLACK * s * h * theta2,
                             s * specular_power_hi(c_hi, n_exp))
                quadratic = quadratic and n_exp * theta2 <= QUADRATIC
            else:
                bound += s * specular_power_hi(c_hi, n_exp)
                quadratic = False
    if mask == 0 and n_l <= MASK_LIGHTS:
        quadratic = False
    return mask, bound, quadratic


@njit_inline
def _towards_light(light_kind, light_vector, j, cx, cy, cz, r):
    """(lx, ly, lz, dl, ok) for light j seen from a ball (centre c, radius r): unit L at c and
    the chord it turns over the ball (|unit(l - p) - unit(l - c)| <= 2 r / d); ok False where
    a point light is within 2 r or not finite away (then L and dl are not meaningful)."""
    if light_kind[j] == LIGHT_DIRECTIONAL:
        return light_vector[j, 0], light_vector[j, 1], light_vector[j, 2], 0.0, True
    lx = light_vector[j, 0] - cx
    ly = light_vector[j, 1] - cy
    lz = light_vector[j, 2] - cz
    d = np.sqrt(lx * lx + ly * ly + lz * lz)
    ok = d > 2.0 * r and d < np.inf
    d = d if ok else 1.0
    return lx / d, ly / d, lz / d, 2.0 * r / d, ok


@njit_inline
def _turn(cos_a, sin_a, ds, dl, dv):
    """(eps, cos_g, sin_g, ok): the chord eps H turns over the face (|H(p) - H(c)| <= 2 |dS| /
    |S(c)|, S = L + V of length ds), and cos and sin of alpha + beta (the cone's half-angle
    plus H's turn): N.H over the face is within that angle of its value for the axis and H(c).
    ok False where that says nothing (grazing L + V ~ 0, eps >= 1, alpha + beta >= 90 deg)."""
    eps = 2.0 * (dl + dv) / ds * (1.0 + 1e-9) + 1e-12 if ds > 1e-3 else 2.0
    cos_b = 1.0 - 0.5 * eps * eps
    sin_b = eps * np.sqrt(max(0.0, 1.0 - 0.25 * eps * eps))
    cos_g = cos_a * cos_b - sin_a * sin_b
    sin_g = sin_a * cos_b + cos_a * sin_b
    return eps, cos_g, sin_g, eps < 1.0 and cos_g > 0.0


@njit_inline
def _reach(ct, cos_g, sin_g):
    """(c_hi, sin): the largest N.H over the face, from ct = cos(axis, H(c)) (one side) and
    alpha + beta (_turn); and sin of ct's angle."""
    st = np.sqrt(max(0.0, 1.0 - ct * ct))
    return (1.0 if ct >= cos_g else ct * cos_g + st * sin_g), st


# The prefilter below (may_hold) is cone_bound's range test for many faces at once; it admits a
# face from this much below the threshold up, so that its rounding (a loop LLVM vectorises,
# with fused multiply-adds) can only admit more faces than cone_bound's own test.
PREFILTER_MARGIN = 1e-6


@njit_inline
def may_hold(cones, lo, hi, m, light_kind, light_vector, two_sided, cos_thr, eye, may):
    """may[i - lo] for the faces whose cones are columns lo..hi - 1 of cones (CONE_COLUMNS, F),
    all of material m: False only where cone_bound's mask is 0 (its range bound rules out
    every (light, side)), so cone_bound need not run; True where it may hold a candidate or
    where a guard of cone_bound's fails. Branch-free per face: the loops vectorise."""
    n = hi - lo
    eye_x, eye_y, eye_z = eye[0], eye[1], eye[2]
    if light_kind.shape[0] > MASK_LIGHTS:
        for i in range(n):
            may[i] = True
        return
    for i in range(n):
        vx = eye_x - cones[CONE_CENTRE, lo + i]
        vy = eye_y - cones[CONE_CENTRE + 1, lo + i]
        vz = eye_z - cones[CONE_CENTRE + 2, lo + i]
        de = np.sqrt(vx * vx + vy * vy + vz * vz)
        r = cones[CONE_RADIUS, lo + i]
        may[i] = not (cones[CONE_COS, lo + i] > 0.05 and de > 2.0 * r and de < np.inf)
    two = two_sided[m]
    for j in range(light_kind.shape[0]):
        thr = cos_thr[m, j] - PREFILTER_MARGIN
        if cos_thr[m, j] == np.inf:
            continue
        for i in range(n):
            c = lo + i
            cx = cones[CONE_CENTRE, c]
            cy = cones[CONE_CENTRE + 1, c]
            cz = cones[CONE_CENTRE + 2, c]
            r = cones[CONE_RADIUS, c]
            vx = eye_x - cx
            vy = eye_y - cy
            vz = eye_z - cz
            de = np.sqrt(vx * vx + vy * vy + vz * vz)
            de = de if de > 0.0 else 1.0  # (a guard above already admits such a face)
            vx, vy, vz = vx / de, vy / de, vz / de
            lx, ly, lz, dl, lit_ok = _towards_light(light_kind, light_vector, j, cx, cy, cz, r)
            sx = lx + vx
            sy = ly + vy
            sz = lz + vz
            ds = np.sqrt(sx * sx + sy * sy + sz * sz)
            _, cos_g, sin_g, turn_ok = _turn(cones[CONE_COS, c], cones[CONE_SIN, c], ds, dl,
                                             2.0 * r / de)
            theta = (cones[CONE_AXIS, c] * sx + cones[CONE_AXIS + 1, c] * sy
                     + cones[CONE_AXIS + 2, c] * sz) / (ds if ds > 0.0 else 1.0)
            front, _ = _reach(theta, cos_g, sin_g)
            back, _ = _reach(-theta, cos_g, sin_g)
            # Written as cone_bound's test is, so NaN admits a face as it does there.
            may[i] = (may[i] or not (lit_ok and turn_ok) or not (front < thr)
                      or (two and not (back < thr)))


@njit_inline
def specular_power_hi(c, n):
    """c^n for c in (0, 1] (the range bound's value)."""
    return min(c, 1.0) ** n
