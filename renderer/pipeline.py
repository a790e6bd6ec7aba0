"""The render pipeline, stage by stage: load, place in the world, frame the camera, split
(paper / adaptive), light vertices, project and clip, rasterize, shade pixels."""
import time
from contextlib import contextmanager


import numpy as np

from .geometry import camera as cam
from .kernels.clip import to_clip
from .memory import check_fits
from .io.mesh_file import load_mesh
from .kernels.pixels import MODE_FLAT, MODE_GOURAUD, MODE_HYBRID, MODE_PHONG, Surface
from .kernels.raster import bin_triangles, rasterize, setup_triangles
from .geometry.camera import auto_camera
from .plan import plan_effects
from .kernels.lighting import (TERMS_AMBIENT, TERMS_AMBIENT_DIFFUSE, TERMS_DIFFUSE, TERMS_SPECULAR,
                      make_lights, make_materials, oriented_face_normals, shade_vertices)
from .kernels.tiles import render_image
from .types import Lighting, RenderResult, WorldMesh

PIXEL_MODE = {"flat": MODE_FLAT, "gouraud": MODE_GOURAUD, "paper": MODE_GOURAUD,
              "adaptive": MODE_GOURAUD, "phong": MODE_PHONG, "hybrid": MODE_HYBRID}


def _unit_rows(v):
    n = np.linalg.norm(v, axis=1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 0)


def load_world(scene, warnings):
    """WorldMesh for the scene's objects; each distinct file is read once."""
    cache = {}
    parts = []
    for index, obj in enumerate(scene.objects):
        if obj.mesh not in cache:
            mesh, report = load_mesh(obj.mesh)
            cache[obj.mesh] = mesh
            if report.warning(obj.mesh):
                warnings.append(report.warning(obj.mesh))
        mesh = cache[obj.mesh]
        world = cam.world_from_object(obj.translate, obj.rotate_deg, obj.scale)
        positions = mesh.positions @ world[:3, :3].T + world[:3, 3]
        # Normals transform by the inverse transpose; a mirroring scale flips the winding.
        normals = _unit_rows(mesh.normals @ np.linalg.inv(world[:3, :3]))
        faces = mesh.faces if np.linalg.det(world[:3, :3]) > 0 else mesh.faces[:, ::-1]
        parts.append((positions, normals, faces, index))
    offsets = np.cumsum([0] + [len(p[0]) for p in parts])
    world = WorldMesh(
        np.concatenate([p[0] for p in parts]),
        np.concatenate([p[1] for p in parts]),
        np.concatenate([p[2] + o for p, o in zip(parts, offsets)]).astype(np.int32),
        np.concatenate([np.full(len(p[0]), p[3], np.int32) for p in parts]),
        np.concatenate([np.full(len(p[2]), p[3], np.int32) for p in parts]))
    if scene.render.shading in EDGE_TABLE_MODES:
        world = with_edge_table(world)
    return world


# Modes whose split starts from the mesh's edge table.
EDGE_TABLE_MODES = ("adaptive", "hybrid")


def with_edge_table(world):
    """The world with its edge table (view-independent preprocessing, done at load)."""
    from .highlight import mesh_edges

    return world._replace(edges=mesh_edges(world.faces, len(world.positions)))


def scene_arrays(scene, active_lights=None):
    """(Materials, Lights, ambient (3,)) as the kernels take them; one material per object;
    only the lights in active_lights (indices; None: all)."""
    chosen = scene.lights if active_lights is None else [scene.lights[i] for i in active_lights]
    materials = make_materials([dict(albedo=o.material.color, ka=o.material.ka,
                                     kd=o.material.kd, ks=o.material.ks,
                                     shininess=o.material.shininess,
                                     specular_color=o.material.specular_color,
                                     two_sided=o.material.two_sided) for o in scene.objects])
    lights = make_lights([dict(kind=l.type, vector=l.vector,
                               radiance=np.multiply(l.color, l.intensity)) for l in chosen])
    return materials, lights, np.asarray(scene.ambient, np.float64)


