"""Image error metrics between a method's image and the Phong reference.

Conventions
-----------
- Every image is (H, W, 3) float, linear RGB (what `render` returns); masks are (H, W) bool.
- Errors are over pixels and channels alike: RMSE = sqrt(mean((a - b)^2)) over every selected
  pixel's three channels; max_abs = the largest |a - b| of any selected channel.
- Luminance is Rec. 709 / sRGB-primaries Y = 0.2126 R + 0.7152 G + 0.0722 B, on linear values.
- Undefined results are float('nan'): an empty mask, or a reference with no highlight for
  peak_recovery. PSNR of identical images is float('inf'). Neither is valid JSON: write results
  through `json_number`, which turns every non-finite value into null.

The highlight and its specular term
-----------------------------------
The Phong reference's specular contribution is obtained by rendering Phong twice, once as is and
once with every material's ks = 0, and subtracting: `specular = phong - phong_ks0`. This is
exact (up to float32 rounding of the two images, ~6e-8): lighting is a sum of an ambient, a
diffuse and a specular term per light (README "Conventions"), ks scales only the specular one,
and coverage does not depend on the material. `highlight_mask` thresholds the luminance of that
difference at a stated level (HIGHLIGHT_LEVEL unless given).
"""
import math

import numpy as np

# Pixels whose Phong specular luminance exceeds this (linear pixel value) form the highlight
# mask. 0.05 is ~13 sRGB 8-bit codes above a mid-grey diffuse base: clearly visible, yet well
# below the peak of any material with ks >= 0.1, so the mask covers the lobe, not just its tip.
HIGHLIGHT_LEVEL = 0.05

LUMINANCE_WEIGHTS = np.array([0.2126, 0.7152, 0.0722])


def _check(*images):
    """The arguments as arrays, after checking they are (H, W, 3) images of one shape (their
    dtype is kept: float32 renders are not copied to float64 here)."""
    images = [np.asarray(x) for x in images]
    for x in images:
        if x.ndim != 3 or x.shape[2] != 3 or x.shape != images[0].shape:
            raise ValueError("expected (H, W, 3) images of one shape, got "
                             + ", ".join(str(y.shape) for y in images))
    return images


def _mask(mask, shape):
    if mask is None:
        return None
    mask = np.asarray(mask, bool)
    if mask.shape != shape[:2]:
        raise ValueError(f"mask shape {mask.shape} does not match the image's {shape[:2]}")
    return mask


def luminance(image):
    """(H, W) float64 Rec. 709 luminance of an (H, W, 3) linear image."""
    image = np.asarray(image)
    y = image[..., 0].astype(np.float64)   # channel by channel: no (H, W, 3) float64 copy
    y *= LUMINANCE_WEIGHTS[0]
    y += LUMINANCE_WEIGHTS[1] * image[..., 1].astype(np.float64)
    y += LUMINANCE_WEIGHTS[2] * image[..., 2].astype(np.float64)
    return y


def _selected_diff(a, b, mask):
    # (N, 3) differences of the selected pixels (all pixels without a mask).
    a, b = _check(a, b)
    d = np.subtract(a, b, dtype=np.float64)
    mask = _mask(mask, a.shape)
    return d.reshape(-1, 3) if mask is None else d[mask]


def rmse(a, b, mask=None):
    """Root mean square of a - b over the mask's pixels (all pixels if None) and their three
    channels; nan for an empty mask."""
    d = _selected_diff(a, b, mask)
    if d.size == 0:
        return math.nan
    return float(np.sqrt(np.mean(d * d)))


def psnr(a, b, peak=1.0):
    """Peak signal-to-noise ratio in dB, 10 log10(peak^2 / MSE) over all pixels and channels.
    peak = 1.0 is the display white of linear values clamped to [0, 1]. Identical images give
    float('inf') (write it through json_number: null)."""
    d = _selected_diff(a, b, None)
    mse = float(np.mean(d * d)) if d.size else 0.0
    if mse == 0.0:
        return math.inf
    return float(10.0 * np.log10(peak * peak / mse))


def highlight_mask(specular, level=HIGHLIGHT_LEVEL):
    """(H, W) bool: pixels where the luminance of the Phong reference's specular term (an
    (H, W, 3) image, `phong - phong_ks0`; see the module notes) exceeds `level`."""
    (specular,) = _check(specular)
    return luminance(specular) > level


def highlight_rmse(image, reference, mask):
    """RMSE restricted to the highlight mask; nan when the mask is empty (no highlight)."""
    return rmse(image, reference, mask)


