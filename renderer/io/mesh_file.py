"""Read mesh files into arrays and repair them (geometry.mesh.clean_mesh). Plain OBJ and PLY
files are read with numpy; every other file, including OBJ and PLY files the plain readers do not
accept, goes through trimesh (the library's only trimesh import)."""
import logging
import os
import re
from contextlib import contextmanager

import numpy as np

from ..errors import UserError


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


@contextmanager
def _trimesh_log_kept():
    """Keep trimesh's log records (e.g. a traceback for a texture it cannot find) from reaching
    the user: with no handler of the program's own, Python prints warnings and their tracebacks
    to stderr. What the file holds and is not rendered is named by _unused_content instead."""
    logger = logging.getLogger("trimesh")
    kept = []
    handler = logging.Handler()
    handler.emit = kept.append
    propagate = logger.propagate
    logger.addHandler(handler)
    logger.propagate = False
    try:
        yield kept
    finally:
        logger.removeHandler(handler)
        logger.propagate = propagate


def _parts_trimesh(path, notes=None):
    """_parts for any file trimesh reads; notes (a list, if given) receives the names of the
    materials and textures its geometry carries."""
    import trimesh

    try:
        with _trimesh_log_kept():
            loaded = trimesh.load(path, process=False)
    except PermissionError:
        raise UserError(f"{path}: permission denied") from None
    except IndexError:
        raise UserError(f"{path}: face indices out of range (file corrupt or truncated?)") from None
    except Exception as exc:  # trimesh raises many types for bad files; all are user input errors
        detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise UserError(f"{path}: cannot read mesh: malformed or truncated file ({detail})") from None
    if notes is not None:
        geometries = (loaded.geometry.values() if isinstance(loaded, trimesh.Scene)
                      else [loaded])
        notes += [note for g in geometries for note in _visual_notes(g)]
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
            parts.append((v, n, np.asarray(geom.faces, np.int64), _vertex_colours(geom)))
        return parts
    if isinstance(loaded, trimesh.Trimesh):
        return [(np.asarray(loaded.vertices, np.float64), _file_normals(loaded),
                 np.asarray(loaded.faces, np.int64), _vertex_colours(loaded))]
    raise UserError(f"{path}: holds a {type(loaded).__name__} with no triangles, not a mesh")


def _vertex_colours(geometry):
    """(V, 3) float64 colours in [0, 1] (8-bit values / 255, as the file stores them: sRGB) of a
    trimesh geometry with per-vertex colours, else None."""
    visual = getattr(geometry, "visual", None)
    if getattr(visual, "kind", None) != "vertex":
        return None
    colours = np.asarray(visual.vertex_colors)
    if colours.shape != (len(geometry.vertices), 4):
        return None
    return colours[:, :3] / 255.0


def _visual_notes(geometry):
    """["material 'name'", "texture"]: what a trimesh geometry's visual carries beyond plain
    geometry (the renderer uses the scene's material)."""
    visual = getattr(geometry, "visual", None)
    material = getattr(visual, "material", None)
    if getattr(visual, "kind", None) != "texture" or material is None:
        return []
    notes = []
    name = getattr(material, "name", None)
    if name:
        notes.append(f"material '{name}'")
    image = getattr(material, "image", None) or getattr(material, "baseColorTexture", None)
    if image is not None:
        notes.append(f"texture of material '{name}'" if name else "a texture")
    return notes


# OBJ material records and PLY texture comments, named in the warning whether or not the file
# they name exists.
_OBJ_MATERIAL = re.compile(rb"^[ \t]*(mtllib|usemtl)[ \t]+([^\r\n#]*\S)", re.M)
_MTL_TEXTURE = re.compile(rb"^[ \t]*(map_\w+|bump|disp|decal|refl)[ \t]+(?:-\S+[ \t]+\S+[ \t]+)*"
                          rb"([^\r\n#]*\S)", re.M)
_PLY_TEXTURE = re.compile(rb"^comment[ \t]+texturefile[ \t]+([^\r\n]*\S)", re.M | re.I)


