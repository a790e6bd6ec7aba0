"""Meshes the project makes itself, and files written in each format variant, so a lone clone
(no GOURAUD_TEST_MESHES folder) tests and benchmarks everything the real meshes are used for.

A mesh here is a GenMesh: positions (V, 3) float64, faces (F, 3) int64 counter-clockwise seen
from outside, normals (V, 3) float64 or None (None: the loader computes smooth ones), colours
(V, 3) float64 in [0, 1] or None. No pytest import: the benchmarks use this module too.
"""
import os
from typing import NamedTuple

import numpy as np

from scenes.generate_meshes import icosphere as _icosphere
from scenes.generate_meshes import torus as _torus
from scenes.generate_meshes import uv_sphere as _uv_sphere


class GenMesh(NamedTuple):
    positions: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None = None
    colours: np.ndarray | None = None


def _mesh(positions, faces, normals=None, colours=None):
    return GenMesh(np.asarray(positions, np.float64), np.asarray(faces, np.int64).reshape(-1, 3),
                   None if normals is None else np.asarray(normals, np.float64),
                   None if colours is None else np.asarray(colours, np.float64))


# ---- Shapes ----------------------------------------------------------------------------------

def sphere(segments=24, rings=12, with_normals=True):
    """UV sphere of radius 1 (poles single vertices), analytic normals."""
    v, n, f = _uv_sphere(segments, rings)
    return _mesh(v, f, n if with_normals else None)


def icosphere(levels=2, with_normals=True):
    v, n, f = _icosphere(levels)
    return _mesh(v, f, n if with_normals else None)


def torus(segments=32, sides=16, major=1.0, minor=0.4, with_normals=True):
    v, n, f = _torus(major, minor, segments, sides)
    return _mesh(v, f, n if with_normals else None)


def grid(n=8, size=2.0, height=None):
    """An n x n grid of quads (two triangles each) in the z = 0 plane facing +z, centred on the
    origin; height(x, y) -> z lifts it (normals then smooth, from the loader)."""
    ys, xs = np.mgrid[0:n + 1, 0:n + 1]
    x = (xs.ravel() / n - 0.5) * size
    y = (ys.ravel() / n - 0.5) * size
    z = np.zeros_like(x) if height is None else height(x, y)
    a = (ys[:-1, :-1] * (n + 1) + xs[:-1, :-1]).ravel()
    faces = np.concatenate([np.stack([a, a + 1, a + n + 2], 1),
                            np.stack([a, a + n + 2, a + n + 1], 1)])
    return _mesh(np.stack([x, y, z], axis=1), faces)


def bumpy_sphere(levels=3, amplitude=0.08, frequency=5.0):
    """An icosphere with radial bumps (a smooth function of direction): curved everywhere, so
    highlights sit inside faces and along edges. No file normals."""
    v, _, f = _icosphere(levels)
    r = 1.0 + amplitude * (np.sin(frequency * v[:, 0]) * np.cos(frequency * v[:, 1])
                           + 0.5 * np.sin(frequency * 1.7 * v[:, 2]))
    return _mesh(v * r[:, None], f)


def noisy(mesh, sigma=0.01, seed=0):
    """mesh with every position moved by Gaussian noise of scale sigma (a rough scan); file
    normals dropped, so the loader computes smooth ones over the noise."""
    rng = np.random.default_rng(seed)
    return _mesh(mesh.positions + rng.normal(scale=sigma, size=mesh.positions.shape),
                 mesh.faces, None, mesh.colours)