def frame_camera(scene, world):
    return scene.camera or auto_camera(world.positions.min(axis=0), world.positions.max(axis=0),
                                       scene.width / scene.height)


def _oriented_face_normals(world):
    out = np.empty((len(world.faces), 3))
    oriented_face_normals(world.positions, world.normals, world.faces, out)
    return out


def pixel_normals(vis, world):
    """(H, W, 3) float32 unit world-space normals as Phong interpolates them; 0 on background."""
    out = np.zeros(vis.face.shape + (3,), np.float32)
    covered = vis.face >= 0
    b1 = vis.b1[covered].astype(np.float64)
    b2 = vis.b2[covered].astype(np.float64)
    bary = np.stack([1.0 - b1 - b2, b1, b2], axis=1)
    n = np.einsum("nj,njc->nc", bary, world.normals[world.faces[vis.face[covered]]])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    out[covered] = np.divide(n, length, out=np.zeros_like(n), where=length > 0)
    return out


def terms_name(terms):
    """'ambient+diffuse+specular' style name of a TERMS_* mask (the kernel specialisation)."""
    names = [n for bit, n in ((TERMS_AMBIENT, "ambient"), (TERMS_DIFFUSE, "diffuse"),
                              (TERMS_SPECULAR, "specular")) if terms & bit]
    return "+".join(names) or "none"


def _split(shading, world, materials, lights, eye, settings, split_objects):
    """The place for the highlight methods: (split WorldMesh, SplitResult aligned with its
    faces). Only faces of `split_objects` are classified; the others pass through whole."""
    from . import highlight

    chosen = np.isin(world.face_material, np.asarray(split_objects, np.int32))
    every = bool(chosen.all())
    faces = world.faces if every else world.faces[chosen]
    face_material = world.face_material if every else world.face_material[chosen]
    args = (world.positions, world.normals, world.vertex_material, faces, face_material,
            materials, lights, eye)
    if shading == "paper":
        result = highlight.split_paper(*args, settings.q)
    else:
        depth = highlight.DEFAULT_MAX_DEPTH if settings.max_depth is None else settings.max_depth
        result = highlight.split_adaptive(*args, settings.q, depth,
                                          edges=world.edges if every else None)
    if not every:
        # Reattach the faces that were not classified, as unsplit pieces of themselves.
        chosen_index = np.flatnonzero(chosen).astype(np.int32)
        kept = np.flatnonzero(~chosen).astype(np.int32)
        result = result._replace(
            faces=np.concatenate([result.faces, world.faces[kept]]),
            face_parent=np.concatenate([chosen_index[result.face_parent], kept]),
            face_class=np.concatenate([result.face_class, np.zeros(len(kept), np.int8)]),
            face_depth=np.concatenate([result.face_depth, np.zeros(len(kept), np.int8)]))
    split_world = WorldMesh(result.positions, result.normals, result.faces,
                            result.vertex_material, world.face_material[result.face_parent])
    return split_world, result


def _highlight_faces(world, materials, lights, eye, settings):
    """(F,) bool: faces the robust classifier says hold a highlight (the hybrid baseline's
    test), from one level of adaptive classification."""
    from . import highlight

    result = highlight.split_adaptive(world.positions, world.normals, world.vertex_material,
                                      world.faces, world.face_material, materials, lights, eye,
                                      settings.q, 1, edges=world.edges)
    flags = np.zeros(len(world.faces), np.bool_)
    flags[result.face_parent[result.face_class > 0]] = True
    return flags


def _light_corners(points, normals, material, materials, lights, ambient, eye, terms, two_sided):
    """(S, N, 3) colours at points (N, 3) with normals (N, 3): [0] lit from the front and, when
    some material is two-sided (S = 2), [1] lit with -N for the back."""
    out = np.empty((2 if two_sided else 1, len(points), 3))
    shade_vertices(points, normals, material, materials, lights, ambient, eye, terms, False,
                   out[0])
    if two_sided:
        shade_vertices(points, normals, material, materials, lights, ambient, eye, terms, True,
                       out[1])
    return out


@contextmanager
def _stage(timings, name):
    t = time.perf_counter()
    yield
    timings[name] = timings.get(name, 0.0) + (time.perf_counter() - t) * 1e3


