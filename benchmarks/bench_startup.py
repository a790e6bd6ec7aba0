#!/usr/bin/env python
"""Wall-clock of the whole `gouraud render` command, as a user sees it: Python start, imports,
kernel cache, load, render, write. Issue 13 targets: warm (kernels cached) at most 0.6 s, cold
(empty Numba cache) at most 10 s for the first render in any one mode and 25 s for gouraud,
adaptive and phong in one process, for the full-resolution bunny at 1920x1080.

    python benchmarks/bench_startup.py [--repeats 9] [--cold-repeats 1] [--mesh PATH]
                                       [--cold-modes gouraud,adaptive,phong]
                                       [--baseline OTHER_GOURAUD] [--png-repeats 7]

Method: each run is a fresh subprocess timed from spawn to exit. Cold runs use a new, empty
NUMBA_CACHE_DIR each: one `gouraud render` per --cold-modes mode (and --shading's, whose last
cold run fills the cache the warm runs share, so the figures do not depend on, or disturb, the
kernels cached next to the sources), and one `gouraud batch --shading` of all of them, which
renders the modes one after another in one process; and, with the default modes, the README's
first command (`gouraud compare scenes/floor_lamp.toml`: four modes, no target). The children run
without
PYTHONDONTWRITEBYTECODE (a user's Python caches bytecode; with it set, every run compiles the
project's sources again). --baseline: another `gouraud` executable (e.g. an older checkout's
venv) whose cold runs follow this one's, case by case, and whose warm runs are interleaved with
this one's, for ratios from one run.
Then a breakdown: the renderer's stage timings (--stats-json, medians over the warm runs), what
remains for Python start-up and imports, the largest imports from `python -X importtime`, and
the PNG encoder's time and size by zlib level on this render (the write's trade-off). Default
runs write their figures block into benchmarks/README.md (readme_block.py).
"""
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import click

PROJECT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if PROJECT not in sys.path:
    sys.path.insert(0, PROJECT)

from tests.real_meshes import meshes_dir  # noqa: E402

DEFAULT_MESH = os.path.join(meshes_dir(), "stanford-bunny.obj")  # GOURAUD_TEST_MESHES


def gouraud_command():
    """The installed `gouraud` script, else the module through this interpreter."""
    exe = shutil.which("gouraud")
    return [exe] if exe else [sys.executable, "-m", "gouraud_cli.main"]


def run(cmd, env, cwd):
    """(seconds from spawn to exit, CompletedProcess); raises on a failed render."""
    t = time.perf_counter()
    proc = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True)
    seconds = time.perf_counter() - t
    if proc.returncode != 0:
        raise SystemExit(f"command failed ({proc.returncode}): {' '.join(cmd)}\n{proc.stderr}")
    return seconds, proc


def import_times(stderr):
    """[(self_us, cumulative_us, depth, module)] from -X importtime output (depth 0: imported
    by the program itself)."""
    rows = []
    for line in stderr.splitlines():
        if not line.startswith("import time:") or "self [us]" in line:
            continue
        self_us, cum_us, name = line[len("import time:"):].split("|")
        depth = (len(name) - len(name.lstrip()) - 1) // 2
        rows.append((int(self_us), int(cum_us), depth, name.strip()))
    return rows


def spread(values):
    return f"median {statistics.median(values):.3f} s (min {min(values):.3f}, max {max(values):.3f}, n={len(values)})"


# PNG encodes compared: (label, png:filter or None for libpng's adaptive choice, zlib level).
PNG_CASES = [("adaptive filters, level 6 (OpenImageIO's default)", None, 6)] + [
    (f"Up filter, level {level}", 0x20, level) for level in (1, 2, 3, 4, 6)]