def _unused_content(path, notes):
    """[names]: the materials and textures the file at path names (OBJ mtllib / usemtl and the
    .mtl's maps, PLY TextureFile comments, trimesh's notes), each once, in order, missing files
    marked; none of them is rendered."""
    ext = os.path.splitext(path)[1].lower()
    found = []
    try:
        with open(path, "rb") as fh:
            data = fh.read() if ext == ".obj" else fh.read(1 << 16)
    except OSError:
        return list(dict.fromkeys(notes))
    folder = os.path.dirname(os.path.abspath(path))

    def named(kind, name):
        exists = os.path.isfile(os.path.join(folder, name))
        return f"{kind} {name}" + ("" if exists else " (missing)"), exists

    if ext == ".obj":
        for kind, name in _OBJ_MATERIAL.findall(data):
            name = name.decode("utf-8", "replace")
            if kind == b"usemtl":
                found.append(f"material '{name}'")
                continue
            line, exists = named("material library", name)
            found.append(line)
            if exists:
                with open(os.path.join(folder, name), "rb") as fh:
                    for _, tex in _MTL_TEXTURE.findall(fh.read()):
                        found.append(named("texture", tex.decode("utf-8", "replace"))[0])
    elif ext == ".ply":
        head = data[:data.find(b"end_header")] if b"end_header" in data else data
        for tex in _PLY_TEXTURE.findall(head):
            found.append(named("texture", tex.decode("utf-8", "replace"))[0])
    else:
        found += notes
    return list(dict.fromkeys(found))


# ---- Plain OBJ and PLY without trimesh ---------------------------------------------------------
# Importing trimesh pulls in scipy: 0.5 s, more than loading and rendering the full-resolution
# bunny at 1920x1080 together. Most meshes are files of the plainest kind, which numpy reads in a
# few passes. These readers accept only that kind, exactly, and return None for anything else
# (other records, odd whitespace, short lines, bad numbers, indices out of range, ...), which
# then goes to trimesh: so errors, and every file they do not accept, are trimesh's. For the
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
        except _BadStrips as exc:  # trimesh does not read strips: nothing else can
            raise UserError(f"{path}: cannot decode the triangle strips ({exc})") from None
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
    return positions, None, faces, None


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
    kinds = [e[0] for e in elements]
    if kinds not in (["vertex", "face"], ["vertex", "tristrips"]):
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
    if kinds[1] == "tristrips":
        return _read_ply_strips(body, endian, names, vtypes, nv, nf,
                                _PLY_TYPES[fprops[0][1]], _PLY_TYPES[fprops[0][2]])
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
    return positions, normals, index.astype(np.int64), _ply_colours(vertex, names, vtypes)


def _ply_colours(vertex, names, vtypes):
    """(V, 3) float64 uchar red, green, blue / 255, None without them; raises ValueError for
    colours of other types (trimesh reads those)."""
    if not {"red", "green", "blue"} <= set(names):
        return None
    types = dict(zip(names, vtypes))
    if any(types.get(c) != "u1" for c in ("red", "green", "blue")):
        raise ValueError("colours other than uchar red, green, blue")
    return np.column_stack([vertex[c] for c in ("red", "green", "blue")]) / 255.0


class _BadStrips(ValueError):
    """A PLY's tristrips element does not match its header."""


