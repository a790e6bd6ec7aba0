"""The options that change the scene (view, material, light, any key by --set), shared by
render, compare and batch."""
import click

# render.cull_backfaces' default as the help states it (gouraud.types.CULL_AUTO, kept equal by
# tests/test_help.py; written out so that --help imports no numpy).
DEFAULT_CULL = "auto"
# Defaults as the help states them (a scene file's own values come first). Kept equal to
# gouraud.types' defaults and highlight.DEFAULT_REFINE_DEPTH by tests/test_help.py; written
# out here so that --help does not import numpy or Numba.
DEFAULT_WIDTH, DEFAULT_HEIGHT, DEFAULT_Q, DEFAULT_MAX_DEPTH = 800, 600, 0.02, 6


def setting_options(threads_help="Worker threads [default: all cores]."):
    """--width, --height, --threads, --q and --max-depth: the render settings every command
    that renders takes (render, compare, batch), as one decorator."""
    options = (
        click.option("--width", type=click.IntRange(1, 16384),
                     help=f"Image width in pixels [default: the scene's, else {DEFAULT_WIDTH}]."),
        click.option("--height", type=click.IntRange(1, 16384),
                     help="Image height in pixels [default: the scene's, else "
                          f"{DEFAULT_HEIGHT}]."),
        click.option("--threads", type=click.IntRange(min=1), help=threads_help),
        click.option("--q", "q", type=click.FloatRange(min=0.0),
                     help="Highlight threshold for paper/adaptive, in units of pixel value "
                          f"[default: the scene's, else {DEFAULT_Q}]."),
        click.option("--max-depth", type=click.IntRange(0, 16),
                     help="Refinement passes of adaptive [default: the scene's, else "
                          f"{DEFAULT_MAX_DEPTH}]."))

    def apply(command):
        for option in reversed(options):
            command = option(command)
        return command
    return apply


# --cull-backfaces: a render setting, not a scene flag, shared by render and batch.
cull_option = click.option(
    "--cull-backfaces/--no-cull-backfaces", default=None,
    help="Skip triangles facing away from the camera; --no-cull-backfaces draws them [default: "
         f"the scene's render.cull_backfaces, else {DEFAULT_CULL}: cull only where every "
         "object is closed, consistently wound, outward and one-sided and is seen from "
         "outside, which leaves the image unchanged; --explain says which].")


class Triple(click.ParamType):
    """Three comma-separated numbers ("0.8,0.2,0.1"); with grey=True one number means grey."""
    name = "R,G,B"

    def __init__(self, grey=True, nonzero=False, minimum=None):
        self.grey, self.nonzero, self.minimum = grey, nonzero, minimum
        if not grey:
            self.name = "X,Y,Z"

    def convert(self, value, param, ctx):
        if isinstance(value, (tuple, list)):
            return tuple(value)
        try:
            parts = [float(x) for x in str(value).split(",")]
        except ValueError:
            self.fail(f"'{value}' is not {self.name} numbers", param, ctx)
        if len(parts) == 1 and self.grey:
            parts = parts * 3
        if len(parts) != 3 or not all(abs(x) < float("inf") for x in parts):
            self.fail(f"'{value}' is not three finite numbers {self.name}", param, ctx)
        if self.minimum is not None and min(parts) < self.minimum:
            self.fail(f"'{value}': components must be >= {self.minimum:g}", param, ctx)
        if self.nonzero and not any(parts):
            self.fail(f"'{value}' is the zero vector", param, ctx)
        return tuple(parts)


def _settings(ctx, param, values):
    """--set values as KEY=VALUE strings; a missing '=' is a usage error (exit 2)."""
    for text in values:
        if "=" not in text or not text.split("=", 1)[0].strip():
            raise click.BadParameter(f"'{text}' is not KEY=VALUE (e.g. --set render.q=0.01)")
    return values


SCENE_FLAGS = ("up", "azimuth", "elevation", "fov", "background", "color", "ks", "shininess",
               "light_dir")


def scene_options(command):
    """The options that change the scene (view, material, light, any key by --set), shared by
    render and compare; their values reach the command as `scene_flags` and `settings`."""
    options = [
        click.option("--up", type=click.Choice(["+x", "-x", "+y", "-y", "+z", "-z"]),
                     help="World axis shown upwards (camera.up) [default: +y; scans and CAD "
                          "files are often +z]."),
        click.option("--azimuth", type=click.FloatRange(-360, 360), metavar="DEG",
                     help="Turn the automatic camera about the up axis, towards the screen's "
                          "right (camera.azimuth) [default: 0: from +Z, or from -Y if up is z]."),
        click.option("--elevation", type=click.FloatRange(-90, 90, min_open=True,
                                                          max_open=True), metavar="DEG",
                     help="Raise the automatic camera towards the up axis (camera.elevation) "
                          "[default: 0]."),
        click.option("--fov", type=click.FloatRange(0, 180, min_open=True, max_open=True),
                     metavar="DEG", help="Vertical field of view (camera.fov_y) [default: 40]."),
        click.option("--background", type=Triple(minimum=0.0),
                     help="Background, linear RGB or one grey value (image.background) "
                          "[default: 0,0,0]."),
        click.option("--color", type=Triple(minimum=0.0),
                     help="Albedo of every object, linear RGB or one grey value "
                          "(objects[*].material.color) [default: 0.8]."),
        click.option("--ks", type=click.FloatRange(0, 1e6),
                     help="Specular coefficient of every object [default: 0.35]."),
        click.option("--shininess", type=click.FloatRange(min=0),
                     help="Blinn-Phong exponent of every object [default: 64]."),
        click.option("--light-dir", type=Triple(grey=False, nonzero=True),
                     help="Light the scene with one white directional light travelling along "
                          "X,Y,Z (world axes; replaces the scene's lights) [default for a bare "
                          "mesh: from the upper left in front, as the camera sees it]."),
        click.option("--set", "settings", multiple=True, metavar="KEY=VALUE", callback=_settings,
                     help="Set any scene key by its dotted name, checked as in a scene file "
                          "(repeatable; applied after the flags above), e.g. --set render.q=0.01 "
                          "--set 'lights[0].intensity=2' --set 'objects[*].material.kd=0.5'."),
    ]
    for option in reversed(options):
        command = option(command)
    return command


def _scene_settings(api, flags, settings):
    """(dotted key, value) pairs of the scene flags then the --set values (UserError on a value
    that is not TOML)."""
    return (api.flag_settings(**flags) + [api.parse_setting(text) for text in settings])
