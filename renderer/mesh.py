"""Load meshes with trimesh (the project's only trimesh import) into plain arrays.

MeshData arrays:
    positions : (V, 3) float64, object space
    normals   : (V, 3) float64, unit (file normals where the file has them, else smooth
                angle-weighted normals over merged positions)
    faces     : (F, 3) int32, counter-clockwise front faces
"""
import os
from typing import NamedTuple

import numpy as np

from .errors import UserError


class MeshData(NamedTuple):
    positions: np.ndarray
    normals: np.ndarray
    faces: np.ndarray


class LoadReport(NamedTuple):
    """What loading repaired or noticed, for the user's warning line (README "Mesh defects")."""
    dropped_degenerate_faces: int
    repaired_normals: int
    had_file_normals: bool
    dropped_duplicate_faces: int = 0
    non_manifold_edges: int = 0
    inconsistent_winding_edges: int = 0

    def warning(self, path):
        """One line listing what was repaired or noticed, or None."""
        parts = []
        if self.dropped_degenerate_faces:
            parts.append(f"dropped {self.dropped_degenerate_faces} zero-area faces")
        if self.dropped_duplicate_faces:
            parts.append(f"dropped {self.dropped_duplicate_faces} duplicate faces")
        if self.repaired_normals:
            parts.append(f"repaired {self.repaired_normals} zero-length or non-finite normals")
        if self.non_manifold_edges:
            parts.append(f"{self.non_manifold_edges} non-manifold edges (rendered as they are)")
        if self.inconsistent_winding_edges:
            parts.append(f"{self.inconsistent_winding_edges} edges with inconsistent winding "
                         "(rendered as they are; back-face culling may drop faces)")
        return f"{path}: " + ", ".join(parts) if parts else None


def _file_normals(geometry):
    # trimesh keeps normals read from the file in its cache; computing `vertex_normals` on a
    # mesh without them would silently invent area-weighted ones, so look before touching it.
    cache = getattr(geometry, "_cache", None)
    if cache is not None and "vertex_normals" in cache.cache:
        n = np.asarray(geometry.vertex_normals, np.float64)
        if n.shape == geometry.vertices.shape:
            return n
    return None


def _parts(path):
    """[(positions, normals or None, faces)] in the file's world frame: scenes are flattened with
    their node transforms, so multi-part files keep their layout."""
    import trimesh

    try:
        loaded = trimesh.load(path, process=False)
    except PermissionError:
        raise UserError(f"{path}: permission denied") from None
    except IndexError:
        raise UserError(f"{path}: face indices out of range (file corrupt or truncated?)") from None
    except Exception as exc:  # trimesh raises many types for bad files; all are user input errors
        detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise UserError(f"{path}: cannot read mesh: malformed or truncated file ({detail})") from None
    if isinstance(loaded, trimesh.Scene):
        parts = []
        for node in loaded.graph.nodes_geometry:
            transform, geom_name = loaded.graph[node]
            geom = loaded.geometry[geom_name]
            if not isinstance(geom, trimesh.Trimesh):
                continue
            v = np.asarray(geom.vertices, np.float64)
            n = _file_normals(geom)
            v = v @ transform[:3, :3].T + transform[:3, 3]
            if n is not None:
                n = n @ np.linalg.inv(transform[:3, :3])  # normals take the inverse transpose
            parts.append((v, n, np.asarray(geom.faces, np.int64)))
        return parts
    if isinstance(loaded, trimesh.Trimesh):
        return [(np.asarray(loaded.vertices, np.float64), _file_normals(loaded),
                 np.asarray(loaded.faces, np.int64))]
    raise UserError(f"{path}: holds a {type(loaded).__name__} with no triangles, not a mesh")


def face_normals(positions, faces):
    """(F, 3) unit geometric normals; (0, 0, 0) for zero-area faces."""
    p0, p1, p2 = (positions[faces[:, i]] for i in range(3))
    cross = np.cross(p1 - p0, p2 - p0)
    length = np.linalg.norm(cross, axis=1, keepdims=True)
    return np.divide(cross, length, out=np.zeros_like(cross), where=length > 0)


def smooth_normals(positions, faces):
    """(V, 3) angle-weighted vertex normals over positions merged by exact equality, so seams
    that split a vertex (UVs, patch borders) do not make shading discontinuous. Rows may be zero
    where incident faces cancel; repair_normals fixes those."""
    unique, merged = np.unique(positions, axis=0, return_inverse=True)
    merged = merged.reshape(-1)
    fn = face_normals(positions, faces)
    acc = np.zeros((len(unique), 3))
    for corner in range(3):
        a = positions[faces[:, corner]]
        b = positions[faces[:, (corner + 1) % 3]] - a
        c = positions[faces[:, (corner + 2) % 3]] - a
        cos = np.einsum("ij,ij->i", b, c)
        sin = np.linalg.norm(np.cross(b, c), axis=1)
        angle = np.arctan2(sin, cos)  # well defined for degenerate corners (0 weight)
        np.add.at(acc, merged[faces[:, corner]], fn * angle[:, None])
    return acc[merged]


def repair_normals(normals, positions, faces):
    """Unit normals; rows that are zero-length or non-finite take the normal of the first
    non-degenerate face using the vertex, else +Z. Returns (normals, repaired count)."""
    normals = np.array(normals, np.float64)
    length = np.linalg.norm(normals, axis=1)
    bad = ~np.isfinite(length) | (length < 1e-12)
    normals[~bad] /= length[~bad, None]
    if bad.any():
        fn = face_normals(positions, faces)
        fallback = np.zeros_like(normals)
        fallback[:, 2] = 1.0
        good_face = np.linalg.norm(fn, axis=1) > 0
        # Reverse order so the first face using the vertex wins the assignment.
        for corner in range(3):
            idx = faces[good_face, corner][::-1]
            fallback[idx] = fn[good_face][::-1]
        normals[bad] = fallback[bad]
    return normals, int(bad.sum())


