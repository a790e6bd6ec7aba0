"""The paper's method exactly as written (METHOD.md steps 1-5), blind spots included: one level,
per-triangle H taken at the centroid, new vertices per triangle (so neighbours can crack). With
several lights an edge is crossed if it is crossed for any light, at the peak of the light with
the largest peak value."""
import numpy as np
from numba import prange

from ..jit import njit_parallel
from ..kernels.lighting import MAT_SHININESS, face_unit_normal, specular_scale, unit3
from ..types import SplitResult
from .common import coerce_inputs, halfway_at, sides, specular, unit_copy
from .pieces import fill_pieces, first_level_stats


@njit_parallel
def _paper_classify(faces, positions, normals, face_material, mat, light, eye, q,
                    split_t):
    """split_t (F, 3) float64: parameter of the crossing on edge k (from v_k), or -1.

    METHOD.md as written: H constant from the centroid; test (1) on raw cosine differences;
    formula (7) on the edges whose inequality failed; crossed if S at the peak exceeds q."""
    for f in prange(faces.shape[0]):
        i0 = faces[f, 0]
        i1 = faces[f, 1]
        i2 = faces[f, 2]
        m = face_material[f]
        cx = (positions[i0, 0] + positions[i1, 0] + positions[i2, 0]) / 3.0
        cy = (positions[i0, 1] + positions[i1, 1] + positions[i2, 1]) / 3.0
        cz = (positions[i0, 2] + positions[i1, 2] + positions[i2, 2]) / 3.0
        n_sides = sides(mat, m)
        for k in range(3):
            a = faces[f, k]
            b = faces[f, (k + 1) % 3]
            split_t[f, k] = -1.0
            best_value = -1.0
            for j in range(light.shape[0]):
                scale = specular_scale(mat, light, m, j)
                if not (scale > 0.0):
                    continue
                hx0, hy0, hz0, lx0, ly0, lz0 = halfway_at(light, j, cx, cy, cz, eye)
                for side in range(n_sides):
                    sg = 1.0 if side == 0 else -1.0
                    hx, hy, hz = sg * hx0, sg * hy0, sg * hz0
                    lx, ly, lz = sg * lx0, sg * ly0, sg * lz0
                    # Step 1, test (1): cos(gamma) = N_A.H, cos(beta) = N_B.H.
                    cos_a = normals[a, 0] * hx + normals[a, 1] * hy + normals[a, 2] * hz
                    cos_b = normals[b, 0] * hx + normals[b, 1] * hy + normals[b, 2] * hz
                    if abs(cos_a - cos_b) <= q:
                        continue
                    # Step 2, formula (7). A maximum needs (1 - cos phi)(cos b + cos a) > 0;
                    # this also guards 0/0 at equal normals and the sum going to 0.
                    cos_phi = (normals[a, 0] * normals[b, 0] + normals[a, 1] * normals[b, 1]
                               + normals[a, 2] * normals[b, 2])
                    den = (1.0 - cos_phi) * (cos_b + cos_a)
                    if not (den > 0.0):
                        continue
                    t = (cos_b - cos_a * cos_phi) / den
                    if not (t > 0.0 and t < 1.0):
                        continue
                    # Steps 3-4: S at the peak against q.
                    nx, ny, nz = unit3(normals[a, 0] + t * (normals[b, 0] - normals[a, 0]),
                                       normals[a, 1] + t * (normals[b, 1] - normals[a, 1]),
                                       normals[a, 2] + t * (normals[b, 2] - normals[a, 2]))
                    value = specular(scale, mat[m, MAT_SHININESS], nx, ny, nz,
                                     hx, hy, hz, lx, ly, lz)
                    if value > q and value > best_value:
                        best_value = value
                        split_t[f, k] = t


