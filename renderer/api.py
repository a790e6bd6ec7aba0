"""What the command line calls: one function per step of `gouraud render`."""
import os
import platform
import time

import numpy as np

from . import __version__
from .errors import UserError
from .io.atomic import all_or_nothing, write_json  # noqa: F401  (re-exported for the CLI)
from .io.image import check_writable, warm_up_encoder, write_image
from .io.inputs import load_input  # noqa: F401  (re-exported for the CLI)
from .jit import on_first_compile  # noqa: F401  (re-exported for the CLI)
from .pipeline import render  # noqa: F401  (re-exported for the CLI)
from .warmup import split_compiles_started, warm_up as warm_up_pipeline, warm_up_split_world
from .io.scene import (flag_settings, load_scene, parse_setting, scene_for_mesh,  # noqa: F401
                       with_overrides)

def check_outputs(image_path, stats_path=None, *extra_images):
    """Refuse before rendering if an output cannot be written."""
    check_writable(image_path)
    for path in extra_images:
        check_writable(path)
    if stats_path:
        folder = os.path.dirname(os.path.abspath(stats_path))
        if not os.path.isdir(folder):
            raise UserError(f"{stats_path}: folder {folder} does not exist")
        if not os.access(folder, os.W_OK):
            raise UserError(f"{stats_path}: folder {folder} is not writable")


def warm_up(scene, shadings=None, world=None, children=None):
    """Compile or load from the cache every kernel rendering and writing `scene` will call (the
    pipeline's and the image encoder's), so the stage timings hold none of it; in each of
    `shadings` (None: the scene's own); world: the WorldMesh it draws, if known (only its
    paths, warmup.warm_up); children: its split compiles, if started already. Returns ms."""
    t = time.perf_counter()
    # The encoder where the pipeline's warm-up would wait for a child: no child starts later.
    warm_up_pipeline(scene, shadings, world, children, meanwhile=warm_up_encoder)
    return (time.perf_counter() - t) * 1e3


def render_warm(scene, out=None):
    """(RenderResult, ms): render(scene, out=out) with the kernels for the world it loads
    compiled or loaded from the cache first (warm_up for that world: the paths it takes only;
    a split mode's split mesh adds its own after the split, warm_up_split_world), outside the
    stage timings, the split kernels compiling aside from the start (while the mesh loads); ms
    is the warm-up's time."""
    spent, loaded = [], []

    def warm(world):
        loaded.append(world)
        spent.append(warm_up(scene, world=world, children=children))

    def warm_split(split):
        spent.append(warm_up_split_world(scene, loaded[0], split))

    with split_compiles_started([scene.render.shading]) as children:
        result = render(scene, out=out, loaded=warm, split_done=warm_split)
    return result, sum(spent)


def touched_frame(width, height):
    """A callable giving a new (height, width, 3) float32 frame buffer whose pages a thread of
    its own touches meanwhile, so a single render's first touch of its frame (memory the
    process never used: on the project's VM 70 ms for a 3840x2160 frame with 4 KiB pages, 40
    to 290 ms with huge pages) overlaps loading the mesh and the kernels instead of lengthening
    the render. The callable waits for the thread; it gives None (the render then allocates
    its own frame, and checks that it fits) for a frame over an eighth of the available
    memory, or if touching failed."""
    import threading

    from .memory import available_bytes

    available = available_bytes()
    if available is None or width * height * 12 > available // 8:
        return lambda: None
    box = {}

    def touch():
        try:
            frame = np.empty((height, width, 3), np.float32)
            frame.fill(0.0)  # (numpy lets go of the GIL for a fill this large)
            box["frame"] = frame
        except MemoryError:
            pass

    thread = threading.Thread(target=touch, name="gouraud-frame", daemon=True)
    thread.start()

    def frame():
        thread.join()
        return box.get("frame")

    return frame


def set_threads(threads):
    """Use `threads` worker threads (None: all the cores Numba sees). Returns the count used."""
    import numba

    available = numba.config.NUMBA_NUM_THREADS
    n = available if threads is None else min(int(threads), available)
    numba.set_num_threads(n)
    return n


