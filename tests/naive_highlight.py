"""Slow, plain-numpy float64 twins of gouraud.highlight (dense sampling), used by the tests.

Conventions as in gouraud.highlight.common: S(c) = ks * max_rgb(radiance * specular_color) *
max(0, c)^n, 0 where N.L <= 0; H = unit(L + V), local viewer; edge k of a face runs v_k -> v_k+1.
Materials and lights are the tables of gouraud.kernels.lighting (read through its column names).
"""
import numpy as np

from gouraud.kernels.lighting import (LIGHT_DIRECTIONAL, LIGHT_KIND, LIGHT_RADIANCE, LIGHT_VECTOR,
                                      MAT_KS, MAT_SHININESS, MAT_SPECULAR, MAT_TWO_SIDED)
from tests.naive_mesh import edge_use_counts, triangle_areas  # noqa: F401  (mesh checks)
from tests.tolerances import HL_DEGENERATE_AREA


def unit(v):
    v = np.asarray(v, np.float64)
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > 1e-300, v / np.where(n > 1e-300, n, 1.0), 0.0)


def light_dir(lights, j, p):
    vector = lights[j, LIGHT_VECTOR:LIGHT_VECTOR + 3]
    if lights[j, LIGHT_KIND] == LIGHT_DIRECTIONAL:
        return np.broadcast_to(vector, np.shape(p)).astype(np.float64)
    return unit(vector - p)


def halfway(lights, j, p, eye):
    """(H, L) for light j at point(s) p, (..., 3)."""
    p = np.asarray(p, np.float64)
    l = light_dir(lights, j, p)
    return unit(l + unit(eye - p)), l


def spec_scale(materials, lights, m, j):
    return materials[m, MAT_KS] * np.max(lights[j, LIGHT_RADIANCE:LIGHT_RADIANCE + 3]
                                         * materials[m, MAT_SPECULAR:MAT_SPECULAR + 3])


def specular(scale, shininess, n, h, l):
    """S for unit normal(s) n (..., 3); 0 where N.L <= 0; 0^0 = 1."""
    c = np.clip(np.sum(n * h, axis=-1), 0.0, 1.0)
    power = np.ones_like(c) if shininess == 0 else c ** shininess
    return np.where(np.sum(n * l, axis=-1) > 0.0, scale * power, 0.0)


def sides(materials, m):
    return (1.0, -1.0) if materials[m, MAT_TWO_SIDED] else (1.0,)


# ---------------------------------------------------------------------------------------------
# Edge peak
# ---------------------------------------------------------------------------------------------

def edge_f(na, nb, h, t):
    """f(t) = N(t).H / |N(t)| at parameters t, with N(t) = na + t (nb - na) (0 where |N| = 0)."""
    n = unit(na[None, :] + np.asarray(t)[:, None] * (nb - na)[None, :])
    return n @ h


def sampled_edge_peak(na, nb, h, samples):
    """(t, f) of the largest f over a dense uniform grid of t in [0, 1]."""
    t = np.linspace(0.0, 1.0, samples)
    f = edge_f(na, nb, h, t)
    i = int(np.argmax(f))
    return t[i], f[i]


# ---------------------------------------------------------------------------------------------
# Paper's per-triangle decision
# ---------------------------------------------------------------------------------------------

def paper_face(p3, n3, m, materials, lights, eye, q, samples):
    """Twin of the paper's classification of one face (METHOD.md steps 1-4), with the edge peak
    found by dense sampling instead of formula (7): per edge k, the largest S over the lights
    whose test (1) fails there and whose sampled maximum lies strictly inside the edge, when it
    exceeds q. Returns (3,) t (from v_k) or -1, and (3,) the S values (for margins)."""
    centroid = p3.mean(axis=0)
    ts = np.full(3, -1.0)
    values = np.full(3, -1.0)
    for k in range(3):
        na, nb = n3[k], n3[(k + 1) % 3]
        for j in range(len(lights)):
            scale = spec_scale(materials, lights, m, j)
            if not scale > 0:
                continue
            h0, l0 = halfway(lights, j, centroid, eye)
            for sg in sides(materials, m):
                h, l = sg * h0, sg * l0
                if abs(na @ h - nb @ h) <= q:
                    continue
                t, _ = sampled_edge_peak(na, nb, h, samples)
                if not (0.0 < t < 1.0):
                    continue
                value = specular(scale, materials[m, MAT_SHININESS], unit(na + t * (nb - na)), h, l)
                if value > q and value > values[k]:
                    values[k], ts[k] = value, t
    return ts, values


# ---------------------------------------------------------------------------------------------
# Interior peak
# ---------------------------------------------------------------------------------------------

# ---------------------------------------------------------------------------------------------
# Mesh checks
# ---------------------------------------------------------------------------------------------

def barycentric_in(p3, x):
    """Barycentric coordinates of points x (K, 3) in triangle p3 (3, 3), in its own plane (least
    squares; x are assumed in the plane). Returns (K, 3)."""
    e1, e2 = p3[1] - p3[0], p3[2] - p3[0]
    gram = np.array([[e1 @ e1, e1 @ e2], [e1 @ e2, e2 @ e2]])
    rhs = np.stack([(x - p3[0]) @ e1, (x - p3[0]) @ e2], axis=1)
    uv = np.linalg.solve(gram, rhs.T).T
    return np.stack([1 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]], axis=1)