def _read_ply_strips(body, endian, names, vtypes, nv, ns, count_type, index_type):
    """(positions, normals or None, faces) of a PLY whose faces are `ns` triangle strips (element
    tristrips: a list of vertex indices per strip, -1 restarting the strip), which trimesh does
    not read. Raises _BadStrips where the body does not hold exactly the vertex rows and the
    strips."""
    if endian is None:
        text = bytes(body)
        if text.translate(None, b"0123456789.-+eE \t\r\n"):
            raise _BadStrips("characters other than numbers in the body")
        values = np.fromstring(text.replace(b"\t", b" ").replace(b"\r", b" "),
                               dtype=np.float64, sep=" ")  # every number, any layout
        rows = values[:nv * len(names)]
        if len(rows) != nv * len(names):
            raise _BadStrips(f"{len(rows)} vertex values, expected {nv * len(names)}")
        rows = rows.reshape(nv, len(names))
        vertex = {n: rows[:, i].astype(t) for i, (n, t) in enumerate(zip(names, vtypes))}
        lists = values[nv * len(names):]
        strips, at = [], 0
        for _ in range(ns):
            if at >= len(lists) or lists[at] < 0 or lists[at] != int(lists[at]):
                raise _BadStrips(f"strip {len(strips)} of {ns} is missing or has a bad count")
            count = int(lists[at])
            strips.append(lists[at + 1:at + 1 + count])
            at += 1 + count
        if at != len(lists) or (strips and len(strips[-1]) != count):
            raise _BadStrips("the strip lists do not match their counts")
    else:
        vdtype = np.dtype([(n, endian + t) for n, t in zip(names, vtypes)])
        cdt, idt = np.dtype(endian + count_type), np.dtype(endian + index_type)
        at = nv * vdtype.itemsize
        strips = []
        try:
            vertex = np.frombuffer(body, vdtype, nv)
            for _ in range(ns):
                count = int(np.frombuffer(body, cdt, 1, at)[0])
                at += cdt.itemsize
                if count < 0:
                    raise _BadStrips(f"strip {len(strips)} has a negative length")
                strips.append(np.frombuffer(body, idt, count, at))
                at += count * idt.itemsize
        except _BadStrips:
            raise
        except ValueError:
            raise _BadStrips("the file ends inside the strips (truncated?)") from None
        if at != len(body):
            raise _BadStrips(f"{len(body) - at} bytes after the last strip")
    indices = np.concatenate([np.append(np.asarray(s, np.float64), -1.0) for s in strips]
                             or [np.zeros(0)])
    if (indices != np.round(indices)).any() or (indices < -1).any():
        raise _BadStrips("indices must be whole numbers >= 0, -1 restarting a strip")
    positions = np.column_stack([vertex[c] for c in "xyz"]).astype(np.float64)
    normals = (np.column_stack([vertex[c] for c in ("nx", "ny", "nz")]).astype(np.float64)
               if {"nx", "ny", "nz"} <= set(names) else None)
    return (positions, normals, strip_triangles(indices.astype(np.int64)),
            _ply_colours(vertex, names, vtypes))


def strip_triangles(indices):
    """(F, 3) int64 triangles of triangle strips: indices (N,) int64 with -1 between strips.
    Triangle k of a strip s is (s[k], s[k+1], s[k+2]) for even k and (s[k+1], s[k], s[k+2]) for
    odd k, so all keep the first one's winding; the count restarts after each -1. Degenerate
    triangles (a strip's stitches) are kept here and dropped by the mesh repair."""
    if len(indices) < 3:
        return np.zeros((0, 3), np.int64)
    a, b, c = indices[:-2], indices[1:-1], indices[2:]
    whole = (a >= 0) & (b >= 0) & (c >= 0)
    position = np.arange(len(indices))
    # Index of the last restart marker at or before each position (-1: none).
    last_restart = np.maximum.accumulate(np.where(indices < 0, position, -1))
    odd = (position[:-2] - (last_restart[:-2] + 1)) % 2 == 1
    faces = np.stack([np.where(odd, b, a), np.where(odd, a, b), c], axis=1)
    return faces[whole]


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


def _concatenate(path, parts):
    """(positions (V, 3) float64 with every zero +0.0, file normals (V, 3) float64 or None,
    faces (F, 3) int32, vertex albedo (V, 3) float64 linear or None) of the parts
    (positions, normals, faces, colours) with faces, checked. File colours are display values
    (sRGB, in [0, 1]), so they are decoded to linear albedo."""
    positions, normals, faces, colours = [], [], [], []
    offset = 0
    had_file_normals = bool(parts) and all(p[1] is not None for p in parts)
    had_colours = bool(parts) and all(p[3] is not None for p in parts if len(p[2]))
    for v, n, f, c in parts:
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
        if had_colours:
            if c.shape != v.shape or not np.isfinite(c).all():
                raise UserError(f"{path}: vertex colours malformed (expected 3 finite values "
                                "per vertex)")
            colours.append(c)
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
    albedo = None
    if had_colours:
        from .image import srgb_decode

        albedo = srgb_decode(np.concatenate(colours).astype(np.float64))
    return positions, normals, faces, albedo


