"""Diagnostic images: the debug-splits image (each rasterized piece coloured by how its parent
triangle was split, as the paper's Fig. 4 draws the cases, with piece outlines) and the error
heat map against the Phong reference."""
import numpy as np
from numba import prange

from .io.image import srgb_decode
from .jit import njit, njit_parallel
from .metrics import luminance

# Heat-map scale: an error luminance of 0.25 (a quarter of display white, linear) or more is
# white. Highlights that Gouraud loses are 0.1..0.6 here, diffuse interpolation errors ~0.01, so
# both stay readable.
ERROR_MAP_SCALE = 0.25

# Colour ramp of the heat map: (position in [0, 1], display sRGB colour). Monotonic in
# brightness, so the map also reads in grey.
ERROR_MAP_STOPS = ((0.0, (0.0, 0.0, 0.0)), (0.25, (0.15, 0.15, 0.75)), (0.5, (0.85, 0.1, 0.15)),
                   (0.75, (1.0, 0.8, 0.1)), (1.0, (1.0, 1.0, 1.0)))


# Linear RGB per split class (SplitResult.face_class): unsplit grey; Fig. 4 case b (2 pieces)
# blue; cases c/d (3 pieces) green; case a (4 pieces) red; interior-peak insertion yellow.
CLASS_COLOURS = np.array([
    [0.35, 0.35, 0.35],
    [0.0, 0.0, 0.0],     # unused class id 1
    [0.10, 0.30, 1.00],
    [0.10, 0.80, 0.15],
    [1.00, 0.12, 0.08],
    [1.00, 0.85, 0.05],
])
CLASS_NAMES = {0: "unsplit", 2: "2 pieces (Fig. 4b)", 3: "3 pieces (Fig. 4c/d)",
               4: "4 pieces (Fig. 4a)", 5: "interior peak"}


# Piece outlines are drawn only on pieces covering at least this many pixels (a triangle about
# 10 pixels across): on a dense mesh, outlining every piece turns the image into outlines.
OUTLINE_MIN_PIXELS = 48
# Brightness of a pixel: 0.35 + 0.65 * the rendered luminance (so the shape stays readable);
# outline pixels at a quarter of that.
SHADE_BASE, SHADE_SCALE, OUTLINE_DIM = 0.35, 0.65, 0.25


def piece_colours(face_class, face_depth):
    """(F2, 3) float32 linear colour of each piece: its class colour, lighter with deeper
    refinement so recursion shows."""
    table = CLASS_COLOURS[face_class.astype(np.int64)]
    depth = face_depth.astype(np.float64)[:, None]
    return (table + (1.0 - table) * np.minimum(np.maximum(depth - 1.0, 0.0) * 0.25, 0.75)
            ).astype(np.float32)


def split_debug_image(piece_id, face_class, face_depth, shaded, background):
    """(H, W, 3) float32 linear RGB.

    piece_id   : (H, W) int32, the split-mesh face drawn at each pixel (-1 for background)
    face_class : (F2,) int8 and face_depth : (F2,) int8, from SplitResult
    shaded     : (H, W, 3) float32, the rendered colour image, whose luminance modulates the
                 class colour so the shape stays readable
    Pieces of OUTLINE_MIN_PIXELS or more get a dark outline: pixels whose right or lower
    neighbour shows another piece. One pass over the pixels (tests/naive_debug_view.py holds
    the numpy twin).
    """
    piece_id = np.ascontiguousarray(piece_id, np.int32)
    table = piece_colours(face_class, face_depth)
    areas = np.zeros(len(table), np.int64)
    _piece_areas(piece_id, areas)
    out = np.empty(piece_id.shape + (3,), np.float32)
    _debug_pixels(piece_id, table, areas >= OUTLINE_MIN_PIXELS,
                  np.ascontiguousarray(shaded, np.float32),
                  np.asarray(background, np.float32).reshape(3), out)
    return out


@njit
def _piece_areas(piece_id, areas):
    """areas[f] += number of pixels showing piece f."""
    h, w = piece_id.shape
    for y in range(h):
        for x in range(w):
            f = piece_id[y, x]
            if f >= 0:
                areas[f] += 1


@njit_parallel
def _debug_pixels(piece_id, table, outlined, shaded, background, out):
    h, w = piece_id.shape
    for y in prange(h):
        for x in range(w):
            f = piece_id[y, x]
            if f < 0:
                for c in range(3):
                    out[y, x, c] = background[c]
                continue
            lum = (np.float32(0.2126) * shaded[y, x, 0] + np.float32(0.7152) * shaded[y, x, 1]
                   + np.float32(0.0722) * shaded[y, x, 2])
            lum = min(max(lum, np.float32(0.0)), np.float32(1.0))
            shade = np.float32(SHADE_BASE) + np.float32(SHADE_SCALE) * lum
            if outlined[f] and ((x + 1 < w and piece_id[y, x + 1] != f)
                                or (y + 1 < h and piece_id[y + 1, x] != f)):
                shade *= np.float32(OUTLINE_DIM)
            for c in range(3):
                out[y, x, c] = table[f, c] * shade


def error_map(image, reference, scale=ERROR_MAP_SCALE):
    """(H, W, 3) float32 linear image whose sRGB encoding shows the heat map of
    Y(|image - reference|) / scale through ERROR_MAP_STOPS (so write_image's PNG has exactly
    the ramp's colours)."""
    err = luminance(np.abs(np.subtract(image, reference, dtype=np.float64)))
    x = np.clip(err / scale, 0.0, 1.0)
    positions = [s[0] for s in ERROR_MAP_STOPS]
    display = np.stack([np.interp(x, positions, [s[1][c] for s in ERROR_MAP_STOPS])
                        for c in range(3)], axis=-1)
    return srgb_decode(display).astype(np.float32)
