"""Diagnostic images: the debug-splits image (each rasterized piece coloured by how its parent
triangle was split, as the paper's Fig. 4 draws the cases, with piece outlines) and the error
heat map against the Phong reference."""
import numpy as np

from .io.image import srgb_decode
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


def split_debug_image(piece_id, face_class, face_depth, shaded, background):
    """(H, W, 3) float32 linear RGB.

    piece_id   : (H, W) int32, the split-mesh face drawn at each pixel (-1 for background)
    face_class : (F2,) int8 and face_depth : (F2,) int8, from SplitResult
    shaded     : (H, W, 3) float32, the rendered colour image, whose luminance modulates the
                 class colour so the shape stays readable
    """
    covered = piece_id >= 0
    ids = np.where(covered, piece_id, 0)
    colour = CLASS_COLOURS[face_class[ids].astype(np.int64)]
    # Deeper refinement levels are drawn lighter, so recursion is visible.
    depth = face_depth[ids].astype(np.float64)[..., None]
    colour = colour + (1.0 - colour) * np.minimum(np.maximum(depth - 1.0, 0.0) * 0.25, 0.75)
    lum = shaded @ np.array([0.2126, 0.7152, 0.0722])
    colour = colour * (0.35 + 0.65 * np.clip(lum, 0.0, 1.0))[..., None]
    # Outline every piece: a pixel whose right or lower neighbour shows another piece.
    edge = np.zeros_like(covered)
    edge[:, :-1] |= piece_id[:, :-1] != piece_id[:, 1:]
    edge[:-1, :] |= piece_id[:-1, :] != piece_id[1:, :]
    colour[edge & covered] *= 0.25
    out = np.where(covered[..., None], colour, np.asarray(background, np.float64))
    return out.astype(np.float32)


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
