"""The scene as arrays: its objects placed in one world-space mesh, its materials and lights as
the kernels take them, the camera that frames it and the projection to clip space."""
import functools
import os

import numpy as np

from .geometry import camera as cam
from .geometry.camera import auto_camera
from .geometry.mesh import mesh_closure
from .io.mesh_file import load_mesh
from .kernels.clip import to_clip
from .kernels.lighting import make_lights, make_materials, unit_rows
from .modes import MODES
from .types import ObjectShape, SceneArrays, WorldMesh


def load_world(scene, warnings, meshes=None):
    """WorldMesh for the scene's objects; each distinct file is read once. Appends one line per
    file that needed repairs to `warnings`. meshes: {object mesh name: (MeshData, LoadReport)} already
    loaded with its LoadReport (arrays given in code), read from no file."""
    cache = {}
    parts = []
    shapes = []
    for index, obj in enumerate(scene.objects):
        if obj.mesh not in cache:
            mesh, report = (meshes[obj.mesh] if meshes and obj.mesh in meshes
                            else load_mesh(obj.mesh))
            cache[obj.mesh] = mesh
            if report.warning(obj.mesh):
                warnings.append(report.warning(obj.mesh))
        mesh = cache[obj.mesh]
        world = cam.world_from_object(obj.translate, obj.rotate_deg, obj.scale)
        positions = mesh.positions @ world[:3, :3].T + world[:3, 3]
        # Normals transform by the inverse transpose; a mirroring scale flips the winding.
        normals = unit_rows(mesh.normals @ np.linalg.inv(world[:3, :3]))
        faces = mesh.faces if np.linalg.det(world[:3, :3]) > 0 else mesh.faces[:, ::-1]
        albedo = (mesh.albedo if mesh.albedo is not None
                  else np.tile(np.asarray(obj.material.color, np.float64), (len(positions), 1)))
        parts.append((positions, normals, faces, index, albedo, mesh.albedo is not None))
        # The closure holds as placed: a mirror reverses the faces, so the winding stays outward.
        shapes.append(ObjectShape(os.path.basename(obj.mesh), mesh.closure,
                                  positions.min(axis=0), positions.max(axis=0)))
    offsets = np.cumsum([0] + [len(p[0]) for p in parts])
    world = WorldMesh(
        np.concatenate([p[0] for p in parts]),
        np.concatenate([p[1] for p in parts]),
        np.concatenate([p[2] + o for p, o in zip(parts, offsets)]).astype(np.int32),
        np.concatenate([np.full(len(p[0]), p[3], np.int32) for p in parts]),
        np.concatenate([np.full(len(p[2]), p[3], np.int32) for p in parts]),
        vertex_albedo=(np.concatenate([p[4] for p in parts]) if any(p[5] for p in parts)
                       else None),
        shapes=tuple(shapes))
    if MODES[scene.render.shading].edge_table:
        world = with_edge_table(world)
    return world


def with_shapes(world, names=None):
    """The world with one ObjectShape per object (numbered by face_material; names: one each,
    for messages), each closure found from the arrays as load_mesh finds a file's: for worlds
    built in code, so that automatic back-face culling can judge them."""
    shapes = []
    for index in range(int(world.face_material.max()) + 1 if len(world.faces) else 0):
        faces = world.faces[world.face_material == index]
        used = np.unique(faces)
        positions = world.positions[used]
        shapes.append(ObjectShape(names[index] if names else f"object {index}",
                                  mesh_closure(positions, np.searchsorted(used, faces)),
                                  positions.min(axis=0), positions.max(axis=0)))
    return world._replace(shapes=tuple(shapes))


def with_edge_table(world):
    """The world with the adaptive refinement's tables (welded position ids and geometric
    edges): view-independent, so built once at load."""
    from .highlight import refine_tables

    return world._replace(edges=refine_tables(world.positions, world.faces, world.normals))


def scene_arrays(scene, active_lights=None):
    """SceneArrays (materials, lights, ambient (3,)) as the kernels take them; one material per
    object; only the lights in active_lights (indices; None: all)."""
    chosen = scene.lights if active_lights is None else [scene.lights[i] for i in active_lights]
    materials = make_materials([dict(albedo=o.material.color, ka=o.material.ka,
                                     kd=o.material.kd, ks=o.material.ks,
                                     shininess=o.material.shininess,
                                     specular_color=o.material.specular_color,
                                     two_sided=o.material.two_sided) for o in scene.objects])
    lights = make_lights([dict(kind=l.type, vector=l.vector,
                               radiance=np.multiply(l.color, l.intensity)) for l in chosen])
    return SceneArrays(materials, lights, np.asarray(scene.ambient, np.float64))


def frame_camera(scene, world):
    """The scene's Camera, or one framing the world's bounding box when the scene has none."""
    return scene.camera or auto_camera(world.positions.min(axis=0), world.positions.max(axis=0),
                                       scene.width / scene.height, scene.framing)


def cached_by_value(func):
    """func with its results kept for the last 8 argument values seen again (frozen scenes and
    cameras compare by value); arguments built in code with unhashable values (numpy arrays)
    are computed each time. Callers only read the results."""
    cached = functools.lru_cache(maxsize=8)(func)

    @functools.wraps(func)
    def wrapper(*args):
        try:
            return cached(*args)
        except TypeError:  # unhashable arguments
            return func(*args)

    return wrapper


def clip_positions(camera, aspect, positions):
    """(V, 4) float64 clip-space positions of world positions (V, 3) seen by camera."""
    return to_clip(_clip_from_world(camera, aspect), positions)


# A camera seen again (every frame of a still view) reuses its matrix: on an empty frame its
# small numpy calls were a tenth of the per-frame cost.
@cached_by_value
def _clip_from_world(camera, aspect):
    return (cam.clip_from_view(camera.fov_y, aspect, camera.near, camera.far)
            @ cam.view_from_world(camera.eye, camera.target, camera.up))
