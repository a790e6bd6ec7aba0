"""Estimate a render's memory before allocating it, and refuse one that cannot fit."""
import os
import time

from .errors import UserError

# Bytes per pixel: the float32 RGB image (12 B), the visibility buffer when an output needs it
# (face, two barycentrics, depth: 4 x 4 B), and the 8-bit encode's temporaries (up to 3 x 12 B).
BYTES_PER_PIXEL = 64
# Bytes per raster triangle: setup (fixed-point corners 24 B, depth and perspective planes
# 96 B, box, flags, face, clip reference 25 B), setup's per-face counts and offsets (25 B),
# attribute planes (Phong 168 B, Gouraud 72 B), binning (4 B per tile touched, counted as 16 B).
BYTES_PER_TRIANGLE = 360
# Bytes per vertex: position, normal, colour front and back (4 x 24 B), clip coordinates (32 B).
BYTES_PER_VERTEX = 128


# How long a reading of the available memory is reused: a frame's check then costs nothing in
# a run of frames, and memory seldom changes by a frame's size within it.
AVAILABLE_REUSE_S = 0.5
_last_available = (-AVAILABLE_REUSE_S, None)  # (time.monotonic(), bytes)


def available_bytes(now=None):
    """MemAvailable from /proc/meminfo, else physical memory, else None (unknown); a reading
    less than AVAILABLE_REUSE_S old is reused. now: time.monotonic() (a test's clock)."""
    global _last_available
    now = time.monotonic() if now is None else now
    if now - _last_available[0] < AVAILABLE_REUSE_S:
        return _last_available[1]
    _last_available = (now, _read_available_bytes())
    return _last_available[1]


def _read_available_bytes():
    """available_bytes without the reuse."""
    # One raw read (MemAvailable is the third line): this runs every frame, and reading the
    # file line by line through Python's text layer cost several times as much.
    try:
        fd = os.open("/proc/meminfo", os.O_RDONLY)
        try:
            data = os.read(fd, 4096)
        finally:
            os.close(fd)
        i = data.find(b"MemAvailable:")
        if i >= 0:
            return int(data[i + len(b"MemAvailable:"):data.index(b"kB", i)]) * 1024
    except (OSError, ValueError):
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def estimate_bytes(width, height, triangles, vertices):
    """Peak bytes of a render by the per-pixel, per-triangle and per-vertex costs above."""
    return (width * height * BYTES_PER_PIXEL + triangles * BYTES_PER_TRIANGLE
            + vertices * BYTES_PER_VERTEX)


def check_fits(width, height, triangles, vertices, source, available=None, held=0):
    """Raise UserError with the figures when the render would not fit in available memory.
    held: bytes of the estimate already allocated (a frame buffer the caller passed in), which
    the available memory no longer counts."""
    need = estimate_bytes(width, height, triangles, vertices) - held
    have = available_bytes() if available is None else available
    if have is not None and need > have:
        raise UserError(f"{source}: a {width}x{height} render of {triangles} triangles needs "
                        f"about {need / 2**30:.1f} GiB, but only {have / 2**30:.1f} GiB is "
                        "available; lower --width/--height")
