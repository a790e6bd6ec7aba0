"""A Numba CPU renderer comparing plain Gouraud, highlight-adaptive Gouraud and Phong shading.

    import gouraud
    img = gouraud.render("scenes/torus.toml", shading="adaptive")   # or a mesh file, a
    img.linear, img.srgb8, img.stats      # trimesh.Trimesh, vertices + faces=, or a Scene
    scene = gouraud.with_overrides(gouraud.load_scene("scenes/torus.toml"), shading="adaptive")
    gouraud.warm_up(scene)            # compile or load the kernels (optional: render does too)
    result = gouraud.render(scene)    # an Image, a RenderResult: image (H, W, 3) float32, stats

Importing gouraud sets nothing process-wide (the command line sets OMP_WAIT_POLICY=PASSIVE
for Numba's threads; set it yourself before the first render if you want the same).

Names are resolved on first use (PEP 562), so importing a light module such as `gouraud.modes`
(as the command line's --help does) does not import numba.
"""
from .errors import UserError
from .modes import DEFAULT_MODE, REFERENCE, SHADING_MODES

__version__ = "0.1.0"

# Public name -> the module that defines it.
_LAZY = {"render": "render_api", "Image": "render_api", "render_reference": "pipeline", "warm_up": "warmup",
         "load_scene": "io.scene", "scene_for_mesh": "io.scene", "with_overrides": "io.scene",
         "RenderResult": "types", "Scene": "types", "Camera": "types", "Light": "types",
         "Material": "types"}

__all__ = ["UserError", "DEFAULT_MODE", "REFERENCE", "SHADING_MODES", *_LAZY]


def __getattr__(name):
    if name in _LAZY:
        from importlib import import_module

        value = getattr(import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
