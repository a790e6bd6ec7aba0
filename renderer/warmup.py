"""Compile (or load from Numba's cache) the kernels a render will call, before it is timed.

Run as `python -m gouraud.warmup --splits METHOD[,METHOD]`: compile those split methods' kernels
into Numba's disk cache (the child process of split_compiles_aside); as `python -m gouraud.warmup
--tile-pass MODE vertices|planes [common]`, that mode's tile kernel (the child of
tile_pass_aside), with `common` first the binning and image encoder kernels."""
import contextlib
import os
import subprocess
import sys
import time
from dataclasses import replace

import numpy as np

from .geometry.mesh import part_labels
from .kernels.attributes import CHUNK as PLANES_CHUNK
from .kernels.lighting import VERTEX_CHUNK
from .kernels.pixels import MODE_GOURAUD
from .kernels.raster import SETUP_CHUNK
from .kernels.tiles import tile_kernels_after, vertex_path
from .modes import MODES, ROWS, SPLIT_ADAPTIVE, SPLIT_NONE, split_free
from .pipeline import render
from .types import Camera, WorldMesh
from .world import with_edge_table

# A grid past every kernel's one-chunk threshold (4,096 faces and vertices), so the warm-up
# also reaches the parallel variants a large mesh uses (and the dense-mesh pixel path).
WARM_UP_GRID = 70
# The warm-up renders' camera: the one-triangle mesh and the grid wholly in view.
FACING = Camera((0.0, 0.0, 3.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 60.0, 0.5, 10.0)


def grid_world(n):
    """An n x n quad grid in z = 0 facing +z, spanning [-1, 1]^2 (2 n^2 triangles)."""
    u = np.linspace(-1.0, 1.0, n + 1)
    x, y = np.meshgrid(u, u)
    positions = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    i = np.arange(n)
    a = (i[None, :] + (n + 1) * i[:, None]).ravel()
    faces = np.concatenate([np.column_stack([a, a + 1, a + n + 2]),
                            np.column_stack([a, a + n + 2, a + n + 1])]).astype(np.int32)
    return WorldMesh(positions, np.tile([0.0, 0.0, 1.0], (len(positions), 1)), faces,
                     np.zeros(len(positions), np.int32), np.zeros(len(faces), np.int32))


def warm_up(scene, shadings=None, world=None, children=None, meanwhile=None):
    """Compile (or load from Numba's cache) every kernel `render(scene)` will call, in the
    scene's shading or in each of `shadings`: on a one-triangle scene and on a grid large enough
    for the parallel and dense-mesh paths, with the same dtypes; and the split kernels of each
    mode's own split method, if any. Where those split kernels must compile, a child process
    compiles them meanwhile (split_compiles_aside). world: the WorldMesh the render will draw,
    if known: a mode then warms up only the paths that world takes at the scene's size
    (warm_up_cases; a render that takes another compiles it on the way), a split mode with a
    twin those of the world as loaded (warm_up_split_world adds the split mesh's, after the
    split), and a child process compiles a split-free mode's tile kernel meanwhile
    (tile_pass_aside). children: the split compiles, if already started
    (split_compiles_started). meanwhile: a callable (more warm-up, api's image encoder's) run
    once where this process would first wait for a child, else at the end. Returns the time
    it took in ms."""
    from .io.scene import with_overrides

    t = time.perf_counter()
    pending = [meanwhile] if meanwhile is not None else []

    def idle():
        while pending:
            pending.pop()()

    shadings = list(dict.fromkeys([scene.render.shading] if shadings is None else shadings))
    modes = [MODES[s] for s in shadings]
    if children is None:
        children = split_compiles_aside(modes)
    if children and any(m.split_kernels == SPLIT_ADAPTIVE for m in modes):
        # The refinement's first pass here while the child compiles its loop (the child's
        # compile_refine_kernels takes the loop first, then loads the first pass from the
        # cache); this process would otherwise wait idle for it.
        from .highlight.warmup import compile_first_pass_kernels

        pending.insert(0, compile_first_pass_kernels)
    try:
        if children:
            # Meanwhile, the render kernels: those of the modes without a split, and of each
            # split mode's twin without it (adaptive renders as gouraud does after its split).
            for name in dict.fromkeys(split_free(m) for m in modes):
                if name is not None:
                    twin_scene = with_overrides(scene, shading=name)
                    _warm_up_mode(twin_scene, _cases_for(twin_scene, world))
        if children:
            idle()
    except BaseException:  # an interrupt, or a failure here: nobody waits for the children
        _end(children)
        raise
    _wait(children)
    for shading in shadings:
        mode_scene = with_overrides(scene, shading=shading)
        cases = _cases_for(mode_scene, world)
        child = tile_pass_aside(mode_scene, cases)

        def gate(child=child):
            if child:
                idle()
            _wait(child)

        try:
            with tile_kernels_after(gate):
                _warm_up_mode(mode_scene, cases)
        finally:
            _end(child)  # (done by then, unless interrupted)
    idle()
    return (time.perf_counter() - t) * 1e3


def warm_up_cases(world=None, width=None, height=None):
    """[(WorldMesh, (width, height))]: the warm-up renders. Without a world, all three: one
    triangle (the one-thread variants of the per-item kernels), and a grid past one chunk of
    faces and of vertices (their parallel variants) at a size where it takes the vertex path
    and at one where it takes attribute planes. For a world drawn at width x height, only what
    its render will call (each kernel a render never calls costs a cold start a second or
    more): each per-item kernel picks its variant by its own count (faces for setup and face
    lighting, vertices for vertex lighting, raster triangles for the planes), so a mesh with
    the world's counts on the same sides of those chunks (_counts_like), at the size of each
    pixel path the world may take (its faces' path, and that of half of them: back-face
    culling leaves about half of a closed mesh); for the planes, also with few raster
    triangles from many faces (a mesh mostly out of view)."""
    if world is None:
        grid = grid_world(WARM_UP_GRID)
        return [(_one_triangle(), (8, 8)), (grid, (8, 8)), (grid, (256, 192))]
    return [_spec_case(spec) for spec in _case_specs(world, width, height)]


def _case_specs(world, width, height):
    """warm_up_cases of a world drawn at width x height, as specs (many faces, many vertices,
    vertex path, many raster triangles): which side of each chunk threshold, which pixel
    path."""
    n_faces = len(world.faces)
    counts = (n_faces > SETUP_CHUNK, len(world.positions) > VERTEX_CHUNK)
    specs = []
    for vertices in sorted({vertex_path(n, width, height) for n in (n_faces, n_faces // 2)}):
        for many in (False,) if vertices else sorted({False, n_faces > PLANES_CHUNK}):
            specs.append(counts + (vertices, many))
    return specs


def _spec_case(spec):
    """The warm-up case (WorldMesh, (width, height)) of a _case_specs spec."""
    many_faces, many_vertices, vertices, many = spec
    mesh = _counts_like(many_faces, many_vertices)
    one = len(mesh.faces) == 1
    if vertices:
        return mesh, ((2, 2) if one else (8, 8))
    if not many and len(mesh.faces) > PLANES_CHUNK:
        # Fewer raster triangles than a chunk from as many faces: mostly out of view.
        mesh = mesh._replace(positions=mesh.positions * 10.0)
    return mesh, ((8, 8) if one else (256, 192))


def _one_triangle():
    return WorldMesh(np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]]),
                     np.array([[0.0, 0.0, 1.0]] * 3), np.array([[0, 1, 2]], np.int32),
                     np.zeros(3, np.int32), np.zeros(1, np.int32))


def _counts_like(many_faces, many_vertices):
    """A warm-up mesh, wholly in view of FACING, with more faces than a setup chunk or not and
    more vertices than a lighting chunk or not, as asked (and as many raster triangles as
    faces at 256 x 192)."""
    if not many_faces and not many_vertices:
        return _one_triangle()
    if many_faces:
        # 9,800 faces and 5,041 vertices; 4,608 faces and 2,401 vertices.
        return grid_world(WARM_UP_GRID if many_vertices else 48)
    grid = grid_world(10)  # 200 faces; vertices no face uses, to pass one chunk
    extra = VERTEX_CHUNK + 1 - len(grid.positions)
    return grid._replace(
        positions=np.concatenate([grid.positions, np.zeros((extra, 3))]),
        normals=np.concatenate([grid.normals, np.tile([0.0, 0.0, 1.0], (extra, 1))]),
        vertex_material=np.zeros(len(grid.positions) + extra, np.int32))


def _cases_for(scene, world):
    """warm_up_cases for scene's mode: for world if the mode draws it as loaded, or as its
    split-free twin draws the split mesh (the twin renders the cases, _warm_up_mode, and
    warm_up_split_world adds the paths of the split mesh); else (hybrid) every case."""
    known = _drawn_as_loaded(MODES[scene.render.shading])
    return warm_up_cases(world if known else None, scene.width, scene.height)


def _drawn_as_loaded(mode):
    """Whether a mode's warm-up can follow its world as loaded: a mode without a split, or a
    split mode with a split-free twin (hybrid's split changes the mesh its stages see)."""
    return not mode.uses_split_kernels or split_free(mode) is not None


def world_paths(scene, world):
    """What of `world` decides which paths a render of it in scene's mode takes at the
    scene's size (warm_up_cases' specs), or None where the mode warms up every path (hybrid):
    warm_up for one world warms up every world with equal world_paths."""
    if not _drawn_as_loaded(MODES[scene.render.shading]):
        return None
    return tuple(_case_specs(world, scene.width, scene.height))


def warm_up_split_world(scene, source, split):
    """After scene's split mode split the world `source` (warmed up for by warm_up) into
    `split`: the warm-up renders, in the mode's twin, of the paths the split mesh takes and
    `source` does not (its counts past a chunk threshold, or its pixel path), so the stages
    after the split compile nothing. Returns the time it took in ms."""
    from .io.scene import with_overrides

    t = time.perf_counter()
    twin = split_free(MODES[scene.render.shading])
    if twin is not None and split is not source:
        done = set(_case_specs(source, scene.width, scene.height))
        new = [spec for spec in _case_specs(split, scene.width, scene.height)
               if spec not in done]
        if new:
            _warm_up_mode(with_overrides(scene, shading=twin), [_spec_case(s) for s in new])
    return (time.perf_counter() - t) * 1e3


def _warm_up_mode(scene, cases=None):
    """The warm-up renders `cases` (default: all, warm_up_cases) in scene's mode, then its split
    kernels; with all cases, the mesh loader's kernel too. Given cases, a split mode with a
    twin has the twin render them: its own renders would split the cases' meshes into counts
    of their own, past other thresholds (the 9,800-face grid, split at 256 x 192, takes the
    vertex path: a tile kernel the render may never call)."""
    from .io.scene import with_overrides

    mode = MODES[scene.render.shading]
    every = cases is None
    drawn = scene
    if not every and mode.uses_split_kernels and split_free(mode) is not None:
        drawn = with_overrides(scene, shading=split_free(mode))
    edge_table = MODES[drawn.render.shading].edge_table
    for mesh, (width, height) in warm_up_cases() if every else cases:
        if edge_table:
            mesh = with_edge_table(mesh)
        render(replace(drawn, width=width, height=height, camera=FACING), world=mesh)
    if mode.uses_split_kernels:
        from .highlight import warm_up_splits

        warm_up_splits(mode.split_kernels)
    if every:
        # Loading a closed mesh finds its parts with the loader's one kernel.
        part_labels(np.zeros(1, np.int32), np.zeros(1, np.int32), np.int64(1))


def _tile_kernel_cached(mode, vertices):
    """Whether Numba's disk cache holds the tile kernel a pixel pass (MODE_*) on the vertex
    path or from planes calls (tiles.tile_kernel), for the current source: an index entry
    naming its shade function, where it takes one. True where it cannot tell."""
    from .kernels import tiles

    kernel = tiles.tile_kernel(mode, vertices)
    keys = _cached_keys(kernel)
    if keys is None:
        return True
    if kernel is not tiles._tiles:
        return bool(keys)
    # _tiles has a specialisation per shade function, each a type named after it in the key.
    shade = tiles.SHADE[mode].py_func.__name__
    return any(shade in str(key) for key in keys)


# The (pixel pass, vertex path) whose tile child also compiles the kernels common to every
# render (binning, the image encoder): Gouraud from colour planes, whose tile kernel is the
# lighter half of a cold render (the parent's per-triangle kernels are the longer). Phong's
# tile child is the longer of the two already.
COMMON_IN_CHILD = {(MODE_GOURAUD, False)}


def tile_pass_aside(scene, cases):
    """[a child process compiling into Numba's disk cache the tile kernel that the warm-up
    renders `cases` (of one pixel path) call in scene's mode], or [] if it is cached, if the
    mode has a split (whose child may hold the other core), on one core or under
    NUMBA_DISABLE_JIT.
    The child reaches that kernel with no per-triangle kernel (_compile_tile_pass) while this
    process compiles those, and waits for the child just before its own tile pass
    (tiles.tile_kernels_after): the tile kernel is about half of a cold single render. Where
    the tile kernel is the lighter half (COMMON_IN_CHILD), the child first also compiles the
    binning and image encoder kernels, which this process then loads from the cache."""
    import numba

    mode = MODES[scene.render.shading]
    paths = {vertex_path(len(mesh.faces), width, height) for mesh, (width, height) in cases}
    if numba.config.DISABLE_JIT or mode.uses_split_kernels or len(paths) != 1 or _cores() < 2:
        return []
    vertices = paths.pop()
    if _tile_kernel_cached(mode.pixel_kernel, vertices):
        return []
    common = ["common"] if (mode.pixel_kernel, vertices) in COMMON_IN_CHILD else []
    return [subprocess.Popen([sys.executable, "-m", "gouraud.warmup", "--tile-pass",
                              scene.render.shading, "vertices" if vertices else "planes"]
                             + common, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)]


def _compile_tile_pass(shading, vertices, common=False):
    """Call the tile pass of mode `shading` on the vertex path or from planes as a render
    would, with the same argument types, reaching no per-triangle kernel but vertex lighting
    and the planes' (of one triangle): one raster triangle made here, binned in no tile (so the
    tile kernel writes the background only). common: first bin that triangle and encode an
    image (kernels of every render, whatever its mode and counts)."""
    from .io.image import warm_up_encoder
    from .kernels.raster import TILE, Triangles, bin_triangles
    from .pipeline import _scene_tables
    from .surface import light_surface, shade_pixels
    from .types import Light, RenderSettings, Scene, SceneObject

    mesh = warm_up_cases()[0][0]
    width, height = (2, 2) if vertices else (8, 8)
    scene = Scene("<tile pass>", width, height, camera=FACING,
                  lights=(Light("directional", (0.0, 0.0, -1.0)),),
                  objects=(SceneObject("<tile pass>"),), render=RenderSettings(shading=shading))
    plan, arrays = _scene_tables(scene)
    eye = np.asarray(FACING.eye, np.float64)
    lighting = light_surface(plan, mesh, arrays, eye, scene.render)
    tris = Triangles(np.zeros((1, 3), np.int32), np.zeros((1, 3), np.int32), np.zeros((1, 3)),
                     np.zeros((1, 3, 3)), np.zeros((1, 4), np.int32), np.zeros(1, np.uint8),
                     np.zeros(1, np.int32), np.full(1, -1, np.int32), np.zeros((0, 3, 3)))
    if common:
        bin_triangles(tris, width, height)
        warm_up_encoder()
    n_tiles = -(-width // TILE) * -(-height // TILE)
    bins = (np.zeros(n_tiles + 1, np.int64), np.zeros(0, np.int32))
    shade_pixels(plan, scene, tris, bins, mesh, lighting, arrays, eye)


def _cores():
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # (not Linux)
        return os.cpu_count() or 1


def _split_kernels_cached(method):
    """Whether Numba's disk cache holds each of the split method's kernels that a size of mesh
    may reach alone, for the current source (an index entry; a changed source makes Numba's
    index empty): the paper's last kernel; the refinement's first pass on one thread and in
    parallel (below and from PARALLEL_MIN_FACES faces), and its refinement loop. (Checking the
    loop alone, a cache filled by small meshes only passed, and a first large mesh then
    compiled the parallel first pass inside its timed split.) True where it cannot tell, so
    nothing is compiled aside then."""
    from .highlight import pieces, refine

    kernels = ((refine._first_serial, refine._first_requests, refine._refine)
               if method == SPLIT_ADAPTIVE else (pieces.fill_pieces,))
    keys = [_cached_keys(kernel) for kernel in kernels]
    return True if any(k is None for k in keys) else all(keys)


def _cached_keys(kernel):
    """The keys of a kernel's Numba disk-cache index for the current source (empty where
    nothing is cached), or None where it cannot tell (no cache, an unreadable index)."""
    index = getattr(getattr(kernel, "_cache", None), "_cache_file", None)
    if not hasattr(index, "_load_index"):
        return None
    try:
        return index._load_index()
    except Exception:  # (an unreadable index: Numba recompiles, and so may this process)
        return None


def split_compiles_aside(modes):
    """Child processes (at most one per core but one) compiling, into Numba's disk cache, the
    split kernels of those modes that are not in it, while this process compiles the rest: a
    cold adaptive start is two thirds split kernels. [] if all are cached, if the machine has
    one core, or under NUMBA_DISABLE_JIT. The children write only the cache: where one fails,
    this process compiles what it left, as it would have anyway."""
    import numba

    if numba.config.DISABLE_JIT:
        return []
    methods = list(dict.fromkeys(m.split_kernels for m in modes if m.uses_split_kernels))
    methods = [m for m in methods if not _split_kernels_cached(m)]
    n = min(len(methods), _cores() - 1)
    if n <= 0:
        return []
    return [subprocess.Popen([sys.executable, "-m", "gouraud.warmup", "--splits",
                              ",".join(methods[i::n])],
                             stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL) for i in range(n)]


@contextlib.contextmanager
def split_compiles_started(shadings):
    """split_compiles_aside for these shading names, started on entering, so that the children
    compile while this process loads the mesh (on a cold start that is compiling too: the
    mesh kernels); gives the children for warm_up, and ends any still running on leaving (an
    error before warm_up waited for them)."""
    children = split_compiles_aside([MODES[s] for s in dict.fromkeys(shadings)])
    try:
        yield children
    finally:
        _end(children)


def _wait(children):
    """Wait for the children; on an interrupt, end them first."""
    try:
        for child in children:
            child.wait()
    except BaseException:
        _end(children)
        raise


def _end(children):
    for child in children:
        child.kill()
        child.wait()


def _main(argv):
    from .highlight import warm_up_splits

    if len(argv) in (3, 4) and argv[0] == "--tile-pass":
        if (argv[1] not in MODES or argv[2] not in ("vertices", "planes")
                or argv[3:] not in ([], ["common"])):
            raise SystemExit(f"--tile-pass: unknown mode, path or option {argv[1:]}")
        _compile_tile_pass(argv[1], argv[2] == "vertices", argv[3:] == ["common"])
        return
    if len(argv) != 2 or argv[0] != "--splits":
        raise SystemExit("usage: python -m gouraud.warmup --splits METHOD[,METHOD] | "
                         "--tile-pass MODE vertices|planes [common]")
    methods = argv[1].split(",")
    for method in methods:
        if method not in {m.split_kernels for m in ROWS} - {SPLIT_NONE}:
            raise SystemExit(f"--splits: unknown split method {method!r}")
    if SPLIT_ADAPTIVE in methods:
        # First what the parent does not compile meanwhile (its mesh loading compiles the
        # refinement tables' kernels, which warm_up_splits then loads here).
        from .highlight.warmup import compile_refine_kernels

        compile_refine_kernels()
    grid = grid_world(WARM_UP_GRID)
    for method in methods:
        warm_up_splits(method, grid=grid)


if __name__ == "__main__":
    _main(sys.argv[1:])
