#!/usr/bin/env python
"""Where adaptive Gouraud beats Phong: a sweep of lights x resolution x mesh density.

    python benchmarks/bench_crossover.py --quick    # 3 generated meshes, 720p and 1080p (~2 min)
    python benchmarks/bench_crossover.py            # every mesh, 1/2/4/8 lights, 720p..2160p
    python benchmarks/bench_crossover.py --resume   # continue an interrupted sweep
    python benchmarks/bench_crossover.py --report-only   # redraw figures from crossover.jsonl

Method of measurement
---------------------
- Each configuration (mesh, lights, resolution) is a scene written as TOML and read by
  gouraud.io.scene.load_scene: the mesh auto-framed (no [camera]), N white directional lights
  of intensity 1 spread on a cone of 35 degrees around the bare-mesh scene's key light (upper
  left, towards -Z), the default material (ks 0.35, shininess 64), black background. Rendered by
  gouraud.pipeline.render, which loads the mesh itself each time; times are its stage timings,
  "work" = split + prepare + raster + shade (no load, no compile).
- gouraud, adaptive (the scene's q, 0.02, and any --q values) and phong run interleaved,
  `repeats` rounds after one untimed render each; medians are reported and every ratio is of
  medians from the same configuration. The kernels are compiled first (bench_split.warm_up).
- Errors against the Phong image of the same configuration (gouraud.metrics.rmse, and the
  largest absolute difference, linear pixel values) over covered pixels: those that differ from the black
  background in both images (with ambient 0.05 and ka = 1 every covered pixel is > 0), and
  max_abs_interior over those whose 4 neighbours are covered too (no silhouette pixels, where
  a split can move coverage by a pixel).
- Every configuration is appended to crossover.jsonl as soon as it is measured; --resume skips
  the configurations already there (same repeats, threads and q values), so a long sweep can be
  stopped and continued. The Markdown summary and the figures are rebuilt from the whole file.

Outputs in --out (default benchmarks/results/): crossover.jsonl (a header line per session,
then one line per configuration), crossover.json (header + records), crossover.md,
crossover_heatmap.png (phong / adaptive per mesh, lights x resolution) and
crossover_pareto.png (error against time relative to phong).
"""
import json
import math
import os
import statistics
import sys
import tempfile
import time

import click
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
if HERE not in sys.path:
    sys.path.insert(0, HERE)

import bench_split as common  # noqa: E402  (also puts the project on sys.path)
from gouraud import metrics  # noqa: E402
from gouraud.io.scene import load_scene, with_overrides  # noqa: E402
from scenes.generate_meshes import torus, write_obj  # noqa: E402

LIGHTS = (1, 2, 4, 8)
RESOLUTIONS = ((1280, 720), (1920, 1080), (3840, 2160))
QUICK_RESOLUTIONS = ((1280, 720), (1920, 1080))
SPHERE_LEVELS = (1, 2, 3, 4, 5)                  # 80 .. 20,480 faces
TORUS_SIZES = ((12, 6), (24, 10), (48, 20), (96, 40), (192, 80))   # 144 .. 30,720 faces
QUICK_MESHES = ("icosphere_320", "icosphere_5120", "torus_1920")
KEY_DIRECTION = np.array([1.0, -1.0, -1.0]) / np.sqrt(3.0)
CONE_DEG = 35.0


# ---- Scenes ---------------------------------------------------------------------------------

