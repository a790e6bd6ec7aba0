"""Write images with OpenImageIO (the project's only OpenImageIO import).

The format follows the file extension. Display formats (PNG, JPEG, ...) get 8-bit sRGB-encoded
values; EXR gets linear half floats (data such as depth: 32-bit), TIFF and HDR linear 32-bit
floats. Writes go through
io/atomic.py (a temporary file beside the target, renamed into place when complete), so a failed
write never leaves a partial image or replaces a good one.
"""
import os

import numpy as np

from numba import prange

from .atomic import copy_fd, replacing
from ..errors import UserError
from ..jit import njit_parallel

# PNG: one filter (Up, 0x20) at zlib level 3 instead of libpng's per-row filter search at
# OpenImageIO's level 6: about a fifth of the time for files 20-34% larger. Levels 1-3 are
# zlib's fast matcher and cost about the same (most of the time is the filter pass and CRCs,
# level 0 is no faster); 3 gives the smallest files of the three; 4 and up switch to lazy
# matching, about twice the time. bench_startup.py measures the table on the bunny. Lossless.
PNG_SETTINGS = {"png:filter": 0x20, "png:compressionLevel": 3}

LINEAR_HALF = {".exr"}
LINEAR_FLOAT = {".tif", ".tiff", ".hdr", ".pfm"}


def srgb_encode(linear):
    """sRGB transfer function (IEC 61966-2-1) on values clamped to [0, 1]."""
    c = np.clip(np.nan_to_num(linear, nan=0.0, posinf=1.0, neginf=0.0), 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1.0 / 2.4) - 0.055)


def srgb_decode(encoded):
    c = np.asarray(encoded, np.float64)
    return np.where(c <= 0.04045, c / 12.92, np.power((c + 0.055) / 1.055, 2.4))


def _to_8bit_exact(linear):
    """(...) uint8 sRGB code values of linear values: the sRGB curve in float64, times 255,
    rounded half to even. NaN and values <= 0 give 0, values >= 1 (and +inf) 255. The
    definition the encode kernel (_encode_8bit) reproduces exactly."""
    return np.round(srgb_encode(np.asarray(linear, np.float64)) * 255.0).astype(np.uint8)


def _thresholds(float_type, uint_type):
    """(256,) float_type: entry k-1 is the smallest value of float_type that _to_8bit_exact
    maps to k or more (k = 1..255); the last entry is NaN, which no comparison passes. Found by
    bisection over the bit patterns of [0, 1] (non-negative floats sort as their bits do), 255
    searches side by side. Exact for every input of float_type, given that the reference is
    non-decreasing there (checked for all float32 values in [0, 1] once; the tests check every
    boundary and its neighbours)."""
    k = np.arange(1, 256)
    lo = np.zeros(255, uint_type)
    hi = np.full(255, np.array(1.0, float_type).view(uint_type))
    while (lo < hi).any():
        mid = lo + (hi - lo) // 2
        ok = _to_8bit_exact(mid.view(float_type)) >= k
        hi = np.where(ok, mid, hi)
        lo = np.where(ok, lo, mid + 1)
    return np.append(lo.view(float_type), float_type(np.nan))


_THRESHOLDS_F32 = None
_BUCKETS_F32 = None
# The encode's table is indexed by the top 16 bits of a float32 (sign, exponent, 7 mantissa
# bits): a bucket of 2^16 consecutive floats, 0.8% wide or less in relative terms, where an
# 8-bit sRGB step is 0.9% or more, so at most one threshold falls inside each (checked when the
# table is built). Buckets up to 1.0's, plus one for everything above.
BUCKET_SHIFT = 16
LAST_BUCKET = (0x3F800000 >> BUCKET_SHIFT) + 1
FLOAT32_INF_BITS = 0x7F800000


