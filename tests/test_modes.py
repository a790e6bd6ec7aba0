"""The mode table (gouraud.modes) is the one home of the shading modes: its rows are consistent,
every reader follows it, and no library file tests a mode's name."""
import ast
import os
import subprocess
import sys

import pytest
from click.testing import CliRunner

from gouraud import modes
from gouraud.io.scene import parse_scene_text
from gouraud.modes import (LIGHT_FACE, LIGHT_PIXEL, LIGHT_VERTEX, MODE_FLAT, MODE_GOURAUD,
                           MODE_HYBRID, MODE_PHONG, MODES, ROWS, SHADING_MODES, SPLIT_ADAPTIVE,
                           SPLIT_NONE, SPLIT_PAPER)
from gouraud.plan import plan_effects
from gouraud_cli.main import main
from tests.conftest import SCENES

LIBRARY = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "renderer")


def test_rows_are_consistent():
    assert [m.name for m in ROWS] == list(SHADING_MODES) == list(MODES)
    assert len(set(SHADING_MODES)) == len(ROWS)
    assert modes.DEFAULT_MODE in MODES
    assert [m.name for m in ROWS if m.reference] == [modes.REFERENCE]
    for m in ROWS:
        assert m.split in (SPLIT_NONE, SPLIT_PAPER, SPLIT_ADAPTIVE), m
        assert m.light_at in (LIGHT_FACE, LIGHT_VERTEX, LIGHT_PIXEL), m
        # The pixel kernel interpolates what the row says is lit where.
        expected = {LIGHT_FACE: MODE_FLAT, LIGHT_PIXEL: MODE_PHONG,
                    LIGHT_VERTEX: MODE_HYBRID if m.highlight_faces else MODE_GOURAUD}
        assert m.pixel_kernel == expected[m.light_at], m
        # The edge table is built for exactly the modes that run the adaptive classifier.
        assert m.edge_table == (m.split == SPLIT_ADAPTIVE or m.highlight_faces), m
        # A split refines Gouraud's vertex interpolation; highlight faces refine it too.
        if m.split != SPLIT_NONE or m.highlight_faces:
            assert m.light_at == LIGHT_VERTEX, m
        assert m.uses_split_kernels == (m.split != SPLIT_NONE or m.highlight_faces), m
        assert m.per_pixel_lighting == (m.light_at == LIGHT_PIXEL or m.highlight_faces), m
        if m.reference:
            assert m.light_at == LIGHT_PIXEL and m.split == SPLIT_NONE and not m.baseline, m
        assert m.help and "\n" not in m.help, m


def test_pixel_kernel_ids_are_distinct_and_shared_with_the_kernels():
    from gouraud.kernels import pixels

    ids = (MODE_FLAT, MODE_GOURAUD, MODE_PHONG, MODE_HYBRID)
    assert len(set(ids)) == len(ids) and all(isinstance(i, int) for i in ids)
    assert (pixels.MODE_FLAT, pixels.MODE_GOURAUD, pixels.MODE_PHONG,
            pixels.MODE_HYBRID) == ids
    assert {m.pixel_kernel for m in ROWS} == set(ids)


def test_each_pixel_kernel_id_has_one_shade_function_of_its_own():
    from gouraud.kernels import tiles

    # One compiled pass per id (tiles._tiles is specialised on it), none shared.
    assert set(tiles.SHADE) == {m.pixel_kernel for m in ROWS}
    assert len(set(tiles.SHADE.values())) == len(tiles.SHADE)


SHINY = """
[[lights]]
direction = [0, 0, -1]
[[objects]]
mesh = "meshes/sphere_lowpoly.obj"
[objects.material]
ks = 0.5
"""


