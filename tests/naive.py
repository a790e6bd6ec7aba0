"""Slow, plain-numpy twins of the kernels: the references tests compare them with."""
import numpy as np

from gouraud.kernels.lighting import (LIGHT_DIRECTIONAL, LIGHT_KIND, LIGHT_RADIANCE, LIGHT_VECTOR,
                                      MAT_ALBEDO, MAT_KA, MAT_KD, MAT_KS, MAT_SHININESS,
                                      MAT_SPECULAR)

SUB = 256  # must match gouraud.kernels.raster.SUBPIXEL; tests assert that


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def blinn_phong(p, n, m, materials, lights, ambient, eye):
    """(N, 3) Blinn-Phong colours at points p (N, 3) with unit normals n (N, 3) and material
    rows m (N,) (or one int) of the material table, lit by every light of the light table
    (the tables of gouraud.kernels.lighting, read through its column names); no cutoffs."""
    mat = materials[np.broadcast_to(m, (len(p),))]
    albedo = mat[:, MAT_ALBEDO:MAT_ALBEDO + 3]
    shininess = mat[:, MAT_SHININESS]
    v = _unit(eye[None, :] - p)
    out = mat[:, MAT_KA, None] * ambient[None, :] * albedo
    for light in lights:
        vector = light[LIGHT_VECTOR:LIGHT_VECTOR + 3]
        if light[LIGHT_KIND] == LIGHT_DIRECTIONAL:
            l = np.broadcast_to(vector, p.shape)
        else:
            l = _unit(vector[None, :] - p)
        ndl = np.einsum("ij,ij->i", n, l)
        lit = ndl > 0
        h = _unit(l + v)
        ndh = np.clip(np.einsum("ij,ij->i", n, h), 0.0, 1.0)
        spec = mat[:, MAT_KS] * np.where(shininess == 0, 1.0, ndh ** shininess)
        term = ((mat[:, MAT_KD] * np.minimum(ndl, 1.0))[:, None] * albedo
                + spec[:, None] * mat[:, MAT_SPECULAR:MAT_SPECULAR + 3])
        out += np.where(lit[:, None], light[None, LIGHT_RADIANCE:LIGHT_RADIANCE + 3] * term, 0.0)
    return out


def snap(x):
    return int(np.floor(x * SUB + 0.5))


def coverage(tri_px, width, height):
    """(H, W) int32 buffer of the triangle covering each pixel centre (last writer wins; the
    tests use non-overlapping triangles), from exact integer edge functions on snapped corners
    and the top-left rule. tri_px: (T, 3, 2) pixel coordinates."""
    out = np.full((height, width), -1, np.int32)
    hits = np.zeros((height, width), np.int32)
    ys, xs = np.mgrid[0:height, 0:width]
    cx = xs.astype(object) * SUB + SUB // 2
    cy = ys.astype(object) * SUB + SUB // 2
    for t, tri in enumerate(tri_px):
        X = [snap(x) for x, _ in tri]
        Y = [snap(y) for _, y in tri]
        area = (X[1] - X[0]) * (Y[2] - Y[0]) - (X[2] - X[0]) * (Y[1] - Y[0])
        if area == 0:
            continue
        if area < 0:
            X[1], X[2] = X[2], X[1]
            Y[1], Y[2] = Y[2], Y[1]
        inside = np.ones((height, width), bool)
        for a, b in ((1, 2), (2, 0), (0, 1)):
            dx, dy = X[b] - X[a], Y[b] - Y[a]
            e = dx * (cy - Y[a]) - dy * (cx - X[a])
            top_left = (dy == 0 and dx > 0) or dy < 0
            inside &= (e >= 0) if top_left else (e > 0)
        out[inside] = t
        hits += inside
    return out, hits


def to_8bit(linear):
    """(...) uint8 sRGB code values (IEC 61966-2-1 curve in float64, times 255, rounded half to
    even) of linear values clamped to [0, 1]; NaN and -inf give 0, +inf 255."""
    c = np.clip(np.nan_to_num(np.asarray(linear, np.float64), nan=0.0, posinf=1.0, neginf=0.0),
                0.0, 1.0)
    encoded = np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1.0 / 2.4) - 0.055)
    return np.round(encoded * 255.0).astype(np.uint8)


def tile_lists(bbox, width, height, tile):
    """Brute-force binning: for each tile (row-major, tile x tile pixels), the indices of the
    triangles whose inclusive pixel box bbox (T, 4: x0, y0, x1, y1; empty if x0 > x1 or
    y0 > y1) overlaps it, in triangle order."""
    tiles_x, tiles_y = -(-width // tile), -(-height // tile)
    out = []
    for k in range(tiles_x * tiles_y):
        x0, y0 = (k % tiles_x) * tile, (k // tiles_x) * tile
        bx0, by0, bx1, by1 = bbox.T
        out.append(np.flatnonzero((bx0 <= bx1) & (by0 <= by1) & (bx0 < x0 + tile) & (bx1 >= x0)
                                  & (by0 < y0 + tile) & (by1 >= y0)))
    return out


def perspective_barycentrics(corners_px, w, x, y):
    """(3,) perspective-correct barycentrics at the pixel centre (x + 0.5, y + 0.5) of a
    triangle with screen corners corners_px (3, 2) and clip w (3,): (l_i / w_i) / sum(l / w)
    from the screen-space barycentrics l (unsnapped corners)."""
    m = np.column_stack([corners_px[1] - corners_px[0], corners_px[2] - corners_px[0]])
    l1, l2 = np.linalg.solve(m, np.array([x + 0.5, y + 0.5]) - corners_px[0])
    q = np.array([1 - l1 - l2, l1, l2]) / w
    return q / q.sum()
