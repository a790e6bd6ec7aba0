"""Compile (or load from numba's cache) a split method's kernels before a render is timed."""
import numpy as np

from ..kernels.lighting import make_lights, make_materials
from ..modes import SPLIT_PAPER
from . import refine
from .paper import split_paper
from .refine import refine_tables, split_refine
from .refine_bound import CONE_COLUMNS
from .refine_error import lighting_arrays


def _first_pass_arguments():
    """refine._first_serial's arguments on a mesh of no faces, its tables made here in the dtypes
    that refine_tables and coerce_inputs give (so that no kernel of refine_tables' runs)."""
    materials, lights = _fan_lighting()
    tables = lighting_arrays(materials, lights, 0.001)
    eye = np.array([0.0, 0.0, 3.0])
    return (np.zeros((CONE_COLUMNS, 0)), np.zeros(0, np.int32), np.zeros((0, CONE_COLUMNS)),
            np.zeros(0, np.int32), np.zeros((0, 3)), np.zeros((0, 3)),
            np.zeros((0, 3), np.int32), np.zeros(0, np.int32)) + tables + (eye, 0.001)


def compile_first_pass_kernels():
    """Compile the refinement's first pass (refine._first_serial, _first_requests and all they
    call) on a mesh of no faces: a cold adaptive start's parent does this while it would wait
    for its child, which compiles the refinement loop first (compile_refine_kernels)."""
    first = _first_pass_arguments()
    refine._first_serial(*first)
    refine._first_requests(*first, np.int64(2))


def compile_refine_kernels():
    """Compile the refinement's own kernels (refine._refine, _first_serial, _first_requests, and
    everything they call) on a mesh of no faces, its tables made here in the dtypes that
    refine_tables and coerce_inputs give, so that no kernel of refine_tables' runs: the cold
    adaptive start's child calls this first, while its parent's mesh loading compiles those
    (the same mesh kernels; the child's warm_up_splits then loads them from the cache). The
    loop comes first, from a first pass's outputs made in their dtypes (refine._first_arrays),
    since the parent compiles the first pass meanwhile (compile_first_pass_kernels): by the time
    this child reaches it, it loads from the cache. tests/test_highlight.py checks that these
    are the signatures a real split compiles."""
    def ints(*shape):
        return np.zeros(shape, np.int32)

    def floats(*shape):
        return np.zeros(shape)

    first = _first_pass_arguments()
    tables, eye = first[8:14], first[14]
    request, model, state = refine._first_arrays(0, len(tables[0]))
    mesh = (floats(0, 3), floats(0, 3), floats(0, 3), ints(0), ints(0, 3), ints(0))
    edges = (ints(0), ints(0), ints(0), ints(0, 3), ints(1), ints(0))
    refine._refine(*mesh, *edges, request, model, state, *tables, eye, 0.001, np.int64(3),
                   np.int64(refine.BUDGET_MIN), np.int64(2), np.zeros(len(refine.PHASES),
                                                                    np.int64))
    compile_first_pass_kernels()


def _fan_lighting():
    """The warm-up's (materials, lights): a shiny material, a directional and a point light."""
    materials = make_materials([dict(albedo=(0.8, 0.8, 0.8), ka=0.1, kd=0.7, ks=1.0,
                                     shininess=200.0, specular_color=(1.0, 1.0, 1.0),
                                     two_sided=False)])
    lights = make_lights([dict(kind="directional", vector=(0.3, 0.2, -1.0),
                               radiance=(1.0, 1.0, 1.0)),
                          dict(kind="point", vector=(0.2, 0.1, 3.0), radiance=(1.0, 1.0, 1.0))])
    return materials, lights


def warm_up_splits(method, grid=None):
    """Run split method `method` (modes.SPLIT_PAPER: the paper's split, SPLIT_ADAPTIVE: the
    adaptive refinement; only that one, so a mode compiles its own kernels) once on a small mesh
    that splits every way (edge and interior peaks, several passes). A scene's own one-triangle
    warm-up does not do: the rejection tests dismiss it, and the estimate kernels would compile
    inside the first timed render. grid: also on this WorldMesh, as the scene warm-up's large
    grid reaches the parallel variants."""
    # A fan of four triangles around a centre whose normals tilt outwards by 50 degrees, lit
    # and seen from straight ahead: the highlight sits on the shared edges and inside.
    positions = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0],
                          [0.0, -1.0, 0.0]])
    tilt = np.sin(np.radians(50.0))
    normals = np.array([[0.0, 0.0, 1.0]] + [[x * tilt, y * tilt, np.cos(np.radians(50.0))]
                                            for x, y in ((1, 0), (0, 1), (-1, 0), (0, -1))])
    faces = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1]], np.int32)
    materials, lights = _fan_lighting()
    eye = np.array([0.0, 0.0, 3.0])
    meshes = [(positions, normals, np.zeros(5, np.int32), faces, np.zeros(4, np.int32), None)]
    if grid is not None:  # its edge table with the normals, as with_edge_table builds it
        meshes.append((grid.positions, grid.normals, grid.vertex_material, grid.faces,
                       grid.face_material, grid.normals))
    for p, n, vertex_material, f, face_material, table_normals in meshes:
        args = (p, n, vertex_material, f, face_material, materials, lights, eye)
        if method == SPLIT_PAPER:
            split_paper(*args, 0.001)
        else:
            split_refine(*args, 0.001, 3, tables=refine_tables(p, f, table_normals))
