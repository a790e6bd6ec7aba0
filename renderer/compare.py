"""Render one scene with several shading methods and compare each against Phong: images, error
heat maps, a labelled contact sheet and a table (the library side of `gouraud compare`).

Files written to out_dir, with <stem> the scene file's stem:
    <stem>_<method>.png        each method's image (sRGB 8-bit)
    <stem>_<method>_error.png  heat map of the luminance of |image - phong|, linear luminance 0
                               (black) to ERROR_MAP_SCALE (white) through blue, red, yellow;
                               larger errors are clipped to white
    <stem>_<method>_flip.png   FLIP's own error map (its magma ramp: black 0 to yellow 1), only
                               when FLIP is computed (with_flip and flip_evaluator installed)
    <stem>_sheet.png           all images (top row) and heat maps (bottom row), one label each
    <stem>_compare.json        {"scene", "width", "height", "threads", "highlight_level",
                               "error_map_scale", "labels", "flip" (computed or not),
                               "warnings", "rows": [...]}, non-finite -> null

Times are of `render` with the mesh already loaded and the kernels warmed up (warm_up, then one
untimed render of the scene itself; no compile, no file I/O); with repeats > 1 the median.
Errors are gouraud.metrics.image_errors against a Phong render of the same scene (the highlight
mask from Phong minus Phong with ks = 0).
"""
import dataclasses
import math
import os
import statistics

import numpy as np

from . import metrics
from .io.atomic import write_json
from .errors import UserError
from .io.image import draw_labels, srgb_decode, write_image
from .debug_view import ERROR_MAP_SCALE, error_map  # noqa: F401  (re-exported)
from .io.scene import with_overrides
from .modes import REFERENCE, SHADING_MODES
from .pipeline import render, render_reference
from .warmup import split_compiles_started, warm_up
from .world import load_world, with_edge_table

DEFAULT_METHODS = ("gouraud", "paper", "adaptive", "phong")

# Said once when FLIP was asked for but its package is missing (its column then shows "-").
FLIP_MISSING = ("FLIP not computed: the flip-evaluator package is not installed "
                "(pip install flip-evaluator, or pip install -e \".[compare]\" in the project)")

# Contact sheet layout, in sheet pixels.
PANEL_MAX_WIDTH = 480
PANEL_MIN_WIDTH = 240
LABEL_HEIGHT = 22
LABEL_FONT_SIZE = 15
GAP = 4
SHEET_BACKGROUND = 0.1


def without_specular(scene):
    """The scene with every material's ks = 0 (for the Phong specular term: see metrics)."""
    return dataclasses.replace(scene, objects=tuple(
        dataclasses.replace(o, material=dataclasses.replace(o.material, ks=0.0))
        for o in scene.objects))