@pytest.mark.parametrize("name", SHADING_MODES)
def test_scene_check_and_plan_follow_the_row(name):
    text = SHINY + f'[render]\nshading = "{name}"\n'
    source = os.path.join(SCENES, "x.toml")  # the mesh path is relative to it
    row = MODES[name]
    plan = plan_effects(parse_scene_text(text, source))
    assert plan.mode is row
    assert plan.per_pixel_lighting == row.per_pixel_lighting
    assert bool(plan.split_objects) == (row.split != SPLIT_NONE)
    assert plan.classify_highlights == row.highlight_faces
    # Without specular nothing is split or classified, whatever the mode.
    matte = plan_effects(parse_scene_text(text.replace("ks = 0.5", "ks = 0.0"), source))
    assert matte.split_objects == () and not matte.classify_highlights
    assert matte.mode is row and matte.per_pixel_lighting == row.per_pixel_lighting


def test_scene_check_rejects_a_name_not_in_the_table():
    from gouraud.errors import UserError

    with pytest.raises(UserError, match="render.shading"):
        parse_scene_text(SHINY + '[render]\nshading = "toon"\n',
                         os.path.join(SCENES, "x.toml"))


def test_cli_offers_exactly_the_table():
    result = CliRunner().invoke(main, ["render", "--help"])
    assert result.exit_code == 0
    for name in SHADING_MODES:
        assert name in result.output
    bad = CliRunner().invoke(main, ["render", "x.obj", "--shading", "toon"])
    assert bad.exit_code == 2
    assert all(f"'{name}'" in bad.output for name in SHADING_MODES), bad.output


def test_modes_and_the_cli_import_no_numba():
    code = ("import sys; import gouraud_cli.main, gouraud.modes; "
            "print('numba' in sys.modules, 'numpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.split() == ["False", "False"]


# The mode-name test finder: a comparison with a mode-name literal (`shading == "phong"`,
# `mode in ("paper", "adaptive")`), a dict keyed by mode names, or `shading="phong"` passed as
# an argument. Data that names modes (defaults, compare's method list) is none of these.
def _literal_names(node):
    if isinstance(node, ast.Constant) and node.value in MODES:
        return [node.value]
    if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
        return [e.value for e in node.elts if isinstance(e, ast.Constant) and e.value in MODES]
    return []


def mode_name_tests(source, filename="<test>"):
    found = []
    for node in ast.walk(ast.parse(source, filename)):
        if isinstance(node, ast.Compare):
            for operand in [node.left, *node.comparators]:
                found += [(node.lineno, n) for n in _literal_names(operand)]
        elif isinstance(node, ast.Dict):
            found += [(node.lineno, k.value) for k in node.keys
                      if isinstance(k, ast.Constant) and k.value in MODES]
        elif isinstance(node, ast.keyword) and node.arg == "shading":
            found += [(node.value.lineno, n) for n in _literal_names(node.value)]
    return found


def test_the_finder_finds_mode_name_tests():
    assert mode_name_tests('if shading == "phong":\n    pass\n') == [(1, "phong")]
    assert mode_name_tests('x = s in ("paper", "adaptive")\n') == [(1, "paper"), (1, "adaptive")]
    assert mode_name_tests('x = "hybrid" != s\n') == [(1, "hybrid")]
    assert mode_name_tests('PIXEL = {"flat": 0}\n') == [(1, "flat")]
    assert mode_name_tests('r = with_overrides(s, shading="phong")\n') == [(1, "phong")]
    assert mode_name_tests('if m.split == SPLIT_PAPER or kind == "depth":\n    pass\n') == []
    assert mode_name_tests('DEFAULT_METHODS = ("gouraud", "phong")\n') == []


def test_no_library_file_outside_the_table_tests_a_mode_name():
    found = []
    for folder, _, files in os.walk(LIBRARY):
        for name in sorted(files):
            path = os.path.join(folder, name)
            if name.endswith(".py") and path != os.path.join(LIBRARY, "modes.py"):
                with open(path, encoding="utf-8") as fh:
                    found += [(os.path.relpath(path, LIBRARY), line, mode)
                              for line, mode in mode_name_tests(fh.read(), path)]
    assert found == [], f"mode names tested outside modes.py: {found}"
