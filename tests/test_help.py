"""--help: the defaults it states are the library's, every command shows examples, and the
examples parse (the one on a shipped scene also renders)."""
import os
import shlex

import pytest
from click.testing import CliRunner

from gouraud import highlight
from gouraud.types import RenderSettings, Scene
from gouraud_cli import main as cli
from tests.real_meshes import PROJECT


def help_text(*command):
    r = CliRunner().invoke(cli.main, [*command, "--help"])
    assert r.exit_code == 0
    return r.output


def test_stated_defaults_are_the_library_defaults():
    scene, settings = Scene(source="x"), RenderSettings()
    assert (cli.DEFAULT_WIDTH, cli.DEFAULT_HEIGHT) == (scene.width, scene.height)
    assert cli.DEFAULT_Q == settings.q
    assert cli.DEFAULT_MAX_DEPTH == highlight.DEFAULT_REFINE_DEPTH
    assert cli.DEFAULT_CULL == settings.cull_backfaces
    text = " ".join(help_text("render").split())
    for phrase in (f"else {scene.width}]", f"else {scene.height}]", f"else {settings.q}]",
                   f"else {highlight.DEFAULT_REFINE_DEPTH}]", f"else {settings.shading}]",
                   f"render.cull_backfaces, else {settings.cull_backfaces}:"):
        assert phrase in text
    assert f"render.cull_backfaces, else {settings.cull_backfaces}:" in " ".join(
        help_text("batch").split())
    assert "[default: 3; 1<=x<=100]" in " ".join(help_text("compare").split())


def examples(command):
    text = help_text(command)
    lines = text.split("Examples:", 1)[1].strip().splitlines()
    return [shlex.split(line.strip()) for line in lines if line.strip().startswith("gouraud ")]


@pytest.mark.parametrize("command", ["render", "compare", "batch"])
def test_examples_parse(command):
    found = examples(command)
    assert len(found) >= 2
    for args in found:
        assert args[1] == command
        # make_context parses and validates every option without running the command.
        cli.main.commands[command].make_context(command, args[2:])


def test_render_example_on_a_shipped_scene_runs(tmp_path):
    args = next(a for a in examples("render") if a[2].startswith("scenes/"))
    args[2] = os.path.join(PROJECT, args[2])
    out = args.index("-o") + 1
    args[out] = str(tmp_path / args[out])
    r = CliRunner().invoke(cli.main, args[1:] + ["--width", "64", "--height", "48"])
    assert r.exit_code == 0, r.output
    assert os.path.exists(args[out])


def test_batch_example_on_a_shipped_scene_runs(tmp_path):
    args = next(a for a in examples("batch") if a[2].startswith("scenes/"))
    args[2] = os.path.join(PROJECT, args[2])
    template = args.index("-o") + 1
    args[template] = str(tmp_path / args[template])
    orbit = args.index("--orbit") + 1
    args[orbit] = "2"
    r = CliRunner().invoke(cli.main, args[1:] + ["--width", "32", "--height", "24"])
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in (tmp_path / "orbit").glob("*.png")) == ["gouraud_000.png",
                                                                     "gouraud_001.png"]
