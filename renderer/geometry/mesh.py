"""Mesh repair: face and smooth normals, edge defects and closure, normal repair and welding.

Arrays: positions (V, 3) float64, normals (V, 3) float64 unit, faces (F, 3) int32.
"""
import numpy as np

from ..errors import UserError
from ..jit import njit
from ..types import Closure, LoadReport, MeshData
from .edges import edge_key


# Faces per slice where work goes a slice at a time: each (F, 3) float64 temporary is 1.5 MB
# instead of full size (240 MB for a 10M-face mesh). Slices this small are no slower (they stay
# in cache) and halve the peak of larger ones (a 1M-face torus: 191 MB, 411 MB with 2^20).
CHUNK = 1 << 16


def _chunks(count):
    """Slices covering range(count) in steps of CHUNK."""
    return [slice(i, min(i + CHUNK, count)) for i in range(0, count, CHUNK)] or [slice(0, 0)]


def _cross(a, b):
    """Row-wise a x b of (N, 3) arrays: np.cross's products and differences in its order (so
    the same bits), without its copies and axis shuffles (2x faster)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    np.subtract(a[:, 1] * b[:, 2], a[:, 2] * b[:, 1], out=out[:, 0])
    np.subtract(a[:, 2] * b[:, 0], a[:, 0] * b[:, 2], out=out[:, 1])
    np.subtract(a[:, 0] * b[:, 1], a[:, 1] * b[:, 0], out=out[:, 2])
    return out


def _face_cross(positions, faces):
    """(F, 3) (p1 - p0) x (p2 - p0): twice the area times the unit normal."""
    out = np.empty((len(faces), 3))
    for rows in _chunks(len(faces)):
        f = faces[rows]
        p0 = positions[f[:, 0]]
        out[rows] = _cross(positions[f[:, 1]] - p0, positions[f[:, 2]] - p0)
    return out


def _row_norms(v):
    """(N,) np.linalg.norm(v, axis=1), a slice at a time (the same bits, no (N, 3) squares)."""
    out = np.empty(len(v))
    for rows in _chunks(len(v)):
        out[rows] = np.linalg.norm(v[rows], axis=1)
    return out


def _unit(cross, length):
    """cross / length row-wise, (0, 0, 0) where length is 0."""
    length = length[:, None]
    return np.divide(cross, length, out=np.zeros_like(cross), where=length > 0)


def face_normals(positions, faces):
    """(F, 3) unit geometric normals; (0, 0, 0) for zero-area faces."""
    cross = _face_cross(positions, faces)
    return _unit(cross, np.linalg.norm(cross, axis=1))


def smooth_normals(positions, faces):
    """(V, 3) angle-weighted vertex normals over positions merged by exact equality, so seams
    that split a vertex (UVs, patch borders) do not make shading discontinuous. Rows may be zero
    where incident faces cancel; repair_normals fixes those."""
    unique, merged = unique_rows(positions)
    return _smooth_normals(positions, faces, face_normals(positions, faces), merged, len(unique))


def _smooth_normals(positions, faces, fn, merged, merged_count):
    """smooth_normals with the face normals fn (F, 3) and the merged positions (inverse (V,)
    into merged_count unique positions) given."""
    # Corner angles from the three edge vectors, a slice of faces at a time; p0 - p1 is exactly
    # -(p1 - p0), so three differences give both edge vectors of every corner, bit for bit.
    angle = np.empty((3, len(faces)))
    for rows in _chunks(len(faces)):
        p0, p1, p2 = (positions[faces[rows, k]] for k in range(3))
        e01, e02, e12 = p1 - p0, p2 - p0, p2 - p1
        for corner, (b, c) in enumerate(((e01, e02), (e12, -e01), (-e02, -e12))):
            cos = np.einsum("ij,ij->i", b, c)
            sin = np.linalg.norm(_cross(b, c), axis=1)
            # Well defined for degenerate corners (0 weight).
            np.arctan2(sin, cos, out=angle[corner, rows])
    # Sum fn * angle per merged position: corner 0 of every face in face order, then corner 1,
    # then corner 2, one component at a time. np.add.at adds in exactly that order whether it is
    # given a slice or all of it, so slicing does not change a bit of the sums and needs no
    # full-size index and weight arrays (720 MB for a 10M-face mesh).
    acc = np.zeros((3, merged_count))
    for corner in range(3):
        for rows in _chunks(len(faces)):
            target = merged[faces[rows, corner]]
            for k in range(3):
                np.add.at(acc[k], target, fn[rows, k] * angle[corner, rows])
    return acc.T[merged]


def unique_rows(rows):
    """(unique rows in lexicographic order, inverse (N,) int64 with unique[inverse] == rows):
    what np.unique(rows, axis=0, return_inverse=True) gives for rows with no NaN and no -0.0
    (load_mesh makes every zero +0.0), from a stable lexsort of the columns; np.unique sorts a
    structured view, 5-10x slower."""
    order = np.lexsort(rows.T[::-1])
    ranked = rows[order]
    first = np.empty(len(rows), bool)
    first[:1] = True
    np.any(ranked[1:] != ranked[:-1], axis=1, out=first[1:])
    unique = ranked[first]
    del ranked
    inverse = np.empty(len(rows), np.int64)
    inverse[order] = np.cumsum(first) - 1
    return unique, inverse


def repair_normals(normals, positions, faces, fn=None):
    """Unit normals; rows that are zero-length or non-finite take the normal of the first
    non-degenerate face using the vertex, else +Z. fn: face_normals(positions, faces) if known.
    Returns (normals, repaired count)."""
    normals = np.array(normals, np.float64)
    length = np.linalg.norm(normals, axis=1)
    bad = ~np.isfinite(length) | (length < 1e-12)
    normals[~bad] /= length[~bad, None]
    if bad.any():
        fn = face_normals(positions, faces) if fn is None else fn
        fallback = np.zeros_like(normals)
        fallback[:, 2] = 1.0
        good_face = np.linalg.norm(fn, axis=1) > 0
        # Reverse order so the first face using the vertex wins the assignment.
        for corner in range(3):
            idx = faces[good_face, corner][::-1]
            fallback[idx] = fn[good_face][::-1]
        normals[bad] = fallback[bad]
    return normals, int(bad.sum())


def _first_occurrences(faces, vertex_count):
    """(F,) bool: False for a face whose corners, in the same cyclic order, an earlier face
    already has."""
    n = np.int64(max(vertex_count, 1))
    if vertex_count < 2**20:
        # One int64 key per face (n^3 < 2^60): one stable sort instead of lexsort's three.
        key = np.empty(len(faces), np.int64)
        for rows in _chunks(len(faces)):
            c = _rotate_min_first(faces[rows]).astype(np.int64)
            key[rows] = (c[:, 0] * n + c[:, 1]) * n + c[:, 2]
        order = np.argsort(key, kind="stable")
        ranked = key[order]
        repeat = np.r_[False, ranked[1:] == ranked[:-1]]
    else:
        canonical = _rotate_min_first(faces).astype(np.int64)
        order = np.lexsort((canonical[:, 2], canonical[:, 1], canonical[:, 0]))
        ranked = canonical[order]
        repeat = np.r_[False, (ranked[1:] == ranked[:-1]).all(axis=1)]
    keep = np.ones(len(faces), bool)
    keep[order[repeat]] = False  # a stable sort keeps the first occurrence of each face
    return keep


def _rotate_min_first(faces):
    """Each face's corners rotated (winding kept) so the smallest index comes first."""
    k = np.argmin(faces, axis=1)
    idx = (k[:, None] + np.arange(3)[None, :]) % 3
    return np.take_along_axis(faces, idx, axis=1)