def load_mesh(path):
    """MeshData and LoadReport for a mesh file. Raises UserError for unreadable or empty input."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise UserError(f"{path}: no such file")
    if os.path.isdir(path):
        raise UserError(f"{path}: is a directory, not a mesh file")
    notes = []
    plain = _read_plain(path)
    parts = plain if plain is not None else _parts_trimesh(path, notes)
    positions, normals, faces, albedo = _concatenate(path, parts)
    from ..geometry.mesh import clean_mesh  # here, so that importing this module loads no Numba

    mesh, report = clean_mesh(path, positions, normals, faces, albedo)
    if plain is not None and path.lower().endswith(".obj"):
        # The plain OBJ reader accepts no file naming a material (mtllib / usemtl): nothing to
        # search for, and a second pass over the text costs a fifth of the load.
        return mesh, report
    return mesh, report._replace(ignored=tuple(_unused_content(path, notes)))


def trimesh_arrays(mesh):
    """(positions (V, 3) float64, normals (V, 3) or None, faces (F, 3) int64, colours (V, 3)
    uint8 sRGB or None) of a trimesh.Trimesh: normals only where it holds some (read from its
    file or set), not the ones trimesh would compute on request."""
    colours = _vertex_colours(mesh)
    return (np.asarray(mesh.vertices, np.float64), _file_normals(mesh),
            np.asarray(mesh.faces, np.int64),
            None if colours is None else np.round(colours * 255).astype(np.uint8))


def mesh_from_arrays(label, positions, faces, normals=None, colours=None):
    """MeshData and LoadReport for arrays given in code (positions (V, 3), faces (F, 3) integer
    indices, normals (V, 3) or None, colours (V, 3) or (V, 4): uint8 sRGB as a file stores them,
    or floats taken as linear albedo), checked and repaired as a file's are; errors name
    label."""
    try:
        v = np.array(positions, np.float64, ndmin=2)
        f = np.asarray(faces)
        n = None if normals is None else np.array(normals, np.float64, ndmin=2)
    except (TypeError, ValueError) as exc:
        raise UserError(f"{label}: not numeric arrays ({exc})") from None
    if f.size and f.dtype.kind not in "iu":
        raise UserError(f"{label}: faces must be integer vertex indices, got {f.dtype}")
    f = f.astype(np.int64).reshape(-1, 3) if f.ndim == 1 and f.size % 3 == 0 else f.astype(np.int64)
    if n is not None and n.shape != v.shape:
        raise UserError(f"{label}: normals have shape {n.shape}, positions {v.shape}")
    c, linear = None, None
    if colours is not None:
        c = np.asarray(colours)
        if c.ndim != 2 or len(c) != len(v) or c.shape[1] not in (3, 4):
            raise UserError(f"{label}: colours have shape {c.shape}, expected ({len(v)}, 3)")
        if c.dtype == np.uint8:
            c = c[:, :3] / 255.0
        else:
            linear = np.array(c[:, :3], np.float64)
            if not (np.isfinite(linear).all() and (linear >= 0).all()):
                raise UserError(f"{label}: colours must be finite and >= 0")
            c = np.zeros_like(linear)
    positions, normals, faces, albedo = _concatenate(label, [(v, n, f, c)])
    from ..geometry.mesh import clean_mesh

    return clean_mesh(label, positions, normals, faces, linear if linear is not None else albedo)


def mesh_extensions():
    """File extensions (lower case, no dot) trimesh can load."""
    import trimesh

    return set(trimesh.available_formats())
