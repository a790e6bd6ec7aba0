"""The stages that depend on the shading mode, each following the effect plan and its mode row:
split the mesh for the highlight methods, light faces or vertices, shade the visible pixels."""
import numpy as np

from .kernels.lighting import (MAT_ALBEDO, TERMS_AMBIENT_DIFFUSE, TERMS_SPECULAR,
                               oriented_face_normals, shade_vertices)
from .kernels.pixels import Surface
from .kernels.tiles import render_image
from .modes import LIGHT_FACE, LIGHT_VERTEX, MODE_GOURAUD, MODE_PHONG, SPLIT_PAPER
from .types import Lighting, WorldMesh


def split_surface(plan, world, arrays, eye, settings):
    """(split WorldMesh, SplitResult aligned with its faces) by the mode's split method. Only
    faces of plan.split_objects are classified; the others pass through whole."""
    from . import highlight

    chosen = None
    if len(set(plan.split_objects)) < len(arrays.materials):
        split_object = np.zeros(len(arrays.materials), np.bool_)
        split_object[np.asarray(plan.split_objects, np.int64)] = True
        chosen = split_object[world.face_material]
    every = chosen is None or bool(chosen.all())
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
    if every and result.stats["vertices_added"] == 0 and len(result.faces) == len(faces):
        # Nothing was split: the faces are the input's, in order (each its own parent), so the
        # world renders as it is, with no arrays rebuilt.
        return world, result
    if not every:
        # Reattach the faces that were not classified, as unsplit pieces of themselves.
        chosen_index = np.flatnonzero(chosen).astype(np.int32)
        kept = np.flatnonzero(~chosen).astype(np.int32)
        result = result._replace(
            faces=np.concatenate([result.faces, world.faces[kept]]),
            face_parent=np.concatenate([chosen_index[result.face_parent], kept]),
            face_class=np.concatenate([result.face_class, np.zeros(len(kept), np.int8)]),
            face_depth=np.concatenate([result.face_depth, np.zeros(len(kept), np.int8)]))
    # np.take: a few times faster than fancy indexing on a 1-D table.
    split_world = WorldMesh(result.positions, result.normals, result.faces,
                            result.vertex_material, np.take(world.face_material,
                                                            result.face_parent),
                            vertex_albedo=split_albedo(world, result))
    return split_world, result


def split_albedo(world, result):
    """(V2, 3) vertex albedo of a split mesh, or None: input vertices keep theirs; each new
    vertex lies on its parent face, and takes the albedo interpolated there (barycentric in the
    parent's plane), as Gouraud interpolates it over the parent."""
    if world.vertex_albedo is None:
        return None
    count = len(world.positions)
    albedo = np.empty((len(result.positions), 3))
    albedo[:count] = world.vertex_albedo
    piece, corner = np.nonzero(result.faces >= count)
    vertex = result.faces[piece, corner]
    vertex, first = np.unique(vertex, return_index=True)
    parent = world.faces[result.face_parent[piece[first]]]
    a, b, c = (world.positions[parent[:, k]] for k in range(3))
    p = result.positions[vertex]
    n = np.cross(b - a, c - a)
    area2 = np.einsum("ij,ij->i", n, n)
    # Sub-areas over the whole area; split faces have area (zero-area ones were dropped at load).
    safe = np.where(area2 > 0, area2, 1.0)
    wa = np.einsum("ij,ij->i", np.cross(c - b, p - b), n) / safe
    wb = np.einsum("ij,ij->i", np.cross(a - c, p - c), n) / safe
    wc = 1.0 - wa - wb
    colours = world.vertex_albedo
    albedo[vertex] = (wa[:, None] * colours[parent[:, 0]] + wb[:, None] * colours[parent[:, 1]]
                      + wc[:, None] * colours[parent[:, 2]])
    return albedo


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


def light_corners(points, normals, material, arrays, eye, terms, two_sided, albedo=None):
    """(S, N, 3) colours at points (N, 3) with normals (N, 3): [0] lit from the front and, when
    some material is two-sided (S = 2), [1] lit with -N for the back. albedo: (N, 3) per point
    instead of the material's colour: lighting is linear in the albedo (ambient and diffuse
    are multiplied by it, specular is not), so the colours are albedo * (the lighting of a
    white material, ambient and diffuse) + its specular."""
    if albedo is not None:
        white = with_white_albedo(arrays)
        out = albedo * light_corners(points, normals, material, white, eye,
                                     terms & TERMS_AMBIENT_DIFFUSE, two_sided)
        if terms & TERMS_SPECULAR:
            out += light_corners(points, normals, material, arrays, eye, terms & TERMS_SPECULAR,
                                 two_sided)
        return out
    out = np.empty((2 if two_sided else 1, len(points), 3))
    for side in range(len(out)):
        shade_vertices(points, normals, material, arrays.materials, arrays.lights, arrays.ambient,
                       eye, terms, side == 1, out[side])
    return out