@njit_parallel
def _paper_vertices(faces, split_t, vertex_offsets, n_vertices, positions, normals,
                    face_material, out_positions, out_normals, out_material, edge_point):
    """New per-triangle vertices at P_A + t (P_B - P_A), normal unit(N_A + t (N_B - N_A))
    (METHOD.md step 5, 3D form); a zero interpolated normal falls back to the face normal, then
    to N_A. Rows are local to the new-vertex block; edge_point gets global vertex indices."""
    for f in prange(faces.shape[0]):
        o = vertex_offsets[f]
        for k in range(3):
            edge_point[f, k] = -1
            t = split_t[f, k]
            if not (t > 0.0):
                continue
            a = faces[f, k]
            b = faces[f, (k + 1) % 3]
            for c in range(3):
                out_positions[o, c] = positions[a, c] + t * (positions[b, c] - positions[a, c])
            nx, ny, nz = unit3(normals[a, 0] + t * (normals[b, 0] - normals[a, 0]),
                               normals[a, 1] + t * (normals[b, 1] - normals[a, 1]),
                               normals[a, 2] + t * (normals[b, 2] - normals[a, 2]))
            if nx == 0.0 and ny == 0.0 and nz == 0.0:
                nx, ny, nz = face_unit_normal(positions, faces[f, 0], faces[f, 1], faces[f, 2])
            if nx == 0.0 and ny == 0.0 and nz == 0.0:
                nx, ny, nz = normals[a, 0], normals[a, 1], normals[a, 2]
            out_normals[o, 0] = nx
            out_normals[o, 1] = ny
            out_normals[o, 2] = nz
            out_material[o] = face_material[f]
            edge_point[f, k] = n_vertices + o
            o += 1


def split_paper(positions, normals, vertex_material, faces, face_material, materials, lights,
                eye, q) -> SplitResult:
    """The paper's method as written (the module docstring). Shapes and units: common.py's
    conventions; q in units of the specular contribution."""
    (positions, normals, vertex_material, faces, face_material, materials, lights, eye,
     q) = coerce_inputs(positions, normals, vertex_material, faces, face_material, materials,
                        lights, eye, q)
    n_v, n_f = positions.shape[0], faces.shape[0]
    unit_normals = unit_copy(normals)

    # Classify: where does each face's highlight cross its edges?
    split_t = np.empty((n_f, 3), np.float64)
    _paper_classify(faces, positions, unit_normals, face_material, materials, lights, eye, q,
                    split_t)

    # New vertices, per triangle, at prefix-sum offsets.
    n_new = np.count_nonzero(split_t > 0.0, axis=1)
    vertex_offsets = (np.cumsum(n_new) - n_new).astype(np.int64)
    total_new = int(n_new.sum())
    new_positions = np.empty((total_new, 3), np.float64)
    new_normals = np.empty((total_new, 3), np.float64)
    new_material = np.empty(total_new, np.int32)
    edge_point = np.empty((n_f, 3), np.int32)
    _paper_vertices(faces, split_t, vertex_offsets, n_v, positions, unit_normals, face_material,
                    new_positions, new_normals, new_material, edge_point)
    all_positions = np.concatenate([positions, new_positions])

    # Split faces into pieces at prefix-sum offsets.
    pieces = n_new + 1
    offsets = (np.cumsum(pieces) - pieces).astype(np.int64)
    n_out = int(pieces.sum())
    out_faces = np.empty((n_out, 3), np.int32)
    out_parent = np.empty(n_out, np.int32)
    out_class = np.empty(n_out, np.int8)
    out_depth = np.empty(n_out, np.int8)
    fill_pieces(faces, edge_point, np.full(n_f, -1, np.int32), offsets, all_positions,
                np.arange(n_f, dtype=np.int32), np.zeros(n_f, np.int8), np.zeros(n_f, np.int8),
                1, True, out_faces, out_parent, out_class, out_depth)

    stats = first_level_stats(pieces, np.zeros(n_f, np.bool_))
    stats.update(depth_reached=int(total_new > 0), vertices_added=total_new,
                 triangles_out=n_out)
    return SplitResult(all_positions, np.concatenate([normals, new_normals]),
                       np.concatenate([vertex_material, new_material]), out_faces, out_parent,
                       out_class, out_depth, stats)
