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
    their node transforms, so multi-part files keep their layout. Plain OBJ and PLY files are read
    without trimesh (see _read_plain); everything else, and anything unusual in those, by
    trimesh."""
    plain = _read_plain(path)
    if plain is not None:
        return plain
    return _parts_trimesh(path)


def _parts_trimesh(path):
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


# ---- Plain OBJ and PLY without trimesh ---------------------------------------------------------
# Importing trimesh pulls in scipy: 0.5 s, more than loading and rendering the full-resolution
# bunny at 1920x1080 together. Most meshes are files of the plainest kind, which numpy reads in a
# few passes. These readers accept only that kind, exactly, and return None for anything else
# (other records, odd whitespace, short lines, bad numbers, indices out of range, ...), which
# then goes to trimesh: so errors, and every file they do not accept, behave as before. For the
# files they accept they give what trimesh.load(path, process=False) gives (tests compare the
# two on every shared mesh and on generated files).

PLAIN_FORMATS = ("obj", "ply")

# PLY scalar type names (trimesh's table).
_PLY_TYPES = {"char": "i1", "uchar": "u1", "short": "i2", "ushort": "u2", "int": "i4",
              "uint": "u4", "float": "f4", "double": "f8", "int8": "i1", "uint8": "u1",
              "int16": "i2", "uint16": "u2", "int32": "i4", "uint32": "u4", "int64": "i8",
              "uint64": "u8", "float16": "f2", "float32": "f4", "float64": "f8"}
_PLY_FORMATS = {b"format ascii 1.0": None, b"format binary_little_endian 1.0": "<",
                b"format binary_big_endian 1.0": ">"}


def _read_plain(path):
    """[(positions, normals or None, faces int64)] for a plain OBJ or PLY file, else None."""
    ext = os.path.splitext(path)[1].lower().lstrip(".")
    if ext not in PLAIN_FORMATS:
        return None
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError:
        return None  # trimesh reports it (permission denied, ...)
    import warnings

    # np.fromstring stops at text it cannot parse with only a DeprecationWarning: make that an
    # error, so bad numbers fall back instead of being read short.
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        try:
            part = _read_plain_obj(data) if ext == "obj" else _read_plain_ply(data)
        except ValueError:
            return None
    return None if part is None else [part]


def _numbers(text, dtype, count):
    """`count` whitespace-separated numbers of text as a 1-D array, or None if there are not
    exactly that many."""
    values = np.fromstring(text, dtype=dtype, sep=" ")
    return values if len(values) == count else None


def _read_plain_obj(data):
    """An OBJ holding only `v x y z` and `f a b c` lines (1-based positive indices; `#` comments
    and blank lines allowed), with vertices no face uses dropped as trimesh drops them."""
    if (not data.isascii() or len(data.translate(None, _CONTROL)) != len(data)
            or any(s in data for s in (b"\\", b"+e", b"-e", b"mtllib", b"usemtl"))):
        return None  # control characters, continuations, exponent quirks, materials
    # Lines as byte ranges and their first two bytes, classified with array operations (a
    # Python loop over the bunny's 105,000 lines costs more than all of the rest).
    b = np.frombuffer(data + b"\n\n", np.uint8)  # every line, even the last, ends in \n
    ends = np.flatnonzero(b == 10)
    starts = np.r_[0, ends[:-1] + 1]
    first, second = b[starts], b[np.minimum(starts + 1, len(b) - 1)]
    is_v = (first == ord("v")) & (second == ord(" "))
    is_f = (first == ord("f")) & (second == ord(" "))
    tokens = _tokens_per_line(b, starts)
    others = ~(is_v | is_f | (first == ord("#")))
    nv, nf = int(is_v.sum()), int(is_f.sum())
    # Other lines must be blank; v and f lines hold 4 tokens each (the letter and 3 numbers).
    if (nv == 0 or nf == 0 or tokens[others].any() or (tokens[is_v] != 4).any()
            or (tokens[is_f] != 4).any()):
        return None
    # The letters occur only at line starts (inside a number they would add a token and fail
    # the count), so blanking them leaves just the numbers.
    positions = _numbers(_lines(data, starts, ends, is_v).replace(b"v", b" "), np.float64, 3 * nv)
    text = _lines(data, starts, ends, is_f).replace(b"f", b" ")
    if positions is None or text.translate(None, b"0123456789 \n"):
        return None  # only unsigned decimal integers: no negative (relative) or v/vt/vn refs
    faces = _numbers(text, np.int64, 3 * nf)
    if faces is None or faces.min() < 1 or faces.max() > nv:
        return None
    faces = faces.reshape(-1, 3) - 1
    positions = positions.reshape(-1, 3)
    used = np.zeros(len(positions), bool)
    used[faces] = True
    if not used.all():
        faces = (np.cumsum(used) - 1)[faces]
        positions = positions[used]
    return positions, None, faces


# Bytes 0-31 but tab and newline: carriage returns, vertical tabs, form feeds, NUL, ...
_CONTROL = bytes(c for c in range(32) if c not in (9, 10))


def _tokens_per_line(b, starts):
    """(lines,) int64: how many blank-separated tokens each line of text b (uint8, lines
    starting at `starts`, each ending in a newline) holds; blanks are space, tab and newline."""
    blank = (b == 32) | (b == 10) | (b == 9)
    token_start = ~blank
    token_start[1:] &= blank[:-1]
    return np.add.reduceat(token_start.view(np.uint8), starts, dtype=np.int64)


def _lines(data, starts, ends, mask):
    """The lines of data where mask is set, each with its newline, joined: one slice per run of
    consecutive chosen lines."""
    edges = np.flatnonzero(np.diff(np.r_[False, mask, False].astype(np.int8)))
    return b"".join(data[starts[i]:ends[j - 1] + 1] for i, j in zip(edges[::2], edges[1::2]))


def _read_plain_ply(data):
    """A PLY with one `vertex` element of scalar properties (x, y, z required; nx, ny, nz kept as
    normals) and one `face` element holding only a list of 3 vertex indices per face."""
    end = data.find(b"\nend_header\n")
    if end < 0:
        return None
    header = data[:end].split(b"\n")
    body = memoryview(data)[end + 12:]
    if len(header) < 2 or header[0] != b"ply" or header[1] not in _PLY_FORMATS:
        return None
    endian = _PLY_FORMATS[header[1]]
    elements = []
    for line in header[2:]:
        words = line.decode("ascii", "replace").split()
        if words and words[0] in ("comment", "obj_info"):
            continue
        if len(words) == 3 and words[0] == "element" and words[2].isdigit():
            elements.append((words[1], int(words[2]), []))
        elif words and words[0] == "property" and elements:
            elements[-1][2].append(words[1:])
        else:
            return None
    if [e[0] for e in elements] != ["vertex", "face"]:
        return None
    (_, nv, vprops), (_, nf, fprops) = elements
    names = [p[1] for p in vprops if len(p) == 2 and p[0] in _PLY_TYPES]
    if (nv == 0 or nf == 0 or len(names) != len(vprops) or len(set(names)) != len(names)
            or not {"x", "y", "z"} <= set(names)):
        return None
    if (len(fprops) != 1 or len(fprops[0]) != 4 or fprops[0][0] != "list"
            or fprops[0][3] not in ("vertex_indices", "vertex_index")
            or fprops[0][1] not in _PLY_TYPES or fprops[0][2] not in _PLY_TYPES
            or _PLY_TYPES[fprops[0][1]][0] not in "iu" or _PLY_TYPES[fprops[0][2]][0] not in "iu"):
        return None
    vtypes = [_PLY_TYPES[p[0]] for p in vprops]
    if endian is None:
        vertex, counts, index = _ply_ascii_body(bytes(body), names, vtypes, nv, nf,
                                                _PLY_TYPES[fprops[0][2]])
        if vertex is None:
            return None
    else:
        vdtype = np.dtype([(n, endian + t) for n, t in zip(names, vtypes)])
        fdtype = np.dtype([("count", endian + _PLY_TYPES[fprops[0][1]]),
                           ("index", endian + _PLY_TYPES[fprops[0][2]], (3,))])
        if len(body) != nv * vdtype.itemsize + nf * fdtype.itemsize:
            return None  # a truncated or padded file, or lists longer than 3: trimesh decides
        vertex = np.frombuffer(body, vdtype, nv)
        faces = np.frombuffer(body, fdtype, nf, offset=nv * vdtype.itemsize)
        counts, index = faces["count"], faces["index"]
    if not (counts == 3).all():
        return None
    positions = np.column_stack([vertex[c] for c in "xyz"]).astype(np.float64)
    normals = (np.column_stack([vertex[c] for c in ("nx", "ny", "nz")]).astype(np.float64)
               if {"nx", "ny", "nz"} <= set(names) else None)
    return positions, normals, index.astype(np.int64)


def _ply_ascii_body(body, names, vtypes, nv, nf, index_type):
    """(vertex columns {name: array}, face counts, (F, 3) indices) of an ASCII PLY body whose
    lines are exactly nv vertex rows of len(names) numbers and nf rows `3 a b c`, else
    (None, None, None). Values are parsed as float64 and cast to the declared types, as trimesh
    does."""
    fail = None, None, None
    if body.translate(None, b"0123456789.-+eE \n"):
        return fail  # tabs, carriage returns, nan/inf words, ...: trimesh reads those
    b = np.frombuffer(body + b"\n", np.uint8)
    per_line = _tokens_per_line(b, np.r_[0, np.flatnonzero(b == 10)[:-1] + 1])
    k = len(names)
    if (len(per_line) < nv + nf or (per_line[:nv] != k).any()
            or (per_line[nv:nv + nf] != 4).any() or per_line[nv + nf:].any()):
        return fail  # rows of other lengths, or more rows: trimesh decides
    values = _numbers(body, np.float64, nv * k + nf * 4)
    if values is None:
        return fail
    rows = values[:nv * k].reshape(nv, k)
    vertex = {n: rows[:, i].astype(t) for i, (n, t) in enumerate(zip(names, vtypes))}
    face_rows = values[nv * k:].reshape(nf, 4)
    index = face_rows[:, 1:]
    if (index != np.round(index)).any() or np.abs(index).max() >= 2**31:
        return fail
    return vertex, face_rows[:, 0], index.astype(index_type)


# Faces per slice where work goes a slice at a time: temporaries of 1.5 MB per (F, 3) float64
# array instead of full-size ones (240 MB each for a 10M-face mesh). Measured on a 1M-face torus:
# process peak 191 MB with 2^16, 239 MB with 2^18, 411 MB with 2^20, and no slower (the slices
# stay in cache).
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
    # -(p1 - p0), so these are the values the per-corner differences gave.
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
    # given a slice or all of it, so the sums keep their bits, without full-size index and weight
    # arrays (720 MB for a 10M-face mesh).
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


def _concatenate(path, parts):
    """(positions (V, 3) float64 with every zero +0.0, file normals (V, 3) float64 or None,
    faces (F, 3) int32) of the parts with faces, checked."""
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
        if had_file_normals:
            normals.append(n)
        faces.append(f + offset if offset else f)
        offset += len(v)
    if not faces:
        raise UserError(f"{path}: contains no triangles (empty, truncated or not a mesh file)")
    if offset >= 2**31:
        raise UserError(f"{path}: {offset} vertices; at most {2**31 - 1} are supported")
    # Adding +0.0 turns -0.0 into +0.0 and changes nothing else: exact-equality merging then
    # sees equal values as equal bits, whichever sign of zero a file wrote.
    positions = (np.concatenate(positions) if len(positions) > 1 else positions[0]) + 0.0
    normals = np.concatenate(normals).astype(np.float64) if had_file_normals else None
    faces = np.concatenate(faces).astype(np.int32)
    return positions, normals, faces


def load_mesh(path):
    """MeshData and LoadReport for a mesh file. Raises UserError for unreadable or empty input."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise UserError(f"{path}: no such file")
    if os.path.isdir(path):
        raise UserError(f"{path}: is a directory, not a mesh file")
    positions, normals, faces = _concatenate(path, _parts(path))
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
    non_manifold, inconsistent = edge_defects(faces)
    # Unreferenced vertices carry no shading and would only inflate the counts below.
    used = np.zeros(len(positions), bool)
    used[faces.reshape(-1)] = True
    if not used.all():
        faces = (np.cumsum(used, dtype=np.int64) - 1).astype(np.int32)[faces]
        positions = positions[used]
        normals = normals[used] if had_file_normals else None
    del used

    # face_normals(positions, faces), from the same cross product, in place (every face left
    # has area2 > 0).
    fn = cross
    fn /= area2[:, None]
    del cross, area2
    unique, merged = unique_rows(positions)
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
    normals += 0.0
    positions, normals, faces = _weld(normals, faces, unique, merged)
    return (MeshData(positions, normals, faces),
            LoadReport(dropped, max(repaired, bad_before), had_file_normals, duplicates,
                       non_manifold, inconsistent))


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


