"""The 8-bit sRGB encode: the bucket-table kernel against the float64 numpy twin (tests/naive.py)."""
import numpy as np
import pytest

from gouraud.io import image as image_io
from gouraud.io.image import to_8bit, write_image
from tests import naive
from tests.render_helpers import read_image


def _thresholds():
    to_8bit(np.zeros(1, np.float32))  # builds the table on first use
    return image_io._THRESHOLDS_F32


def test_every_boundary_and_its_neighbours():
    # Entry k-1 is the smallest float32 giving k: it and the next float up give k, the float
    # below it gives k-1 (the definition of an exact threshold), in the kernel and the reference.
    t = _thresholds()[:255]
    assert (np.diff(t) > 0).all() and np.isnan(_thresholds()[255])
    below = np.nextafter(t, np.float32(-1))
    above = np.nextafter(t, np.float32(2))
    k = np.arange(1, 256)
    for x, expected in ((t, k), (above, k), (below, k - 1)):
        np.testing.assert_array_equal(naive.to_8bit(x), expected)
        np.testing.assert_array_equal(to_8bit(x), expected)


def test_random_values_match_the_reference(rng):
    x = rng.uniform(-0.5, 1.5, (1080, 64, 3)).astype(np.float32)
    # Values spread log-uniformly over small magnitudes too, where the linear segment lives.
    y = (10.0 ** rng.uniform(-12, 0.3, 200_000)).astype(np.float32)
    for a in (x, y):
        np.testing.assert_array_equal(to_8bit(a), naive.to_8bit(a))


def test_a_sweep_of_float32_bit_patterns_matches():
    # Every 97th float32 in [0, 1] (11 million values; all 1,065,353,217 were checked once).
    bits = np.arange(0, np.float32(1).view(np.uint32) + 1, 97, dtype=np.uint32)
    x = bits.view(np.float32)
    np.testing.assert_array_equal(to_8bit(x), naive.to_8bit(x))


def test_adversarial_values():
    f32 = np.float32
    x = np.array([np.nan, -np.nan, np.inf, -np.inf, -0.0, 0.0, -1e-30, 1e-45, 1e-38,
                  0.0031308, np.nextafter(f32(0.0031308), f32(1)), 1.0,
                  np.nextafter(f32(1), f32(0)), 1.0000001, 3.4e38, -3.4e38], f32)
    expected = naive.to_8bit(x)
    np.testing.assert_array_equal(to_8bit(x), expected)
    assert list(expected[:6]) == [0, 0, 255, 0, 0, 0]  # NaN -> 0, +inf -> 255, -inf -> 0
    assert expected[11] == 255 and expected[-2] == 255 and expected[-1] == 0


def test_shapes_layouts_and_dtypes(rng):
    x = rng.uniform(0, 1, (7, 5, 3)).astype(np.float32)
    np.testing.assert_array_equal(to_8bit(x[:, ::2]), naive.to_8bit(x[:, ::2]))
    assert to_8bit(x).shape == x.shape and to_8bit(x).dtype == np.uint8
    # Other dtypes take the float64 curve itself.
    d = x.astype(np.float64)
    np.testing.assert_array_equal(to_8bit(d), naive.to_8bit(d))
    assert to_8bit(np.zeros((0, 3), np.float32)).shape == (0, 3)
    assert len(image_io._encode_8bit.signatures) == 1


def test_png_round_trip(tmp_path, rng):
    x = rng.uniform(-0.1, 1.1, (9, 11, 3)).astype(np.float32)
    path = str(tmp_path / "x.png")
    write_image(path, x)
    back = np.round(read_image(path) * 255).astype(np.uint8)
    np.testing.assert_array_equal(back, naive.to_8bit(x))


def test_png_of_a_render_decodes_to_its_pixels(tmp_path):
    # The written file, decoded by OpenImageIO, holds exactly the rendered image's sRGB code
    # values (PNG_SETTINGS' compression level and filter are lossless), and says it is sRGB.
    from gouraud import api
    from tests.conftest import SCENES

    scene = api.with_overrides(api.load_input(f"{SCENES}/shapes.toml"), width=640, height=360)
    result = api.render(scene)
    path = tmp_path / "shapes.png"
    api.write_outputs(result, str(path))
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    try:
        decoded = np.asarray(inp.read_image(oiio.UINT8))
        colour_space = inp.spec().getattribute("oiio:ColorSpace")
    finally:
        inp.close()
    expected = naive.to_8bit(result.image)
    assert len(np.unique(expected.reshape(-1, 3), axis=0)) > 100  # a real picture, not a flat one
    np.testing.assert_array_equal(decoded, expected)
    assert b"sRGB" in path.read_bytes()[:256]  # the sRGB chunk, before the image data
    assert "srgb" in colour_space.lower()


def test_bucket_table_holds_each_threshold_once():
    # Rebuilt from the table, the thresholds come back: each bucket's base plus its step.
    t = _thresholds()
    base, step = image_io._BUCKETS_F32
    has_step = step != np.iinfo(np.int32).max
    inside = step[has_step]
    # A bucket starting one code above where the previous one ended starts at a threshold.
    b = base[:-1].astype(int)
    at_start = np.flatnonzero(b[1:] - b[:-1] - has_step[:-2] == 1) + 1
    rebuilt = np.sort(np.concatenate([inside, at_start << image_io.BUCKET_SHIFT]))
    np.testing.assert_array_equal(rebuilt, t[:255].view(np.int32))
    # Two thresholds in one bucket cannot be expressed: the builder refuses them.
    fake = np.array(t)
    fake[1] = np.nextafter(fake[0], np.float32(1))
    with pytest.raises(AssertionError):
        image_io._buckets(np.sort(fake[:255]).astype(np.float32))