def png_tradeoff(mesh, width, height, shading, repeats, folder):
    """[(label, median ms, KB, chosen)] of OpenImageIO PNG encodes of one render's 8-bit pixels,
    each case timed `repeats` times interleaved; every file decodes to the same pixels."""
    import OpenImageIO as oiio
    import numpy as np

    from gouraud import api
    from gouraud.io import image as image_io

    scene = api.with_overrides(api.load_input(mesh), width=width, height=height, shading=shading)
    api.warm_up(scene)
    pixels = image_io.to_8bit(api.render(scene).image)
    times = {c: [] for c in PNG_CASES}
    sizes = {}
    path = os.path.join(folder, "tradeoff.png")
    for _ in range(repeats):
        for case in PNG_CASES:
            spec = oiio.ImageSpec(width, height, 3, oiio.UINT8)
            if case[1] is not None:
                spec.attribute("png:filter", case[1])
            spec.attribute("png:compressionLevel", case[2])
            t = time.perf_counter()
            out = oiio.ImageOutput.create(path)
            ok = out.open(path, spec) and out.write_image(pixels)
            ok = out.close() and ok
            times[case].append((time.perf_counter() - t) * 1e3)
            if not ok:
                raise SystemExit(f"PNG write failed: {out.geterror()}")
            sizes[case] = os.path.getsize(path)
            inp = oiio.ImageInput.open(path)
            same = np.array_equal(inp.read_image(oiio.UINT8), pixels)
            inp.close()
            if not same:
                raise SystemExit(f"{case[0]}: the PNG does not decode to the pixels written")
    chosen = (image_io.PNG_SETTINGS.get("png:filter"), image_io.PNG_SETTINGS["png:compressionLevel"])
    return [(c[0], statistics.median(times[c]), sizes[c] / 1e3, (c[1], c[2]) == chosen)
            for c in PNG_CASES]


@click.command()
@click.option("--mesh", default=DEFAULT_MESH, show_default=True)
@click.option("--width", type=int, default=1920, show_default=True)
@click.option("--height", type=int, default=1080, show_default=True)
@click.option("--shading", default="gouraud", show_default=True)
@click.option("--repeats", type=click.IntRange(min=1), default=9, show_default=True,
              help="Warm runs.")
@click.option("--cold-repeats", type=click.IntRange(min=0), default=1, show_default=True,
              help="Cold runs per case (each compiles every kernel its modes use: 15-90 s on 2 "
                   "cores).")
@click.option("--cold-modes", default="gouraud,adaptive,phong", show_default=True,
              help="Modes timed cold one by one and together in one process ('': --shading's "
                   "alone).")
@click.option("--baseline", help="Another gouraud executable, timed warm interleaved with this one.")
@click.option("--png-repeats", type=click.IntRange(min=0), default=7, show_default=True,
              help="Encodes per PNG case (0: skip the PNG trade-off).")
@click.option("--top", type=int, default=12, show_default=True, help="Imports listed.")
@click.option("--readme/--no-readme", default=None,
              help="Write the figures block into benchmarks/README.md [default: yes for the "
                   "default mesh, size and mode].")
