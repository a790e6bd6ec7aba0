"""Compile (or load from Numba's cache) the kernels a render will call, before it is timed.

Run as `python -m gouraud.warmup --splits METHOD[,METHOD]`: compile those split methods' kernels
into Numba's disk cache (the child process of split_compiles_aside)."""
import os
import subprocess
import sys
import time
from dataclasses import replace

import numpy as np

from .geometry.mesh import part_labels
from .modes import MODES, ROWS, SPLIT_ADAPTIVE, SPLIT_NONE, split_free
from .pipeline import render
from .types import Camera, WorldMesh
from .world import with_edge_table

# A grid past every kernel's one-chunk threshold (4,096 faces and vertices), so the warm-up
# also reaches the parallel variants a large mesh uses (and the dense-mesh pixel path).
WARM_UP_GRID = 70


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


def warm_up(scene, shadings=None):
    """Compile (or load from Numba's cache) every kernel `render(scene)` will call, in the
    scene's shading or in each of `shadings`: on a one-triangle scene and on a grid large enough
    for the parallel and dense-mesh paths, with the same dtypes; and the split kernels of each
    mode's own split method, if any. Where those split kernels must compile, a child process
    compiles them meanwhile (split_compiles_aside). Returns the time it took in ms."""
    from .io.scene import with_overrides

    t = time.perf_counter()
    shadings = list(dict.fromkeys([scene.render.shading] if shadings is None else shadings))
    modes = [MODES[s] for s in shadings]
    children = split_compiles_aside(modes)
    try:
        if children:
            # Meanwhile, the render kernels: those of the modes without a split, and of each
            # split mode's twin without it (adaptive renders as gouraud does after its split).
            for name in dict.fromkeys(split_free(m) for m in modes):
                if name is not None:
                    _warm_up_mode(with_overrides(scene, shading=name))
    except BaseException:  # an interrupt, or a failure here: nobody waits for the children
        _end(children)
        raise
    _wait(children)
    for shading in shadings:
        _warm_up_mode(with_overrides(scene, shading=shading))
    return (time.perf_counter() - t) * 1e3


def _warm_up_mode(scene):
    mode = MODES[scene.render.shading]
    small = WorldMesh(np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]]),
                      np.array([[0.0, 0.0, 1.0]] * 3), np.array([[0, 1, 2]], np.int32),
                      np.zeros(3, np.int32), np.zeros(1, np.int32))
    facing = Camera((0.0, 0.0, 3.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 60.0, 0.5, 10.0)
    grid = grid_world(WARM_UP_GRID)
    # The grid at 8 x 8 is dense (vertex path), at 256 x 192 not (per-triangle planes).
    for world, (width, height) in ((small, (8, 8)), (grid, (8, 8)), (grid, (256, 192))):
        if mode.edge_table:
            world = with_edge_table(world)
        render(replace(scene, width=width, height=height, camera=facing), world=world)
    if mode.uses_split_kernels:
        from .highlight import warm_up_splits

        warm_up_splits(mode.split_kernels)
    # Loading a closed mesh finds its parts with the loader's one kernel.
    part_labels(np.zeros(1, np.int32), np.zeros(1, np.int32), np.int64(1))


def _cores():
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # (not Linux)
        return os.cpu_count() or 1


def _split_kernels_cached(method):
    """Whether Numba's disk cache holds the split method's last kernel for the current source
    (an index entry; a changed source makes Numba's index empty). True where it cannot tell,
    so nothing is compiled aside then."""
    from .highlight import pieces, refine

    kernel = refine._refine if method == SPLIT_ADAPTIVE else pieces.fill_pieces
    index = getattr(getattr(kernel, "_cache", None), "_cache_file", None)
    if not hasattr(index, "_load_index"):
        return True
    try:
        return bool(index._load_index())
    except Exception:  # (an unreadable index: Numba recompiles, and so may this process)
        return True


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

    if len(argv) != 2 or argv[0] != "--splits":
        raise SystemExit("usage: python -m gouraud.warmup --splits METHOD[,METHOD]")
    methods = argv[1].split(",")
    for method in methods:
        if method not in {m.split_kernels for m in ROWS} - {SPLIT_NONE}:
            raise SystemExit(f"--splits: unknown split method {method!r}")
    grid = grid_world(WARM_UP_GRID)
    for method in methods:
        warm_up_splits(method, grid=grid)


if __name__ == "__main__":
    _main(sys.argv[1:])