def _buckets(thresholds):
    """(base (LAST_BUCKET + 1,) uint8, step (LAST_BUCKET + 1,) int32): per bucket of float32
    bit patterns, the code of its first value and the bit pattern inside it from which the
    code is one more (INT32 max where none), from the 255 thresholds."""
    t = thresholds[:255].view(np.int32).astype(np.int64)
    starts = np.arange(LAST_BUCKET + 1, dtype=np.int64) << BUCKET_SHIFT
    base = np.searchsorted(t, starts, side="right").astype(np.uint8)
    base[LAST_BUCKET] = 255
    inside = t[(t & ((1 << BUCKET_SHIFT) - 1)) != 0]
    if len(np.unique(inside >> BUCKET_SHIFT)) != len(inside):
        raise AssertionError("two sRGB thresholds in one float32 bucket")
    step = np.full(LAST_BUCKET + 1, np.iinfo(np.int32).max, np.int32)
    step[inside >> BUCKET_SHIFT] = inside
    return base, step


def to_8bit(linear):
    """(...) uint8 sRGB code values of linear values, equal to _to_8bit_exact for every input.
    float32 arrays (the renderer's images) take the parallel bucket-table kernel; other dtypes
    take the float64 curve itself."""
    global _THRESHOLDS_F32, _BUCKETS_F32
    linear = np.asarray(linear)
    if linear.dtype != np.float32:
        return _to_8bit_exact(linear)
    if _BUCKETS_F32 is None:
        _THRESHOLDS_F32 = _thresholds(np.float32, np.uint32)
        _BUCKETS_F32 = _buckets(_THRESHOLDS_F32)
    bits = np.ascontiguousarray(linear).reshape(-1).view(np.int32)
    out = np.empty(bits.shape, np.uint8)
    _encode_8bit(bits, _BUCKETS_F32[0], _BUCKETS_F32[1], out)
    return out.reshape(linear.shape)


def warm_up_encoder():
    """Compile (or load from Numba's cache) the encode kernel on a one-pixel image."""
    to_8bit(np.zeros((1, 1, 3), np.float32))


@njit_parallel
def _encode_8bit(bits, base, step, out):
    """out[i]: the code of the float32 with bit pattern bits[i] (int32), from its bucket's base
    and step (_buckets): a table look-up where a binary search over the 255 thresholds took
    branches that data such as noise mispredicts (1.4 s against 38 ms for a 3840x2160 image of
    random values, one thread). Negative values and NaN give 0, above 1 and +inf 255."""
    for i in prange(bits.size):
        b = bits[i]
        k = min(max(b >> BUCKET_SHIFT, 0), LAST_BUCKET)
        code = base[k] + (1 if b >= step[k] else 0)
        # Negative floats are negative as int32; NaNs lie above +inf's pattern.
        out[i] = code if (b >= 0 and b <= FLOAT32_INF_BITS) else 0


