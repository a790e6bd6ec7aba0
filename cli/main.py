"""`gouraud`: render meshes and scenes from the command line. Parses, calls the library, reports."""
import gc
import os
import signal
import sys
import threading

import click

from gouraud.modes import DEFAULT_MODE, REFERENCE, ROWS

MESH_HINT = "a scene file (.toml) or a mesh file (.obj, .ply, .stl, .off, .glb, ...)"

RENDER_EXAMPLES = """\b
Examples:
  gouraud render scenes/lowpoly_sphere.toml -o sphere.png --shading adaptive
  gouraud render scan.ply --up +z --azimuth 30 --elevation 20 --ks 0.6 --shininess 120
  gouraud render model.obj --set render.q=0.01 --depth depth.exr --stats-json stats.json
"""
COMPARE_EXAMPLES = """\b
Examples:
  gouraud compare scenes/floor_lamp.toml --out-dir first_look
  gouraud compare scan.ply --up +z --methods gouraud,adaptive,phong --width 1920 --height 1080
"""
SHADING_HELP = (f"Shading mode [default: the scene's, else {DEFAULT_MODE}]: "
                + "; ".join(f"{m.name} ({m.help})" for m in ROWS) + ".")


def _is_command_process():
    """True when this process is the `gouraud` command itself (the console script or
    `python -m gouraud_cli.main`), not a test runner or a program calling main()."""
    argv0 = sys.argv[0] if sys.argv else ""
    return (os.path.basename(argv0) in ("gouraud", "gouraud.exe")
            or os.path.abspath(argv0) == os.path.abspath(__file__))


def _library():
    """gouraud.api, imported (in the command's own process) with Python's cycle collector
    paused: importing Numba, numpy and OpenImageIO makes a few hundred thousand objects, and
    the collections they set off took a quarter of the imports' time (90 of ~350 ms). None of
    those objects is garbage; they are frozen (gc.freeze: left out of every later collection)
    and collection resumes for what the command itself makes."""
    if not (_is_command_process() and gc.isenabled()):
        from gouraud import api
        return api
    gc.disable()
    try:
        from gouraud import api
    finally:
        gc.freeze()
        gc.enable()
    return api


def _exit_now(code):
    """Exit at once after a finished command. Tearing down the interpreter (freeing Numba's and
    LLVM's objects, numpy's arrays, thousands of modules) takes 150 ms, 13% of a whole bunny
    render; every output is already written, closed and renamed into place, and no atexit
    handler of ours or of the libraries we use does work that matters, so skip it."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like Ctrl-C so that every cleanup (temporary files)
    runs; Python's default for SIGTERM is to die at once."""


def _raise_terminated(signum, frame):
    raise Terminated()


def _interrupted(exc):
    """Exit as a shell reports a process stopped by the signal: 128 + its number."""
    if isinstance(exc, Terminated):
        click.echo("error: terminated", err=True)
        sys.exit(128 + signal.SIGTERM)
    click.echo("error: interrupted", err=True)
    sys.exit(128 + signal.SIGINT)


# Extra outputs as the compile notice names them.
OUTPUT_WORDS = {"debug_splits": "the split view", "depth": "depth", "normals": "normals",
                "error": "the error map"}


def _compile_notice(modes, outputs=()):
    """The line printed when the first kernel starts compiling (a kernel used for the first time:
    Numba has it in no cache), naming what compiles: each mode and extra output has kernels of
    its own, so a first run in another mode compiles again."""
    what = f"{', '.join(dict.fromkeys(modes))} shading"
    extra = [OUTPUT_WORDS.get(k, k) for k in outputs if k != "color"]
    if extra:
        what += " and " + ", ".join(extra)
    return f"compiling kernels for {what} (each on its first use only; cached on disk afterwards)..."


def _say(line):
    """A callable that prints line on stderr."""
    return lambda: click.echo(line, err=True)


from gouraud_cli.scene_flags import (DEFAULT_CULL, DEFAULT_HEIGHT,  # noqa: E402,F401
                                     DEFAULT_MAX_DEPTH, DEFAULT_Q, DEFAULT_WIDTH, SCENE_FLAGS,
                                     Triple, _scene_settings, _settings, cull_option,
                                     scene_options, setting_options)


def _fail(message, verbose, code=1):
    if verbose:
        import traceback
        traceback.print_exc()
    click.echo(f"error: {message}", err=True)
    sys.exit(code)


def _user_error(exc, verbose):
    """Exit on a UserError: 2 for a bad command-line setting (a usage error, as click's own
    are), else 1."""
    from gouraud.errors import SettingError

    _fail(str(exc), verbose, 2 if isinstance(exc, SettingError) else 1)