# Bits of closure's int64 keys (the sign bit left out).
KEY_BITS = 63

# A part whose signed volume is at most this fraction of the sum of its faces' |volume_terms|
# encloses nothing: a two-sided fin pair cancels to rounding (~1e-16), while a solid's ratio is
# of order 1 (exactly 1 for a convex one around the centre).
VOLUME_RTOL = 1e-9


def volume_terms(positions, faces, cross):
    """(F,) float64 six times the signed volume of the tetrahedron each face spans with the
    centre c of the positions' box: (p0 - c) . cross, cross (F, 3) = (p1 - p0) x (p2 - p0). Over
    a closed part they sum to six times its volume, positive when its faces wind counter-
    clockwise seen from outside (the divergence theorem); c keeps the terms small for a mesh far
    from the origin."""
    centred = positions - (positions.min(axis=0) + positions.max(axis=0)) / 2
    out = np.empty(len(faces))
    for rows in _chunks(len(faces)):
        first = faces[rows, 0]
        # Column by column: 3x faster than gathering (n, 3) rows for einsum.
        out[rows] = (centred[first, 0] * cross[rows, 0] + centred[first, 1] * cross[rows, 1]
                     + centred[first, 2] * cross[rows, 2])
    return out


def closure(faces, position_id, n_positions, positions, cross):
    """Closure of faces (F, 3) int whose vertex v sits at position id position_id[v] (int,
    < n_positions; vertices of equal positions share one) of positions (V, 3); cross (F, 3) the
    faces' (p1 - p0) x (p2 - p0) (volume_terms, needed only for a closed, consistent mesh).

    One int64 key per face side, sorted once: the undirected geometric edge (edges.edge_key of
    its two position ids), then its direction (1 from the higher id to the lower), then, where
    the bits allow (under about 2.6M faces), the face. Counting equal keys gives the edge uses;
    in a closed, consistent mesh each edge is then two keys in a row, so the face bits pair the
    faces across every edge, and a union-find of those pairs gives the parts whose volumes are
    summed. (Above the bit budget, parts join at shared positions instead of edges, which
    differs only for solids touching at a single vertex.)"""
    n_faces = len(faces)
    n = np.int64(max(int(n_positions), 1))
    face_bits = max((n_faces - 1).bit_length(), 1)
    packed = (int(n * n - 1).bit_length() + 1 + face_bits) <= KEY_BITS
    shift = face_bits if packed else 0
    # Filled a slice at a time into one buffer and sorted in place: the only full-size array.
    keys = np.empty(3 * n_faces, np.int64)
    for rows in _chunks(n_faces):
        ids = position_id[faces[rows]].astype(np.int64)
        face = np.arange(rows.start, rows.stop, dtype=np.int64)
        for corner in range(3):
            a, b = ids[:, corner], ids[:, (corner + 1) % 3]
            key = edge_key(a, b, n)
            key *= 2
            key += a > b
            if packed:
                key <<= shift
                key |= face
            keys[corner * n_faces + rows.start:corner * n_faces + rows.stop] = key
    keys.sort()
    edges, shared, crowded = _run_counts(keys, shift + 1, (0, 1, 2))
    (repeated,) = _run_counts(keys, shift, (1,))
    result = Closure(open_edges=edges - shared, non_manifold_edges=crowded,
                     inconsistent_edges=repeated)
    if not (result.closed and result.consistent) or n_faces == 0:
        return result
    if packed:
        mask = np.int64((1 << shift) - 1)
        labels, parts = part_labels((keys[0::2] & mask).astype(np.int32),
                                    (keys[1::2] & mask).astype(np.int32), np.int64(n_faces))
    else:
        del keys
        ids = position_id[faces].astype(np.int32)
        vertex_part, parts = part_labels(np.concatenate([ids[:, 0], ids[:, 0]]),
                                         np.concatenate([ids[:, 1], ids[:, 2]]), n)
        labels = vertex_part[ids[:, 0]]
    terms = volume_terms(positions, faces, cross)
    volume = np.bincount(labels, terms, parts)
    scale = np.bincount(labels, np.abs(terms), parts)
    inward = int(np.count_nonzero(~(volume > VOLUME_RTOL * scale)))
    return result._replace(parts=int(parts), inward_parts=inward)