def coverage_counts(result, parent_positions, parent_face, samples, rng, tol):
    """For random points of a parent face, (inside_loose, inside_strict) counts per point: how
    many of its pieces contain the point with barycentric tolerance +tol and -tol."""
    b = rng.dirichlet([1.0, 1.0, 1.0], size=samples)
    x = b @ parent_positions
    pieces = np.flatnonzero(result.face_parent == parent_face)
    loose = np.zeros(samples, int)
    strict = np.zeros(samples, int)
    for f in pieces:
        p3 = result.positions[result.faces[f]]
        area = triangle_areas(p3, np.array([[0, 1, 2]]))[0]
        if area <= HL_DEGENERATE_AREA * np.abs(p3).max() ** 2:
            continue
        bb = barycentric_in(p3, x)
        loose += (bb >= -tol).all(axis=1)
        strict += (bb > tol).all(axis=1)
    return loose, strict


# ---------------------------------------------------------------------------------------------
# Gouraud versus Phong on the specular term (for quality checks and the depth measurement)
# ---------------------------------------------------------------------------------------------

def gouraud_specular_error(result, positions, normals, faces, m, materials, lights, eye,
                           samples_per_piece, rng):
    """|Gouraud - Phong| of the summed specular term S at random points of every piece.

    Gouraud: S at the piece's vertices (each with its own H), mixed barycentrically. Phong (the
    reference): the parent's normals interpolated at the point's barycentric coordinates in the
    parent, normalized, with H at the point. Returns the max over all samples and the
    area-weighted mean."""
    def s_total(n, p):
        total = np.zeros(n.shape[:-1])
        for j in range(len(lights)):
            scale = spec_scale(materials, lights, m, j)
            if not scale > 0:
                continue
            h, l = halfway(lights, j, p, eye)
            total += specular(scale, materials[m, MAT_SHININESS], n, h, l)
        return total

    vertex_s = s_total(result.normals, result.positions)
    pieces = result.faces
    b = rng.dirichlet([1.0, 1.0, 1.0], size=(pieces.shape[0], samples_per_piece))  # (F, K, 3)
    x = np.einsum("fkc,fcd->fkd", b, result.positions[pieces])
    gouraud = np.einsum("fkc,fc->fk", b, vertex_s[pieces])
    parent = positions[faces[result.face_parent]]                       # (F, 3, 3)
    e1, e2 = parent[:, 1] - parent[:, 0], parent[:, 2] - parent[:, 0]
    gram = np.stack([np.stack([np.sum(e1 * e1, 1), np.sum(e1 * e2, 1)], 1),
                     np.stack([np.sum(e1 * e2, 1), np.sum(e2 * e2, 1)], 1)], 1)
    rel = x - parent[:, None, 0]
    rhs = np.stack([np.einsum("fkd,fd->fk", rel, e1), np.einsum("fkd,fd->fk", rel, e2)], 2)
    uv = np.linalg.solve(gram[:, None], rhs[..., None])[..., 0]
    bp = np.concatenate([1 - uv.sum(2, keepdims=True), uv], axis=2)
    phong_n = unit(np.einsum("fkc,fcd->fkd", bp, normals[faces[result.face_parent]]))
    errors = np.abs(gouraud - s_total(phong_n, x))
    area = triangle_areas(result.positions, pieces)
    mean = np.sum(errors.mean(axis=1) * area) / max(np.sum(area), 1e-300)
    return float(errors.max()), float(mean)


def icosphere(subdivisions, radius=1.0):
    """Unit icosphere: positions (V, 3) float64, faces (F, 3) int32 counter-clockwise from
    outside; its vertex normals are positions / radius."""
    t = (1 + 5 ** 0.5) / 2
    p = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t),
         (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
         (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
         (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    verts = [np.array(v, float) / np.linalg.norm(v) for v in p]
    faces = f
    for _ in range(subdivisions):
        cache, new_faces = {}, []

        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in cache:
                v = verts[a] + verts[b]
                verts.append(v / np.linalg.norm(v))
                cache[key] = len(verts) - 1
            return cache[key]
        for a, b, c in faces:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            new_faces += [(a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca)]
        faces = new_faces
    return np.array(verts) * radius, np.array(faces, np.int32)


def input_problem(positions, normals, vertex_material, faces, face_material, materials, eye,
                  check_mesh, check_materials):
    """Twin of highlight.common.input_problem: the first code of INPUT_PROBLEMS broken, or 0
    (the numpy reductions that kernel replaced)."""
    n_v, n_m = len(positions), len(materials)
    if check_mesh and faces.size and (faces.min() < 0 or faces.max() >= n_v):
        return 1
    for code, idx in ((2, vertex_material), (3, face_material)):
        if check_materials and idx.size and (idx.min() < 0 or idx.max() >= n_m):
            return code
    if check_mesh and not np.isfinite(positions).all():
        return 4
    if check_mesh and not np.isfinite(normals).all():
        return 5
    if not np.isfinite(eye).all():
        return 6
    shininess = materials[:, MAT_SHININESS]
    if np.isnan(shininess).any() or (shininess < 0).any():
        return 7
    return 0