def load_mesh(path):
    """MeshData and LoadReport for a mesh file. Raises UserError for unreadable or empty input."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise UserError(f"{path}: no such file")
    if os.path.isdir(path):
        raise UserError(f"{path}: is a directory, not a mesh file")
    parts = _parts(path)
    positions, normals, faces = [], [], []
    offset = 0
    had_file_normals = bool(parts) and all(n is not None for _, n, _ in parts)
    for v, n, f in parts:
        if len(f) == 0:
            continue
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
            raise UserError(f"{path}: malformed vertex or face records (expected 3 coordinates "
                            "per vertex, 3 indices per triangle)")
        if f.min() < 0 or f.max() >= len(v):
            raise UserError(f"{path}: face indices out of range (0..{len(v) - 1})")
        if not np.isfinite(v).all():
            raise UserError(f"{path}: vertex positions contain NaN or Inf")
        positions.append(v)
        normals.append(n if n is not None and had_file_normals else np.full(v.shape, np.nan))
        faces.append(f + offset)
        offset += len(v)
    if not faces:
        raise UserError(f"{path}: contains no triangles (empty, truncated or not a mesh file)")
    positions = np.concatenate(positions)
    faces = np.concatenate(faces)
    normals = np.concatenate(normals)

    # Drop faces that cover no area (repeated index or collinear corners): they raster nothing
    # and have no normal.
    area2 = np.linalg.norm(np.cross(positions[faces[:, 1]] - positions[faces[:, 0]],
                                    positions[faces[:, 2]] - positions[faces[:, 0]]), axis=1)
    keep = area2 > 0
    dropped = int((~keep).sum())
    faces = faces[keep]
    if len(faces) == 0:
        raise UserError(f"{path}: every triangle has zero area")
    # Exact duplicates (same corners, same winding) draw the same pixels twice: drop them.
    # A face repeated with the opposite winding is a two-sided "fin" and is kept.
    canonical = _rotate_min_first(faces).astype(np.int64)
    order = np.lexsort((canonical[:, 2], canonical[:, 1], canonical[:, 0]))
    ranked = canonical[order]
    repeat = np.r_[False, (ranked[1:] == ranked[:-1]).all(axis=1)]
    keep_dup = np.ones(len(faces), bool)
    keep_dup[order[repeat]] = False  # a stable sort keeps the first occurrence of each face
    duplicates = int(repeat.sum())
    faces = faces[keep_dup]
    non_manifold, inconsistent = edge_defects(faces)
    # Unreferenced vertices carry no shading and would only inflate the counts below.
    used = np.zeros(len(positions), bool)
    used[faces.reshape(-1)] = True
    new_index = np.cumsum(used) - 1
    positions, normals, faces = positions[used], normals[used], new_index[faces]

    if not had_file_normals:
        normals = smooth_normals(positions, faces)
    else:
        # Zero-length or NaN file normals take the smooth normal where that one is usable.
        bad = ~(np.linalg.norm(normals, axis=1) > 1e-12)
        if bad.any():
            normals[bad] = smooth_normals(positions, faces)[bad]
    bad_before = int((~(np.linalg.norm(normals, axis=1) > 1e-12)).sum())
    normals, repaired = repair_normals(normals, positions, faces)
    positions, normals, faces = weld(positions, normals, faces)
    return (MeshData(positions, normals, faces),
            LoadReport(dropped, max(repaired, bad_before), had_file_normals, duplicates,
                       non_manifold, inconsistent))


def _rotate_min_first(faces):
    """Each face's corners rotated (winding kept) so the smallest index comes first."""
    k = np.argmin(faces, axis=1)
    idx = (k[:, None] + np.arange(3)[None, :]) % 3
    return np.take_along_axis(faces, idx, axis=1)


def edge_defects(faces):
    """(non-manifold edge count, inconsistently wound edge count) over vertex indices: an
    undirected edge used by more than two faces; a directed edge used twice (its two faces
    disagree on the winding)."""
    a = np.concatenate([faces[:, 0], faces[:, 1], faces[:, 2]]).astype(np.int64)
    b = np.concatenate([faces[:, 1], faces[:, 2], faces[:, 0]]).astype(np.int64)
    n = int(max(a.max(), b.max())) + 1
    # One int64 key per edge (n^2 < 2^63 for any mesh that fits in memory): a 1-D sort, far
    # cheaper than np.unique over rows.
    directed = np.sort(a * n + b)
    undirected = np.sort(np.minimum(a, b) * n + np.maximum(a, b))
    return _max_run_over(undirected, 2), _max_run_over(directed, 1)


def _max_run_over(sorted_keys, limit):
    """How many distinct keys occur more than `limit` times in a sorted array."""
    starts = np.flatnonzero(np.r_[True, sorted_keys[1:] != sorted_keys[:-1]])
    runs = np.diff(np.r_[starts, len(sorted_keys)])
    return int((runs > limit).sum())


def weld(positions, normals, faces):
    """Merge vertices equal in both position and normal, so edges across UV or patch seams are
    shared by index (the adaptive split relies on shared edges to stay crack-free). Vertices with
    one position but different normals stay apart: those are creases the file asked for."""
    key = np.concatenate([positions, normals], axis=1)
    unique, inverse = np.unique(key, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    return (np.ascontiguousarray(unique[:, :3]), np.ascontiguousarray(unique[:, 3:]),
            inverse[faces].astype(np.int32))


def mesh_extensions():
    """File extensions (lower case, no dot) trimesh can load."""
    import trimesh

    return set(trimesh.available_formats())