@click.group(context_settings={"help_option_names": ["-h", "--help"]},
             epilog="Run 'gouraud COMMAND --help' for a command's options and examples. First "
                    "try: gouraud compare scenes/floor_lamp.toml --out-dir first_look")
@click.version_option(package_name="gouraud-highlight")
@click.pass_context
def main(ctx):
    """Highlight-preserving Gouraud shading against full Phong, on the CPU."""
    # Numba's OpenMP layer lets idle worker threads spin (libgomp's "active" default). On a
    # machine shared with other processes a spinning thread takes the core the working one
    # needs: a 64x48 render on 2 cores with another process busy takes 36 ms so, 0.4 ms with
    # passive waiting. The command sets it (before numba starts its threads, which the commands
    # import inside); the user's own setting wins. The library leaves it to its caller.
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    if threading.current_thread() is threading.main_thread():  # only it may set handlers
        previous = signal.signal(signal.SIGTERM, _raise_terminated)
        ctx.call_on_close(lambda: signal.signal(signal.SIGTERM, previous))


@main.command(epilog=RENDER_EXAMPLES)
@click.argument("input_path", metavar="INPUT", type=click.Path(dir_okay=True))
@click.option("-o", "--output", type=click.Path(dir_okay=False),
              help="Image to write; the extension picks the format (.png, .jpg, .exr, .tif). "
                   "Default: INPUT's stem + .png in the current folder.")
@click.option("--shading", type=click.Choice([m.name for m in ROWS]), help=SHADING_HELP)
@setting_options()
@cull_option
@click.option("--stats-json", type=click.Path(dir_okay=False), help="Write render statistics here.")
@click.option("--debug-splits", type=click.Path(dir_okay=False),
              help="Also write an image colouring each triangle by how it was split (Fig. 4).")
@click.option("--depth", "depth_path", type=click.Path(dir_okay=False),
              help="Also write depth: one 32-bit float channel, in EXR (named Z) or TIFF "
                   "(which names no channels). "
                   "Default (--depth-kind camera): linear camera-space depth, the distance from "
                   "the eye along the view axis in scene units, 0 where nothing was drawn.")
@click.option("--depth-kind", type=click.Choice(["camera", "window"]),
              help="What --depth writes (render.depth_kind) [default: camera]; window: OpenGL "
                   "window depth, NDC z mapped to 0..1, 1 where nothing was drawn (also 8-bit).")
@click.option("--normals", "normals_path", type=click.Path(dir_okay=False),
              help="Also write per-pixel world normals (EXR: -1..1; 8-bit: mapped to 0..1).")
@click.option("--error-map", type=click.Path(dir_okay=False),
              help="Also write a heat map of |image - phong| (renders the Phong reference).")
@click.option("--explain", is_flag=True,
              help="Print the effect plan: what was simulated and what was skipped, and why "
                   "(back-face culling included).")
@scene_options
@click.option("--verbose", is_flag=True, help="Show tracebacks (for bug reports).")
def render(input_path, output, shading, width, height, threads, q, max_depth, cull_backfaces,
           stats_json, debug_splits, depth_path, depth_kind, normals_path, error_map, explain,
           settings, verbose, **scene_flags):
    """Render INPUT (a scene TOML or a mesh file) to an image."""
    api = _library()
    from gouraud.errors import UserError

    try:
        scene = api.load_input(input_path, _scene_settings(api, scene_flags, settings))
        flags = {k: v for k, v in (("debug_splits", debug_splits), ("depth", depth_path),
                                   ("normals", normals_path), ("error", error_map)) if v}
        scene = api.with_overrides(scene, width=width, height=height, shading=shading,
                                   threads=threads, q=q, max_depth=max_depth,
                                   cull_backfaces=cull_backfaces, depth_kind=depth_kind,
                                   outputs=scene.render.outputs + tuple(flags))
        if output is None:
            output = os.path.splitext(os.path.basename(input_path))[0] + ".png"
        extra_outputs = api.output_paths(scene, output, flags)
        api.check_outputs(output, stats_json, *extra_outputs.values())
        api.set_threads(scene.render.threads)
        frame = api.touched_frame(scene.width, scene.height)

        # Say so when kernels compile rather than load from the cache (their first use).
        with api.on_first_compile(_say(_compile_notice([scene.render.shading],
                                                       scene.render.outputs))):
            result, compile_ms = api.render_warm(scene, out=frame)
        if explain:
            click.echo(api.explain(result), err=True)
        with api.all_or_nothing():  # a failed write changes none of the outputs
            write_ms = api.write_outputs(result, output, extra_outputs)
            stats = api.finish_stats(result, scene, compile_ms, write_ms, output)
            if stats_json:
                api.write_json(stats_json, stats)
    except UserError as exc:
        _user_error(exc, verbose)
    except KeyboardInterrupt as exc:
        _interrupted(exc)
    except MemoryError:
        _fail("out of memory; try a smaller --width/--height", verbose)
    except Exception as exc:  # a bug, not a user mistake: still one line unless --verbose
        _fail(f"internal error: {type(exc).__name__}: {exc} (re-run with --verbose for a "
              "traceback and please report it)", verbose)
    for warning in result.warnings:
        click.echo(f"warning: {warning}", err=True)
    click.echo(api.summary(stats, output), err=True)
    if _is_command_process():
        _exit_now(0)


