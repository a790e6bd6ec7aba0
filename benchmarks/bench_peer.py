#!/usr/bin/env python
"""Our renderer against OpenGL on Mesa's llvmpipe (benchmarks/peer_gl.py), same scenes, same run.

    python benchmarks/bench_peer.py --quick   # one sphere, 2 resolutions, 1 and 2 threads (<1 min)
    python benchmarks/bench_peer.py           # the issue's scenes + a sphere sweep at 1920x1080
    python benchmarks/bench_peer.py --full    # more repeats, the sweep at both resolutions
    python benchmarks/bench_peer.py --cull    # the issue's rows, back faces drawn and culled

Needs the peer: `apt-get install libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri`, `pip install -e
".[peers]"`; without it the script says so in one line and exits with status 1.

Method of measurement
---------------------
- One worker process per thread count T: llvmpipe reads LP_NUM_THREADS when its screen is
  created, so each worker gets LP_NUM_THREADS=T in its environment before its GL context
  exists, and calls numba.set_num_threads(T) (gouraud.api.set_threads) for ours. llvmpipe's T
  threads rasterize and shade fragments; its vertex processing and binning run on the calling
  thread. The workers run one after the other, never at the same time.
- In a worker: kernels compiled first (warmup.warm_up per shading, timed apart), meshes
  generated in memory and uploaded to GL once per mesh, then per case (scene, resolution) the
  four configurations ours-gouraud, GL-gouraud, ours-phong, GL-phong each render once untimed
  (warm; these renders give the correctness images), then `repeats` rounds interleaved
  A B C D A B C D ..., with the garbage collector off.
- Ours: `gouraud.pipeline.render(scene, world=preloaded_world, out=frame)` (a frame buffer
  reused across frames, as GL's framebuffer is); the time is the renderer's
  own stats["timings_ms"]["total"] - ["load"] (perf_counter inside render; load is ~0 with a
  preloaded world). Wall time around render() is recorded too (ours_wall_ms).
- llvmpipe: clear + draw + ctx.finish() (perf_counter), RGBA32F colour + depth24 (see
  peer_gl.py for why), uniforms set before the clock starts, no read-back in the timing (the
  read-back of one warm RGBA32F frame is reported apart as gl_read_ms). --color-format rgba8
  times an 8-bit unorm attachment instead (llvmpipe's fast path; the correctness image is still
  read from RGBA32F).
- Reported: median and IQR (q1-q3) of the repeats; ratio = llvmpipe median / ours median
  (target >= 2: ours at least twice as fast); ours per covered pixel and per input triangle
  (ns, total time divided by each); ours 2-thread vs 1-thread speed-up on 3840x2160 phong
  (target >= 1.8): in the 2-thread worker, after its cases, ours alone at 1 and 2 threads
  alternating render by render (interleaved_speedup; the workers run seconds apart, and this
  machine's speed drifts by more than the target between them); llvmpipe's from the two
  workers' rows (its thread count is fixed per process).
- --cull: every case also with back faces culled on both sides (ours: cull_backfaces "auto",
  which culls these closed, outward meshes seen from outside, recorded as backfaces_culled;
  llvmpipe: GL_CULL_FACE), all configurations interleaved in the same rounds; the report adds
  culled / drawn per renderer and the ratio with both culling. Without --quick or --full it
  runs the issue's rows (spheres of 5,120, 81,920 and 1,310,720 triangles, the torus) at
  1920x1080 and 3840x2160.
- Correctness: PSNR (peak 1, linear) of ours vs GL, phong vs phong and gouraud vs gouraud, over
  pixels covered in both and on no silhouette (3x3 neighbourhood coverage mixed in either image:
  peer_gl.interior_mask); `mismatch` counts pixels whose coverage differs off silhouettes.

Outputs in --out (default benchmarks/results/): peer.jsonl (a header record, then one record
per case, shading and thread count; ours_stage_ms holds the median of each of our stages over
the timed repeats, gl_read_ms one read-back; then the interleaved speed-up records) and
peer.md (what is printed).
"""
import argparse
import dataclasses
import datetime
import gc
import json
import math
import os
import platform
import shlex
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
PROJECT = os.path.dirname(HERE)
for _path in (PROJECT, HERE, os.path.join(PROJECT, "scenes")):
    if _path not in sys.path:
        sys.path.insert(0, _path)

