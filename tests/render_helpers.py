"""Build small scenes in a temporary folder for tests."""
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
