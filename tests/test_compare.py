"""gouraud.compare on the shipped low-poly sphere at 64x48: files, rows, Phong exactly 0."""
import json
import math
import os

import numpy as np
import pytest

from gouraud import debug_view
from gouraud import compare as cmp
from gouraud.errors import UserError
from gouraud.io.image import srgb_encode
from tests.render_helpers import read_image
from gouraud.io.scene import load_scene, with_overrides
from tests.conftest import SCENES
from tests.tolerances import ERROR_MAP_STOP_ATOL

ROW_KEYS = {"method", "time_ms", "triangles_rasterized", "rmse", "max_abs", "highlight_rmse", "psnr_srgb",
            "psnr", "flip", "peak_recovery", "highlight_pixels"}


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    out = tmp_path_factory.mktemp("compare")
    scene = with_overrides(load_scene(os.path.join(SCENES, "lowpoly_sphere.toml")),
                           width=64, height=48)
    messages = []
    rows = cmp.compare(scene, methods=("gouraud", "paper", "adaptive", "phong"), out_dir=str(out),
                       progress=messages.append)
    return out, rows, messages


def test_files_exist(compared):
    out, rows, messages = compared
    names = set(os.listdir(out))
    for m in ("gouraud", "paper", "adaptive", "phong"):
        assert f"lowpoly_sphere_{m}.png" in names and f"lowpoly_sphere_{m}_error.png" in names
    assert {"lowpoly_sphere_sheet.png", "lowpoly_sphere_compare.json"} <= names
    assert read_image(out / "lowpoly_sphere_gouraud.png").shape == (48, 64, 3)
    # Four panels wide, two rows; the label engine is reported.
    summary = json.loads((out / "lowpoly_sphere_compare.json").read_text())
    assert summary["labels"] == "openimageio"  # its wheel ships fonts; no labels would be a regression
    assert read_image(out / "lowpoly_sphere_sheet.png").shape[1] > 4 * 64
    assert any("phong" in m for m in messages)


def test_phong_exactly_zero_others_finite(compared):
    _, rows, _ = compared
    assert [r["method"] for r in rows] == ["gouraud", "paper", "adaptive", "phong"]
    for row in rows:
        assert set(row) == ROW_KEYS
        assert row["time_ms"] > 0 and row["triangles_rasterized"] > 0
    phong = rows[-1]
    assert (phong["rmse"], phong["max_abs"], phong["highlight_rmse"], phong["flip"]) == (0, 0, 0, 0)
    assert phong["psnr"] == math.inf and phong["peak_recovery"] == 1.0
    for row in rows[:-1]:
        for key in ("rmse", "max_abs", "highlight_rmse", "psnr", "flip", "peak_recovery"):
            assert math.isfinite(row[key]), (row["method"], key)
    # This scene's highlight sits inside a face: plain Gouraud misses it, adaptive finds it.
    gouraud, adaptive = rows[0], rows[2]
    assert gouraud["highlight_pixels"] > 0
    assert adaptive["highlight_rmse"] < gouraud["highlight_rmse"]


def test_json_matches_rows_with_null_for_inf(compared):
    out, rows, _ = compared
    summary = json.loads((out / "lowpoly_sphere_compare.json").read_text())
    assert summary["error_map_scale"] == cmp.ERROR_MAP_SCALE
    phong = summary["rows"][-1]
    assert phong["psnr"] is None and phong["rmse"] == 0.0
    assert summary["rows"][0]["rmse"] == pytest.approx(rows[0]["rmse"])


def test_phong_heat_map_is_black(compared):
    out, _, _ = compared
    assert read_image(out / "lowpoly_sphere_phong_error.png").max() == 0.0


def test_error_map_colours():
    ref = np.zeros((1, 3, 3))
    img = np.array([[[0.0] * 3, [cmp.ERROR_MAP_SCALE / 2] * 3, [5.0] * 3]])
    shown = srgb_encode(debug_view.error_map(img, ref))
    # 0 -> the first stop, scale/2 -> the middle stop, beyond the scale -> clipped to the last.
    stops = debug_view.ERROR_MAP_STOPS
    np.testing.assert_allclose(shown[0, 0], stops[0][1], atol=ERROR_MAP_STOP_ATOL)
    np.testing.assert_allclose(shown[0, 1], stops[2][1], atol=ERROR_MAP_STOP_ATOL)
    np.testing.assert_allclose(shown[0, 2], stops[-1][1], atol=ERROR_MAP_STOP_ATOL)


def test_unknown_method_and_unusable_folder(tmp_path):
    scene = load_scene(os.path.join(SCENES, "lowpoly_sphere.toml"))
    with pytest.raises(UserError, match="unknown shading"):
        cmp.compare(scene, methods=("gouraud", "blinn"), out_dir=str(tmp_path))
    (tmp_path / "file").write_text("x")
    with pytest.raises(UserError, match="not a folder"):
        cmp.compare(scene, out_dir=str(tmp_path / "file"))
    with pytest.raises(UserError, match="cannot create"):
        cmp.compare(scene, out_dir=str(tmp_path / "file" / "sub"))