import peer_gl  # noqa: E402
from bench_shading import _load_average, _spread, _sphere_world  # noqa: E402
from bench_split import cpu_model, run_context  # noqa: E402
from generate_meshes import torus  # noqa: E402
from gouraud.geometry import camera as cam  # noqa: E402
from gouraud.io.atomic import write_text  # noqa: E402
from gouraud.pipeline import render  # noqa: E402
from gouraud.warmup import warm_up  # noqa: E402
from gouraud.types import WorldMesh  # noqa: E402
from gouraud.world import with_shapes  # noqa: E402
from gouraud.io.scene import (KEY_LIGHT, Camera, Material, RenderSettings, Scene,  # noqa: E402
                            SceneObject)

DEFAULT_OUT = os.path.join(HERE, "results")
SHADINGS = ("gouraud", "phong")
TARGET_RATIO = 2.0          # llvmpipe ms / ours ms
NEXT_GOAL_RATIO = 3.0       # reported as such (issue 13: "that is the next goal")
# The rows issue 13's ratio target names: 2 threads, back faces drawn, gouraud and phong.
ISSUE_ROWS = (("sphere_5120", 1920, 1080), ("sphere_5120", 3840, 2160),
              ("sphere_81920", 1920, 1080), ("sphere_81920", 3840, 2160),
              ("sphere_1310720", 1920, 1080))
TARGET_THREAD_SPEEDUP = 1.8  # ours, 1 thread / 2 threads, 3840x2160 phong
SPEEDUP_SIZE = (3840, 2160)
FOV_Y = 40.0
SHININESS = 64.0
# Torus framing: R = 1, r = 0.4, tilted 60 degrees about X towards the camera; at this camera
# distance it covers ~27% of a 16:9 frame (measured: the table reports the coverage it got).
TORUS_TILT_DEG = 60.0
TORUS_DISTANCE = 4.42


# ---- Meshes and scenes ----------------------------------------------------------------------

def icosahedron():
    """WorldMesh of the unit icosahedron (20 faces, counter-clockwise seen from outside)."""
    t = (1.0 + math.sqrt(5.0)) / 2.0
    v = np.array([(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t),
                  (0, -1, -t), (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)],
                 np.float64)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    f = np.array([(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9),
                  (5, 11, 4), (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2),
                  (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10),
                  (8, 6, 7), (9, 8, 1)], np.int32)
    return WorldMesh(v, v.copy(), f, np.zeros(len(v), np.int32), np.zeros(len(f), np.int32))


def icosphere(levels):
    """Unit icosphere with 20 * 4^levels faces and radial (exact) normals."""
    base = icosahedron()
    return base if levels == 0 else _sphere_world(base, levels)


def torus_world(segments=128, sides=64, major=1.0, minor=0.4, tilt_deg=TORUS_TILT_DEG):
    """Parametric torus (2 * segments * sides faces, analytic normals), tilted about X."""
    p, n, f = torus(major, minor, segments, sides)
    rot = cam.world_from_object(rotate_deg=(tilt_deg, 0.0, 0.0))[:3, :3]
    return WorldMesh(p @ rot.T, n @ rot.T, f.astype(np.int32), np.zeros(len(p), np.int32),
                     np.zeros(len(f), np.int32))


def sphere_distance(coverage, width, height, fov_y=FOV_Y):
    """Camera distance at which a centred unit sphere covers `coverage` of the frame: its
    silhouette is a disc of NDC-y radius tan(asin(1/d)) / tan(fov/2), area pi r^2 H / (4 W)."""
    r_ndc = math.sqrt(4.0 * coverage * width / (math.pi * height))
    return math.sqrt(1.0 + (1.0 / (r_ndc * math.tan(math.radians(fov_y) / 2.0))) ** 2)


def make_scene(name, width, height, distance, shading="phong", material=None, lights=None,
               eye_dir=(0.0, 0.0, 1.0), ambient=(0.05, 0.05, 0.05)):
    """A Scene for a generated world mesh (one object, material 0): the camera at `distance`
    along eye_dir looking at the origin; by default one directional key light and the default
    material with shininess 64, no back-face culling."""
    eye = tuple(distance * np.asarray(eye_dir, np.float64) / np.linalg.norm(eye_dir))
    return Scene(source=f"<generated {name}>", width=width, height=height,
                 background=(0.0, 0.0, 0.0),
                 camera=Camera(eye, (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), FOV_Y,
                               max(0.05, distance - 2.0), distance + 2.0),
                 ambient=ambient, lights=tuple(lights or (KEY_LIGHT,)),
                 objects=(SceneObject(mesh=f"<generated {name}>",
                                      material=material or Material(shininess=SHININESS)),),
                 render=RenderSettings(shading=shading, cull_backfaces=False))


