"""The kernel cache works across processes: a second identical run compiles nothing.

(A closure kernel capturing another compiled function got a new cache key in every process,
so every run recompiled it: seconds per command.)"""
import os
import subprocess
import sys

import pytest

from tests.conftest import SCENES


def _run(args, env):
    return subprocess.run([sys.executable, "-m", "gouraud_cli.main", *args], env=env,
                          capture_output=True, text=True, timeout=600)


def test_second_run_loads_every_kernel_from_the_cache(tmp_path):
    env = dict(os.environ, NUMBA_DEBUG_CACHE="1")
    for shading in ("gouraud", "phong", "adaptive"):
        args = ["render", os.path.join(SCENES, "lowpoly_sphere.toml"), "--shading", shading,
                "--width", "64", "--height", "48", "-o", str(tmp_path / f"{shading}.png")]
        first = _run(args, env)
        assert first.returncode == 0, first.stderr
        second = _run(args, env)
        assert second.returncode == 0, second.stderr
        saved = [line for line in second.stdout.splitlines() if "data saved" in line]
        assert saved == [], f"{shading}: recompiled on a second run: {saved[:3]}"
        assert any("data loaded" in line for line in second.stdout.splitlines())


WARM_UP_CHECK = """
import sys
from numba.core import event
from gouraud import pipeline, warmup
from gouraud.io.scene import load_scene, with_overrides
from gouraud.modes import MODES
from gouraud.warmup import grid_world
from gouraud.world import with_edge_table

seen = []


class Listener(event.Listener):
    def on_start(self, e):
        pass

    def on_end(self, e):
        seen.append(e.data["dispatcher"].py_func.__qualname__)


event.register("numba:compile", Listener())
world = grid_world(80)  # 12,800 faces, 6,561 vertices: the parallel variants
for shading in sys.argv[2:]:
    for width, height in ((320, 240), (32, 24)):  # per-triangle planes, then the dense path
        scene = with_overrides(load_scene(sys.argv[1]), shading=shading, width=width,
                               height=height)
        warmup.warm_up(scene)
        seen.clear()
        w = with_edge_table(world) if MODES[shading].edge_table else world
        pipeline.render(scene, world=w)
        if seen:
            print(shading, width, sorted(set(seen)))
"""


def test_warm_up_reaches_every_kernel_a_render_uses():
    # Anything compiled (or first loaded from the cache) inside render() after warm_up() is
    # counted in the render's time: the small-input and large-input kernel variants, and the
    # split kernels, must all be reached by the warm-up.
    result = subprocess.run([sys.executable, "-c", WARM_UP_CHECK,
                             os.path.join(SCENES, "lowpoly_sphere.toml"), "gouraud", "phong",
                             "adaptive", "flat", "paper", "hybrid"], capture_output=True,
                            text=True, timeout=900)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == ""


ONE_MODE_CHECK = """
import sys
from numba.core import event
from gouraud import warmup
from gouraud.io.scene import load_scene, with_overrides
from gouraud.kernels import tiles

compiled = []


class Listener(event.Listener):
    def on_start(self, e):
        compiled.append(e.data["dispatcher"])

    def on_end(self, e):
        pass


event.register("numba:compile", Listener())
warmup.warm_up(with_overrides(load_scene(sys.argv[1]), shading=sys.argv[2]))
print(sorted({d.py_func.__name__ for d in compiled if d in tiles.SHADE.values()}))
print(sorted({sig[1].dispatcher.py_func.__name__ for sig in tiles._tiles.signatures}))  # (after thread)
"""


@pytest.mark.parametrize("shading, shade", [("gouraud", "shade_gouraud"), ("phong", "shade_phong")])
def test_a_mode_compiles_only_its_own_pixel_pass(shading, shade):
    # The tile kernel takes the pixel pass as a compile-time argument: a warm-up (and so a
    # render) in one mode reaches, and on a cold cache compiles, that mode's pass alone.
    result = subprocess.run([sys.executable, "-c", ONE_MODE_CHECK,
                             os.path.join(SCENES, "lowpoly_sphere.toml"), shading],
                            capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr
    compiled, reached = result.stdout.splitlines()
    assert compiled in ("[]", f"['{shade}']")  # [] when the cache already held it
    assert reached == f"['{shade}']"


KNOWN_WORLD_CHECK = """
import sys
from dataclasses import replace

import numba
from gouraud import pipeline, warmup
from gouraud.io.scene import load_scene, with_overrides
from gouraud.types import Camera
from gouraud.warmup import grid_world

shading, n, width, height = sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
world = grid_world(n)
# Scaled by argv[6]: at 1 wholly in view, so the frame's triangles are the world's faces.
world = world._replace(positions=world.positions * float(sys.argv[6]))
camera = Camera((0.0, 0.0, 3.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 60.0, 0.5, 10.0)
scene = replace(with_overrides(load_scene(sys.argv[1]), shading=shading, width=width,
                              height=height), camera=camera)
warmup.warm_up(scene, world=world)


def dispatchers():
    found = {}
    for name, module in list(sys.modules.items()):
        if name.startswith("gouraud"):
            for value in vars(module).values():
                if isinstance(value, numba.core.dispatcher.Dispatcher):
                    found[value] = len(value.overloads)
    return found


before = dispatchers()
pipeline.render(scene, world=world)
after = dispatchers()
print(sorted(d.py_func.__qualname__ for d, k in after.items() if k > before.get(d, 0)))
"""


@pytest.mark.parametrize("shading", ["gouraud", "phong", "flat"])
@pytest.mark.parametrize("n, width, height, scale", [
    (10, 320, 240, 1),   # 200 faces (one setup chunk), attribute planes
    (10, 8, 8, 1),       # the vertex path
    (80, 320, 240, 1),   # 12,800 faces: the parallel per-triangle kernels, attribute planes
    (80, 32, 24, 1),     # the vertex path
    (46, 320, 240, 1),   # 4,232 faces past one chunk, 2,209 vertices within one
    (46, 32, 24, 1),
    (80, 320, 240, 10),  # 12,800 faces, about 400 in view: fewer raster triangles than a chunk
])
def test_warm_up_for_a_known_world_reaches_what_its_render_uses(shading, n, width, height,
                                                                 scale):
    # In a process of its own, so nothing an earlier case compiled or loaded hides a kernel
    # this case's warm-up missed: a render after warm_up(world=...) compiles and loads nothing
    # (a kernel first compiled or loaded there adds an overload to its dispatcher). Each
    # per-item kernel picks its one-thread or parallel variant by its own count.
    result = subprocess.run([sys.executable, "-c", KNOWN_WORLD_CHECK,
                             os.path.join(SCENES, "lowpoly_sphere.toml"), shading, str(n),
                             str(width), str(height), str(scale)], capture_output=True,
                            text=True, timeout=900)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"