def creased_cylinder(segments=20, rings=10, radius=0.5, height=2.0):
    """A closed cylinder with hard edges at the caps: side vertices carry radial normals, cap
    vertices (separate, at the same positions) the cap's axial normal. Triangles only."""
    pos, nrm, faces = [], [], []
    phi = 2 * np.pi * np.arange(segments) / segments
    ring = np.stack([radius * np.cos(phi), np.zeros(segments), -radius * np.sin(phi)], axis=1)
    radial = ring / radius
    for k in range(rings + 1):
        pos.append(ring + [0.0, height * (k / rings - 0.5), 0.0])
        nrm.append(radial)
    for k in range(rings):
        for j in range(segments):
            a, b = k * segments + j, k * segments + (j + 1) % segments
            faces += [(a, b, b + segments), (a, b + segments, a + segments)]
    for side, y in ((-1.0, -height / 2), (1.0, height / 2)):
        centre = len(np.concatenate(pos))
        pos.append(np.array([[0.0, y, 0.0]]))
        pos.append(ring + [0.0, y, 0.0])
        nrm.append(np.array([[0.0, side, 0.0]] * (segments + 1)))
        for j in range(segments):
            a, b = centre + 1 + j, centre + 1 + (j + 1) % segments
            faces.append((centre, a, b) if side > 0 else (centre, b, a))
    return _mesh(np.concatenate(pos), faces, np.concatenate(nrm))