def peak_recovery(image, reference, reference_ks0, mask):
    """Fraction of Phong's highlight peak the method reproduces:

        max over mask of (Y(image) - Y(reference_ks0))
        ----------------------------------------------  (Y = luminance)
        max over mask of (Y(reference) - Y(reference_ks0))

    1.0: the peak is as bright as Phong's; 0: no highlight above the diffuse base; > 1: an
    overshoot. The numerator also holds the method's diffuse error (Gouraud interpolates the
    diffuse term too), which is small beside a highlight. nan when the mask is empty or the
    reference has no specular peak (denominator <= 0)."""
    image, reference, base = _check(image, reference, reference_ks0)
    mask = _mask(mask, image.shape)
    if mask is None or not mask.any():
        return math.nan
    y_base = luminance(base)[mask]
    reference_peak = float(np.max(luminance(reference)[mask] - y_base))
    if not reference_peak > 0.0:
        return math.nan
    return float(np.max(luminance(image)[mask] - y_base)) / reference_peak


def flip_available():
    """True when the flip_evaluator package (the `compare` extra) can be imported."""
    try:
        import flip_evaluator  # noqa: F401
    except ImportError:
        return False
    return True


def flip(image, reference):
    """Mean LDR-FLIP error (NVIDIA's perceptual metric, 0 = identical, 1 = worst) of two linear
    (H, W, 3) images, compared as a display shows them: clamped to [0, 1] and sRGB-encoded
    (gouraud.io.image.srgb_encode), at FLIP's default 67 pixels per degree. The flip_evaluator
    package computes it locally (no download)."""
    return flip_with_map(image, reference)[0]


def flip_with_map(image, reference):
    """(mean FLIP error as flip() gives it, (H, W, 3) float32 FLIP error map in FLIP's magma
    colour ramp, as display sRGB values in [0, 1])."""
    import flip_evaluator

    from .io.image import srgb_encode

    image, reference = _check(image, reference)
    test = np.ascontiguousarray(srgb_encode(image), np.float32)
    ref = np.ascontiguousarray(srgb_encode(reference), np.float32)
    error_map, mean_error, _ = flip_evaluator.evaluate(ref, test, "LDR", inputsRGB=True,
                                                       applyMagma=True, computeMeanError=True)
    return float(mean_error), np.asarray(error_map, np.float32)


def psnr_srgb(a, b):
    """PSNR in dB of the sRGB-encoded values (clamped to [0, 1], peak 1): the error as a display
    shows it, where dark differences weigh more than in linear PSNR. inf for identical
    displays."""
    from .io.image import srgb_encode

    a, b = _check(a, b)
    d = srgb_encode(a) - srgb_encode(b)
    mse = float(np.mean(d * d)) if d.size else 0.0
    return math.inf if mse == 0.0 else float(10.0 * math.log10(1.0 / mse))


def image_errors(image, reference, reference_ks0, level=HIGHLIGHT_LEVEL, with_flip=True,
                 flip_map=False):
    """Every metric of `image` against the Phong `reference`, as a dict of floats:
    rmse, psnr (linear values), psnr_srgb (sRGB-encoded values), max_abs, highlight_rmse,
    peak_recovery, flip (nan when with_flip is False), highlight_pixels (mask size, int) and
    highlight_level; with flip_map (and with_flip) also "flip_map", FLIP's error map
    (flip_with_map). reference_ks0 is Phong with ks = 0.
    The same values as the single functions, with one full-size float64 temporary instead of
    a dozen (each costs page faults: the separate calls take ~1 s at 1920x1080)."""
    image, reference, base = _check(image, reference, reference_ks0)
    d2 = np.subtract(image, reference, dtype=np.float64)
    max_abs = float(max(d2.max(), -d2.min())) if d2.size else math.nan
    np.multiply(d2, d2, out=d2)
    mse = float(np.mean(d2)) if d2.size else math.nan
    y_ref, y_base = luminance(reference), luminance(base)
    mask = (y_ref - y_base) > level       # = highlight_mask(reference - base, level): Y is linear
    if mask.any():
        hl_rmse = float(np.sqrt(np.mean(d2[mask])))
        ref_peak = float(np.max(y_ref[mask] - y_base[mask]))
        recovery = (float(np.max(luminance(image)[mask] - y_base[mask])) / ref_peak
                    if ref_peak > 0.0 else math.nan)
    else:
        hl_rmse = recovery = math.nan
    del d2
    psnr_db = math.inf if mse == 0.0 else 10.0 * math.log10(1.0 / mse)
    errors = dict(rmse=math.sqrt(mse), psnr=psnr_db, psnr_srgb=psnr_srgb(image, reference),
                  max_abs=max_abs, highlight_rmse=hl_rmse, peak_recovery=recovery,
                  flip=math.nan, highlight_pixels=int(mask.sum()), highlight_level=float(level))
    if with_flip:
        errors["flip"], heat = flip_with_map(image, reference)
        if flip_map:
            errors["flip_map"] = heat
    return errors


def json_number(value):
    """value as a JSON-safe number: None (null) for nan and +-inf, else the value unchanged."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
