"""`gouraud batch`: many meshes, modes and orbit frames in one run. Parses, calls
gouraud.batch.run_batch, reports."""
import sys

import click

from gouraud_cli.scene_flags import _scene_settings, cull_option, scene_options, setting_options


BATCH_EXAMPLES = """\b
Examples:
  gouraud batch scenes/torus.toml -o 'orbit/{shading}_{frame:03d}.png' --orbit 24
  gouraud batch 'scans/*.ply' -o 'out/{stem}_{shading}.png' --up +z --shading gouraud,phong
  gouraud batch jobs.toml -o 'out/{stem}_{frame:03d}.png' --orbit 120 --movie 'out/{stem}.mp4'
"""


@click.command(epilog=BATCH_EXAMPLES)
@click.argument("inputs", metavar="INPUT...", nargs=-1, required=True)
@click.option("-o", "--output", "template", required=True,
              help="Output template, e.g. 'out/{stem}/{shading}_{frame:04d}.png' (fields: stem, "
                   "shading, frame, width, height).")
@click.option("--orbit", type=click.IntRange(1, 100_000),
              help="Render N frames turning the camera about the up axis around the object.")
@click.option("--shading", "shadings", help="Mode or comma-separated modes, e.g. "
                                            "gouraud,adaptive,phong (default: the scene's).")
@setting_options(threads_help="Threads per render [default: all cores; with --workers, "
                              "cores / N].")
@cull_option
@click.option("--workers", type=click.IntRange(min=1),
              help="Run the jobs in N local worker processes (default: this process).")
@click.option("--scheduler", metavar="ADDRESS",
              help="Send the jobs to a running Dask cluster, e.g. tcp://host:8786 (needs the "
                   "dask extra; the workers must see the output folder at the same path).")
@click.option("--force", is_flag=True, help="Re-render jobs whose output is current.")
@click.option("--movie", metavar="PATH",
              help="Also assemble each orbit into a .gif or .mp4 (fields: stem, shading, width, "
                   "height; needs the movie extra).")
@click.option("--fps", type=click.IntRange(1, 240), default=24, show_default=True,
              help="Frames per second of --movie.")
@scene_options
@click.option("--verbose", is_flag=True, help="Show tracebacks (for bug reports).")
def batch(inputs, template, orbit, shadings, width, height, threads, q, max_depth,
          cull_backfaces, workers, scheduler, force, movie, fps, settings, verbose,
          **scene_flags):
    """Render every INPUT (mesh or scene files, globs, or a .toml manifest of [[jobs]]) in every
    --shading mode and --orbit frame to the -o template. Reruns skip outputs that are current."""
    import os

    from gouraud.batch import parse_shadings, run_batch
    from gouraud.errors import UserError
    from gouraud.io import scene as scene_io  # not gouraud.api: the parent imports no Numba
    from gouraud_cli.main import (_exit_now, _fail, _interrupted, _is_command_process,
                                  _user_error)

    bar = []
    seen_warnings = set()

    def on_start(count):
        # A bar with ETA on a terminal only (elsewhere click would print its label alone).
        if sys.stderr.isatty():
            bar.append(click.progressbar(length=count, label="batch", file=sys.stderr,
                                         show_eta=True, show_pos=True))
        else:
            bar.append(_NoBar())
        bar[0].__enter__()

    def on_record(record):
        # On a terminal a message starts below the bar's line; elsewhere there is no bar.
        lead = "" if isinstance(bar[0], _NoBar) else "\n"
        for line in record["warnings"]:
            if line not in seen_warnings:
                seen_warnings.add(line)
                click.echo(f"{lead}warning: {line}", err=True)
        if record["status"] == "failed":
            click.echo(f"{lead}error: {record['error']}", err=True)
        bar[0].update(1)

    if threads is None and workers:
        threads = max(1, (os.cpu_count() or 1) // workers)
    try:
        modes = parse_shadings(shadings) if shadings else ()
        scene_settings = _scene_settings(scene_io, scene_flags, settings)
        summary = run_batch(
            inputs, template, modes, orbit,
            dict(width=width, height=height, threads=threads, q=q, max_depth=max_depth,
                 cull_backfaces=cull_backfaces),
            workers=workers, scheduler=scheduler, force=force, movie=movie, fps=fps,
            on_start=on_start, on_record=on_record, scene_settings=scene_settings)
    except UserError as exc:
        _close(bar)
        _user_error(exc, verbose)
    except KeyboardInterrupt as exc:
        _close(bar)
        _interrupted(exc)
    except Exception as exc:  # a bug, not a user mistake
        _close(bar)
        _fail(f"internal error: {type(exc).__name__}: {exc} (re-run with --verbose for a "
              "traceback and please report it)", verbose)
    _close(bar)
    for failed in summary["inputs_failed"]:
        click.echo(f"error: {failed['error']}", err=True)
    for entry in summary["movies"]:
        click.echo(f"error: {entry['error']}" if entry["error"] else f"movie: {entry['path']} "
                   f"({entry['frames']} frames)", err=True)
    c = summary["counts"]
    click.echo(f"batch: {c['done']} done, {c['skipped']} skipped, {c['failed']} failed in "
               f"{summary['elapsed_s']:.1f} s ({summary['ran_in']}); {summary['path']}", err=True)
    code = 1 if c["failed"] or any(m["error"] for m in summary["movies"]) else 0
    if _is_command_process():
        _exit_now(code)
    sys.exit(code)


def _close(bar):
    if bar:
        bar.pop().__exit__(None, None, None)


class _NoBar:
    """The progress bar's interface, silent (stderr is not a terminal)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def update(self, n):
        pass