def edge_defects(faces):
    """(non-manifold edge count, inconsistently wound edge count) over vertex indices: an
    undirected edge used by more than two faces; a directed edge used twice (its two faces
    disagree on the winding)."""
    n = np.int64(faces.max()) + 1
    # One int64 key per edge (n^2 < 2^63 for any mesh that fits in memory): a 1-D sort, far
    # cheaper than np.unique over rows. Filled a slice at a time into one buffer (directed
    # edges, then undirected) and sorted in place: the only full-size array.
    keys = np.empty(3 * len(faces), np.int64)
    counts = []
    for directed, limit in ((True, 1), (False, 2)):
        for corner in range(3):
            for rows in _chunks(len(faces)):
                a = faces[rows, corner].astype(np.int64)
                b = faces[rows, (corner + 1) % 3].astype(np.int64)
                at = slice(corner * len(faces) + rows.start, corner * len(faces) + rows.stop)
                keys[at] = a * n + b if directed else np.minimum(a, b) * n + np.maximum(a, b)
        keys.sort()
        counts.append(_max_run_over(keys, limit))
    inconsistent, non_manifold = counts
    return non_manifold, inconsistent


def _max_run_over(sorted_keys, limit):
    """How many distinct keys occur more than `limit` times in a sorted array: a run longer than
    limit has its first element equal to the one `limit` places on."""
    if len(sorted_keys) <= limit:
        return 0
    long_run = sorted_keys[limit:] == sorted_keys[:-limit]
    run_start = np.empty(len(long_run), bool)
    run_start[0] = True
    np.not_equal(sorted_keys[1:len(long_run)], sorted_keys[:len(long_run) - 1], out=run_start[1:])
    return int(np.count_nonzero(long_run & run_start))


