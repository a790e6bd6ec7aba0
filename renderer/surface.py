"""The stages that depend on the shading mode, each following the effect plan and its mode row:
split the mesh for the highlight methods, light faces or vertices, shade the visible pixels."""
import numpy as np

from .kernels.lighting import TERMS_AMBIENT_DIFFUSE, oriented_face_normals, shade_vertices
from .kernels.pixels import Surface
from .kernels.tiles import render_image
from .modes import LIGHT_FACE, LIGHT_VERTEX, SPLIT_PAPER
from .types import Lighting, WorldMesh


def split_surface(plan, world, arrays, eye, settings):
    """(split WorldMesh, SplitResult aligned with its faces) by the mode's split method. Only
    faces of plan.split_objects are classified; the others pass through whole."""
    from . import highlight

    chosen = np.isin(world.face_material, np.asarray(plan.split_objects, np.int32))
    every = bool(chosen.all())
    faces = world.faces if every else world.faces[chosen]
    face_material = world.face_material if every else world.face_material[chosen]
    args = (world.positions, world.normals, world.vertex_material, faces, face_material,
            arrays.materials, arrays.lights, eye)
    if plan.mode.split == SPLIT_PAPER:
        result = highlight.split_paper(*args, settings.q)
    else:
        depth = (highlight.DEFAULT_REFINE_DEPTH if settings.max_depth is None
                 else settings.max_depth)
        result = highlight.split_refine(*args, settings.q, depth,
                                        tables=world.edges if every else None)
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


def split_warnings(split):
    """Warning lines about a split (a refinement stopped by its triangle budget)."""
    from .highlight import cap_warning

    line = cap_warning(split.stats)
    return [line] if line else []


def highlight_faces(world, materials, lights, eye, settings):
    """(F,) bool: faces the robust classifier says hold a highlight (the hybrid baseline's
    test), from one level of adaptive classification."""
    from . import highlight

    result = highlight.split_refine(world.positions, world.normals, world.vertex_material,
                                    world.faces, world.face_material, materials, lights, eye,
                                    settings.q, 1, tables=world.edges)
    flags = np.zeros(len(world.faces), np.bool_)
    flags[result.face_parent[result.face_class > 0]] = True
    return flags


def light_corners(points, normals, material, arrays, eye, terms, two_sided):
    """(S, N, 3) colours at points (N, 3) with normals (N, 3): [0] lit from the front and, when
    some material is two-sided (S = 2), [1] lit with -N for the back."""
    out = np.empty((2 if two_sided else 1, len(points), 3))
    for side in range(len(out)):
        shade_vertices(points, normals, material, arrays.materials, arrays.lights, arrays.ambient,
                       eye, terms, side == 1, out[side])
    return out


def light_surface(plan, world, arrays, eye, settings):
    """Lighting at faces or vertices (plan.mode.light_at), and hybrid-style highlight flags."""
    mode, terms, two_sided = plan.mode, plan.terms, plan.two_sided
    face_rgb = vertex_rgb = base_rgb = np.zeros((1, 0, 3))
    face_normal = np.zeros((0, 3))
    face_flag = np.zeros(0, np.bool_)
    # Face normals: face lighting's normal, and per-pixel lighting's fallback where interpolated
    # normals cancel; vertex lighting alone never reads them.
    if mode.light_at == LIGHT_FACE or plan.per_pixel_lighting:
        face_normal = np.empty((len(world.faces), 3))
        oriented_face_normals(world.positions, world.normals, world.faces, face_normal)
    if mode.light_at == LIGHT_FACE:
        centroids = world.positions[world.faces].mean(axis=1)
        face_rgb = light_corners(centroids, face_normal, world.face_material, arrays, eye, terms,
                                 two_sided)
    elif mode.light_at == LIGHT_VERTEX:
        vertex_rgb = light_corners(world.positions, world.normals, world.vertex_material, arrays,
                                   eye, terms, two_sided)
    if mode.highlight_faces:
        face_flag = (highlight_faces(world, arrays.materials, arrays.lights, eye, settings)
                     if plan.classify_highlights else np.zeros(len(world.faces), np.bool_))
        if face_flag.any():
            # The flagged faces' ambient + diffuse, under the specular lit per pixel.
            base_rgb = light_corners(world.positions, world.normals, world.vertex_material,
                                     arrays, eye, terms & TERMS_AMBIENT_DIFFUSE, two_sided)
    return Lighting(face_rgb, vertex_rgb, base_rgb, face_normal, face_flag)


def shade_pixels(plan, scene, tris, bins, world, lighting, arrays, eye, out=None):
    """((H, W, 3) float32 linear image, covered pixel count): the tile pass with the mode's
    pixel kernel."""
    surface = Surface(world.faces, world.face_material, lighting.face_rgb, lighting.vertex_rgb,
                      lighting.base_rgb, world.positions, world.normals, lighting.face_normal,
                      lighting.face_flag)
    image, covered, bad = render_image(plan.mode.pixel_kernel, tris, scene.width, scene.height,
                                       surface, arrays.materials, arrays.lights, arrays.ambient,
                                       eye, plan.terms, scene.background, bins, out)
    if bad:
        # A guarded kernel never produces these; refuse rather than write a corrupt image.
        raise RuntimeError("non-finite pixel values; this is a bug, please report it")
    return image, covered
