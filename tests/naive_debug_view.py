"""Slow numpy twin of gouraud.debug_view.split_debug_image (float64, whole-array steps)."""
import numpy as np

from gouraud.debug_view import (CLASS_COLOURS, OUTLINE_DIM, OUTLINE_MIN_PIXELS, SHADE_BASE,
                                SHADE_SCALE)


def split_debug_image(piece_id, face_class, face_depth, shaded, background):
    covered = piece_id >= 0
    ids = np.where(covered, piece_id, 0)
    colour = CLASS_COLOURS[face_class[ids].astype(np.int64)]
    depth = face_depth[ids].astype(np.float64)[..., None]
    colour = colour + (1.0 - colour) * np.minimum(np.maximum(depth - 1.0, 0.0) * 0.25, 0.75)
    lum = shaded.astype(np.float64) @ np.array([0.2126, 0.7152, 0.0722])
    shade = SHADE_BASE + SHADE_SCALE * np.clip(lum, 0.0, 1.0)
    # A pixel is on an outline if its right or lower neighbour shows another piece (or the
    # background), and its piece covers at least OUTLINE_MIN_PIXELS pixels.
    area = np.array([np.count_nonzero(piece_id == f) for f in range(len(face_class))])
    edge = np.zeros(piece_id.shape, bool)
    edge[:, :-1] |= piece_id[:, :-1] != piece_id[:, 1:]
    edge[:-1, :] |= piece_id[:-1, :] != piece_id[1:, :]
    outline = covered & edge & (area[ids] >= OUTLINE_MIN_PIXELS)
    shade = np.where(outline, shade * OUTLINE_DIM, shade)
    out = colour * shade[..., None]
    return np.where(covered[..., None], out, np.asarray(background, np.float64))