def write_outputs(result, image_path, extra_outputs=None):
    """Write the colour image and each requested extra output {kind: path}; returns the time it
    took in ms."""
    t = time.perf_counter()
    write_image(image_path, result.image)
    for kind, path in (extra_outputs or {}).items():
        values = result.extras[kind]
        if kind in DATA_OUTPUTS:
            float_format = os.path.splitext(path)[1].lower() in FLOAT_EXTENSIONS
            if kind == "normals" and not float_format:
                values = values * 0.5 + 0.5  # [-1, 1] -> [0, 1] for 8-bit files
            write_image(path, values, data=True, channel_names=CHANNELS.get(kind))
        else:
            write_image(path, values)
    return (time.perf_counter() - t) * 1e3


# Outputs holding data, not pictures: written without the sRGB curve.
DATA_OUTPUTS = ("depth", "normals")
# Channel names of the data outputs in their files (depth in Z, as renderers and readers of
# EXR depth expect).
CHANNELS = {"depth": ("Z",)}
FLOAT_EXTENSIONS = {".exr", ".tif", ".tiff", ".hdr", ".pfm"}
# Default file for an output requested in the scene's [render] outputs but not on the command
# line: the colour image's stem plus this suffix.
DEFAULT_SUFFIX = {"depth": "_depth.exr", "normals": "_normals.exr",
                  "debug_splits": "_debug_splits.png", "error": "_error.png"}


def output_paths(scene, image_path, flags):
    """{kind: path} for every extra output: the CLI's flags, else the scene's [render] outputs
    with default names beside the colour image."""
    stem = os.path.splitext(image_path)[0]
    paths = {}
    for kind in scene.render.outputs:
        if kind != "color":
            paths[kind] = flags.get(kind) or stem + DEFAULT_SUFFIX[kind]
    depth = paths.get("depth")
    if (depth and scene.render.depth_kind == "camera"
            and os.path.splitext(depth)[1].lower() not in FLOAT_EXTENSIONS):
        raise UserError(f"{depth}: camera-space depth needs a float image format (.exr, .tif); "
                        "give one, or --depth-kind window for 0..1 window depth")
    return paths


def finish_stats(result, scene, compile_ms, write_ms, image_path):
    import numba

    stats = dict(result.stats)
    timings = dict(stats["timings_ms"])
    timings["write"] = write_ms
    timings["total"] = timings["total"] + write_ms
    stats["timings_ms"] = {k: round(v, 3) for k, v in timings.items()}
    stats["compile_ms"] = round(compile_ms, 3)
    stats["threads"] = numba.get_num_threads()
    stats["input"] = scene.source
    stats["output"] = os.path.abspath(image_path)
    stats["version"] = __version__
    stats["machine"] = dict(python=platform.python_version(), numba=numba.__version__,
                            numpy=np.__version__, cpu_count=os.cpu_count(),
                            platform=platform.platform())
    stats["warnings"] = list(result.warnings)
    return stats


def summary(stats, image_path):
    t = stats["timings_ms"]
    return (f"{image_path}: {stats['width']}x{stats['height']} {stats['shading']}, "
            f"{stats['triangles_in']} triangles in, {stats['triangles_rasterized']} rasterized, "
            f"render {t['total'] - t['write'] - t['load']:.1f} ms (load {t['load']:.1f}, "
            f"write {t['write']:.1f}, compile/cache {stats['compile_ms']:.0f} ms, "
            f"{stats['threads']} threads)")


def compare(scene, methods, out_dir, progress=None, repeats=3, with_flip=True, warn=None):
    from .compare import compare as run_compare

    return run_compare(scene, methods, out_dir, progress=progress, repeats=repeats,
                       with_flip=with_flip, warn=warn)


def compare_table(rows):
    """A Markdown table of compare() rows."""
    def fmt(v, spec):
        return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else format(v, spec)

    lines = ["| method | time ms | triangles | RMSE | max abs | highlight RMSE | PSNR dB "
             "| PSNR sRGB dB | FLIP |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['method']} | {fmt(r['time_ms'], '.1f')} | {r['triangles_rasterized']} "
                     f"| {fmt(r['rmse'], '.5f')} | {fmt(r['max_abs'], '.4f')} "
                     f"| {fmt(r['highlight_rmse'], '.5f')} | {fmt(r['psnr'], '.2f')} "
                     f"| {fmt(r.get('psnr_srgb'), '.2f')} | {fmt(r['flip'], '.4f')} |")
    return "\n".join(lines)


def explain(result):
    """The effect plan a render followed (RenderResult), as `--explain` prints it: decided in
    full only once the mesh and camera are known (back-face culling)."""
    return result.extras["plan"].explain()
