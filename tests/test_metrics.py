"""gouraud.metrics against values computed by hand on tiny images, and the guarded cases."""
import json
import math

import numpy as np
import pytest

from gouraud import metrics
from tests.tolerances import FLOAT64_ATOL, PSNR_DB_ATOL, SHARED_WORK_RTOL

def two_pixels(p0, p1):
    """(1, 2, 3) image with pixels p0 and p1."""
    return np.array([[p0, p1]], np.float64)


A = two_pixels((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
# Differences 0.1, 0.2, 0.2 | 0, 0, 0.4: squares sum to 0.01 + 0.04 + 0.04 + 0.16 = 0.25 over 6
# values, so MSE = 1/24, RMSE = sqrt(1/24), PSNR = 10 log10(24), max |d| = 0.4.
B = two_pixels((0.1, 0.2, 0.2), (0.0, 0.0, 0.4))


def test_rmse_max_psnr_by_hand():
    assert metrics.rmse(A, B) == pytest.approx(math.sqrt(1.0 / 24.0), abs=FLOAT64_ATOL)
    assert metrics.image_errors(A, B, A, with_flip=False)["max_abs"] == pytest.approx(
        0.4, abs=FLOAT64_ATOL)
    assert metrics.psnr(A, B) == pytest.approx(10.0 * math.log10(24.0), abs=PSNR_DB_ATOL)
    # peak 2: peak^2 = 4 adds 10 log10(4) dB.
    assert metrics.psnr(A, B, peak=2.0) == pytest.approx(10.0 * math.log10(96.0),
                                                         abs=PSNR_DB_ATOL)


def test_mask_selects_pixels():
    first = np.array([[True, False]])
    # Only pixel 0: (0.01 + 0.04 + 0.04) / 3 = 0.03.
    assert metrics.rmse(A, B, first) == pytest.approx(math.sqrt(0.03), abs=FLOAT64_ATOL)
    assert metrics.rmse(A, B, ~first) == pytest.approx(math.sqrt(0.16 / 3.0), abs=FLOAT64_ATOL)


def test_identical_and_empty_guards():
    assert metrics.rmse(B, B) == 0.0
    assert metrics.image_errors(B, B, B, with_flip=False)["max_abs"] == 0.0
    assert metrics.psnr(B, B) == math.inf
    empty = np.zeros((1, 2), bool)
    assert math.isnan(metrics.rmse(A, B, empty))
    assert math.isnan(metrics.highlight_rmse(A, B, empty))
    # Non-finite values become null in JSON; finite ones pass unchanged.
    row = {k: metrics.json_number(v) for k, v in
           dict(p=math.inf, n=-math.inf, r=math.nan, x=0.25, k=3).items()}
    assert json.loads(json.dumps(row, allow_nan=False)) == dict(p=None, n=None, r=None, x=0.25, k=3)


def test_shape_checks():
    with pytest.raises(ValueError):
        metrics.rmse(A, B[:, :1])
    with pytest.raises(ValueError):
        metrics.rmse(A, B, np.ones((2, 1), bool))
    with pytest.raises(ValueError):
        metrics.rmse(A[..., :2], B[..., :2])


def test_luminance_and_highlight_mask():
    # Y = 0.2126 R + 0.7152 G + 0.0722 B: grey 0.1 -> 0.1 (in); grey 0.04 -> 0.04 (out);
    # pure green 0.07 -> 0.050064 (in, just); pure red 0.2 -> 0.04252 (out, though brighter in R).
    spec = np.array([[[0.1, 0.1, 0.1], [0.04, 0.04, 0.04]],
                     [[0.0, 0.07, 0.0], [0.2, 0.0, 0.0]]])
    assert metrics.luminance(spec)[1, 0] == pytest.approx(0.050064, abs=FLOAT64_ATOL)
    assert metrics.highlight_mask(spec, 0.05).tolist() == [[True, False], [True, False]]
    # The default level is the documented module constant.
    assert metrics.highlight_mask(spec).tolist() == (metrics.luminance(spec) >
                                                     metrics.HIGHLIGHT_LEVEL).tolist()


def test_peak_recovery_by_hand():
    base = np.full((2, 2, 3), 0.2)
    ref = base.copy()
    ref[0, 0] += 0.5        # Phong's highlight: +0.5 luminance at one pixel
    ref[0, 1] += 0.1
    img = base.copy()
    img[0, 1] += 0.25       # the method's brightest highlight pixel: +0.25, elsewhere
    mask = metrics.highlight_mask(ref - base, 0.05)
    assert mask.tolist() == [[True, True], [False, False]]
    assert metrics.peak_recovery(img, ref, base, mask) == pytest.approx(0.5, abs=FLOAT64_ATOL)
    assert metrics.peak_recovery(ref, ref, base, mask) == pytest.approx(1.0, abs=FLOAT64_ATOL)


def test_peak_recovery_guards():
    base = np.full((2, 2, 3), 0.2)
    # No highlight in the reference: the ratio is undefined, not 0 or inf.
    assert math.isnan(metrics.peak_recovery(base + 0.1, base, base, np.ones((2, 2), bool)))
    # Empty mask.
    assert math.isnan(metrics.peak_recovery(base, base + 0.1, base, np.zeros((2, 2), bool)))


def test_flip_zero_for_identical_positive_for_different(rng):
    img = rng.random((24, 32, 3))
    assert metrics.flip(img, img) == 0.0
    worse = metrics.flip(np.clip(img + 0.3, 0, 1), img)
    better = metrics.flip(np.clip(img + 0.05, 0, 1), img)
    assert 0.0 < better < worse <= 1.0


def test_flip_compares_display_values():
    # Linear values above 1 clamp to display white, so these two are the same on screen.
    a = np.full((16, 16, 3), 1.5)
    b = np.full((16, 16, 3), 3.0)
    assert metrics.flip(a, b) == 0.0


def test_image_errors_of_reference_is_zero():
    base = np.full((4, 4, 3), 0.2)
    ref = base.copy()
    ref[1:3, 1:3] += 0.4
    e = metrics.image_errors(ref, ref, base)
    assert (e["rmse"], e["max_abs"], e["highlight_rmse"], e["flip"]) == (0.0, 0.0, 0.0, 0.0)
    assert e["psnr"] == math.inf and e["peak_recovery"] == 1.0 and e["highlight_pixels"] == 4
    g = metrics.image_errors(base, ref, base, with_flip=False)
    # Missing the highlight entirely: error 0.4 on the 4 mask pixels, recovery 0.
    assert g["highlight_rmse"] == pytest.approx(0.4, abs=FLOAT64_ATOL)
    assert g["peak_recovery"] == pytest.approx(0.0, abs=FLOAT64_ATOL)
    assert math.isnan(g["flip"])


def test_image_errors_matches_single_functions(rng):
    # image_errors shares work between metrics; it must give what the single functions give.
    ref = rng.random((20, 30, 3)).astype(np.float32)
    base = (ref * rng.random((20, 30, 1))).astype(np.float32)
    img = np.clip(ref + rng.normal(0, 0.05, ref.shape), 0, None).astype(np.float32)
    e = metrics.image_errors(img, ref, base, level=0.1)
    mask = metrics.highlight_mask(ref.astype(np.float64) - base, 0.1)
    assert 0 < mask.sum() < mask.size
    expected = dict(rmse=metrics.rmse(img, ref), psnr=metrics.psnr(img, ref),
                    max_abs=float(np.max(np.abs(np.subtract(img, ref, dtype=np.float64)))),
                    highlight_rmse=metrics.highlight_rmse(img, ref, mask),
                    peak_recovery=metrics.peak_recovery(img, ref, base, mask),
                    flip=metrics.flip(img, ref))
    for key, value in expected.items():
        assert e[key] == pytest.approx(value, rel=SHARED_WORK_RTOL), key
    assert e["highlight_pixels"] == mask.sum() and e["highlight_level"] == 0.1
