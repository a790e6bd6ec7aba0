"""api.touched_frame: the command line's frame buffer, its pages touched on a thread of its own
while the mesh and the kernels load."""
import os

import numpy as np

from gouraud import api, memory
from gouraud.io.scene import load_scene, with_overrides
from gouraud.pipeline import render
from tests.conftest import SCENES


def test_the_frame_is_a_touched_buffer_of_the_render_size():
    frame = api.touched_frame(40, 30)()
    assert frame.shape == (30, 40, 3) and frame.dtype == np.float32
    assert frame.flags.c_contiguous and not frame.any()


def test_no_frame_where_memory_is_short_or_unknown(monkeypatch):
    monkeypatch.setattr(memory, "available_bytes", lambda: 40 * 30 * 12 * 8 - 1)
    assert api.touched_frame(40, 30)() is None
    monkeypatch.setattr(memory, "available_bytes", lambda: None)
    assert api.touched_frame(40, 30)() is None
    monkeypatch.setattr(memory, "available_bytes", lambda: 40 * 30 * 12 * 8)
    assert api.touched_frame(40, 30)() is not None


def test_a_render_into_it_writes_every_pixel_as_into_a_new_frame():
    scene = with_overrides(load_scene(os.path.join(SCENES, "lowpoly_sphere.toml")),
                           width=64, height=48)
    fresh = render(scene).image
    frame = api.touched_frame(64, 48)()
    frame[:] = np.nan  # whatever it held: the render must write each pixel
    into = render(scene, out=frame)
    assert into.image is frame
    assert np.array_equal(into.image, fresh)