@dataclasses.dataclass(frozen=True)
class Case:
    group: str        # "scenes" or "sweep"
    mesh: str         # "sphere" (with levels) or "torus"
    levels: int       # icosphere subdivision levels (sphere only)
    width: int
    height: int
    threads: int
    coverage: float = 0.4   # target fraction of the frame (sphere framing)

    @property
    def name(self):
        return "torus_16384" if self.mesh == "torus" else f"sphere_{20 * 4 ** self.levels}"


def _scenes(resolutions, threads, names=("sphere_5120", "sphere_81920", "torus_16384")):
    levels = {"sphere_5120": 4, "sphere_81920": 6, "sphere_1310720": 8}
    out = []
    for t in threads:
        for w, h in resolutions:
            for n in names:
                mesh = "torus" if n.startswith("torus") else "sphere"
                out.append(Case("scenes", mesh, levels.get(n, 0), w, h, t))
    return out


def config_quick(threads):
    return dict(name="quick", repeats=3,
                cases=_scenes(((1920, 1080), (3840, 2160)), threads, names=("sphere_5120",)))


def config_default(threads, sweep_resolutions=((1920, 1080),), repeats=7, name="default"):
    cases = _scenes(((1920, 1080), (3840, 2160)), threads)
    cases += [Case("scenes", "sphere", 8, 512, 512, t) for t in threads]
    seen = {(c.name, c.width, c.height, c.threads) for c in cases}
    for t in threads:
        for w, h in sweep_resolutions:
            for k in range(3, 9):   # 1,280 .. 1,310,720 triangles
                c = Case("sweep", "sphere", k, w, h, t)
                if (c.name, w, h, t) not in seen:
                    cases.append(c)
    return dict(name=name, repeats=repeats, cases=cases)


def config_full(threads):
    return config_default(threads, ((1920, 1080), (3840, 2160)), repeats=11, name="full")


def config_cull(threads):
    return dict(name="cull", repeats=7, cases=_scenes(
        ((1920, 1080), (3840, 2160)), threads,
        names=("sphere_5120", "sphere_81920", "sphere_1310720", "torus_16384")))


CONFIGS = dict(quick=config_quick, default=config_default, full=config_full, cull=config_cull)
# Back-face culling of each configuration: ours' cull_backfaces and GL_CULL_FACE.
CULL_SETTINGS = {"off": (False, False), "auto": ("auto", True)}


def case_world(case):
    """The case's mesh with its closure (world.with_shapes), so "auto" can judge it."""
    world = icosphere(case.levels) if case.mesh == "sphere" else torus_world()
    return with_shapes(world, (case.name,))


def case_scene(case, shading):
    if case.mesh == "torus":
        distance = TORUS_DISTANCE
    else:
        distance = sphere_distance(case.coverage, case.width, case.height)
    return make_scene(case.name, case.width, case.height, distance, shading)


# ---- Measuring (one worker process per thread count) ----------------------------------------

def compare_images(ours, ours_covered, gl):
    """{psnr, interior_pixels, mismatch} of our image against a GLFrame read back."""
    interior = peer_gl.interior_mask(ours_covered, gl.covered)
    return dict(psnr=peer_gl.masked_psnr(ours, gl.image, interior),
                interior_pixels=int(interior.sum()),
                mismatch=peer_gl.coverage_mismatch_off_silhouette(ours_covered, gl.covered))


