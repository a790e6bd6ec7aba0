"""What a command's INPUT names: a scene file or a bare mesh file, as a Scene (without reading the
mesh, so a process that only plans renders, such as `gouraud batch`'s parent, imports no Numba)."""
import os

from ..errors import UserError
from .mesh_file import PLAIN_FORMATS, mesh_extensions
from .scene import load_scene, scene_for_mesh

# The mesh formats an unknown-extension error names first (trimesh reads more).
COMMON_MESH = {"obj", "ply", "stl", "off", "glb", "gltf"}


def load_input(path, settings=()):
    """Scene for a scene file (.toml) or a bare mesh file, with settings ((dotted key, value)
    pairs: io.scene.apply_settings) applied and validated with the scene's own checks."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise UserError(f"{path}: no such file")
    ext = os.path.splitext(path)[1].lower().lstrip(".")
    if ext == "toml":
        return load_scene(path, settings)
    if os.path.isdir(path):
        raise UserError(f"{path}: is a directory, not a scene or mesh file")
    # OBJ and PLY are recognised without asking trimesh (importing it costs 0.5 s, and mesh.py
    # reads plain files of those two itself).
    known = PLAIN_FORMATS if ext in PLAIN_FORMATS else mesh_extensions()
    if ext not in known:
        raise UserError(f"{path}: unknown file type '.{ext}'; give a scene (.toml) or a mesh "
                        f"({', '.join('.' + e for e in sorted(known) if e in COMMON_MESH)}, ...)")
    return scene_for_mesh(path, settings)