def _light_surface(shading, world, materials, lights, ambient, eye, plan, settings, stats):
    """Lighting at faces (flat) or vertices (the Gouraud family), as the plan says."""
    terms = plan.terms
    empty = np.zeros((0, 3))
    face_rgb = vertex_rgb = base_rgb = np.zeros((1, 0, 3))
    # Face normals: flat shading's normal, and per-pixel lighting's fallback where interpolated
    # normals cancel; the vertex-lit modes never read them.
    face_normal = (_oriented_face_normals(world) if shading in ("flat", "phong", "hybrid")
                   else empty)
    face_flag = np.zeros(0, np.bool_)
    if shading == "flat":
        centroids = world.positions[world.faces].mean(axis=1)
        face_rgb = _light_corners(centroids, face_normal, world.face_material, materials, lights,
                                  ambient, eye, terms, plan.two_sided)
    elif shading != "phong":
        vertex_rgb = _light_corners(world.positions, world.normals, world.vertex_material,
                                    materials, lights, ambient, eye, terms, plan.two_sided)
    if shading == "hybrid":
        face_flag = (_highlight_faces(world, materials, lights, eye, settings)
                     if terms & TERMS_SPECULAR else np.zeros(len(world.faces), np.bool_))
        if face_flag.any():
            base_rgb = _light_corners(world.positions, world.normals, world.vertex_material,
                                      materials, lights, ambient, eye,
                                      terms & TERMS_AMBIENT_DIFFUSE, plan.two_sided)
        stats["highlight_faces"] = int(face_flag.sum())
    return Lighting(face_rgb, vertex_rgb, base_rgb, face_normal, face_flag)


# Outputs drawn from the frame-sized visibility buffer (written only when one is asked for).
VISIBILITY_OUTPUTS = ("debug_splits", "depth", "normals")


def _extra_outputs(scene, image, vis, world, source_world, split):
    """{kind: image array} for each output asked for besides colour; nothing else is made."""
    outputs = scene.render.outputs
    extras = {}
    if "debug_splits" in outputs:
        from .debug_view import split_debug_image

        unsplit = np.zeros(len(world.faces), np.int8)
        face_class = unsplit if split is None else split.face_class
        face_depth = unsplit if split is None else split.face_depth
        extras["debug_splits"] = split_debug_image(vis.face, face_class, face_depth, image,
                                                   scene.background)
    if "depth" in outputs:
        # NDC depth mapped to [0, 1] (OpenGL's window depth), 1 where nothing was drawn.
        extras["depth"] = np.where(np.isfinite(vis.depth), (vis.depth + 1.0) * 0.5,
                                   1.0).astype(np.float32)[..., None]
    if "normals" in outputs:
        extras["normals"] = pixel_normals(vis, world)
    if "error" in outputs:
        from .debug_view import error_map
        from .io.scene import with_overrides

        # The Phong reference is rendered only here, when the error map is asked for.
        reference = render(with_overrides(scene, shading="phong", outputs=("color",)),
                           world=source_world).image
        extras["error"] = error_map(image, reference)
    return extras