def run_case(case, repeats, peer, world, color_format, culls=("off",)):
    """Records (one per shading and cull setting) for one case: both renderers' times,
    interleaved."""
    from gouraud.io.scene import with_overrides

    configs = []
    for shading in SHADINGS:
        for cull in culls:
            ours_cull, gl_cull = CULL_SETTINGS[cull]
            scene = with_overrides(case_scene(case, shading), cull_backfaces=ours_cull)
            configs.append(dict(shading=shading, cull=cull, gl_cull=gl_cull, scene=scene,
                                inputs=peer_gl.peer_inputs(scene, world), ours=[], wall=[],
                                gl=[], stages=[]))
    # Warm: one untimed render each; these give the correctness images (GL's always read from
    # RGBA32F, whatever format is timed: an 8-bit image would measure its own quantization).
    for c in configs:
        image, covered, c["stats"] = peer_gl.render_ours_with_coverage(c["scene"], world)
        # Our frame buffer is reused across frames, as the GL framebuffer is (a new image per
        # frame adds its page faults: about 4 ms at 1920x1080, 16 ms at 3840x2160 here).
        c["frame"] = np.empty((c["scene"].height, c["scene"].width, 3), np.float32)
        render(c["scene"], world=world, out=c["frame"])   # warm the configuration that is timed
        frame = peer.render_inputs(c["shading"], c["inputs"], read=True, color_format="rgba32f",
                                   cull=c["gl_cull"])
        if color_format != "rgba32f":
            peer.render_inputs(c["shading"], c["inputs"], color_format=color_format,
                               cull=c["gl_cull"])  # warm
        c["check"] = compare_images(image, covered, frame)
        c["gl_read_ms"] = frame.read_ms
        c["gl_pixels_covered"] = int(frame.covered.sum())
        c["pixels_covered"] = int(covered.sum())
        del image, covered, frame
    gc.collect()
    gc.disable()
    try:
        for _ in range(repeats):
            for c in configs:
                t = time.perf_counter()
                result = render(c["scene"], world=world, out=c["frame"])
                c["wall"].append((time.perf_counter() - t) * 1e3)
                timings = result.stats["timings_ms"]
                c["ours"].append(timings["total"] - timings["load"])
                c["stages"].append(timings)
                del result
                c["gl"].append(peer.render_inputs(c["shading"], c["inputs"],
                                                  color_format=color_format,
                                                  cull=c["gl_cull"]).ms)
    finally:
        gc.enable()
    records = []
    for c in configs:
        ours, gl = _spread(c["ours"]), _spread(c["gl"])
        s = c["stats"]
        pixels = c["pixels_covered"]
        records.append(dict(
            record="run", group=case.group, scene=case.name, width=case.width,
            height=case.height, threads=case.threads, shading=c["shading"], repeats=repeats,
            cull=c["cull"], backfaces_culled=s["backfaces_culled"], gl_cull_face=c["gl_cull"],
            triangles=s["triangles_in"], triangles_rasterized=s.get("triangles_rasterized"),
            pixels_covered=pixels, coverage=pixels / (case.width * case.height),
            gl_pixels_covered=c["gl_pixels_covered"],
            ours_ms=ours, ours_wall_ms=_spread(c["wall"]), gl_ms=gl,
            ours_stage_ms={k: round(float(np.median([t.get(k, 0.0) for t in c["stages"]])), 3)
                           for k in c["stages"][0]},
            gl_read_ms=c["gl_read_ms"], color_format=color_format,
            ratio=gl["median"] / ours["median"],
            ours_ns_per_pixel=ours["median"] * 1e6 / pixels if pixels else None,
            ours_ns_per_triangle=ours["median"] * 1e6 / s["triangles_in"],
            **c["check"]))
    return records


def worker(config_name, threads, out_path, color_format, culls=("off",)):
    """Run every case of the config for one thread count; write JSONL records to out_path."""
    from gouraud.api import set_threads

    if os.environ.get("LP_NUM_THREADS") != str(threads):
        raise SystemExit("worker: LP_NUM_THREADS must be set before the GL context is created")
    used = set_threads(threads)
    peer = peer_gl.GLPeer()
    config = CONFIGS[config_name]([threads])
    t = time.perf_counter()
    compile_ms = {s: round(warm_up(case_scene(config["cases"][0], s)), 1) for s in SHADINGS}
    info = dict(record="worker", threads=threads, numba_threads=used,
                lp_num_threads=peer.lp_num_threads, gl_renderer=peer.renderer,
                gl_version=peer.info.get("GL_VERSION"), compile_ms=compile_ms,
                threading_layer=_threading_layer())
    records = [info]
    # Cases grouped by mesh so each mesh is generated and uploaded once.
    cases = sorted(config["cases"], key=lambda c: (c.mesh, c.levels))
    world_key = world = None
    for i, case in enumerate(cases):
        key = (case.mesh, case.levels)
        if key != world_key:
            world = world_key = None
            gc.collect()
            world = case_world(case)
            peer.upload_world(world)
            world_key = key
        print(f"  [T={threads}] {i + 1}/{len(cases)} {case.name} {case.width}x{case.height}",
              file=sys.stderr, flush=True)
        records += run_case(case, config["repeats"], peer, world, color_format, culls)
        if threads > 1 and (case.width, case.height) == SPEEDUP_SIZE:
            records.append(interleaved_speedup(case, world, config["repeats"], threads))
    info["worker_s"] = round(time.perf_counter() - t, 1)
    peer.release()
    write_text(out_path, "".join(json.dumps(_jsonable(r)) + "\n" for r in records))