def light_directions(n):
    """n unit directions (the way the light travels): the key light first, the others evenly
    around it on a cone of CONE_DEG."""
    key = KEY_DIRECTION
    if n == 1:
        return [key]
    u = np.cross(key, [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(key, u)
    c, s = math.cos(math.radians(CONE_DEG)), math.sin(math.radians(CONE_DEG))
    out = [key]
    for k in range(n - 1):
        a = 2.0 * math.pi * k / (n - 1)
        d = c * key + s * (math.cos(a) * u + math.sin(a) * v)
        out.append(d / np.linalg.norm(d))
    return out


def scene_text(mesh_path, n_lights, width, height):
    """TOML for one configuration (see the module notes)."""
    lines = ["[image]", f"width = {width}", f"height = {height}", "background = [0.0, 0.0, 0.0]",
             "", "[ambient]", "color = [1.0, 1.0, 1.0]", "intensity = 0.05", ""]
    for d in light_directions(n_lights):
        lines += ["[[lights]]", 'type = "directional"',
                  f"direction = [{d[0]:.9g}, {d[1]:.9g}, {d[2]:.9g}]", "intensity = 1.0", ""]
    lines += ["[[objects]]", f"mesh = {json.dumps(mesh_path)}", "[objects.material]",
              "ka = 1.0", ""]
    return "\n".join(lines)


def write_generated(folder, names=None):
    """[(name, path)] of the generated meshes (icospheres and tori), written to folder."""
    out = []
    for name, path in common.write_icospheres(folder, SPHERE_LEVELS):
        out.append((name, path))
    for segments, sides in TORUS_SIZES:
        name = f"torus_{2 * segments * sides}"
        path = os.path.join(folder, name + ".obj")
        write_obj(path, *torus(1.0, 0.4, segments, sides), f"torus {segments} x {sides}")
        out.append((name, path))
    if names is not None:
        out = [(n, p) for n, p in out if n in names]
    return out


def config_key(mesh, n_lights, width, height):
    return f"{mesh}|L{n_lights}|{width}x{height}"


# ---- Measuring ------------------------------------------------------------------------------

def covered(image):
    return np.any(image != 0.0, axis=2)


def interior(mask):
    """mask with every pixel that has an uncovered 4-neighbour (or lies on the border) removed."""
    inner = mask.copy()
    inner[1:, :] &= mask[:-1, :]
    inner[:-1, :] &= mask[1:, :]
    inner[:, 1:] &= mask[:, :-1]
    inner[:, :-1] &= mask[:, 1:]
    inner[0, :] = inner[-1, :] = False
    inner[:, 0] = inner[:, -1] = False
    return inner


def max_abs(image, reference, mask):
    """Largest |image - reference| over the mask's pixels and channels; nan for an empty mask
    (gouraud.metrics has RMSE over a mask, not this)."""
    if not mask.any():
        return math.nan
    return float(np.max(np.abs(np.subtract(image[mask], reference[mask], dtype=np.float64))))


def errors(image, reference):
    both = covered(image) & covered(reference)
    inner = interior(both)
    return dict(rmse=metrics.rmse(image, reference, both),
                max_abs=max_abs(image, reference, both),
                max_abs_interior=max_abs(image, reference, inner),
                covered_pixels=int(both.sum()))


def method_labels(q_values):
    return ["gouraud", "adaptive"] + [f"adaptive q={q:g}" for q in q_values] + ["phong"]


def measure_config(mesh, mesh_path, n_lights, width, height, repeats, q_values, folder):
    path = os.path.join(folder, f"{mesh}_L{n_lights}_{width}x{height}.toml")
    with open(path, "w") as fh:
        fh.write(scene_text(mesh_path, n_lights, width, height))
    base = load_scene(path)
    scenes = {"gouraud": with_overrides(base, shading="gouraud"),
              "adaptive": with_overrides(base, shading="adaptive")}
    for q in q_values:
        scenes[f"adaptive q={q:g}"] = with_overrides(base, shading="adaptive", q=q)
    scenes["phong"] = with_overrides(base, shading="phong")
    runs, images = common.interleaved(scenes, repeats)
    reference = images["phong"]
    methods = {}
    for label, stats in runs.items():
        work = [common.work_ms(s) for s in stats]
        methods[label] = dict(
            work_ms=float(statistics.median(work)), samples_work_ms=work,
            split_ms=common.median_stage(stats, "split"),
            shade_ms=common.median_stage(stats, "shade"),
            triangles_out=stats[-1].get("triangles_out", stats[-1]["triangles_in"]),
            errors=errors(images[label], reference))
    phong = methods["phong"]["work_ms"]
    for m in methods.values():
        m["phong_over"] = phong / m["work_ms"] if m["work_ms"] > 0 else None
    return dict(key=config_key(mesh, n_lights, width, height), mesh=mesh, lights=n_lights,
                width=width, height=height, triangles=int(runs["phong"][0]["triangles_in"]),
                methods=methods)


# ---- Files ----------------------------------------------------------------------------------

def read_jsonl(path):
    """(headers, records) of crossover.jsonl; a torn last line (interrupted write) is ignored."""
    headers, records = [], []
    if not os.path.isfile(path):
        return headers, records
    with open(path) as fh:
        for line in fh:
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            (headers if rec.get("record") == "header" else records).append(rec)
    return headers, records


def append_jsonl(path, record):
    with open(path, "a") as fh:
        fh.write(json.dumps(common.jsonable(record)) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


# ---- Reporting ------------------------------------------------------------------------------

def _fmt(v, spec):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def markdown(headers, records):
    ctx = dict(headers[-1])
    if records and records[-1].get("load_average") is not None:
        ctx["load_average_after"] = records[-1]["load_average"]
    out = ["# Crossover: adaptive against phong", "", common.context_line(ctx), "",
           f"{len(records)} configurations; medians of {ctx['repeats']} interleaved runs; work ="
           " split + prepare + raster + shade (ms); errors against phong over covered pixels "
           "(linear values).", "",
           "| mesh | tris | lights | resolution | gouraud ms | adaptive ms | phong ms | "
           "phong / adaptive | adaptive / gouraud | adaptive tris | adaptive RMSE | "
           "adaptive max abs (interior) | gouraud RMSE | gouraud max abs (interior) |",
           "|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in sorted(records, key=lambda r: (r["triangles"], r["mesh"], r["lights"],
                                            r["width"])):
        g, a, p = (r["methods"][k] for k in ("gouraud", "adaptive", "phong"))
        out.append(
            f"| {r['mesh']} | {r['triangles']:,} | {r['lights']} | {r['width']}x{r['height']} | "
            f"{g['work_ms']:.1f} | {a['work_ms']:.1f} | {p['work_ms']:.1f} | "
            f"{_fmt(a['phong_over'], '.2f')} | {a['work_ms'] / g['work_ms']:.2f} | "
            f"{a['triangles_out']:,} | {_fmt(a['errors']['rmse'], '.4f')} | "
            f"{_fmt(a['errors']['max_abs'], '.3f')} "
            f"({_fmt(a['errors']['max_abs_interior'], '.3f')}) | "
            f"{_fmt(g['errors']['rmse'], '.4f')} | {_fmt(g['errors']['max_abs'], '.3f')} "
            f"({_fmt(g['errors']['max_abs_interior'], '.3f')}) |")
    wins = [r for r in records if (r["methods"]["adaptive"]["phong_over"] or 0) > 1.0]
    out += ["", f"adaptive faster than phong in {len(wins)} of {len(records)} configurations."]
    if records:
        best = max(records, key=lambda r: r["methods"]["adaptive"]["phong_over"] or 0)
        worst = min(records, key=lambda r: r["methods"]["adaptive"]["phong_over"] or math.inf)
        for word, r in (("largest", best), ("smallest", worst)):
            out.append(f"{word} phong / adaptive: {r['methods']['adaptive']['phong_over']:.2f} "
                       f"({r['mesh']}, {r['lights']} lights, {r['width']}x{r['height']})")
    return "\n".join(out) + "\n"


def _resolutions(records):
    return sorted({(r["width"], r["height"]) for r in records}, key=lambda wh: wh[0] * wh[1])


def _panels(records, panel_w, panel_h, extra_w=0.0, **kw):
    """(pyplot, figure, axes, meshes by size, light counts, resolutions): one panel per mesh,
    up to 4 a row (matplotlib with the Agg backend, imported here: only plots need it)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    meshes = sorted({r["mesh"] for r in records},
                    key=lambda m: next(r["triangles"] for r in records if r["mesh"] == m))
    cols = min(4, len(meshes))
    rows = math.ceil(len(meshes) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(panel_w * cols + extra_w, panel_h * rows),
                             squeeze=False, **kw)
    return plt, fig, axes, meshes, sorted({r["lights"] for r in records}), _resolutions(records)


def heatmap(records, path):
    """One panel per mesh: phong / adaptive over lights (rows) x resolution (columns)."""
    from matplotlib.colors import LogNorm

    plt, fig, axes, meshes, lights, res = _panels(records, 3.3, 2.8, 1.2,
                                                  constrained_layout=True)
    values = [r["methods"]["adaptive"]["phong_over"] for r in records
              if r["methods"]["adaptive"]["phong_over"]]
    span = max(2.0, max(max(values), 1.0 / min(values))) if values else 2.0
    norm = LogNorm(vmin=1.0 / span, vmax=span)
    image = None
    for ax, mesh in zip(axes.flat, meshes):
        grid = np.full((len(lights), len(res)), np.nan)
        for r in records:
            if r["mesh"] == mesh and r["methods"]["adaptive"]["phong_over"]:
                grid[lights.index(r["lights"]), res.index((r["width"], r["height"]))] = \
                    r["methods"]["adaptive"]["phong_over"]
        image = ax.imshow(grid, cmap="RdBu", norm=norm, origin="lower", aspect="auto")
        for i in range(len(lights)):
            for j in range(len(res)):
                if np.isfinite(grid[i, j]):
                    ax.text(j, i, f"{grid[i, j]:.2f}", ha="center", va="center", fontsize=8)
        tris = next(r["triangles"] for r in records if r["mesh"] == mesh)
        ax.set_title(f"{mesh} ({tris:,} tris)", fontsize=8)
        ax.set_xticks(range(len(res)))
        ax.set_xticklabels([f"{w}x{h}" for w, h in res], fontsize=7)
        ax.set_yticks(range(len(lights)))
        ax.set_yticklabels([str(n) for n in lights], fontsize=7)
        ax.set_ylabel("lights", fontsize=7)
    for ax in list(axes.flat)[len(meshes):]:
        ax.axis("off")
    if image is not None:
        fig.colorbar(image, ax=axes.ravel().tolist(), shrink=0.9,
                     label="phong / adaptive (> 1: adaptive faster)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def pareto_front(points, reference=None):
    """plot_common.pareto_front: indices of the non-dominated (time, error) points, without
    those the reference (phong) beats in both."""
    from plot_common import pareto_front as front

    return front(points, reference)


def pareto(records, path, metric="max_abs_interior"):
    """One panel per mesh: error against phong vs time relative to phong for every method and
    configuration (colour: lights, marker: method (down triangles: extra q values), size:
    resolution; thin lines join one configuration's methods), the panel's Pareto front dashed,
    drawn only through points phong (time 1, error 0) does not beat in both."""
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    plt, fig, axes, meshes, lights, res = _panels(records, 3.6, 3.0)
    markers = {"gouraud": "o", "adaptive": "^"}
    for ax, mesh in zip(axes.flat, meshes):
        pts = []
        for r in records:
            if r["mesh"] != mesh:
                continue
            phong = r["methods"]["phong"]["work_ms"]
            colour = f"C{lights.index(r['lights'])}"
            config = []
            for label, m in r["methods"].items():
                err = m["errors"][metric]
                if label == "phong" or err is None or not math.isfinite(err):
                    continue
                x, y = m["work_ms"] / phong, max(err, 1e-5)
                pts.append((x, y))
                config.append((x, y))
                ax.scatter(x, y, marker=markers.get(label, "v"), color=colour,
                           s=12 + 14 * res.index((r["width"], r["height"])), alpha=0.8)
            # One configuration's methods joined: its own trade-off.
            config.sort()
            ax.plot([c[0] for c in config], [c[1] for c in config], color=colour, lw=0.5,
                    alpha=0.5)
        front = pareto_front(pts, reference=(1.0, 0.0))
        if front:
            ax.plot([pts[i][0] for i in front], [pts[i][1] for i in front], "k--", lw=0.8)
        ax.axvline(1.0, color="grey", lw=0.8, ls=":")
        ax.set_yscale("log")
        ax.set_xscale("log")
        ax.xaxis.set_major_formatter(ScalarFormatter())
        ax.xaxis.set_minor_formatter(NullFormatter())
        tris = next(r["triangles"] for r in records if r["mesh"] == mesh)
        ax.set_title(f"{mesh} ({tris:,} tris)", fontsize=8)
        ax.set_xlabel("work time / phong's (dotted: phong; dashed: front)", fontsize=7)
        ax.set_ylabel(f"{metric} vs phong", fontsize=7)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(meshes):]:
        ax.axis("off")
    handles = [plt.Line2D([], [], marker=mk, ls="", color="k", label=lab)
               for lab, mk in markers.items()]
    handles += [plt.Line2D([], [], marker="s", ls="", color=f"C{i}", label=f"{n} lights")
                for i, n in enumerate(lights)]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=7,
               frameon=False)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_reports(out_dir, plots=True):
    headers, records = read_jsonl(os.path.join(out_dir, "crossover.jsonl"))
    if not headers:
        raise click.ClickException(f"no crossover.jsonl with a header in {out_dir}")
    common.write_atomic(os.path.join(out_dir, "crossover.json"),
                        json.dumps(common.jsonable(dict(sessions=headers, records=records)),
                                   indent=1))
    md = markdown(headers, records)
    common.write_atomic(os.path.join(out_dir, "crossover.md"), md)
    if plots and records:
        heatmap(records, os.path.join(out_dir, "crossover_heatmap.png"))
        pareto(records, os.path.join(out_dir, "crossover_pareto.png"))
    return md


# ---- Driver ---------------------------------------------------------------------------------

def run(meshes, lights, resolutions, repeats, threads, q_values, out_dir, argv, resume,
        plots=True, progress=True):
    """Measure every (mesh, lights, resolution) not yet in crossover.jsonl (with resume)."""
    threads = common.set_threads(threads)
    os.makedirs(out_dir, exist_ok=True)
    path = os.path.join(out_dir, "crossover.jsonl")
    ctx = common.run_context(argv, threads)
    ctx.update(record="header", repeats=repeats, q_values=list(q_values))
    done = set()
    if resume:
        headers, records = read_jsonl(path)
        for h in headers[-1:]:
            if (h["repeats"], h["threads"], h["q_values"]) != (repeats, threads, list(q_values)):
                raise click.ClickException(
                    f"--resume: {path} was made with repeats {h['repeats']}, threads "
                    f"{h['threads']}, q {h['q_values']}; give the same or start afresh")
        done = {r["key"] for r in records}
    elif os.path.exists(path):
        os.remove(path)
    with tempfile.TemporaryDirectory() as tmp:
        ctx["warm_up_ms"] = round(common.warm_up(tmp, 64, 48), 1)
        append_jsonl(path, ctx)
        t0 = time.perf_counter()
        for mesh, mesh_path in meshes:
            for n_lights in lights:
                for width, height in resolutions:
                    if config_key(mesh, n_lights, width, height) in done:
                        continue
                    rec = measure_config(mesh, mesh_path, n_lights, width, height, repeats,
                                         q_values, tmp)
                    rec["load_average"] = common.load_average()
                    append_jsonl(path, rec)
                    if progress:
                        a = rec["methods"]["adaptive"]
                        click.echo(f"{time.perf_counter() - t0:6.0f} s  {rec['key']:<36} "
                                   f"phong/adaptive {_fmt(a['phong_over'], '.2f')}  adaptive "
                                   f"max abs {_fmt(a['errors']['max_abs_interior'], '.3f')}",
                                   err=True)
    return write_reports(out_dir, plots)


def _pairs(text):
    try:
        return tuple(tuple(int(x) for x in item.lower().split("x")) for item in text.split(","))
    except ValueError:
        raise click.BadParameter(f"{text!r}: expected WxH[,WxH...]") from None


def _ints(text):
    try:
        return tuple(int(x) for x in text.split(","))
    except ValueError:
        raise click.BadParameter(f"{text!r}: expected N[,N...]") from None


def _floats(text):
    try:
        return tuple(float(x) for x in text.split(",")) if text else ()
    except ValueError:
        raise click.BadParameter(f"{text!r}: expected Q[,Q...]") from None


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--quick", is_flag=True, help=f"Meshes {', '.join(QUICK_MESHES)}, 720p and 1080p, "
              "3 repeats (about 2 minutes).")
@click.option("--lights", "lights_text", default=",".join(map(str, LIGHTS)), show_default=True,
              help="Light counts, comma-separated.")
@click.option("--resolutions", "res_text", default=None,
              help="WxH list (default 1280x720,1920x1080,3840x2160; quick: the first two).")
@click.option("--mesh", "names", multiple=True, metavar="NAME",
              help="Only this mesh (repeatable): a generated icosphere_N / torus_N or a shared "
                   "mesh's file stem.")
@click.option("--repeats", type=click.IntRange(min=1), help="Timed rounds (default 5; quick 3).")
@click.option("--threads", type=click.IntRange(min=1), default=2, show_default=True)
@click.option("--q", "q_text", default="", help="Extra adaptive runs at these q values "
              "(comma-separated) beside the scene's 0.02: more points on the Pareto plot.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default=common.DEFAULT_OUT,
              show_default=True)
@click.option("--resume", is_flag=True, help="Keep crossover.jsonl and skip what it holds.")
@click.option("--report-only", is_flag=True, help="Only rebuild crossover.md/.json and figures.")
@click.option("--no-plots", is_flag=True)
def main(quick, lights_text, res_text, names, repeats, threads, q_text, out_dir, resume,
         report_only, no_plots):
    """Time adaptive against phong and gouraud over lights, resolution and mesh density."""
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    if report_only:
        click.echo(write_reports(out_dir, not no_plots))
        return
    lights = _ints(lights_text)
    resolutions = _pairs(res_text) if res_text else (QUICK_RESOLUTIONS if quick else RESOLUTIONS)
    repeats = repeats or (3 if quick else 5)
    with tempfile.TemporaryDirectory() as tmp:
        generated = write_generated(tmp)
        # The shared meshes the issue names (the rest are tiny or repeat the bunny), or their
        # generated stand-ins.
        shared = [] if quick else common.shared_meshes(
            only=("suzanne", "teapot", "spot", "stanford-bunny"))
        pool = generated + [m for m in common.shared_meshes() if m not in generated]
        chosen = [m for m in generated if not quick or m[0] in QUICK_MESHES] + shared
        if names:
            known = {n: (n, p) for n, p in pool}
            unknown = sorted(set(names) - set(known))
            if unknown:
                raise click.BadParameter(f"unknown mesh {', '.join(unknown)} (known: "
                                         f"{', '.join(sorted(known))})", param_hint="--mesh")
            chosen = [known[n] for n in names]
        md = run(chosen, lights, resolutions, repeats, threads, _floats(q_text), out_dir,
                 common.command_line(__file__), resume,
                 plots=not no_plots)
    if not names and os.path.abspath(out_dir) == os.path.abspath(common.DEFAULT_OUT):
        readme_block(out_dir, "bench_crossover-quick" if quick else "bench_crossover")
    click.echo(md)


def readme_block(out_dir, name):
    """This run's figures block (the table and where adaptive wins) in benchmarks/README.md."""
    from readme_block import write_figures_block

    headers, records = read_jsonl(os.path.join(out_dir, "crossover.jsonl"))
    body = markdown(headers, records).split("\n", 3)[3]  # without its title and context line
    write_figures_block(name, headers[-1], [], body)
    if name == "bench_crossover":
        write_figures_block("crossover-summary", headers[-1], [], summary(records),
                            readme=os.path.join(common.PROJECT, "README.md"))


def summary(records):
    """Markdown lines: per mesh, the range of phong / adaptive and where adaptive wins."""
    lines = ["| mesh | triangles | adaptive faster in | phong / adaptive (min - max) | "
             "best case | worst case |", "|---|---:|---:|---:|---|---|"]
    meshes = sorted({r["mesh"] for r in records},
                    key=lambda m: next(r["triangles"] for r in records if r["mesh"] == m))
    def label(r):
        return (f"{r['lights']} light{'s' if r['lights'] != 1 else ''}, "
                f"{r['width']}x{r['height']}")
    for m in meshes:
        rows = [r for r in records if r["mesh"] == m
                and r["methods"]["adaptive"]["phong_over"] is not None]
        if not rows:
            continue
        ratio = [r["methods"]["adaptive"]["phong_over"] for r in rows]
        best, worst = rows[int(np.argmax(ratio))], rows[int(np.argmin(ratio))]
        lines.append(f"| {m} | {rows[0]['triangles']:,} | {sum(x > 1 for x in ratio)} of "
                     f"{len(rows)} | {min(ratio):.2f} - {max(ratio):.2f} | {label(best)} | "
                     f"{label(worst)} |")
    wins = sum((r["methods"]["adaptive"]["phong_over"] or 0) > 1 for r in records)
    lines += ["", f"Adaptive is faster than phong in {wins} of {len(records)} configurations "
                  "(work = split + prepare + raster + shade, medians of interleaved runs)."]
    return "\n".join(lines)


if __name__ == "__main__":
    main()
