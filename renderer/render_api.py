"""gouraud.render: one call from a file, a trimesh.Trimesh, arrays or a Scene to an Image.

    import gouraud
    img = gouraud.render("scenes/meshes/sphere_lowpoly.obj", shading="adaptive",
                         material={"ks": 0.6, "shininess": 200}, width=320, height=240)
    img.linear   # (H, W, 3) float32 linear RGB;  img.srgb8: (H, W, 3) uint8 for display
    img.stats    # the stats the command's --stats-json writes (timings, triangles, ...)
    img          # in a notebook: shown as a PNG (_repr_png_)
"""
import dataclasses
import os
import struct
import warnings as _warnings
import zlib

import numpy as np

from .errors import UserError
from .types import RenderResult, Scene, SceneObject

# What an image from arrays or a Trimesh is called in messages and stats.
ARRAYS = "<arrays>"


class Image(RenderResult):
    """A RenderResult (image, stats, warnings, extras) with the views a notebook wants."""
    __slots__ = ()

    @property
    def linear(self):
        """(H, W, 3) float32 linear RGB (1 = display white), as rendered."""
        return self.image

    @property
    def srgb8(self):
        """(H, W, 3) uint8 sRGB code values, as a PNG of the image holds (what imshow expects)."""
        from .io.image import to_8bit

        return to_8bit(self.image)

    def _repr_png_(self):
        """PNG bytes of srgb8 (IPython and Jupyter call this to display the image)."""
        return png_bytes(self.srgb8)

    def __repr__(self):
        h, w = self.image.shape[:2]
        return (f"<gouraud.Image {w}x{h} {self.stats.get('shading')}, "
                f"{self.stats.get('triangles_in')} triangles>")


def png_bytes(rgb8):
    """A PNG file's bytes of an (H, W, 3) uint8 image (zlib from the standard library: display
    needs no file and no image library)."""
    rgb8 = np.ascontiguousarray(rgb8, np.uint8)
    h, w = rgb8.shape[:2]
    rows = np.zeros((h, 1 + 3 * w), np.uint8)  # filter byte 0 (None) per row
    rows[:, 1:] = rgb8.reshape(h, 3 * w)

    def chunk(kind, data):
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(rows.tobytes(), 6)) + chunk(b"IEND", b""))


def render(source=None, world=None, keep_visibility=False, out=None, *, vertices=None,
           faces=None, normals=None, colors=None, camera=None, lights=None, material=None, shading=None,
           width=None, height=None, background=None, ambient=None, q=None, max_depth=None,
           cull_backfaces=None, warn=True):
    """Render and return an Image (a RenderResult: .image / .linear, .srgb8, .stats, .warnings,
    .extras; shown as a PNG in a notebook).

    source: a Scene (as before: world, keep_visibility and out as pipeline.render takes them),
    a path to a scene file (.toml) or mesh file, a trimesh.Trimesh, or vertices (V, 3) with
    faces= (F, 3) integer indices and optionally normals= (V, 3) and colors= (V, 3): the
    albedo per vertex (floats: linear RGB; uint8: sRGB as files store them), interpolated over
    each face as the shading mode interpolates (a file's or Trimesh's vertex colours likewise).
    camera: None (framed automatically), a Camera or a dict with the scene file's [camera] keys
    (eye, target, up, fov_y, near, far). lights: a Light, a dict with a [[lights]] table's keys
    (type, direction or position, color, intensity) or a list of them; None keeps the scene's
    (for a bare mesh: a key light from the upper left). material: a Material or a dict of
    [objects.material] keys (color, ka, kd, ks, shininess, specular_color, two_sided), applied
    to every object. shading, width, height, q, max_depth, cull_backfaces: as the command's
    flags (cull_backfaces: True, False or "auto", where None keeps the scene's, by default
    "auto"); background: linear RGB; ambient: linear RGB (colour times intensity).
    Values are checked as a scene file's are: a bad one raises gouraud.UserError naming it.
    warn: also issue the mesh warnings (repairs, a mesh outside the view) as Python warnings.
    """
    from .pipeline import render as render_scene

    scene, meshes = _scene_and_meshes(source, vertices, faces, normals, colors)
    scene = _with_settings(scene, camera, lights, material, shading, width, height, background,
                           ambient, q, max_depth, cull_backfaces)
    result = render_scene(scene, world=world, keep_visibility=keep_visibility, out=out,
                          meshes=meshes)
    if warn:
        for line in result.warnings:
            _warnings.warn(line, UserWarning, stacklevel=2)
    return Image(*result)


def _scene_and_meshes(source, vertices, faces, normals, colors):
    """(Scene, {mesh name: MeshData} of meshes given in code, or None)."""
    from .io.mesh_file import mesh_from_arrays, trimesh_arrays
    from .io.scene import bare_mesh_scene

    if source is None and vertices is not None:
        source = vertices
    if isinstance(source, Scene):
        return source, None
    if isinstance(source, (str, os.PathLike)):
        from .api import load_input

        return load_input(source), None
    if _is_trimesh(source):
        if faces is not None or normals is not None or colors is not None:
            raise UserError("render(): faces=, normals= and colors= go with vertex arrays, not "
                            "a Trimesh")
        positions, normals, faces, colors = trimesh_arrays(source)
    elif isinstance(source, (np.ndarray, list, tuple)):
        if faces is None:
            raise UserError("render(): vertex arrays need faces= ((F, 3) vertex indices)")
        positions = source
    else:
        raise UserError(f"render(): cannot render a {type(source).__name__}; give a Scene, a "
                        "file path, a trimesh.Trimesh or vertex arrays with faces=")
    mesh, report = mesh_from_arrays(ARRAYS, positions, faces, normals, colors)
    scene = bare_mesh_scene(ARRAYS)
    return scene, {ARRAYS: (mesh, report)}


def _is_trimesh(value):
    return (type(value).__module__.split(".")[0] == "trimesh" and hasattr(value, "vertices")
            and hasattr(value, "faces"))


def _with_settings(scene, camera, lights, material, shading, width, height, background, ambient,
                   q, max_depth, cull_backfaces):
    from .io.scene import _Checker, scene_tables_changes, with_overrides

    where = "render()"
    changes = scene_tables_changes(scene, where, camera, lights, material)
    check = _Checker(where)
    if background is not None:
        changes["background"] = check.color(list(np.asarray(background, float)), "background")
    if ambient is not None:
        changes["ambient"] = check.color(list(np.asarray(ambient, float)), "ambient")
    if shading is not None:
        from .modes import SHADING_MODES

        check.choice(shading, "shading", SHADING_MODES)
    for key, value, lo, hi in (("width", width, 1, 16384), ("height", height, 1, 16384),
                               ("max_depth", max_depth, 0, 16)):
        if value is not None:
            check.integer(value, key, lo, hi)
    if q is not None:
        check.number(q, "q", 0.0)
    if cull_backfaces is not None:
        check.cull(cull_backfaces, "cull_backfaces")
    scene = dataclasses.replace(scene, **changes) if changes else scene
    return with_overrides(scene, width=width, height=height, shading=shading, q=q,
                          max_depth=max_depth, cull_backfaces=cull_backfaces)