def interleaved_speedup(case, world, repeats, threads):
    """A record of ours alone in phong at 1 and `threads` threads, render by render alternately
    in this process (2 * repeats + 1 rounds): the workers of different thread counts run
    seconds apart, and this machine's speed drifts more than that between them, so their
    ratio is not one of times taken side by side. llvmpipe's thread count is fixed once its
    context exists, so its speed-up stays the workers' ratio."""
    import numba

    from gouraud.api import set_threads
    from gouraud.io.scene import with_overrides

    scene = with_overrides(case_scene(case, "phong"), cull_backfaces=CULL_SETTINGS["off"][0])
    frame = np.empty((scene.height, scene.width, 3), np.float32)
    times = {1: [], threads: []}
    before = numba.get_num_threads()
    try:
        for _ in range(2 * repeats + 1):
            for t in times:
                set_threads(t)
                timings = render(scene, world=world, out=frame).stats["timings_ms"]
                times[t].append(timings["total"] - timings["load"])
    finally:
        set_threads(before)
    one, many = _spread(times[1]), _spread(times[threads])
    return dict(record="speedup", scene=case.name, width=case.width, height=case.height,
                shading="phong", threads=threads, rounds=2 * repeats + 1, ours_1_ms=one,
                ours_n_ms=many, speedup=one["median"] / many["median"])


def _threading_layer():
    import numba

    try:
        return numba.threading_layer()
    except ValueError:
        return None


