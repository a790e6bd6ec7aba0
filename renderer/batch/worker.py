"""Render one Job in whatever process runs it (this one, a local worker, a Dask worker), keeping
what jobs share: loaded meshes, warmed kernels, frame buffers."""
import collections
import dataclasses
import os
import socket
import threading
import time

import numpy as np

from ..errors import UserError
from ..modes import MODES
from .jobs import job_record, orbit_camera

# Worlds (meshes placed in one world-space mesh, with and without the adaptive edge table) kept
# per process: an orbit's frames and a mesh's shading modes reuse one load.
WORLDS_KEPT = 4

_local = threading.local()  # per thread: a Dask worker may run several tasks at once


def _state():
    if not hasattr(_local, "worlds"):
        # key -> ({needs edge table: WorldMesh} | UserError, warnings)
        _local.worlds = collections.OrderedDict()
        _local.warmed = set()                        # (_warm_key, warmup.world_paths)
        _local.buffers = {}                          # (height, width) -> (H, W, 3) float32
    return _local


def render_frame(job):
    """(RenderResult, {stage: ms}, [warning lines]) of one Job, not written. Raises UserError for
    a bad input."""
    from ..api import set_threads, warm_up
    from ..warmup import split_compiles_started, warm_up_split_world, world_paths
    from ..io.scene import with_overrides
    from ..pipeline import render
    from ..world import frame_camera

    state = _state()
    timings = {}
    set_threads(job.scene.render.threads)
    scene = job.scene
    # All the input's shadings at once: one's split kernels compile aside (from before the
    # mesh loads) while the others' render kernels compile here (warmup.split_compiles_aside);
    # for the paths this world takes (another world warms up again, where it takes others).
    cold = all(key != _warm_key(scene) for key, _ in state.warmed)
    together = [with_overrides(scene, shading=s) for s in
                dict.fromkeys((scene.render.shading,) + tuple(job.shadings))]
    with split_compiles_started([s.render.shading for s in together] if cold else ()) as children:
        t = time.perf_counter()
        world, load_warnings = _world(state, job.scene)
        timings["load"] = (time.perf_counter() - t) * 1e3
        if job.frames:
            scene = dataclasses.replace(
                scene, camera=orbit_camera(frame_camera(scene, world), job.frame, job.frames))
        t = time.perf_counter()
        paths = {(_warm_key(s), world_paths(s, world)) for s in together}
        if not paths <= state.warmed:
            warm_up(scene, shadings=[s.render.shading for s in together], world=world,
                    children=children)
            state.warmed |= paths
        timings["warm"] = (time.perf_counter() - t) * 1e3

    def warm_split(split):
        # A split mode's split mesh may take paths its world did not (warm_up_split_world).
        key = (_warm_key(scene), world_paths(scene, split))
        if key not in state.warmed:
            t_split = time.perf_counter()
            warm_up_split_world(scene, world, split)
            state.warmed.add(key)
            timings["warm"] += (time.perf_counter() - t_split) * 1e3

    size = (scene.height, scene.width)
    if size not in state.buffers:
        state.buffers.clear()  # one size at a time: a 4K buffer is 100 MB
        state.buffers[size] = np.empty(size + (3,), np.float32)
    result = render(scene, world=world, out=state.buffers[size], split_done=warm_split)
    timings["render"] = result.stats["timings_ms"]["total"]
    return result, timings, load_warnings + list(result.warnings)


def render_job(job):
    """Render and write one Job; a record (dict) for batch.json. Never raises for a bad input
    or a failed write: the record says `failed` with the one-line error."""
    from ..api import write_outputs

    t_start = time.perf_counter()
    record = job_record(job, "done", worker=f"{socket.gethostname()}:{os.getpid()}")
    try:
        result, timings, warnings = render_frame(job)
        os.makedirs(os.path.dirname(job.output), exist_ok=True)
        timings["write"] = write_outputs(result, job.output)
        record["warnings"] = warnings
        record["triangles_in"] = result.stats["triangles_in"]
    except UserError as exc:
        record.update(status="failed", error=str(exc))
        timings = {}
    except MemoryError:
        record.update(status="failed", error=f"{job.input}: out of memory; try a smaller "
                                             "--width/--height")
        timings = {}
    except Exception as exc:  # a bug: the batch goes on, the record says so
        record.update(status="failed", error=f"{job.input}: internal error: "
                                             f"{type(exc).__name__}: {exc}")
        timings = {}
    timings["total"] = (time.perf_counter() - t_start) * 1e3
    record["timings"] = {k: round(v, 3) for k, v in timings.items()}
    return record


def _world(state, scene):
    """(WorldMesh, load warnings) for the scene's objects, from this process's cache: the files
    are read once whatever the modes (a mode that needs the adaptive edge table gets it built
    once from the loaded world). A failed load is cached too (its UserError raised again), so a
    broken mesh is read once."""
    from ..world import load_world, with_edge_table

    key = (scene.objects, _stats(scene))
    needs_edges = MODES[scene.render.shading].edge_table
    if key not in state.worlds:
        warnings = []
        try:
            loaded = {needs_edges: load_world(scene, warnings)}
        except UserError as exc:
            loaded = exc
        state.worlds[key] = (loaded, warnings)
        while len(state.worlds) > WORLDS_KEPT:
            state.worlds.popitem(last=False)
    state.worlds.move_to_end(key)
    loaded, warnings = state.worlds[key]
    if isinstance(loaded, UserError):
        raise UserError(str(loaded))
    if needs_edges not in loaded:
        other = loaded[not needs_edges]
        # Exactly what load_world gives for this mode: the table added, or left out.
        loaded[needs_edges] = with_edge_table(other) if needs_edges else other._replace(edges=None)
    return loaded[needs_edges], list(warnings)


def _stats(scene):
    out = []
    for obj in scene.objects:
        try:
            st = os.stat(obj.mesh)
            out.append((st.st_size, st.st_mtime_ns))
        except OSError:
            out.append(None)  # load_world reports it
    return tuple(out)


def _warm_key(scene):
    """What decides which kernels a render compiles: the mode and the effect set (lights,
    materials, ambient), not the mesh or the view."""
    return (scene.render.shading, scene.lights, scene.ambient,
            tuple(o.material for o in scene.objects), scene.render.cull_backfaces)
