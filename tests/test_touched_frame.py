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


def test_render_warm_warms_up_for_the_loaded_world_before_taking_the_frame(monkeypatch):
    # The command line's render: the warm-up sees the world the render loaded (so it can warm
    # up that world's paths only), the frame is asked for after it (its pages are touched
    # meanwhile), and the warm-up's time is in no stage and not in the total.
    import time

    scene = with_overrides(load_scene(os.path.join(SCENES, "lowpoly_sphere.toml")),
                           width=64, height=48)
    fresh = render(scene)
    events = []

    def warm_up(scene_, shadings=None, world=None, children=None):
        events.append(("warm_up", world))
        time.sleep(1.0)
        return 1000.0

    def frame():
        events.append(("frame", None))
        return api.touched_frame(64, 48)()

    monkeypatch.setattr(api, "warm_up", warm_up)
    result, ms = api.render_warm(scene, out=frame)
    assert [e[0] for e in events] == ["warm_up", "frame"]
    assert len(events[0][1].faces) == fresh.stats["triangles_in"]
    assert ms == 1000.0
    assert result.stats["timings_ms"]["total"] < 1000.0  # (a 64 x 48 render of 120 faces)
    assert np.array_equal(result.image, fresh.image)