def main(mesh, width, height, shading, repeats, cold_repeats, cold_modes, baseline, png_repeats,
         top, readme):
    t_run = time.perf_counter()
    cold_modes = [m for m in cold_modes.split(",") if m]
    default_case = ((mesh, width, height, shading, cold_modes)
                    == (DEFAULT_MESH, 1920, 1080, "gouraud", ["gouraud", "adaptive", "phong"]))
    if mesh == DEFAULT_MESH and not os.path.isfile(mesh):
        from tests.mesh_generators import stand_in_path

        mesh = stand_in_path("stanford-bunny.obj")  # its generated stand-in
        print(f"note: {DEFAULT_MESH} not found (GOURAUD_TEST_MESHES); timing {mesh} instead")
        default_case = False
    if not os.path.isfile(mesh):
        raise SystemExit(f"{mesh}: not found")
    from bench_split import command_line, run_context

    ctx = run_context(command_line(__file__), None)
    work = tempfile.mkdtemp(prefix="bench-startup-")
    cache = os.path.join(work, "numba-cache")
    base = gouraud_command()
    args = ["render", os.path.abspath(mesh), "--width", str(width), "--height", str(height),
            "--shading", shading, "-o", os.path.join(work, "out.png"),
            "--stats-json", os.path.join(work, "stats.json")]
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # see the module docstring
    lines = []

    def say(line=""):
        print(line)
        lines.append(line)

    print(f"machine: {platform.node()}, {os.cpu_count()} cores, {platform.platform()}, "
          f"Python {platform.python_version()}; load average "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    say(f"Command: `NUMBA_CACHE_DIR=<dir> gouraud {' '.join(args[:-4])}` "
        "(fresh process each run, spawn to exit; bytecode cached)")

    # Cold: an empty cache each time. The cases: each mode's `render`, then all the modes'
    # `batch` (one process), with --shading's render last: its last run leaves the cache the warm
    # runs use. Each case's baseline runs follow this one's.
    modes = list(dict.fromkeys(m for m in cold_modes if m != shading)) + [shading]
    cases = [(f"`render --shading {m}`", args[:args.index("--shading") + 1] + [m]
              + args[args.index("--shading") + 2:]) for m in modes]
    if len(cold_modes) > 1:
        together = ",".join(dict.fromkeys(cold_modes))
        cases.insert(len(cases) - 1, (
            f"`batch --shading {together}` (one process)",
            ["batch", os.path.abspath(mesh), "--width", str(width), "--height", str(height),
             "--shading", together, "-o", os.path.join(work, "batch", "{shading}.png")]))
    if cold_modes == ["gouraud", "adaptive", "phong"]:
        cases.insert(len(cases) - 1, (
            "`compare scenes/floor_lamp.toml` (the README's first command: four modes)",
            ["compare", os.path.join(PROJECT, "scenes", "floor_lamp.toml"), "--out-dir",
             os.path.join(work, "first_look")]))
    cold = {}
    for label, case_args in cases:
        fill = case_args is cases[-1][1]
        for i in range(max(cold_repeats, 1) if fill else cold_repeats):
            for who, command in [("this", base)] + ([("baseline", [baseline])] if baseline else []):
                if who == "baseline" and i >= cold_repeats:
                    continue
                where = cache if who == "this" and fill else os.path.join(work, "cold-cache")
                shutil.rmtree(where, ignore_errors=True)
                shutil.rmtree(os.path.join(work, "batch"), ignore_errors=True)
                seconds, _ = run(command + case_args, dict(env, NUMBA_CACHE_DIR=where), work)
                if i < cold_repeats:
                    cold.setdefault((label, who), []).append(seconds)
    if baseline:
        run([baseline] + args, env, work)  # fills the baseline's own cache entries
    if cold:
        say(f"Cold (an empty NUMBA_CACHE_DIR per run; median of {cold_repeats}, s):")
        say("")
        say("| cold run | s |" + (" baseline s | this / baseline |" if baseline else ""))
        say("|---|---:|" + ("---:|---:|" if baseline else ""))
        for label, _ in cases:
            mine = statistics.median(cold[label, "this"])
            row = f"| {label} | {mine:.1f} |"
            if baseline:
                theirs = statistics.median(cold[label, "baseline"])
                row += f" {theirs:.1f} | {mine / theirs:.2f} |"
            say(row)
        say("")

    warm, stats, warm_base = [], [], []
    for _ in range(repeats):
        seconds, _ = run(base + args, env, work)
        warm.append(seconds)
        with open(os.path.join(work, "stats.json")) as fh:
            stats.append(json.load(fh))
        if baseline:
            warm_base.append(run([baseline] + args, env, work)[0])
    say(f"- warm (kernels cached): {spread(warm)}")
    if baseline:
        say(f"- warm, baseline `{baseline}` interleaved: {spread(warm_base)}; this one / "
            f"baseline {statistics.median(warm) / statistics.median(warm_base):.2f}")

    # Where the time goes: the renderer's own stage timings, and the rest.
    stages = {k: statistics.median(s["timings_ms"][k] for s in stats)
              for k in stats[0]["timings_ms"]}
    compile_ms = statistics.median(s["compile_ms"] for s in stats)
    say("")
    say("Breakdown of a warm run (medians, ms):")
    say("")
    say("| part | ms |")
    say("|---|---:|")
    for k in ("load", "prepare", "split", "raster", "shade", "write"):
        if k in stages:
            say(f"| {k} | {stages[k]:.1f} |")
    say(f"| kernels (loading the cached kernels, warm-up renders) | {compile_ms:.1f} |")
    accounted = stages["total"] + compile_ms
    say(f"| rest (Python start-up, imports, scene set-up, CLI: wall median minus the above) | "
        f"{statistics.median(warm) * 1e3 - accounted:.1f} |")

    # Imports, from one more warm run under -X importtime.
    script = base[1:] if base[0] == sys.executable else base  # the gouraud script is Python
    _, proc = run([sys.executable, "-X", "importtime", *script] + args, env, work)
    rows = import_times(proc.stderr)
    top_level = [r for r in rows if r[2] == 0]
    print(f"\nimports (python -X importtime, one warm run): {sum(r[1] for r in top_level) / 1e3:.0f} ms "
          f"in {len(rows)} modules; largest top-level imports (cumulative ms):")
    for self_us, cum_us, _, name in sorted(top_level, key=lambda r: -r[1])[:top]:
        print(f"  {cum_us / 1e3:8.1f}  {name}")
    print("largest single modules (self ms):")
    for self_us, cum_us, _, name in sorted(rows, key=lambda r: -r[0])[:top]:
        print(f"  {self_us / 1e3:8.1f}  {name}")
    heavy = [m for m in ("trimesh", "scipy", "OpenImageIO", "numba", "dask", "matplotlib")
             if any(r[3] == m for r in rows)]
    say("")
    say(f"Imports (`python -X importtime`, one warm run): {sum(r[1] for r in top_level) / 1e3:.0f} ms "
        f"in {len(rows)} modules; heavy packages imported: {', '.join(heavy) or 'none'}.")

    if png_repeats:
        say("")
        say(f"PNG encode of this {width}x{height} render by OpenImageIO (median of {png_repeats}, "
            "interleaved; every file decodes to the same pixels; * the renderer's setting):")
        say("")
        say("| PNG settings | ms | KB |")
        say("|---|---:|---:|")
        for label, ms, kb, chosen in png_tradeoff(mesh, width, height, shading, png_repeats, work):
            say(f"| {label}{' *' if chosen else ''} | {ms:.1f} | {kb:.0f} |")
    shutil.rmtree(work, ignore_errors=True)

    if readme if readme is not None else default_case:
        from readme_block import write_figures_block

        ctx["duration_s"] = time.perf_counter() - t_run
        ctx["threads"] = os.cpu_count()
        warm_s = statistics.median(warm)
        targets = [("warm bunny render to a 1920x1080 PNG <= 0.6 s wall", warm_s <= 0.6,
                    f"median {warm_s:.3f} s")]
        for label, _ in cases if cold else ():
            cold_s = statistics.median(cold[label, "this"])
            if label.startswith("`render --shading "):
                mode = label[len("`render --shading "):-1]
                targets.append((f"cold: the first {mode} render <= 10 s from an empty cache",
                                cold_s <= 10.0, f"median {cold_s:.1f} s"))
            elif label.startswith("`batch --shading gouraud,adaptive,phong`"):
                targets.append(("cold: gouraud, adaptive and phong in one process <= 25 s "
                                "from an empty cache", cold_s <= 25.0, f"median {cold_s:.1f} s"))
        write_figures_block("bench_startup", ctx, targets, "\n".join(lines))
        print("wrote the bench_startup block into benchmarks/README.md")


if __name__ == "__main__":
    main()
