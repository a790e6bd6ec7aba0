#!/usr/bin/env python
"""What the effect plan saves: the same scene with and without specular, and one shiny object
among many matte ones against all shiny, timed side by side in one run.

    python benchmarks/bench_effects.py [--repeats 9] [--width 1920 --height 1080]

Method: meshes loaded once, kernels warmed for every configuration first, then configurations
rendered interleaved (A B C ... A B C ...) `repeats` times; medians and min-max of the renderer's
own stage timings. Prints a Markdown table and writes JSON lines to --out.
"""
import dataclasses
import json
import os
import platform
import statistics
import sys

import click

PROJECT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, PROJECT)
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from gouraud.io.atomic import write_text  # noqa: E402
from gouraud.pipeline import load_world, render  # noqa: E402
from gouraud.warmup import warm_up  # noqa: E402
from gouraud.world import with_edge_table  # noqa: E402
from gouraud.io.scene import (Camera, Light, Material, Scene, SceneObject,  # noqa: E402
                            scene_for_mesh, with_overrides)
from tests.mesh_generators import mesh_or_stand_in  # noqa: E402


def with_ks(scene, ks_of):
    return dataclasses.replace(scene, objects=tuple(
        dataclasses.replace(o, material=dataclasses.replace(o.material, ks=ks_of(i)))
        for i, o in enumerate(scene.objects)))


def many_objects(n_side, width, height):
    """n_side x n_side low-poly tori on a grid, one directional light."""
    mesh = os.path.join(PROJECT, "scenes", "meshes", "torus_lowpoly.obj")
    objects = []
    for j in range(n_side):
        for i in range(n_side):
            objects.append(SceneObject(mesh, translate=(2.6 * (i - (n_side - 1) / 2), 0.0,
                                                        -2.6 * j), rotate_deg=(70.0, 0.0, 0.0),
                                       material=Material(color=(0.3, 0.5, 0.8), shininess=150.0)))
    camera = Camera((0.0, 6.0, 9.0), (0.0, 0.0, -2.6 * (n_side - 1) / 2), (0.0, 1.0, 0.0), 55.0,
                    0.5, 200.0)
    return Scene(source=f"<{n_side * n_side} tori>", width=width, height=height, camera=camera,
                 lights=(Light("directional", (-0.4, -1.0, -0.6)),), objects=tuple(objects))


@click.command()
@click.option("--repeats", type=click.IntRange(min=1), default=9, show_default=True)
@click.option("--width", type=int, default=1920, show_default=True)
@click.option("--height", type=int, default=1080, show_default=True)
@click.option("--out", "out_path", default=os.path.join(PROJECT, "benchmarks", "results",
                                                       "effects.jsonl"), show_default=True)
def main(repeats, width, height, out_path):
    configs = []  # (group, label, scene)
    # GOURAUD_TEST_MESHES's bunny, else its generated stand-in (a dense noisy scan).
    base = scene_for_mesh(mesh_or_stand_in("stanford-bunny.obj")[0])
    base = with_overrides(base, width=width, height=height)
    for mode in ("gouraud", "adaptive", "phong"):
        configs.append((f"specular vs diffuse-only [{mode}]", "with specular",
                        with_overrides(base, shading=mode)))
        configs.append((f"specular vs diffuse-only [{mode}]", "diffuse only (ks = 0)",
                        with_overrides(with_ks(base, lambda i: 0.0), shading=mode)))
    crowd = with_overrides(many_objects(6, width, height), shading="adaptive")
    configs.append(("one shiny among 36 tori [adaptive]", "all 36 shiny", crowd))
    configs.append(("one shiny among 36 tori [adaptive]", "1 shiny, 35 matte",
                    with_ks(crowd, lambda i: 0.35 if i == 0 else 0.0)))
    configs.append(("one shiny among 36 tori [adaptive]", "all matte",
                    with_ks(crowd, lambda i: 0.0)))

    worlds = {}
    for _, _, scene in configs:
        key = scene.source
        if key not in worlds:
            worlds[key] = with_edge_table(load_world(scene, []))
        warm_up(scene)
        render(scene, world=worlds[key])  # untimed: first touch of buffers
    samples = [[] for _ in configs]
    for _ in range(repeats):
        for k, (_, _, scene) in enumerate(configs):
            samples[k].append(render(scene, world=worlds[scene.source]).stats)

    os.makedirs(os.path.dirname(out_path), exist_ok=True)
    rows = []
    lines = [json.dumps({"record": "header", "platform": platform.platform(),
                         "cpu_count": os.cpu_count(), "repeats": repeats,
                         "width": width, "height": height,
                         "loadavg": os.getloadavg()})]
    for (group, label, scene), stats in zip(configs, samples):
        totals = [s["timings_ms"]["total"] for s in stats]
        splits = [s["timings_ms"]["split"] for s in stats]
        shades = [s["timings_ms"]["shade"] + s["timings_ms"]["prepare"] for s in stats]
        row = dict(group=group, config=label, scene=scene.source,
                   triangles_in=stats[0]["triangles_in"],
                   triangles_rasterized=stats[0]["triangles_rasterized"],
                   total_ms=statistics.median(totals), total_min=min(totals),
                   total_max=max(totals), split_ms=statistics.median(splits),
                   lighting_ms=statistics.median(shades),
                   lighting_terms=stats[0]["lighting_terms"],
                   skipped=[s["effect"] for s in stats[0]["skipped"]])
        rows.append(row)
        lines.append(json.dumps(row))
    write_text(out_path, "".join(line + "\n" for line in lines))
    print(f"{width}x{height}, {repeats} interleaved repeats, medians (min-max); load average "
          f"{os.getloadavg()[0]:.2f}")
    print("| comparison | configuration | triangles out | total ms | split ms | prepare+shade ms "
          "| saved vs first |")
    print("|---|---|---:|---:|---:|---:|---:|")
    first = {}
    for r in rows:
        ref = first.setdefault(r["group"], r["total_ms"])
        print(f"| {r['group']} | {r['config']} | {r['triangles_rasterized']} | "
              f"{r['total_ms']:.1f} ({r['total_min']:.1f}-{r['total_max']:.1f}) | "
              f"{r['split_ms']:.1f} | {r['lighting_ms']:.1f} | "
              f"{(1 - r['total_ms'] / ref) * 100:.0f}% |")


if __name__ == "__main__":
    main()