def _jsonable(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None   # inf PSNR (identical pixels) and nan (nothing to compare) are not JSON
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return _jsonable(value.item())
    return value


# ---- The run and its report -----------------------------------------------------------------

def header(config, argv, load_before, gl_info, color_format):
    import moderngl
    import numba

    return dict(record="header", date=datetime.datetime.now(datetime.timezone.utc).isoformat(),
                command=shlex.join(argv), config=config["name"], repeats=config["repeats"],
                color_format=color_format, omp_wait_policy=os.environ.get("OMP_WAIT_POLICY"),
                load_average_before=load_before,
                machine=dict(cpu=cpu_model(), cpu_count=os.cpu_count(),
                             platform=platform.platform(), python=platform.python_version(),
                             numba=numba.__version__, numpy=np.__version__,
                             moderngl=moderngl.__version__, gl_renderer=gl_info.get("GL_RENDERER"),
                             gl_version=gl_info.get("GL_VERSION"),
                             gl_vendor=gl_info.get("GL_VENDOR")),
                notes=["ours: stats timings_ms total - load of render(scene, world=preloaded); "
                       "llvmpipe: clear + draw + ctx.finish()",
                       "one worker process per thread count (LP_NUM_THREADS set before the GL "
                       "context, numba.set_num_threads for ours); configurations interleaved "
                       "per round; median and IQR of the repeats",
                       "ratio = llvmpipe median / ours median; psnr over pixels covered in both "
                       "images and off silhouettes (null: identical, or nothing compared)"])


def _fmt(v, spec):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def _ms(s):
    return f"{s['median']:.1f} ({s['q1']:.1f}-{s['q3']:.1f})"


def report(head, workers, records, speedups=()):
    """The Markdown report (a string)."""
    m = head["machine"]
    lines = [f"# Ours vs OpenGL on llvmpipe ({head['config']}, {head['date'][:19]}Z)", "",
             f"- command: `{head['command']}`",
             f"- machine: {m['cpu']}, {m['cpu_count']} CPUs, {m['platform']}; load average "
             f"before {head['load_average_before']}, after {head.get('load_average_after')}",
             f"- versions: Python {m['python']}, Numba {m['numba']}, NumPy {m['numpy']}, "
             f"moderngl {m['moderngl']}; GL_RENDERER `{m['gl_renderer']}`, GL_VERSION "
             f"`{m['gl_version']}`",
             f"- ours: render() total - load (warm, preloaded world); llvmpipe: clear + draw + "
             f"ctx.finish(), {head['color_format'].upper()} + depth24; median (q1-q3) of "
             f"{head['repeats']} interleaved repeats; OMP_WAIT_POLICY={head['omp_wait_policy']}"]
    for w in workers:
        lines.append(f"- worker T={w['threads']}: numba threads {w['numba_threads']} "
                     f"({w['threading_layer']}), LP_NUM_THREADS={w['lp_num_threads']}, "
                     f"compile/cache {w['compile_ms']} ms, {w['worker_s']} s")
    lines += ["", "| scene | tris | resolution | cov | T | shading | cull | ours ms | "
              "llvmpipe ms | ratio | >= 2 | ours ns/px | ours ns/tri | PSNR dB | mismatch |",
              "|---|---:|---|---:|---:|---|---|---:|---:|---:|---|---:|---:|---:|---:|"]
    order = {"scenes": 0, "sweep": 1}
    for r in sorted(records, key=lambda r: (order[r["group"]], r["scene"].startswith("torus"),
                                            r["triangles"], r["width"] * r["height"],
                                            r["threads"], r["shading"], _cull(r))):
        lines.append(
            f"| {r['scene']} | {r['triangles']} | {r['width']}x{r['height']} "
            f"| {r['coverage']:.0%} | {r['threads']} | {r['shading']} | {_cull_label(r)} "
            f"| {_ms(r['ours_ms'])} "
            f"| {_ms(r['gl_ms'])} | {r['ratio']:.2f} | "
            f"{'yes' if r['ratio'] >= TARGET_RATIO else 'no'} "
            f"| {_fmt(r['ours_ns_per_pixel'], '.1f')} | {_fmt(r['ours_ns_per_triangle'], '.0f')} "
            f"| {_fmt(r['psnr'], '.1f')} | {r['mismatch']} |")
    met = sum(r["ratio"] >= TARGET_RATIO for r in records)
    next_goal = sum(r["ratio"] >= NEXT_GOAL_RATIO for r in records)
    lines += ["", f"Ratio target (llvmpipe/ours >= {TARGET_RATIO:g}): met in {met} of "
              f"{len(records)} rows; >= {NEXT_GOAL_RATIO:g} (the next goal) in {next_goal}."]
    mine = issue_rows(records)
    if mine:
        lines += ["", "The issue's rows (2 threads, back faces drawn): " + "; ".join(
            f"{r['scene']} {r['width']}x{r['height']} {r['shading']} {r['ratio']:.2f}"
            for r in mine) + "."]

    lines += _culling_section(records)
    lines += ["", f"Ours 2-thread vs 1-thread speed-up, 3840x2160 phong (target >= "
              f"{TARGET_THREAD_SPEEDUP:g}; llvmpipe's alongside; back faces drawn):", ""]
    rows = thread_speedups(records, speedups)
    for name, one, two, s, gl_1, gl_2, g, interleaved in rows:
        how = ("1 and 2 threads alternating in one process" if interleaved
               else "the two workers' rows")
        lines.append(f"- {name}: ours {one:.1f} -> {two:.1f} ms, x{s:.2f} "
                     f"({'met' if s >= TARGET_THREAD_SPEEDUP else 'not met'}; {how}); "
                     f"llvmpipe {gl_1:.1f} -> {gl_2:.1f} ms, x{g:.2f} (the workers' rows)")
    if not rows:
        lines.append("- (needs 3840x2160 phong at 1 and 2 threads)")

    psnrs = [r["psnr"] for r in records if r["shading"] == "phong"]
    finite = [p for p in psnrs if p is not None and math.isfinite(p)]
    lines += ["", "Correctness, ours phong vs GL phong over covered interior pixels (silhouettes "
              f"excluded): PSNR min {_fmt(min(finite) if finite else None, '.1f')} dB, median "
              f"{_fmt(float(np.median(finite)) if finite else None, '.1f')} dB over "
              f"{len(psnrs)} rows; coverage mismatches off silhouettes: "
              f"{sum(r['mismatch'] for r in records)} pixels in all rows."]
    return "\n".join(lines) + "\n"


def thread_speedups(records, speedups=()):
    """[(scene, ours 1-thread ms, 2-thread ms, speed-up, llvmpipe 1-thread ms, 2-thread ms,
    speed-up, interleaved)] of the 3840x2160 phong rows with back faces drawn, measured at
    both 1 and 2 threads. Ours from the 2-thread worker's interleaved measurement
    (interleaved_speedup) where there is one (interleaved True), else the workers' rows."""
    by = {(r["scene"], r["width"], r["height"], r["shading"], r["threads"]): r for r in records
          if _cull(r) == "off"}
    side_by_side = {r["scene"]: r for r in speedups
                    if (r["width"], r["height"]) == SPEEDUP_SIZE and r["threads"] == 2}
    out = []
    for name in sorted({k[0] for k in by if k[1:4] == (*SPEEDUP_SIZE, "phong")}):
        one, two = (by.get((name, *SPEEDUP_SIZE, "phong", t)) for t in (1, 2))
        if not (one and two):
            continue
        gl_1, gl_2 = one["gl_ms"]["median"], two["gl_ms"]["median"]
        r = side_by_side.get(name)
        ours_1, ours_2 = ((r["ours_1_ms"]["median"], r["ours_n_ms"]["median"]) if r else
                          (one["ours_ms"]["median"], two["ours_ms"]["median"]))
        out.append((name, ours_1, ours_2, ours_1 / ours_2, gl_1, gl_2, gl_1 / gl_2, r is not None))
    return out


def issue_rows(records):
    """The records of ISSUE_ROWS (2 threads, back faces drawn; gouraud, then phong), in that
    order; rows the run did not measure are left out."""
    by = {(r["scene"], r["width"], r["height"], r["shading"]): r for r in records
          if r["threads"] == 2 and _cull(r) == "off"}
    keys = [(name, w, h, shading) for name, w, h in ISSUE_ROWS for shading in ("gouraud", "phong")]
    return [by[k] for k in keys if k in by]


def targets(records, speedups=()):
    """[(description, met or None, detail)] for readme_block: the ratio over every row, over the
    issue's rows (with the next goal's count), and the thread target."""
    met = sum(r["ratio"] >= TARGET_RATIO for r in records)
    rows = thread_speedups(records, speedups)
    mine = issue_rows(records)
    wanted = 2 * len(ISSUE_ROWS)
    mine_met = sum(r["ratio"] >= TARGET_RATIO for r in mine)
    below = ", ".join(f"{r['scene']} {r['width']}x{r['height']} {r['shading']} {r['ratio']:.2f}"
                      for r in mine if r["ratio"] < TARGET_RATIO)
    mine_detail = (f"{mine_met} of {len(mine)} rows"
                   + (f" ({len(mine)} of {wanted} measured)" if len(mine) < wanted else "")
                   + f"; >= {NEXT_GOAL_RATIO:g} (the next goal) in "
                   f"{sum(r['ratio'] >= NEXT_GOAL_RATIO for r in mine)}"
                   + (f"; below: {below}" if below else ""))
    return [(f"llvmpipe ms / ours ms >= {TARGET_RATIO:g} in every row",
             (met == len(records)) if records else None, f"{met}/{len(records)} rows meet it"),
            (f"llvmpipe ms / ours ms >= {TARGET_RATIO:g} in each of the issue's {wanted} rows "
             "(2 threads: spheres of 5,120 and 81,920 triangles at 1920x1080 and 3840x2160, "
             "1,310,720 at 1920x1080; gouraud and phong)",
             (len(mine) == wanted and mine_met == wanted) if mine else None,
             mine_detail if mine else None),
            (f"ours 2-thread / 1-thread speed-up >= {TARGET_THREAD_SPEEDUP:g} at 3840x2160 phong",
             all(row[3] >= TARGET_THREAD_SPEEDUP for row in rows) if rows else None,
             ", ".join(f"{row[0]} x{row[3]:.2f}" + ("" if row[7] else " (workers' rows)")
                       for row in rows) or None)]


def _cull(record):
    return record.get("cull", "off")   # records from before --cull drew every face


def _cull_label(record):
    """'off', or 'auto' with whether ours did cull ('auto: no' would mean it judged the mesh
    unsafe, so the row compares nothing)."""
    if _cull(record) == "off":
        return "off"
    return f"auto{'' if record.get('backfaces_culled') else ' (not culled)'}"


def _culling_section(records):
    """Markdown lines: per row with both settings, culled / drawn time for each renderer and
    the ratio with both culling."""
    pairs = {}
    for r in records:
        key = (r["scene"], r["triangles"], r["width"], r["height"], r["threads"], r["shading"])
        pairs.setdefault(key, {})[_cull(r)] = r
    rows = [(k, v["off"], v["auto"]) for k, v in sorted(pairs.items(), key=lambda kv: kv[0][1:])
            if "off" in v and "auto" in v]
    if not rows:
        return []
    lines = ["", "Back-face culling, culled against drawn (medians of the same interleaved "
             "rounds; ours: cull_backfaces auto, llvmpipe: GL_CULL_FACE):", "",
             "| scene | resolution | T | shading | ours drawn ms | ours culled ms | ours x "
             "| llvmpipe drawn ms | llvmpipe culled ms | llvmpipe x | ratio, both culled | >= 2 |",
             "|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---|"]
    for (scene, _, w, h, t, shading), off, on in rows:
        ours_x = off["ours_ms"]["median"] / on["ours_ms"]["median"]
        gl_x = off["gl_ms"]["median"] / on["gl_ms"]["median"]
        lines.append(f"| {scene} | {w}x{h} | {t} | {shading} | {off['ours_ms']['median']:.1f} "
                     f"| {on['ours_ms']['median']:.1f} | {ours_x:.2f} "
                     f"| {off['gl_ms']['median']:.1f} | {on['gl_ms']['median']:.1f} "
                     f"| {gl_x:.2f} | {on['ratio']:.2f} "
                     f"| {'yes' if on['ratio'] >= TARGET_RATIO else 'no'} |")
    return lines


def run(config_name, threads, out_dir, color_format, argv, culls=("off",), readme=False):
    """Parent: check the peer, run one worker per thread count, write JSONL and Markdown (and,
    with readme, the run's figures block in benchmarks/README.md)."""
    try:
        probe = peer_gl.create_context()
    except peer_gl.PeerUnavailable as e:
        print(f"error: the GL peer is unavailable: {e}", file=sys.stderr)
        return 1
    gl_info = dict(probe.info)
    probe.release()
    if "llvmpipe" not in str(gl_info.get("GL_RENDERER", "")):
        print(f"warning: GL_RENDERER is {gl_info.get('GL_RENDERER')!r}, not llvmpipe",
              file=sys.stderr)
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")   # as renderer/jit.py and bench_shading
    config = CONFIGS[config_name](threads)
    ctx = run_context([os.path.relpath(argv[0], PROJECT)] + list(argv[1:]), list(threads))
    head = header(config, argv, _load_average(), gl_info, color_format)
    workers, records, speedups = [], [], []
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for t in threads:
            path = os.path.join(tmp, f"worker{t}.jsonl")
            env = dict(os.environ, LP_NUM_THREADS=str(t))
            cmd = ([sys.executable, os.path.abspath(__file__), "--worker", "--threads", str(t),
                    "--worker-out", path, "--color-format", color_format,
                    "--config", config_name] + (["--cull"] if "auto" in culls else []))
            print(f"worker: {t} thread(s) (LP_NUM_THREADS={t})", file=sys.stderr, flush=True)
            done = subprocess.run(cmd, env=env)
            if done.returncode != 0:
                print(f"error: the {t}-thread worker failed (status {done.returncode})",
                      file=sys.stderr)
                return 1
            with open(path) as fh:
                rows = [json.loads(line) for line in fh]
            workers += [r for r in rows if r["record"] == "worker"]
            records += [r for r in rows if r["record"] == "run"]
            speedups += [r for r in rows if r["record"] == "speedup"]
    head["load_average_after"] = _load_average()
    head["run_s"] = round(time.perf_counter() - t0, 1)
    text = report(head, workers, records, speedups)
    print(text)
    os.makedirs(out_dir, exist_ok=True)
    write_text(os.path.join(out_dir, "peer.jsonl"),
               "".join(json.dumps(_jsonable(r)) + "\n"
                       for r in [head] + workers + records + speedups))
    write_text(os.path.join(out_dir, "peer.md"), text)
    print(f"wrote {os.path.join(out_dir, 'peer.jsonl')} and peer.md ({head['run_s']} s)",
          file=sys.stderr)
    if readme:
        from readme_block import write_figures_block

        ctx["duration_s"] = head["run_s"]
        name = "bench_peer" if config_name == "default" else f"bench_peer-{config_name}"
        write_figures_block(name, ctx, targets(records, speedups),
                            f"llvmpipe {head['color_format'].upper()}, GL_RENDERER "
                            f"`{gl_info.get('GL_RENDERER')}`; medians of {head['repeats']} "
                            "interleaved repeats in ms (the method is above and in the "
                            "script's docstring):\n\n" + text[text.index("| scene"):])
    return 0


def main(argv=None):
    argv = sys.argv if argv is None else argv
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--quick", action="store_const", const="quick", dest="config",
                      help="sphere_5120 at 1920x1080 and 3840x2160, 3 repeats (< 1 min)")
    mode.add_argument("--full", action="store_const", const="full", dest="config",
                      help="11 repeats, the sphere sweep at both resolutions")
    p.add_argument("--cull", action="store_true",
                   help="also cull back faces on both sides, interleaved with drawing them "
                        "(without --quick/--full: the issue's rows at both resolutions)")
    p.add_argument("--config", choices=sorted(CONFIGS), help=argparse.SUPPRESS)
    p.add_argument("--threads", default="1,2",
                   help="comma-separated thread counts for both renderers (default 1,2)")
    p.add_argument("--color-format", choices=sorted(peer_gl.COLOR_FORMATS), default="rgba32f",
                   help="GL colour attachment (default rgba32f: like our float32 image)")
    p.add_argument("--out", default=DEFAULT_OUT, help="folder for peer.jsonl and peer.md")
    p.add_argument("--no-readme", action="store_true",
                   help="do not write the run's figures block into benchmarks/README.md "
                        "(written by default when --out is the default)")
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--worker-out", help=argparse.SUPPRESS)
    args = p.parse_args(argv[1:])
    config = args.config or ("cull" if args.cull else "default")
    culls = ("off", "auto") if args.cull else ("off",)
    try:
        threads = [int(t) for t in args.threads.split(",")]
        if any(t < 1 for t in threads):
            raise ValueError
    except ValueError:
        p.error(f"--threads: expected positive integers like 1,2, got {args.threads!r}")
    if args.worker:
        worker(config, threads[0], args.worker_out, args.color_format, culls)
        return 0
    readme = not args.no_readme and os.path.abspath(args.out) == os.path.abspath(DEFAULT_OUT)
    return run(config, threads, args.out, args.color_format, argv, culls, readme)


if __name__ == "__main__":
    sys.exit(main())