def mesh_closure(positions, faces):
    """Closure of a mesh given as arrays (positions (V, 3) float64, faces (F, 3) int, no zero-
    area faces), as load_mesh finds it for a file."""
    positions = np.ascontiguousarray(positions, np.float64).reshape(-1, 3)
    faces = np.ascontiguousarray(faces).reshape(-1, 3)
    unique, position_id = unique_rows(positions + 0.0)  # -0.0 and 0.0 are one position
    return closure(faces, position_id, len(unique), positions, _face_cross(positions, faces))


def _run_counts(sorted_keys, shift, limits):
    """For the sorted values v = sorted_keys >> shift: per limit, how many distinct values occur
    more than `limit` times (0: how many distinct values). A run longer than limit has its first
    element equal to the one `limit` places on. A slice at a time, so no full-size temporary."""
    n = len(sorted_keys)
    counts = [0] * len(limits)
    for rows in _chunks(n):
        i, j = rows.start, rows.stop
        values = sorted_keys[max(i - 1, 0):min(j + max(limits), n)] >> shift
        off = 1 if i > 0 else 0  # values[off + t] is element i + t
        here = values[off:off + j - i]
        start = np.ones(j - i, bool)
        if i > 0:
            np.not_equal(here, values[:j - i], out=start)
        else:
            np.not_equal(here[1:], here[:-1], out=start[1:])
        for c, limit in enumerate(limits):
            if limit == 0:
                counts[c] += int(np.count_nonzero(start))
                continue
            ahead = values[off + limit:off + limit + j - i]
            m = len(ahead)
            counts[c] += int(np.count_nonzero(start[:m] & (ahead == here[:m])))
    return counts


