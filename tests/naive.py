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


def to_8bit(linear):
    """(...) uint8 sRGB code values (IEC 61966-2-1 curve in float64, times 255, rounded half to
    even) of linear values clamped to [0, 1]; NaN and -inf give 0, +inf 255."""
    c = np.clip(np.nan_to_num(np.asarray(linear, np.float64), nan=0.0, posinf=1.0, neginf=0.0),
                0.0, 1.0)
    encoded = np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1.0 / 2.4) - 0.055)
    return np.round(encoded * 255.0).astype(np.uint8)


def blinn_phong_per_point(p, n, m, materials, lights, ambient, eye):
    """(N, 3) float64 Blinn-Phong at points p (N, 3) with unit normals n (N, 3) and material
    rows m (N,) of the kernels' Materials; Lights of any kind (0 directional: vector is the
    unit direction towards the light; else a point light at vector)."""
    albedo = materials.albedo[m]
    out = (materials.ka[m] * 1.0)[:, None] * ambient[None, :] * albedo
    v = eye[None, :] - p
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    for kind, vec, rad in zip(lights.kind, lights.vector, lights.radiance):
        if kind == 0:
            l = np.broadcast_to(vec, p.shape)
        else:
            l = vec[None, :] - p
            l = l / np.linalg.norm(l, axis=1, keepdims=True)
        ndl = np.einsum("ij,ij->i", n, l)
        lit = ndl > 0
        h = l + v
        h /= np.linalg.norm(h, axis=1, keepdims=True)
        ndh = np.clip(np.einsum("ij,ij->i", n, h), 0.0, 1.0)
        spec = materials.ks[m] * ndh ** materials.shininess[m]
        term = ((materials.kd[m] * np.minimum(ndl, 1.0))[:, None] * albedo
                + spec[:, None] * materials.specular_color[m])
        out += np.where(lit[:, None], rad[None, :] * term, 0.0)
    return out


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