def with_white_albedo(arrays):
    """arrays with every material's albedo 1."""
    materials = arrays.materials.copy()
    materials[:, MAT_ALBEDO:MAT_ALBEDO + 3] = 1.0
    return arrays._replace(materials=materials)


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
        face_albedo = (None if world.vertex_albedo is None
                       else world.vertex_albedo[world.faces].mean(axis=1))  # at the centroid
        face_rgb = light_corners(centroids, face_normal, world.face_material, arrays, eye, terms,
                                 two_sided, face_albedo)
    elif mode.light_at == LIGHT_VERTEX:
        vertex_rgb = light_corners(world.positions, world.normals, world.vertex_material, arrays,
                                   eye, terms, two_sided, world.vertex_albedo)
    if mode.highlight_faces:
        face_flag = (highlight_faces(world, arrays.materials, arrays.lights, eye, settings)
                     if plan.classify_highlights else np.zeros(len(world.faces), np.bool_))
        if face_flag.any():
            # The flagged faces' ambient + diffuse, under the specular lit per pixel.
            base_rgb = light_corners(world.positions, world.normals, world.vertex_material,
                                     arrays, eye, terms & TERMS_AMBIENT_DIFFUSE, two_sided,
                                     world.vertex_albedo)
    return Lighting(face_rgb, vertex_rgb, base_rgb, face_normal, face_flag)


def shade_pixels(plan, scene, tris, bins, world, lighting, arrays, eye, out=None):
    """((H, W, 3) float32 linear image, covered pixel count): the tile pass with the mode's
    pixel kernel."""
    if world.vertex_albedo is not None and plan.mode.pixel_kernel == MODE_PHONG:
        return _phong_with_vertex_albedo(plan, scene, tris, bins, world, lighting, arrays, eye,
                                         out)
    return _tile_pass(plan.mode.pixel_kernel, plan.terms, scene.background, scene, tris, bins,
                      world, lighting, arrays, eye, out)


def _phong_with_vertex_albedo(plan, scene, tris, bins, world, lighting, arrays, eye, out):
    """Per-pixel lighting with the albedo interpolated per pixel: as light_corners, albedo *
    (white material's ambient + diffuse) + specular, each a tile pass over the same coverage
    (the albedo interpolated as Gouraud interpolates vertex colours), summed in float32."""
    sides = max(len(lighting.vertex_rgb), 2 if plan.two_sided else 1)
    albedo_rgb = np.ascontiguousarray(np.broadcast_to(world.vertex_albedo,
                                                      (sides,) + world.vertex_albedo.shape))
    black = (0.0, 0.0, 0.0)
    albedo, covered = _tile_pass(MODE_GOURAUD, plan.terms, (1.0, 1.0, 1.0), scene, tris, bins,
                                 world, lighting._replace(vertex_rgb=albedo_rgb), arrays, eye)
    image, _ = _tile_pass(MODE_PHONG, plan.terms & TERMS_AMBIENT_DIFFUSE, scene.background,
                          scene, tris, bins, world, lighting, with_white_albedo(arrays), eye, out)
    image *= albedo  # the background: its colour times 1
    if plan.terms & TERMS_SPECULAR:
        specular, _ = _tile_pass(MODE_PHONG, plan.terms & TERMS_SPECULAR, black, scene, tris,
                                 bins, world, lighting, arrays, eye)
        image += specular
    return image, covered


def _tile_pass(kernel, terms, background, scene, tris, bins, world, lighting, arrays, eye,
               out=None):
    surface = Surface(world.faces, world.face_material, lighting.face_rgb, lighting.vertex_rgb,
                      lighting.base_rgb, world.positions, world.normals, lighting.face_normal,
                      lighting.face_flag)
    image, covered, bad = render_image(kernel, tris, scene.width, scene.height, surface,
                                       arrays.materials, arrays.lights, arrays.ambient, eye,
                                       terms, background, bins, out)
    if bad:
        # A guarded kernel never produces these; refuse rather than write a corrupt image.
        raise RuntimeError("non-finite pixel values; this is a bug, please report it")
    return image, covered