@njit
def part_labels(a, b, n):
    """(labels (n,) int32, count): the connected parts of n nodes joined by the pairs a[i] -
    b[i] (int32 arrays), numbered 0.. in order of their lowest node. Union-find with path
    halving; a root is always its set's lowest node, so labels follow node order."""
    parent = np.arange(n)
    for i in range(a.shape[0]):
        x = np.int64(a[i])
        y = np.int64(b[i])
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        while parent[y] != y:
            parent[y] = parent[parent[y]]
            y = parent[y]
        if x < y:
            parent[y] = x
        elif y < x:
            parent[x] = y
    labels = np.empty(n, np.int32)
    count = 0
    for v in range(n):
        root = v
        while parent[root] != root:
            root = parent[root]
        if root == v:
            labels[v] = count
            count += 1
        else:
            labels[v] = labels[root]  # root < v: labelled already
    return labels, count


def weld(positions, normals, faces):
    """Merge vertices equal in both position and normal, so edges across UV or patch seams are
    shared by index (the adaptive split relies on shared edges to stay crack-free). Vertices with
    one position but different normals stay apart: those are creases the file asked for."""
    unique, merged = unique_rows(positions)
    return _weld(normals, faces, unique, merged)


def _weld(normals, faces, unique_positions, merged):
    """weld() given the merged positions (unique_positions[merged] == positions). The result is
    sorted by (position, normal), as np.unique over the six columns sorts it."""
    # The first vertex of each merged position; if every vertex has its position's normal (no
    # creases, the usual case), welding is the position merge itself.
    first = first_uses(merged, len(unique_positions))
    if (normals == normals[first][merged]).all():
        return (unique_positions, np.ascontiguousarray(normals[first]),
                merged[faces].astype(np.int32))
    # Creases: sort by (merged position, normal); merged indices follow position order. (Rows
    # may carry more columns than a normal, e.g. a vertex colour, which then also keeps
    # vertices apart.)
    order = np.lexsort(tuple(normals[:, k] for k in range(normals.shape[1] - 1, -1, -1))
                       + (merged,))
    ranked_m, ranked_n = merged[order], normals[order]
    new = np.r_[True, (ranked_m[1:] != ranked_m[:-1])
                | (ranked_n[1:] != ranked_n[:-1]).any(axis=1)]
    inverse = np.empty(len(merged), np.int64)
    inverse[order] = np.cumsum(new) - 1
    return (np.ascontiguousarray(unique_positions[ranked_m[new]]),
            np.ascontiguousarray(ranked_n[new]), inverse[faces].astype(np.int32))


def first_uses(values, count):
    """(count,) int64: where each of 0..count - 1 first occurs in the 1-D integer array values
    (each must occur)."""
    first = np.empty(count, np.int64)
    # Assigned from the back: where a value repeats, its first occurrence is written last.
    first[values[::-1]] = np.arange(len(values) - 1, -1, -1)
    return first


