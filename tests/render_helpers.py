"""Build small scenes in a temporary folder for tests, render them, read images back."""
import os
import textwrap

import numpy as np

QUAD_OBJ = """v -1 -1 0
v 1 -1 0
v 1 1 0
v -1 1 0
vn 0 0 1
f 1//1 2//1 3//1
f 1//1 3//1 4//1
"""


def write(path, text):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as fh:
        fh.write(textwrap.dedent(text))
    return path


def quad_scene(folder, material="", lights=None, extra=""):
    write(os.path.join(folder, "quad.obj"), QUAD_OBJ)
    if lights is None:
        lights = """
        [[lights]]
        type = "directional"
        direction = [0.0, 0.0, -1.0]
        intensity = 0.9
        """
    return write(os.path.join(folder, "quad.toml"), f"""
        [image]
        width = 64
        height = 48
        [camera]
        eye = [0.0, 0.0, 1.5]
        target = [0.0, 0.0, 0.0]
        fov_y = 90.0
        near = 0.1
        far = 10.0
        [ambient]
        intensity = 0.3
        {lights}
        [[objects]]
        mesh = "quad.obj"
        [objects.material]
        {material}
        {extra}
        """)


def render(scene, world=None):
    """gouraud.pipeline.render, also returning the visibility buffer (extras["vis"]) that
    coverage checks read."""
    from gouraud.pipeline import render as pipeline_render

    return pipeline_render(scene, world=world, keep_visibility=True)


def read_image(path):
    """(H, W, C) float32 as stored: linear for float formats, sRGB-encoded 0..1 for 8-bit ones."""
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(os.fspath(path))
    assert inp is not None, f"{path}: cannot read image ({oiio.geterror()})"
    try:
        return np.asarray(inp.read_image("float"), np.float32)
    finally:
        inp.close()


def soup_setup(clip_xyzw, width, height, cull_backfaces=False):
    """gouraud.kernels.raster.setup_triangles for a triangle soup: (T, 3, 4) clip coordinates,
    corner k of triangle t is vertex 3 t + k."""
    from gouraud.kernels.raster import setup_triangles

    clip_xyzw = np.ascontiguousarray(clip_xyzw, np.float64)
    faces = np.arange(3 * len(clip_xyzw), dtype=np.int32).reshape(-1, 3)
    return setup_triangles(clip_xyzw.reshape(-1, 4), faces, width, height, cull_backfaces)


def split_counts(stats):
    """A split's stats without its timings (split_phases_ms, whose names are kept): what may
    not depend on the thread count or the run."""
    out = {k: v for k, v in stats.items() if k != "split_phases_ms"}
    if "split_phases_ms" in stats:
        out["split_phases"] = list(stats["split_phases_ms"])
    return out
