"""The render pipeline, stage by stage: load, plan, camera, split (paper / adaptive), light faces
or vertices, project, rasterize, shade pixels, extra outputs, stats."""
import time
from contextlib import contextmanager

import numpy as np

from .io.scene import with_overrides
from .jit import one_thread_if
from .kernels.raster import (SETUP_CHUNK, bin_triangles, kept_setup_block, rasterize,
                             setup_triangles)
from .memory import check_fits
from .modes import REFERENCE
from .outputs import extra_outputs, needs_visibility
from .plan import backface_culling, plan_effects
from .stats import render_stats
from .surface import light_surface, shade_pixels, split_surface, split_warnings
from .types import RenderResult, WorldMesh  # noqa: F401  (WorldMesh: importable from here)
from .world import cached_by_value, clip_positions, frame_camera, load_world, scene_arrays


@contextmanager
def _stage(timings, name):
    t = time.perf_counter()
    yield
    timings[name] = timings.get(name, 0.0) + (time.perf_counter() - t) * 1e3


@cached_by_value
def _scene_tables(scene):
    """(EffectPlan before culling, SceneArrays) of a scene: functions of the scene's values
    alone, so a scene rendered again (frames of an animation, a benchmark, a notebook) reuses
    them: on an empty frame they were a fifth of the per-frame cost. The arrays are shared
    between those renders; the stages only read them."""
    plan = plan_effects(scene)
    return plan, scene_arrays(scene, plan.active_lights)


def render(scene, world=None, keep_visibility=False, out=None, meshes=None, loaded=None,
           split_done=None):
    """RenderResult for a validated Scene. `world` may be passed in to skip loading; meshes:
    {object mesh name: (MeshData, LoadReport)} given in code instead of read from files;
    keep_visibility=True also returns the frame's VisBuffer as extras["vis"] (made anyway when
    an output needs it); out: a (H, W, 3) float32 frame buffer to render into and return as
    the image (reused across frames, as a GL framebuffer is), or a callable giving one or None
    once the world is loaded (api.touched_frame's: its pages are touched meanwhile); loaded:
    called with the world once it is loaded, before the stages that draw it (api.render_warm
    warms up the kernels there); split_done: likewise with the split world, once a split mode
    has split it (api.render_warm warms up any path that mesh takes and the loaded one did
    not); none of their time is in a stage timing or the total."""
    t_start = time.perf_counter()
    timings = {"split": 0.0}  # reported for every mode, 0 where nothing is split
    warnings = []
    width, height, settings = scene.width, scene.height, scene.render
    with _stage(timings, "load"):
        source = load_world(scene, warnings, meshes) if world is None else world
    # (Neither the hook nor waiting for the frame is the render's work.)
    t_between = time.perf_counter()
    if loaded is not None:
        loaded(source)
    if callable(out):
        out = out()
    t_start += time.perf_counter() - t_between
    with _stage(timings, "prepare"):
        camera = frame_camera(scene, source)
        plan, arrays = _scene_tables(scene)
        plan = plan.with_culling(*backface_culling(scene, source, camera))
        eye = np.asarray(camera.eye, np.float64)
    world, split = source, None
    if plan.split_objects:
        with _stage(timings, "split"):
            world, split = split_surface(plan, source, arrays, eye, settings)
        warnings += split_warnings(split)
        if split_done is not None:
            t_between = time.perf_counter()
            split_done(world)
            t_start += time.perf_counter() - t_between
    # Setup's arrays in the block kept from the last frame (a nested render, the reference's,
    # allocates its own); none of them leaves this block.
    with kept_setup_block():
        # A mesh of one setup chunk: its per-vertex and per-face kernels run on this thread
        # (waking the workers for a few items cost more than the items).
        with one_thread_if(max(len(world.faces), len(world.positions)) <= SETUP_CHUNK):
            with _stage(timings, "prepare"):
                lighting = light_surface(plan, world, arrays, eye, settings)
                check_fits(width, height, len(world.faces), len(world.positions), scene.source,
                           held=0 if out is None else out.nbytes)
                clip_pos = clip_positions(camera, width / height, world.positions)
            with _stage(timings, "raster"):
                tris = setup_triangles(clip_pos, world.faces, width, height, plan.cull_backfaces)
                bins = bin_triangles(tris, width, height)
        if len(tris.face) == 0:
            warnings.append(f"{scene.source}: no triangle is inside the view frustum; the "
                            "image is background only")
        with _stage(timings, "shade"):
            image, covered = shade_pixels(plan, scene, tris, bins, world, lighting, arrays,
                                          eye, out)
        vis = None
        if keep_visibility or needs_visibility(plan):
            with _stage(timings, "outputs"):
                vis = rasterize(tris, width, height, bins)
        reference = render_reference(scene, source) if plan.phong_reference else None
        extras = extra_outputs(plan, scene, image, vis, world, split, reference, camera)
        extras["plan"] = plan  # what ran and why (`--explain`)
        timings["total"] = (time.perf_counter() - t_start) * 1e3
        stats = render_stats(scene, plan, camera, source, split, lighting, tris, covered, timings)
    return RenderResult(image, stats, warnings, extras)


def render_reference(scene, world=None):
    """(H, W, 3) float32: the scene's colour image in the reference mode (Phong), the image the
    error map and `compare` measure against. world: the unsplit WorldMesh, if loaded."""
    return render(with_overrides(scene, shading=REFERENCE, outputs=("color",)), world=world).image