def render(scene, world=None, keep_visibility=False, out=None):
    """RenderResult for a validated Scene. `world` may be passed in to skip loading;
    keep_visibility=True also returns the frame's VisBuffer as extras["vis"] (made anyway when
    an output needs it); out: a (H, W, 3) float32 frame buffer to render into and return as
    the image (reused across frames, as a GL framebuffer is)."""
    timings = {"split": 0.0}
    warnings = []
    stats = {}
    split = None
    t_start = time.perf_counter()
    settings = scene.render
    shading = settings.shading
    width, height = scene.width, scene.height

    with _stage(timings, "load"):
        if world is None:
            world = load_world(scene, warnings)
    source_world = world

    with _stage(timings, "prepare"):
        plan = plan_effects(scene)
        camera = frame_camera(scene, world)
        eye = np.asarray(camera.eye, np.float64)
        materials, lights, ambient = scene_arrays(scene, plan.active_lights)

    if plan.split_objects:
        with _stage(timings, "split"):
            world, split = _split(shading, world, materials, lights, eye, settings,
                                  plan.split_objects)
            stats.update(split.stats)

    with _stage(timings, "prepare"):
        lighting = _light_surface(shading, world, materials, lights, ambient, eye, plan,
                                  settings, stats)
        check_fits(width, height, len(world.faces), len(world.positions), scene.source)
        clip_from_world = (cam.clip_from_view(camera.fov_y, width / height, camera.near,
                                              camera.far)
                           @ cam.view_from_world(camera.eye, camera.target, camera.up))
        clip_pos = to_clip(clip_from_world, world.positions)

    with _stage(timings, "raster"):
        tris = setup_triangles(clip_pos, world.faces, width, height, settings.cull_backfaces)
        bins = bin_triangles(tris, width, height)
    if len(tris.face) == 0:
        warnings.append(f"{scene.source}: no triangle is inside the view frustum; the image is "
                        "background only")

    with _stage(timings, "shade"):
        surface = Surface(world.faces, world.face_material, lighting.face_rgb,
                          lighting.vertex_rgb, lighting.base_rgb, world.positions,
                          world.normals, lighting.face_normal, lighting.face_flag)
        image, covered, bad = render_image(PIXEL_MODE[shading], tris, width, height, surface,
                                           materials, lights, ambient, eye, plan.terms,
                                           scene.background, bins, out)
    if bad:
        # A guarded kernel never produces these; refuse rather than write a corrupt image.
        raise RuntimeError("non-finite pixel values; this is a bug, please report it")

    vis = None
    if keep_visibility or any(k in settings.outputs for k in VISIBILITY_OUTPUTS):
        with _stage(timings, "outputs"):
            vis = rasterize(tris, width, height, bins)
    extras = _extra_outputs(scene, image, vis, world, source_world, split)
    extras.update(world=world)
    if vis is not None:
        extras["vis"] = vis
    if split is not None:
        extras["split"] = split
    timings["total"] = (time.perf_counter() - t_start) * 1e3
    stats.update(plan.as_dict())
    stats.update(lighting_terms=terms_name(plan.terms), shading=shading, width=width,
                 height=height, triangles_in=len(source_world.faces),
                 triangles_rasterized=int(len(tris.face)),
                 pixels_covered=covered,
                 camera=dict(eye=list(map(float, camera.eye)),
                             target=list(map(float, camera.target)), fov_y=camera.fov_y,
                             near=camera.near, far=camera.far),
                 timings_ms=timings)
    return RenderResult(image, stats, warnings, extras)


def _grid_world(n):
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


# A grid past every kernel's one-chunk threshold (4,096 faces and vertices), so the warm-up
# also reaches the parallel variants a large mesh uses (and the dense-mesh pixel path).
WARM_UP_GRID = 70


def warm_up(scene):
    """Compile (or load from Numba's cache) every kernel `render(scene)` will call: on a
    one-triangle scene and on a grid large enough for the parallel and dense-mesh paths, with
    the same dtypes; and the split kernels for the highlight methods. Returns the time it took
    in ms."""
    from dataclasses import replace

    from .types import Camera

    t = time.perf_counter()
    small = WorldMesh(np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]]),
                      np.array([[0.0, 0.0, 1.0]] * 3), np.array([[0, 1, 2]], np.int32),
                      np.zeros(3, np.int32), np.zeros(1, np.int32))
    facing = Camera((0.0, 0.0, 3.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 60.0, 0.5, 10.0)
    grid = _grid_world(WARM_UP_GRID)
    # The grid at 8 x 8 is dense (vertex path), at 256 x 192 not (per-triangle planes).
    for world, (width, height) in ((small, (8, 8)), (grid, (8, 8)), (grid, (256, 192))):
        if scene.render.shading in EDGE_TABLE_MODES:
            world = with_edge_table(world)
        render(replace(scene, width=width, height=height, camera=facing), world=world)
    if scene.render.shading in ("paper", "adaptive", "hybrid"):
        from .highlight import warm_up_splits

        warm_up_splits()
    return (time.perf_counter() - t) * 1e3
