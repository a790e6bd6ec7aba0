"""`gouraud compare` as a new user meets it: without FLIP, into a new folder, with mesh warnings,
no progress text off a terminal, exit 2 on a bad method name, PSNR on sRGB values."""
import json
import os
import sys

import numpy as np
from click.testing import CliRunner

from gouraud_cli.main import main
from tests.conftest import SCENES
from tests.render_helpers import quad_scene, read_image, write

SPHERE = os.path.join(SCENES, "lowpoly_sphere.toml")
SMALL = ("--width", "48", "--height", "36", "--repeats", "1")


def run(*args):
    return CliRunner().invoke(main, list(args))


def test_without_flip_package(tmp_path, monkeypatch):
    # sys.modules[name] = None makes `import flip_evaluator` raise ImportError, as on a plain
    # install without the `compare` extra.
    monkeypatch.setitem(sys.modules, "flip_evaluator", None)
    out = tmp_path / "new" / "deeper"   # does not exist yet: compare creates it
    r = run("compare", SPHERE, "--out-dir", str(out), "--methods", "gouraud,phong", *SMALL)
    assert r.exit_code == 0, r.output
    notes = [line for line in r.stderr.splitlines() if line.startswith("note:")]
    assert len(notes) == 1 and "pip install flip-evaluator" in notes[0]
    table = [line for line in r.stdout.splitlines() if line.startswith("| gouraud |")]
    assert table and table[0].rstrip().endswith("| - |")      # the FLIP column
    summary = json.loads((out / "lowpoly_sphere_compare.json").read_text())
    assert summary["flip"] is False and all(row["flip"] is None for row in summary["rows"])
    assert not list(out.glob("*_flip.png"))
    assert (out / "lowpoly_sphere_sheet.png").exists()
    assert f"contact sheet: {out / 'lowpoly_sphere_sheet.png'}" in r.stderr


def test_flip_error_map_written_when_flip_present(tmp_path):
    r = run("compare", SPHERE, "--out-dir", str(tmp_path), "--methods", "gouraud,phong", *SMALL)
    assert r.exit_code == 0, r.output
    assert "note:" not in r.stderr
    gouraud_map = read_image(tmp_path / "lowpoly_sphere_gouraud_flip.png")
    phong_map = read_image(tmp_path / "lowpoly_sphere_phong_flip.png")
    assert gouraud_map.shape == (36, 48, 3)
    # Phong against itself is FLIP 0 everywhere: magma's black; Gouraud loses the highlight.
    assert phong_map.max() < 0.02 and gouraud_map.max() > 0.2


def test_no_progress_label_off_a_terminal(tmp_path):
    r = run("compare", SPHERE, "--out-dir", str(tmp_path), "--methods", "gouraud", "--no-flip",
            *SMALL)
    assert r.exit_code == 0, r.output
    assert not any(line.startswith("compare") for line in r.stderr.splitlines())
    assert "loading mesh" not in r.stderr


def test_bad_method_is_a_usage_error(tmp_path):
    r = run("compare", SPHERE, "--out-dir", str(tmp_path), "--methods", "gouraud,bogus")
    assert r.exit_code == 2 and "bogus" in r.stderr and "Traceback" not in r.output
    assert not list(tmp_path.iterdir())


def test_mesh_warnings_are_printed(tmp_path):
    # A quad with an extra zero-area face (three collinear points): load repairs and warns.
    path = quad_scene(str(tmp_path))
    write(str(tmp_path / "quad.obj"), """
        v -1 -1 0
        v 1 -1 0
        v 1 1 0
        v -1 1 0
        v 0 -1 0
        f 1 2 3
        f 1 3 4
        f 1 5 2
        """)
    r = run("compare", path, "--out-dir", str(tmp_path / "o"), "--methods", "gouraud",
            "--no-flip", *SMALL)
    assert r.exit_code == 0, r.output
    warnings = [line for line in r.stderr.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and "zero-area" in warnings[0]


def test_output_folder_that_is_a_file(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = run("compare", SPHERE, "--out-dir", str(blocker / "sub"), "--methods", "gouraud",
            "--no-flip", *SMALL)
    assert r.exit_code == 1 and r.stderr.startswith("error: ") and "Traceback" not in r.output


def test_psnr_srgb_against_numpy(tmp_path):
    r = run("compare", SPHERE, "--out-dir", str(tmp_path), "--methods", "gouraud,phong",
            "--no-flip", *SMALL)
    assert r.exit_code == 0, r.output
    rows = {row["method"]: row
            for row in json.loads((tmp_path / "lowpoly_sphere_compare.json").read_text())["rows"]}
    # The PNGs hold 8-bit sRGB codes of the same images the PSNR is of: their PSNR agrees
    # with the float one to well within a dB at these error levels (quantisation adds
    # ~(1/255)^2/12 to the mean square error).
    a = read_image(tmp_path / "lowpoly_sphere_gouraud.png").astype(np.float64)  # sRGB 0..1
    b = read_image(tmp_path / "lowpoly_sphere_phong.png").astype(np.float64)
    expected = 10.0 * np.log10(1.0 / np.mean((a - b) ** 2))
    assert abs(rows["gouraud"]["psnr_srgb"] - expected) < 0.5
    # Linear and sRGB PSNR differ (different measures), and Phong against itself is null (inf).
    assert abs(rows["gouraud"]["psnr_srgb"] - rows["gouraud"]["psnr"]) > 0.1
    assert rows["phong"]["psnr_srgb"] is None
    assert "PSNR sRGB dB" in r.stdout


def test_readme_first_command_shows_the_point(tmp_path):
    """The README's first command, as written (out folder redirected into tmp_path): plain
    Gouraud loses the lamp's highlight, adaptive recovers it, and the picture the README names
    is written."""
    import re
    import shlex

    from tests.real_meshes import PROJECT

    readme = open(os.path.join(PROJECT, "README.md")).read()
    line = next(x for x in readme.splitlines() if x.strip().startswith("python -m pip install -e . &&"))
    args = shlex.split(line.split("&&", 1)[1])
    assert args[:2] == ["gouraud", "compare"]
    out_dir = args[args.index("--out-dir") + 1]
    args[args.index("--out-dir") + 1] = str(tmp_path / out_dir)
    args[2] = os.path.join(PROJECT, args[2])
    r = run(*args[1:])
    assert r.exit_code == 0, r.output
    stem = os.path.splitext(os.path.basename(args[2]))[0]
    named = re.search(r"`(" + re.escape(out_dir) + r"/[^`]+_sheet\.png)`", readme).group(1)
    assert named == f"{out_dir}/{stem}_sheet.png" and (tmp_path / named).exists()
    rows = {row["method"]: row for row in
            json.loads((tmp_path / out_dir / f"{stem}_compare.json").read_text())["rows"]}
    assert rows["gouraud"]["highlight_pixels"] > 1000             # Phong has a real highlight
    assert rows["gouraud"]["peak_recovery"] < 0.1                  # lost
    assert rows["adaptive"]["peak_recovery"] > 0.8                 # recovered
    assert rows["adaptive"]["highlight_rmse"] < 0.25 * rows["gouraud"]["highlight_rmse"]