def check_writable(path):
    """Raise UserError unless an image can be written at path (folder exists and is writable,
    OpenImageIO knows the extension)."""
    import OpenImageIO as oiio

    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise UserError(f"{path}: output folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise UserError(f"{path}: output folder {folder} is not writable")
    ext = os.path.splitext(path)[1].lower()
    if not ext:
        raise UserError(f"{path}: output has no extension; give one such as .png or .exr")
    out = oiio.ImageOutput.create(path)
    if out is None:
        oiio.geterror()  # clear OpenImageIO's pending error message
        raise UserError(f"{path}: OpenImageIO cannot write '{ext}' files")


def write_image(path, rgb, data=False, channel_names=None):
    """Write (H, W, C) float linear image to path; format by extension. data=True writes values
    as they are (depth, normals): floats unchanged and as 32-bit floats in EXR too (half floats
    keep 11 bits: 4 cm steps at 10 units of depth), 8-bit formats without the sRGB curve.
    channel_names: C names for the file's channels (e.g. ("Z",)); default OpenImageIO's."""
    import OpenImageIO as oiio

    path = os.fspath(path)
    check_writable(path)
    ext = os.path.splitext(path)[1].lower()
    height, width, channels = rgb.shape
    if ext in LINEAR_HALF:
        pixels, fmt = np.ascontiguousarray(rgb, np.float32), oiio.FLOAT if data else oiio.HALF
    elif ext in LINEAR_FLOAT:
        pixels, fmt = np.ascontiguousarray(rgb, np.float32), oiio.FLOAT
    elif data:
        pixels, fmt = np.round(np.clip(np.nan_to_num(rgb), 0.0, 1.0) * 255.0).astype(np.uint8), oiio.UINT8
    else:
        pixels, fmt = to_8bit(rgb), oiio.UINT8
    spec = oiio.ImageSpec(width, height, channels, fmt)
    if channel_names is not None:
        spec.channelnames = tuple(channel_names)
    if not data and ext != ".png":
        # PNG goes without: OpenImageIO's PNG writer marks every file sRGB (sRGB, gAMA, cHRM
        # chunks; the same bytes either way), and naming a colour space sets up its colour
        # management on first use: 35 ms of a warm CLI render.
        spec.attribute("oiio:ColorSpace", "sRGB" if fmt == oiio.UINT8 else "lin_rec709")
    if ext == ".png":
        for key, value in PNG_SETTINGS.items():
            spec.attribute(key, value)
    with replacing(path) as tmp:
        if not _can_stage_in_memory():
            _encode(path, tmp.name, tmp.name, pixels, spec)
            return
        # OpenImageIO encodes into memory and this module writes the disk, checking every write:
        # OpenImageIO's writers do not all survive a full disk. Measured with OpenImageIO 3.2.2
        # on a full tmpfs: PNG's write_image() returns True and reports the short writes only
        # through has_error(), JPEG's libjpeg calls exit(1) from inside write_image(), WebP
        # loops forever, and no message names the cause. The staged copy costs the file's
        # size in memory, within memory.py's per-pixel budget for the 8-bit encode.
        stage = os.memfd_create("gouraud-image", os.MFD_CLOEXEC)
        try:
            _encode(path, f"/proc/self/fd/{stage}", tmp.name, pixels, spec)
            copy_fd(stage, tmp.fd)
        finally:
            os.close(stage)


def _can_stage_in_memory():
    """True where OpenImageIO can write to an anonymous memory file by name (Linux)."""
    return hasattr(os, "memfd_create") and os.path.isdir("/proc/self/fd")


def _encode(path, name, plugin_name, pixels, spec):
    """Write pixels with OpenImageIO to the file `name`, with the writer for plugin_name's
    extension; raise UserError naming `path` if OpenImageIO reports a failure at any step."""
    import OpenImageIO as oiio

    out = _create_output(plugin_name)
    try:
        ok = (out.open(name, spec) and not out.has_error
              and out.write_image(pixels) and not out.has_error)
    finally:
        # Also after a failure, to release the writer's file. TIFF's close() leaves has_error()
        # set on every successful write ("failed TIFFWriteCustomDirectory() of the Exif data")
        # with the file intact, so only close()'s result counts here.
        closed = out.close()
    if not (ok and closed):
        message = (out.geterror() or oiio.geterror() or "no reason given").strip()
        raise UserError(f"{path}: cannot write image ({message.splitlines()[0].strip()})")


def _create_output(path):
    import OpenImageIO as oiio

    return oiio.ImageOutput.create(path)


def draw_labels(image, labels, size):
    """(H, W, 3) float32 copy of image with white text drawn by OpenImageIO (its wheel ships its
    own fonts, so this works offline), or None if text rendering failed. labels: [(x, y, text)],
    y the text's baseline in pixels."""
    import OpenImageIO as oiio

    buf = oiio.ImageBuf(np.ascontiguousarray(image, np.float32))
    for x, y, text in labels:
        if not oiio.ImageBufAlgo.render_text(buf, x, y, text, size, "", (1.0, 1.0, 1.0)):
            buf.geterror()  # clear the pending message
            return None
    return np.asarray(buf.get_pixels(oiio.FLOAT), np.float32).reshape(image.shape)
