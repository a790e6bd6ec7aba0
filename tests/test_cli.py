"""The command line: exit codes, one-line errors, and a real render read back."""
import json
import os

import numpy as np
from click.testing import CliRunner

from gouraud_cli.main import main
from gouraud.io.image import srgb_encode
from tests.conftest import SCENES
from tests.render_helpers import quad_scene, read_image
from tests.tolerances import EIGHT_BIT_ATOL, HALF_FLOAT_ATOL


def run(*args):
    return CliRunner().invoke(main, list(args))


def test_missing_file():
    r = run("render", "/no/such/file.obj")
    assert r.exit_code == 1
    assert r.output.strip() == "error: /no/such/file.obj: no such file"


def test_unknown_extension(tmp_path):
    p = tmp_path / "model.xyz123"
    p.write_text("hello")
    r = run("render", str(p))
    assert r.exit_code == 1 and "unknown file type '.xyz123'" in r.output
    assert "Traceback" not in r.output


def test_bad_scene_key(tmp_path):
    path = quad_scene(str(tmp_path), extra="[render]\nshadding = 'phong'")
    r = run("render", path, "-o", str(tmp_path / "x.png"))
    assert r.exit_code == 1
    assert r.output.startswith(f"error: {path}: render.shadding: unknown key (did you mean")
    assert not (tmp_path / "x.png").exists()


def test_usage_error_is_exit_2():
    assert run("render").exit_code == 2
    assert run("render", "x.obj", "--shading", "nope").exit_code == 2
    assert run("render", "x.obj", "--threads", "0").exit_code == 2


def test_unwritable_extension(tmp_path):
    path = quad_scene(str(tmp_path))
    r = run("render", path, "-o", str(tmp_path / "out.notaformat"))
    assert r.exit_code == 1 and "cannot write '.notaformat'" in r.output


def test_render_writes_image_and_stats(tmp_path):
    path = quad_scene(str(tmp_path), material="color = [1.0, 1.0, 1.0]\nka = 0.5\nkd = 0.7\nks = 0.0")
    out = tmp_path / "quad.png"
    stats_path = tmp_path / "stats.json"
    r = run("render", path, "-o", str(out), "--shading", "phong", "--width", "40", "--height", "30",
            "--stats-json", str(stats_path))
    assert r.exit_code == 0, r.output
    img = read_image(str(out))
    assert img.shape == (30, 40, 3)
    # Centre pixel is the analytic value, sRGB-encoded to 8 bits.
    expected = float(srgb_encode(np.array(0.5 * 0.3 + 0.7 * 0.9)))
    assert abs(img[15, 20, 0] - expected) <= EIGHT_BIT_ATOL
    stats = json.loads(stats_path.read_text())
    for key in ("shading", "width", "height", "triangles_in", "triangles_rasterized"):
        assert key in stats
    assert stats["shading"] == "phong" and (stats["width"], stats["height"]) == (40, 30)
    assert set(stats["timings_ms"]) >= {"load", "prepare", "raster", "shade", "write", "total"}
    assert "compile_ms" in stats
    assert [f for f in os.listdir(tmp_path) if f.startswith(".tmp-")] == []


def test_exr_is_linear(tmp_path):
    path = quad_scene(str(tmp_path), material="color = [1.0, 1.0, 1.0]\nka = 0.5\nkd = 0.7\nks = 0.0")
    out = tmp_path / "quad.exr"
    assert run("render", path, "-o", str(out), "--width", "40", "--height", "30").exit_code == 0
    img = read_image(str(out))
    assert abs(img[15, 20, 0] - (0.5 * 0.3 + 0.7 * 0.9)) < HALF_FLOAT_ATOL


def test_shipped_scenes_render(tmp_path):
    for name in sorted(os.listdir(SCENES)):
        if name.endswith(".toml"):
            out = tmp_path / (name + ".png")
            r = run("render", os.path.join(SCENES, name), "-o", str(out), "--width", "64",
                    "--height", "48")
            assert r.exit_code == 0, (name, r.output)
            assert read_image(str(out)).std() > 0.01  # not a blank image


def test_compare_command_writes_everything(tmp_path):
    scene = os.path.join(SCENES, "lowpoly_sphere.toml")
    r = run("compare", scene, "--out-dir", str(tmp_path), "--width", "64", "--height", "48",
            "--methods", "gouraud,adaptive,phong", "--repeats", "1", "--no-flip")
    assert r.exit_code == 0, r.output
    for m in ("gouraud", "adaptive", "phong"):
        assert (tmp_path / f"lowpoly_sphere_{m}.png").exists()
        assert (tmp_path / f"lowpoly_sphere_{m}_error.png").exists()
    assert (tmp_path / "lowpoly_sphere_sheet.png").exists()
    table = json.loads((tmp_path / "lowpoly_sphere_compare.json").read_text())
    rows = {row["method"]: row for row in table["rows"]}
    assert rows["phong"]["rmse"] == 0.0 and rows["adaptive"]["rmse"] < rows["gouraud"]["rmse"]
    assert "| adaptive |" in r.output


def test_compare_unknown_method(tmp_path):
    r = run("compare", os.path.join(SCENES, "lowpoly_sphere.toml"), "--out-dir", str(tmp_path),
            "--methods", "gouraud,nope")
    assert r.exit_code == 2 and "nope" in r.output and "Traceback" not in r.output


def test_outputs_get_normal_permissions(tmp_path):
    path = quad_scene(str(tmp_path))
    out, stats = tmp_path / "p.png", tmp_path / "p.json"
    assert run("render", path, "-o", str(out), "--stats-json", str(stats)).exit_code == 0
    umask = os.umask(0)
    os.umask(umask)
    for f in (out, stats):
        assert (f.stat().st_mode & 0o777) == (0o666 & ~umask)


def test_the_command_process_exits_at_once_with_everything_written(tmp_path):
    # The real command skips interpreter teardown (os._exit) after a render: exit code 0, the
    # summary on stderr, the image and stats complete. CliRunner runs (above) return normally.
    import subprocess
    import sys

    from gouraud_cli.main import _is_command_process

    assert not _is_command_process()
    path = quad_scene(str(tmp_path))
    out, stats = tmp_path / "q.png", tmp_path / "s.json"
    proc = subprocess.run([sys.executable, "-m", "gouraud_cli.main", "render", path, "-o", str(out),
                           "--width", "20", "--height", "10", "--stats-json", str(stats)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.strip().splitlines()[-1].startswith(f"{out}: 20x10 gouraud")
    assert read_image(str(out)).shape == (10, 20, 3)
    assert json.loads(stats.read_text())["width"] == 20


def _collector_calls(monkeypatch, command_process):
    import gc

    import gouraud_cli.main as cli_main

    calls = []
    monkeypatch.setattr(cli_main, "_is_command_process", lambda: command_process)
    for name in ("disable", "enable", "freeze"):
        monkeypatch.setattr(gc, name, lambda name=name: calls.append(name))
    from gouraud import api

    assert cli_main._library() is api
    return calls


def test_the_command_imports_the_library_with_the_collector_paused_then_resumed(monkeypatch):
    # Paused for the imports' objects, which are then frozen; resumed for the command's own.
    assert _collector_calls(monkeypatch, command_process=True) == ["disable", "freeze", "enable"]


def test_a_program_calling_main_keeps_its_collector_as_it_was(monkeypatch):
    assert _collector_calls(monkeypatch, command_process=False) == []