def _method_list(ctx, param, value):
    """--methods as a list of mode names; an unknown name is a usage error (exit 2)."""
    methods = [m.strip() for m in value.split(",") if m.strip()]
    names = [m.name for m in ROWS]
    unknown = [m for m in methods if m not in names]
    if unknown or not methods:
        raise click.BadParameter(f"unknown method(s) {', '.join(unknown) or '(none given)'}; "
                                 f"choose from {', '.join(names)}")
    return methods


@main.command(epilog=COMPARE_EXAMPLES)
@click.argument("input_path", metavar="INPUT", type=click.Path(dir_okay=True))
@click.option("--methods", default="gouraud,paper,adaptive,phong", show_default=True,
              callback=_method_list,
              help="Comma-separated shading methods to compare against phong.")
@click.option("--out-dir", type=click.Path(file_okay=False), default=".", show_default=True,
              help="Folder for the images, error maps, contact sheet and JSON table "
                   "(created if missing).")
@setting_options()
@click.option("--repeats", type=click.IntRange(1, 100), default=3, show_default=True,
              help="Timed renders per method (the median is reported).")
@click.option("--flip/--no-flip", default=True, show_default=True,
              help="Compute the FLIP metric and its error map (about 3 s per 1920x1080 image; "
                   "needs the flip-evaluator package, else its column shows -).")
@scene_options
@click.option("--verbose", is_flag=True, help="Show tracebacks (for bug reports).")
def compare(input_path, methods, out_dir, width, height, threads, q, max_depth, repeats, flip,
            settings, verbose, **scene_flags):
    """Render INPUT with several methods; write images, error maps against phong, a contact
    sheet and a table of time and error per method."""
    api = _library()
    from gouraud.compare import FLIP_MISSING
    from gouraud.errors import UserError

    notes = []
    try:
        scene = api.load_input(input_path, _scene_settings(api, scene_flags, settings))
        scene = api.with_overrides(scene, width=width, height=height, threads=threads, q=q,
                                   max_depth=max_depth)
        api.set_threads(scene.render.threads)
        with api.all_or_nothing():
            if sys.stderr.isatty():  # a progress bar only where someone watches it
                # Steps: load, compile, the reference, one per method, the sheet.
                with click.progressbar(length=len(methods) + 4, label="compare",
                                       file=sys.stderr, item_show_func=lambda s: s) as bar:
                    rows = api.compare(scene, methods, out_dir,
                                       progress=lambda step: bar.update(1, step),
                                       repeats=repeats, with_flip=flip, warn=notes.append)
            else:  # no bar to show its "compiling" step: the notice instead
                with api.on_first_compile(_say(_compile_notice(methods + [REFERENCE]))):
                    rows = api.compare(scene, methods, out_dir, repeats=repeats,
                                       with_flip=flip, warn=notes.append)
    except UserError as exc:
        _user_error(exc, verbose)
    except KeyboardInterrupt as exc:
        _interrupted(exc)
    except Exception as exc:  # a bug, not a user mistake
        _fail(f"internal error: {type(exc).__name__}: {exc} (re-run with --verbose for a "
              "traceback and please report it)", verbose)
    for line in notes:
        click.echo(f"{'note' if line == FLIP_MISSING else 'warning'}: {line}", err=True)
    click.echo(api.compare_table(rows))
    stem = os.path.splitext(os.path.basename(input_path))[0] or "scene"
    click.echo(f"contact sheet: {os.path.join(out_dir, stem + '_sheet.png')}", err=True)


from gouraud_cli.batch import batch  # noqa: E402  (its own file: the batch command)

main.add_command(batch)

if __name__ == "__main__":
    main()
