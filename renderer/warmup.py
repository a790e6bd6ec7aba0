"""Compile (or load from Numba's cache) the kernels a render will call, before it is timed."""
import time
from dataclasses import replace

import numpy as np

from .geometry.mesh import part_labels
from .modes import MODES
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


def warm_up(scene):
    """Compile (or load from Numba's cache) every kernel `render(scene)` will call: on a
    one-triangle scene and on a grid large enough for the parallel and dense-mesh paths, with
    the same dtypes; and the split kernels of the mode's own split method, if any. Returns the
    time it took in ms."""
    t = time.perf_counter()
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
    return (time.perf_counter() - t) * 1e3
