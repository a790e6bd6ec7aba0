"""What the highlight splits share (the paper's, paper.py, and the refinement, refine.py): the
specular term, class codes and input coercion.

Conventions
-----------
- positions (V, 3) float64 world space; normals (V, 3) float64 unit; vertex_material (V,) int32;
  faces (F, 3) int32, counter-clockwise seen from the front; face_material (F,) int32;
  materials, lights: the tables of kernels/lighting.py (MAT_*, LIGHT_* columns).
- Edge k of a face (v0, v1, v2) runs from v_k to v_{(k+1) % 3}; its split point is m_k.
- Threshold q is in units of the specular term's contribution to the pixel value. For light j
  and material m the specular contribution at cosine c = N.H is
      S(c) = ks[m] * max_rgb(radiance[j] * specular_color[m]) * max(0, c)^shininess[m]
  (lighting.specular_scale and lighting.specular_power), and S = 0 where N.L <= 0, as vertex
  and pixel lighting light it. A (light, material) pair whose scale is 0 never splits anything.
- H = unit(L + V) with a local viewer, V = unit(eye - p), L = lighting.light_direction at p.
- Two-sided materials are also tested with -N (lighting lights a back side with -N).
- Two crossed edges leave a quadrilateral; both methods cut it along its shorter 3D diagonal
  (ties: the diagonal from the split point of the first crossed edge).
"""
import numpy as np

from ..jit import njit, njit_inline
from ..kernels.lighting import (LIGHT_COLUMNS, MAT_COLUMNS, MAT_SHININESS, MAT_TWO_SIDED,
                                halfway, light_direction, specular_power, unit3, unit3_rows)

# face_class of SplitResult: the first-level split of the parent, 2/3/4 pieces, or these.
CLASS_UNSPLIT = 0
CLASS_INTERIOR = 5


@njit
def specular(scale, shininess, nx, ny, nz, hx, hy, hz, lx, ly, lz):
    """S for unit normal n; 0 where N.L <= 0 (lighting lights no specular there)."""
    if nx * lx + ny * ly + nz * lz <= 0.0:
        return 0.0
    return scale * specular_power(nx * hx + ny * hy + nz * hz, shininess)


@njit_inline
def halfway_at(light, j, px, py, pz, eye):
    """H and L for light j at point p (local viewer), as vertex lighting forms them."""
    lx, ly, lz = light_direction(light, j, px, py, pz)
    vx, vy, vz = unit3(eye[0] - px, eye[1] - py, eye[2] - pz)
    hx, hy, hz = halfway(lx, ly, lz, vx, vy, vz)
    return hx, hy, hz, lx, ly, lz


@njit_inline
def sides(mat, m):
    """2 for a two-sided material (tested with N and -N), else 1."""
    return 2 if mat[m, MAT_TWO_SIDED] != 0.0 else 1


@njit
def dist2(positions, i, j):
    """|p_i - p_j|^2."""
    dx = positions[i, 0] - positions[j, 0]
    dy = positions[i, 1] - positions[j, 1]
    dz = positions[i, 2] - positions[j, 2]
    return dx * dx + dy * dy + dz * dz


def coerce_inputs(positions, normals, vertex_material, faces, face_material, materials, lights,
                  eye, q, mesh_checked=False, known_materials=0):
    """Validate and coerce the inputs to the one dtype/layout every kernel sees. mesh_checked:
    these positions, normals and faces passed before (the O(V + F) checks are skipped);
    known_materials: these vertex_material and face_material passed the index check against
    that many materials before (0: never), so with at least as many now it is skipped."""
    positions = np.ascontiguousarray(positions, np.float64).reshape(-1, 3)
    normals = np.ascontiguousarray(normals, np.float64).reshape(-1, 3)
    vertex_material = np.ascontiguousarray(vertex_material, np.int32).reshape(-1)
    faces = np.ascontiguousarray(faces, np.int32).reshape(-1, 3)
    face_material = np.ascontiguousarray(face_material, np.int32).reshape(-1)
    eye = np.ascontiguousarray(eye, np.float64).reshape(3)
    materials = np.ascontiguousarray(materials, np.float64).reshape(-1, MAT_COLUMNS)
    lights = np.ascontiguousarray(lights, np.float64).reshape(-1, LIGHT_COLUMNS)
    n_v, n_f = positions.shape[0], faces.shape[0]
    if normals.shape[0] != n_v or vertex_material.shape[0] != n_v:
        raise ValueError("positions, normals and vertex_material must have one row per vertex")
    if face_material.shape[0] != n_f:
        raise ValueError("face_material must have one entry per face")
    check_materials = not (known_materials > 0 and materials.shape[0] >= known_materials)
    problem = input_problem(positions, normals, vertex_material, faces, face_material,
                            materials, eye, not mesh_checked, check_materials)
    if problem:
        raise ValueError(INPUT_PROBLEMS[problem])
    q = float(q)
    if not q >= 0.0:
        raise ValueError("q must be >= 0")
    return positions, normals, vertex_material, faces, face_material, materials, lights, eye, q


# input_problem's codes, in the order it checks.
INPUT_PROBLEMS = {1: "faces index a vertex out of range",
                  2: "vertex_material indexes a material out of range",
                  3: "face_material indexes a material out of range",
                  4: "positions must be finite", 5: "normals must be finite",
                  6: "eye must be finite", 7: "shininess must be >= 0"}


# One pass in one call: a split runs once per frame, and a dozen numpy reductions here cost a
# fifth of a small mesh's split (each call some microseconds on caches a frame has just swept).
@njit
def input_problem(positions, normals, vertex_material, faces, face_material, materials, eye,
                  check_mesh, check_materials):
    """The first INPUT_PROBLEMS code the inputs break, or 0. check_mesh: also the O(V + F)
    checks of the faces' vertex indices and of finite positions and normals; check_materials:
    the O(V + F) checks of the material indices."""
    n_v = positions.shape[0]
    n_m = materials.shape[0]
    if check_mesh:
        for f in range(faces.shape[0]):
            for k in range(3):
                if faces[f, k] < 0 or faces[f, k] >= n_v:
                    return 1
    for v in range(vertex_material.shape[0] if check_materials else 0):
        if vertex_material[v] < 0 or vertex_material[v] >= n_m:
            return 2
    for f in range(face_material.shape[0] if check_materials else 0):
        if face_material[f] < 0 or face_material[f] >= n_m:
            return 3
    if check_mesh:
        for v in range(n_v):
            for c in range(3):
                if not np.isfinite(positions[v, c]):
                    return 4
        for v in range(n_v):
            for c in range(3):
                if not np.isfinite(normals[v, c]):
                    return 5
    for c in range(3):
        if not np.isfinite(eye[c]):
            return 6
    for m in range(n_m):
        if not materials[m, MAT_SHININESS] >= 0.0:
            return 7
    return 0


def unit_copy(normals):
    """(V, 3) normals made unit as the kernels round (lighting.unit3_rows)."""
    out = np.empty_like(normals)
    unit3_rows(normals, out)
    return out