def flat_cube(size=1.0):
    """A cube with one normal per face side: 24 vertices (8 corners x 3 sides), 12 triangles."""
    pos, nrm, faces = [], [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = sign
            u, w = np.eye(3)[(axis + 1) % 3], np.eye(3)[(axis + 2) % 3]
            if sign < 0:
                u, w = w, u
            base = len(pos)
            for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                pos.append((n + a * u + b * w) * size / 2)
                nrm.append(n)
            faces += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    return _mesh(pos, faces, nrm)


# ---- Defects ---------------------------------------------------------------------------------

def flipped_winding(mesh, fraction=0.2, seed=0):
    """(mesh with a random `fraction` of its faces wound the other way, flipped face count)."""
    rng = np.random.default_rng(seed)
    flip = rng.random(len(mesh.faces)) < fraction
    faces = mesh.faces.copy()
    faces[flip] = faces[flip][:, ::-1]
    return mesh._replace(faces=faces), int(flip.sum())


class Defects(NamedTuple):
    zero_area: int     # faces with a repeated index or collinear corners
    duplicates: int    # exact repeats (same corners, same winding) of earlier faces
    fin_vertices: int  # vertices used only by a two-sided fin: zero-length smooth normals


def with_defects(mesh, zero_area=5, duplicates=6, fins=4, seed=0):
    """(mesh with the defects of a messy scan added, Defects counts): zero-area faces (repeated
    indices and collinear corners), exact duplicate faces, and `fins` lone triangles stored with
    both windings, whose vertices' smooth normals cancel to zero length (file normals dropped).
    """
    rng = np.random.default_rng(seed)
    pos, faces = mesh.positions, mesh.faces
    extra_pos, extra_faces = [], []
    n = len(pos)
    for i in range(fins):
        c = pos[rng.integers(len(pos))] * 1.02
        tri = c + rng.normal(scale=0.05, size=(3, 3))
        extra_pos.append(tri)
        base = n + 3 * i
        extra_faces += [(base, base + 1, base + 2), (base, base + 2, base + 1)]
    n += 3 * fins
    # Zero area: a repeated index, or three new collinear points on a line parallel to x (the
    # cross product is then exactly zero, which a midpoint in float need not give).
    for i in range(zero_area):
        if i % 2:
            f = faces[rng.integers(len(faces))]
            extra_faces.append((f[0], f[0], f[1]))
        else:
            extra_pos.append(np.array([[0.0, 0.3, 0.1 * i], [0.5, 0.3, 0.1 * i],
                                       [1.0, 0.3, 0.1 * i]]))
            extra_faces.append((n, n + 1, n + 2))
            n += 3
    dup = faces[rng.choice(len(faces), duplicates, replace=False)]
    positions = np.concatenate([pos] + [np.asarray(p, np.float64).reshape(-1, 3)
                                        for p in extra_pos])
    all_faces = np.concatenate([faces, np.asarray(extra_faces, np.int64).reshape(-1, 3), dup])
    return _mesh(positions, all_faces), Defects(zero_area, duplicates, 3 * fins)


def with_colours(mesh, seed=0):
    """mesh with smooth vertex colours in [0.1, 0.9] (a function of position, so welded copies
    of a vertex agree)."""
    p = mesh.positions
    c = 0.5 + 0.4 * np.stack([np.sin(2.1 * p[:, 0] + 0.3), np.sin(1.7 * p[:, 1] + 1.1),
                              np.cos(2.3 * p[:, 2] + seed)], axis=1)
    return mesh._replace(colours=c)


# ---- Files -----------------------------------------------------------------------------------

def _fmt(values):
    return " ".join(repr(float(x)) for x in values)


def obj_text(mesh, normals=True, colours=False, uv=False, quads=None, negative=False,
             header=()):
    """OBJ text: `v x y z [r g b]`, optional `vn` (per vertex), `vt` (spherical u, v with a seam
    where u wraps, so the seam splits vertices), faces `f a`, `a//a`, `a/t` or `a/t/a`.
    quads: (Q, 4) polygons to write instead of faces; negative: relative (negative) indices."""
    lines = list(header)
    cols = mesh.colours if colours else None
    for i, p in enumerate(mesh.positions):
        lines.append("v " + _fmt(p) + ("" if cols is None else " " + _fmt(cols[i])))
    with_n = normals and mesh.normals is not None
    if with_n:
        lines += ["vn " + _fmt(n) for n in mesh.normals]
    polys = mesh.faces if quads is None else np.asarray(quads)
    tex = None
    if uv:
        tex, tex_rows = _seam_uvs(mesh.positions, polys)
        lines += ["vt " + _fmt(t) for t in tex_rows]
    nv = len(mesh.positions)
    for k, poly in enumerate(polys):
        corners = []
        for c, v in enumerate(poly):
            i = v - nv if negative else v + 1
            t = None if tex is None else (tex[k][c] - len(tex_rows) if negative else tex[k][c] + 1)
            if t is None:
                corners.append(f"{i}//{i}" if with_n else f"{i}")
            else:
                corners.append(f"{i}/{t}/{i}" if with_n else f"{i}/{t}")
        lines.append("f " + " ".join(corners))
    return "\n".join(lines) + "\n"


def polygon_cylinder_obj(segments=20, rings=10, radius=0.5, height=2.0):
    """(OBJ text, triangle count) of a closed cylinder written as quads on the side and one
    n-gon per cap, with `vn` normals: radial on the side, axial on the caps (hard edges), the
    way modelling tools export it."""
    phi = 2 * np.pi * np.arange(segments) / segments
    lines = []
    for k in range(rings + 1):
        y = height * (k / rings - 0.5)
        lines += ["v " + _fmt((radius * np.cos(p), y, -radius * np.sin(p))) for p in phi]
    lines += ["vn " + _fmt((np.cos(p), 0.0, -np.sin(p))) for p in phi] + ["vn 0 -1 0", "vn 0 1 0"]
    for k in range(rings):
        for j in range(segments):
            j1 = (j + 1) % segments
            a, b = k * segments + j + 1, k * segments + j1 + 1
            lines.append(f"f {a}//{j + 1} {b}//{j1 + 1} {b + segments}//{j1 + 1} "
                         f"{a + segments}//{j + 1}")
    top = rings * segments
    lines.append("f " + " ".join(f"{j + 1}//{segments + 1}" for j in reversed(range(segments))))
    lines.append("f " + " ".join(f"{top + j + 1}//{segments + 2}" for j in range(segments)))
    return "\n".join(lines) + "\n", 2 * segments * rings + 2 * (segments - 2)


def _seam_uvs(positions, polys):
    """(per-polygon corner texcoord indices, (T, 2) texcoords): u from the longitude, fixed per
    polygon where it wraps (u + 1), so polygons across the seam use other texcoords."""
    u = (np.arctan2(positions[:, 2], positions[:, 0]) / (2 * np.pi)) % 1.0
    r = np.linalg.norm(positions, axis=1)
    w = np.arccos(np.clip(positions[:, 1] / np.where(r > 0, r, 1.0), -1, 1)) / np.pi
    table, index = {}, []
    for poly in polys:
        us = u[list(poly)]
        if us.max() - us.min() > 0.5:
            us = np.where(us < 0.5, us + 1.0, us)
        row = []
        for v, uu in zip(poly, us):
            key = (round(float(uu), 12), round(float(w[v]), 12))
            row.append(table.setdefault(key, len(table)))
        index.append(row)
    return index, np.array(list(table), np.float64)


PLY_FORMATS = ("ascii", "binary_little_endian", "binary_big_endian")


def ply_bytes(mesh, fmt="binary_little_endian", normals=True, colours=False, texture=None,
              strips=None, extra=False, uchar_colours=True):
    """PLY bytes: vertex x y z [nx ny nz] [red green blue (uchar, or float in [0, 1])]
    [confidence]; faces as `list uchar int vertex_indices`, or strips: a list of index lists
    with -1 restart markers, written as element `tristrips` (list int int vertex_indices).
    texture: a file name given in a `comment TextureFile` line."""
    end = {"ascii": "<", "binary_little_endian": "<", "binary_big_endian": ">"}[fmt]
    names = [("x", "f4"), ("y", "f4"), ("z", "f4")]
    if normals and mesh.normals is not None:
        names += [("nx", "f4"), ("ny", "f4"), ("nz", "f4")]
    if colours:
        t = "u1" if uchar_colours else "f4"
        names += [("red", t), ("green", t), ("blue", t)]
    if extra:
        names += [("confidence", "f4")]
    vert = np.zeros(len(mesh.positions), [(n, end + t) for n, t in names])
    for i, n in enumerate("xyz"):
        vert[n] = mesh.positions[:, i]
    if normals and mesh.normals is not None:
        for i, n in enumerate(("nx", "ny", "nz")):
            vert[n] = mesh.normals[:, i]
    if colours:
        for i, n in enumerate(("red", "green", "blue")):
            vert[n] = (np.round(mesh.colours[:, i] * 255) if uchar_colours
                       else mesh.colours[:, i])
    if extra:
        vert["confidence"] = 1.0
    ply_type = {"f4": "float", "u1": "uchar"}
    header = ["ply", f"format {fmt} 1.0", "comment written by tests/mesh_generators.py"]
    if texture:
        header.append(f"comment TextureFile {texture}")
    header += [f"element vertex {len(vert)}"] + [f"property {ply_type[t]} {n}" for n, t in names]
    if strips is None:
        header += [f"element face {len(mesh.faces)}", "property list uchar int vertex_indices"]
    else:
        header += [f"element tristrips {len(strips)}", "property list int int vertex_indices"]
    head = ("\n".join(header + ["end_header"]) + "\n").encode()
    if fmt == "ascii":
        rows = [" ".join(str(x) if isinstance(x, int) else repr(float(x)) for x in r)
                for r in vert.tolist()]
        lists = mesh.faces if strips is None else strips
        rows += [f"{len(s)} " + " ".join(str(int(i)) for i in s) for s in lists]
        return head + ("\n".join(rows) + "\n").encode()
    body = [vert.tobytes()]
    if strips is None:
        face = np.zeros(len(mesh.faces), [("n", "u1"), ("i", end + "i4", (3,))])
        face["n"], face["i"] = 3, mesh.faces
        body.append(face.tobytes())
    else:
        for s in strips:
            body.append(np.array([len(s)] + list(s), end + "i4").tobytes())
    return head + b"".join(body)


def strips_of_grid(n):
    """(strips, triangles) of an n x n grid (grid(n)'s vertices): one strip per row of quads,
    rows separated by -1 restart markers, and the (F, 3) counter-clockwise triangles they
    decode to (strip winding alternates: triangle k of a strip is (s[k], s[k+1], s[k+2]) for
    even k, (s[k+1], s[k], s[k+2]) for odd k)."""
    strip, tris = [], []
    for j in range(n):
        row = []
        for i in range(n + 1):
            row += [(j + 1) * (n + 1) + i, j * (n + 1) + i]
        if strip:
            strip.append(-1)
        strip += row
        for k in range(len(row) - 2):
            a, b, c = row[k], row[k + 1], row[k + 2]
            tris.append((a, b, c) if k % 2 == 0 else (b, a, c))
    return [strip], np.array(tris, np.int64)


def stl_bytes(mesh, binary=True):
    tri = mesh.positions[mesh.faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    if binary:
        rec = np.zeros(len(tri), [("n", "<f4", (3,)), ("v", "<f4", (3, 3)), ("a", "<u2")])
        rec["n"], rec["v"] = n, tri
        return b"\0" * 80 + np.uint32(len(tri)).tobytes() + rec.tobytes()
    out = ["solid generated"]
    for nn, t in zip(n, tri):
        out += [f"facet normal {_fmt(nn)}", "outer loop"] + [f"vertex {_fmt(p)}" for p in t]
        out += ["endloop", "endfacet"]
    return ("\n".join(out + ["endsolid generated"]) + "\n").encode()


def off_text(mesh):
    lines = ["OFF", f"{len(mesh.positions)} {len(mesh.faces)} 0"]
    lines += [_fmt(p) for p in mesh.positions] + ["3 " + " ".join(map(str, f)) for f in mesh.faces]
    return "\n".join(lines) + "\n"


def write(path, data):
    """Write text or bytes to path; returns path."""
    with open(path, "wb") as fh:
        fh.write(data.encode() if isinstance(data, str) else data)
    return path


# ---- Stand-ins for the shared meshes ---------------------------------------------------------
# One generated file per role a real mesh plays in the tests and benchmarks (sizes of the same
# order): a dense noisy scan, a curved mesh of a few thousand faces, a small creased one, a flat
# cube, a mesh with defects, a quad mesh with normals, UV seams.

def stand_ins(folder, names=None):
    """[(name, path)] of the stand-in meshes written to folder (created); names: only those."""
    os.makedirs(folder, exist_ok=True)
    cases = {
        "noisy_bumpy_sphere": lambda p: write(p + ".obj", obj_text(
            noisy(bumpy_sphere(5), 0.002, seed=1), normals=False)),   # 20,480 faces
        "bumpy_sphere": lambda p: write(p + ".ply", ply_bytes(bumpy_sphere(4), "ascii")),
        "torus": lambda p: write(p + ".obj", obj_text(torus(64, 48))),  # 6,144 faces
        "creased_cylinder": lambda p: write(p + ".obj", obj_text(creased_cylinder(20, 10))),
        "flat_cube": lambda p: write(p + ".obj", obj_text(flat_cube(2.0))),
        "scan_with_defects": lambda p: write(p + ".ply", ply_bytes(
            with_defects(noisy(icosphere(4), 0.003, seed=2))[0], "ascii", extra=True)),
        "uv_sphere_seams": lambda p: write(p + ".obj", obj_text(sphere(32, 16), normals=False,
                                                                 uv=True)),
    }
    out = []
    for name, make in cases.items():
        if names is None or name in names:
            out.append((name, make(os.path.join(folder, name))))
    return out


# The stand-in that plays each shared mesh's role (benchmarks/*.py when GOURAUD_TEST_MESHES is
# absent): dense scan, curved mid-size, messy PLY, quads with normals, creased, flat.
STAND_IN_FOR = {"stanford-bunny.obj": "noisy_bumpy_sphere", "teapot.obj": "torus",
                "spot.obj": "bumpy_sphere", "bunny.ply": "scan_with_defects",
                "suzanne.obj": "uv_sphere_seams", "cylinder.obj": "creased_cylinder",
                "cube_compressed.obj": "flat_cube"}
_STAND_IN_FOLDER = []


def stand_in_path(shared_name):
    """Path of the generated stand-in for the shared mesh `shared_name`, written once per process
    to a temporary folder (removed at exit)."""
    if not _STAND_IN_FOLDER:
        import atexit
        import shutil
        import tempfile

        _STAND_IN_FOLDER.append(tempfile.mkdtemp(prefix="gouraud-stand-ins-"))
        atexit.register(shutil.rmtree, _STAND_IN_FOLDER[0], True)
    folder = _STAND_IN_FOLDER[0]
    name = STAND_IN_FOR[shared_name]
    done = [p for p in os.listdir(folder) if os.path.splitext(p)[0] == name]
    return os.path.join(folder, done[0]) if done else stand_ins(folder, [name])[0][1]


def mesh_or_stand_in(shared_name):
    """(path, origin): the shared mesh from GOURAUD_TEST_MESHES ("shared"), else its generated
    stand-in ("stand-in")."""
    from tests.real_meshes import mesh_path

    path = mesh_path(shared_name)
    return (path, "shared") if path else (stand_in_path(shared_name), "stand-in")