def _fit(image):
    # Integer factors only: a box filter shrinks a large panel without aliasing stripes, pixel
    # repetition enlarges a tiny one so its label fits and its pixels stay visible as pixels.
    h, w = image.shape[:2]
    if w > PANEL_MAX_WIDTH:
        f = math.ceil(w / PANEL_MAX_WIDTH)
        h, w = (h // f) * f, (w // f) * f
        return image[:h, :w].reshape(h // f, f, w // f, f, 3).mean(axis=(1, 3))
    f = max(1, PANEL_MIN_WIDTH // w)
    return np.repeat(np.repeat(image, f, axis=0), f, axis=1)


def contact_sheet(columns):
    """(sheet (H, W, 3) float32 linear, labeller) from columns [(label_top, image, label_bottom,
    heat_map)]: images on the top row, heat maps below, a label bar above each panel.
    labeller is "openimageio", or "none" if OpenImageIO could not draw text (no labels)."""
    panels = [(_fit(np.asarray(img, np.float64)), _fit(np.asarray(err, np.float64)))
              for _, img, _, err in columns]
    ph, pw = panels[0][0].shape[:2]
    cell_h = LABEL_HEIGHT + ph
    sheet = np.full((GAP + 2 * (cell_h + GAP), GAP + len(panels) * (pw + GAP), 3),
                    SHEET_BACKGROUND, np.float32)
    labels = []
    for i, ((top, _, bottom, _), (img, err)) in enumerate(zip(columns, panels)):
        x = GAP + i * (pw + GAP)
        for row, (panel, text) in enumerate(((img, top), (err, bottom))):
            y = GAP + row * (cell_h + GAP)
            sheet[y + LABEL_HEIGHT:y + LABEL_HEIGHT + ph, x:x + pw] = panel[:ph, :pw]
            labels.append((x + 4, y + LABEL_HEIGHT - 6, text))
    labelled = draw_labels(sheet, labels, LABEL_FONT_SIZE)
    if labelled is not None:
        return labelled, "openimageio"
    return sheet, "none"


def _timed_render(scene, world, repeats):
    # One untimed render of the real scene first: its first render still pays one-off costs
    # (first touch of its buffers, any kernel warm_up's one-triangle scene did not reach).
    render(scene, world=world)
    results = [render(scene, world=world) for _ in range(max(1, repeats))]
    time_ms = statistics.median(r.stats["timings_ms"]["total"] for r in results)
    return results[-1], time_ms


def check_methods(methods):
    """Raise UserError unless `methods` is a non-empty sequence of shading mode names."""
    unknown = [m for m in methods if m not in SHADING_MODES]
    if unknown or not methods:
        raise UserError(f"unknown shading method(s) {', '.join(unknown) or '(none given)'}; "
                        f"choose from {', '.join(SHADING_MODES)}")


def make_out_dir(out_dir):
    """Create out_dir (and its parents) if missing; UserError if it cannot be."""
    if os.path.isdir(out_dir):
        return
    if os.path.exists(out_dir):
        raise UserError(f"{out_dir}: exists and is not a folder")
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as exc:
        raise UserError(f"{out_dir}: cannot create the output folder ({exc.strerror})") from None


def compare(scene, methods=DEFAULT_METHODS, out_dir=".", progress=None, repeats=1,
            with_flip=True, warn=None):
    """Render `scene` with each shading method, write the files listed in the module docstring
    to out_dir and return one dict per method: method, time_ms, triangles_rasterized, rmse,
    max_abs, highlight_rmse, psnr, psnr_srgb, flip, peak_recovery, highlight_pixels (floats may be nan or
    inf in the returned rows; the JSON has null there). Uses Numba's current thread count.
    progress: optional callable taking one short status string per step; warn: optional
    callable taking each warning line (mesh repairs, a missing FLIP package) as it arises,
    which also go to the JSON's "warnings". out_dir is created if missing."""
    import numba

    say = progress or (lambda message: None)
    methods = tuple(methods)
    check_methods(methods)
    make_out_dir(out_dir)
    stem = os.path.splitext(os.path.basename(scene.source))[0] or "scene"
    warnings = []

    def note(line):
        warnings.append(line)
        if warn is not None:
            warn(line)

    if with_flip and not metrics.flip_available():
        with_flip = False
        note(FLIP_MISSING)

    say("loading mesh")
    mesh_warnings = []
    with split_compiles_started(methods) as children:  # (compiling while the mesh loads)
        # The edge table is view-independent preprocessing, made once (as load_world does for
        # adaptive scenes), so every method is timed on the same footing.
        world = with_edge_table(load_world(scene, mesh_warnings))
        for line in mesh_warnings:
            note(line)
        say("compiling or loading kernels")
        # For this world's paths: the untimed first render of each method (_timed_render)
        # compiles any other its split mesh takes.
        warm_up(scene, shadings=methods + (REFERENCE,), world=world, children=children)

    say(f"rendering the {REFERENCE} reference")
    reference = render_reference(scene, world)
    reference_ks0 = render_reference(without_specular(scene), world)

    rows, columns = [], []
    for m in methods:
        say(f"rendering {m}")
        result, time_ms = _timed_render(with_overrides(scene, shading=m), world, repeats)
        errors = metrics.image_errors(result.image, reference, reference_ks0,
                                      with_flip=with_flip, flip_map=with_flip)
        rows.append(dict(method=m, time_ms=time_ms,
                         triangles_rasterized=result.stats["triangles_rasterized"],
                         rmse=errors["rmse"], max_abs=errors["max_abs"],
                         highlight_rmse=errors["highlight_rmse"], psnr=errors["psnr"],
                         psnr_srgb=errors["psnr_srgb"],
                         flip=errors["flip"], peak_recovery=errors["peak_recovery"],
                         highlight_pixels=errors["highlight_pixels"]))
        heat = error_map(result.image, reference)
        write_image(os.path.join(out_dir, f"{stem}_{m}.png"), result.image)
        write_image(os.path.join(out_dir, f"{stem}_{m}_error.png"), heat)
        if "flip_map" in errors:  # FLIP's map holds display values: decode so the PNG has them
            write_image(os.path.join(out_dir, f"{stem}_{m}_flip.png"),
                        srgb_decode(errors["flip_map"]).astype(np.float32))
        columns.append((f"{m}  {time_ms:.1f} ms  {result.stats['triangles_rasterized']} tris",
                        result.image, f"{m} |error| 0..{ERROR_MAP_SCALE:g}, RMSE "
                        f"{errors['rmse']:.4f}", heat))

    say("writing the contact sheet")
    sheet, labeller = contact_sheet(columns)
    write_image(os.path.join(out_dir, f"{stem}_sheet.png"), sheet)
    if labeller == "none":
        note("OpenImageIO could not render text: the contact sheet has no labels")
    summary = dict(scene=scene.source, width=scene.width, height=scene.height,
                   threads=numba.get_num_threads(), highlight_level=metrics.HIGHLIGHT_LEVEL,
                   error_map_scale=ERROR_MAP_SCALE, labels=labeller, flip=with_flip,
                   warnings=warnings,
                   rows=[{k: metrics.json_number(v) for k, v in row.items()} for row in rows])
    write_json(os.path.join(out_dir, f"{stem}_compare.json"), summary, allow_nan=False)
    return rows