def fetch_order(faces, vertex_count):
    """(order (V,) int64, faces (F, 3) int32): the vertices renumbered in the order the faces
    first use them (positions[order] etc. are the renumbered arrays; the faces, their order and
    their corners' order unchanged, index them), every vertex being used. Vertices a face uses
    then lie near those of the faces before it in memory, as GPU pipelines order a vertex buffer
    (meshoptimizer's optimizeVertexFetch): the per-face passes (triangle setup) gather three
    vertices per face, and from vertices sorted by position (the weld's order) or appended per
    edge (subdivision) most of those gathers missed the cache on large meshes."""
    order = np.argsort(first_uses(np.asarray(faces).reshape(-1), vertex_count))
    renumbered = np.empty(vertex_count, np.int32)
    renumbered[order] = np.arange(vertex_count, dtype=np.int32)
    return order, renumbered[faces]


def clean_mesh(path, positions, normals, faces, albedo=None):
    """(MeshData, LoadReport) of raw arrays read from `path`: zero-area and duplicate faces
    dropped, unused vertices removed, normals made (or repaired) and equal vertices welded
    (README "Mesh defects"). albedo: (V, 3) linear vertex colours or None, kept with their
    vertices (vertices of one position and normal but different colours stay apart); the
    vertices come in the order the faces first use them (fetch_order). Raises
    UserError naming path when nothing is left."""
    had_file_normals = normals is not None

    # Drop faces that cover no area (repeated index or collinear corners): they raster nothing
    # and have no normal.
    cross = _face_cross(positions, faces)
    area2 = _row_norms(cross)
    keep = area2 > 0
    dropped = len(faces) - int(keep.sum())
    if len(faces) == dropped:
        raise UserError(f"{path}: every triangle has zero area")
    # Exact duplicates (same corners, same winding) draw the same pixels twice: drop them.
    # A face repeated with the opposite winding is a two-sided "fin" and is kept.
    if dropped:
        faces, cross, area2 = faces[keep], cross[keep], area2[keep]
    keep = _first_occurrences(faces, len(positions))
    duplicates = len(faces) - int(keep.sum())
    if duplicates:
        faces, cross, area2 = faces[keep], cross[keep], area2[keep]
    del keep
    # Unreferenced vertices carry no shading and would only inflate the counts below.
    used = np.zeros(len(positions), bool)
    used[faces.reshape(-1)] = True
    if not used.all():
        faces = (np.cumsum(used, dtype=np.int64) - 1).astype(np.int32)[faces]
        positions = positions[used]
        normals = normals[used] if had_file_normals else None
        albedo = albedo[used] if albedo is not None else None
    del used

    unique, merged = unique_rows(positions)
    # Edge defects and closure over welded positions: the surface as it is drawn, seams joined.
    shape = closure(faces, merged, len(unique), positions, cross)
    # face_normals(positions, faces), from the same cross product, in place (every face left
    # has area2 > 0).
    fn = cross
    fn /= area2[:, None]
    del cross, area2
    if not had_file_normals:
        normals = _smooth_normals(positions, faces, fn, merged, len(unique))
    else:
        # Zero-length or NaN file normals take the smooth normal where that one is usable.
        bad = ~(np.linalg.norm(normals, axis=1) > 1e-12)
        if bad.any():
            normals[bad] = _smooth_normals(positions, faces, fn, merged, len(unique))[bad]
    bad_before = int((~(np.linalg.norm(normals, axis=1) > 1e-12)).sum())
    normals, repaired = repair_normals(normals, positions, faces, fn)
    del fn
    normals += 0.0  # zeros stored as +0.0 whichever sign a file or the arithmetic gave
    if albedo is None:
        positions, normals, faces = _weld(normals, faces, unique, merged)
    else:
        positions, rows, faces = _weld(np.hstack([normals, albedo]), faces, unique, merged)
        normals, albedo = np.ascontiguousarray(rows[:, :3]), np.ascontiguousarray(rows[:, 3:])
    order, faces = fetch_order(faces, len(positions))
    positions, normals = positions[order], normals[order]
    albedo = albedo[order] if albedo is not None else None
    return (MeshData(positions, normals, faces, albedo, shape),
            LoadReport(dropped, max(repaired, bad_before), had_file_normals, duplicates,
                       shape.non_manifold_edges, shape.inconsistent_edges))
