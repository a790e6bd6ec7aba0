"""Slow, plain-numpy twins of the kernels: the references tests compare them with."""
import numpy as np

SUB = 256  # must match gouraud.kernels.raster.SUBPIXEL; tests assert that


def blinn_phong(p, n, albedo, ka, kd, ks, shininess, spec_color, light_dirs, light_rad, ambient,
                eye):
    """(N, 3) colours at points p (N, 3) with unit normals n (N, 3); one material; light_dirs
    (L, 3) unit vectors towards each (directional) light; light_rad (L, 3)."""
    v = eye[None, :] - p
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    out = np.tile(ka * ambient * albedo, (len(p), 1))
    for l, rad in zip(light_dirs, light_rad):
        ndl = n @ l
        lit = ndl > 0
        h = l[None, :] + v
        h /= np.linalg.norm(h, axis=1, keepdims=True)
        ndh = np.clip(np.einsum("ij,ij->i", n, h), 0.0, 1.0)
        spec = np.ones_like(ndh) if shininess == 0 else ndh ** shininess
        term = (kd * np.minimum(ndl, 1.0))[:, None] * albedo + (ks * spec)[:, None] * spec_color
        out += np.where(lit[:, None], rad[None, :] * term, 0.0)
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
