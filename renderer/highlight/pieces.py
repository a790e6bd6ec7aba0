"""Piece emission for the paper's split: faces replaced by their pieces at prefix-sum offsets
(count, scan, fill; METHOD.md step 5, Fig. 4)."""
import numpy as np
from numba import prange

from ..jit import njit, njit_parallel
from .common import CLASS_INTERIOR, dist2


@njit
def _rot3(k, x0, x1, x2):
    """(x_k, x_{k+1}, x_{k+2}) with indices mod 3."""
    if k == 0:
        return x0, x1, x2
    if k == 1:
        return x1, x2, x0
    return x2, x0, x1


@njit
def _put(out_faces, o, a, b, c):
    out_faces[o, 0] = a
    out_faces[o, 1] = b
    out_faces[o, 2] = c


@njit
def _emit_pieces(out_faces, o, v0, v1, v2, m0, m1, m2, centre, positions):
    """Write the pieces of face (v0, v1, v2) at out_faces[o:], METHOD.md step 5 (Fig. 4).

    m_k: vertex splitting edge k, or -1; centre: interior vertex (fan of 3), or -1. Every piece
    lists its corners in the parent's boundary order, so the winding is kept. Returns the count."""
    if centre >= 0:
        _put(out_faces, o, v0, v1, centre)
        _put(out_faces, o + 1, v1, v2, centre)
        _put(out_faces, o + 2, v2, v0, centre)
        return 3
    n_split = (m0 >= 0) + (m1 >= 0) + (m2 >= 0)
    if n_split == 0:
        _put(out_faces, o, v0, v1, v2)
        return 1
    if n_split == 3:
        _put(out_faces, o, v0, m0, m2)
        _put(out_faces, o + 1, m0, v1, m1)
        _put(out_faces, o + 2, m2, m1, v2)
        _put(out_faces, o + 3, m0, m1, m2)
        return 4
    if n_split == 1:
        # One crossed edge a-b at p: join p to the opposite vertex c.
        k = 0 if m0 >= 0 else (1 if m1 >= 0 else 2)
        a, b, c = _rot3(k, v0, v1, v2)
        p, _, _ = _rot3(k, m0, m1, m2)
        _put(out_faces, o, a, p, c)
        _put(out_faces, o + 1, p, b, c)
        return 2
    # Two crossed edges a-b (at p) and b-c (at r): corner triangle p-b-r and quadrilateral
    # a-p-r-c cut along its shorter diagonal (local to this face, so neighbours need not agree).
    missing = 0 if m0 < 0 else (1 if m1 < 0 else 2)
    k = (missing + 1) % 3
    a, b, c = _rot3(k, v0, v1, v2)
    p, r, _ = _rot3(k, m0, m1, m2)
    _put(out_faces, o, p, b, r)
    if dist2(positions, p, c) <= dist2(positions, a, r):
        _put(out_faces, o + 1, a, p, c)
        _put(out_faces, o + 2, p, r, c)
    else:
        _put(out_faces, o + 1, a, p, r)
        _put(out_faces, o + 2, a, r, c)
    return 3


@njit_parallel
def fill_pieces(faces, edge_point, centre_point, offsets, positions, face_parent, face_class,
                face_depth, level, set_class, out_faces, out_parent, out_class, out_depth):
    """Split every face into its pieces at its prefix-sum offset (count, scan, fill).

    edge_point (F, 3) int32: vertex on edge k or -1; centre_point (F,) int32 or -1; offsets (F,)
    int64. Pieces of a split face get depth `level`; set_class marks the first level, where the
    class (2/3/4 pieces, 5 interior) is recorded; later levels keep the original face's class."""
    for f in prange(faces.shape[0]):
        o = offsets[f]
        n = _emit_pieces(out_faces, o, faces[f, 0], faces[f, 1], faces[f, 2],
                         edge_point[f, 0], edge_point[f, 1], edge_point[f, 2], centre_point[f],
                         positions)
        cls = face_class[f]
        depth = face_depth[f]
        if n > 1:
            depth = level
            if set_class:
                cls = CLASS_INTERIOR if centre_point[f] >= 0 else n
        for i in range(n):
            out_parent[o + i] = face_parent[f]
            out_class[o + i] = cls
            out_depth[o + i] = depth


def first_level_stats(pieces_per_face, centre_mask):
    """split_2, split_3, split_4 and interior counts of the first level (SplitResult.stats)."""
    return {"split_2": int(np.count_nonzero((pieces_per_face == 2) & ~centre_mask)),
            "split_3": int(np.count_nonzero((pieces_per_face == 3) & ~centre_mask)),
            "split_4": int(np.count_nonzero(pieces_per_face == 4)),
            "interior": int(np.count_nonzero(centre_mask))}