def weld(positions, normals, faces):
    """Merge vertices equal in both position and normal, so edges across UV or patch seams are
    shared by index (the adaptive split relies on shared edges to stay crack-free). Vertices with
    one position but different normals stay apart: those are creases the file asked for."""
    unique, merged = unique_rows(positions)
    return _weld(normals, faces, unique, merged)


def _weld(normals, faces, unique_positions, merged):
    """weld() given the merged positions (unique_positions[merged] == positions). The result is
    sorted by (position, normal), as np.unique over the six columns sorts it."""
    count = len(unique_positions)
    # The first vertex of each merged position; if every vertex has its position's normal (no
    # creases, the usual case), welding is the position merge itself.
    first = np.empty(count, np.int64)
    first[merged[::-1]] = np.arange(len(merged) - 1, -1, -1)
    if (normals == normals[first][merged]).all():
        return (unique_positions, np.ascontiguousarray(normals[first]),
                merged[faces].astype(np.int32))
    # Creases: sort by (merged position, normal); merged indices follow position order.
    order = np.lexsort((normals[:, 2], normals[:, 1], normals[:, 0], merged))
    ranked_m, ranked_n = merged[order], normals[order]
    new = np.r_[True, (ranked_m[1:] != ranked_m[:-1])
                | (ranked_n[1:] != ranked_n[:-1]).any(axis=1)]
    inverse = np.empty(len(merged), np.int64)
    inverse[order] = np.cumsum(new) - 1
    return (np.ascontiguousarray(unique_positions[ranked_m[new]]),
            np.ascontiguousarray(ranked_n[new]), inverse[faces].astype(np.int32))


def mesh_extensions():
    """File extensions (lower case, no dot) trimesh can load."""
    import trimesh

    return set(trimesh.available_formats())
