"""Estimate a render's memory before allocating it, and refuse one that cannot fit."""
import os

from .errors import UserError

# Bytes per pixel: visibility buffer (id, two barycentrics, depth: 4 x 4 B), the float32 RGB
# image (12 B), and the 8-bit encode's temporaries (about 3 x 12 B at the end).
BYTES_PER_PIXEL = 64
# Bytes per raster triangle: clip coordinates (96 B), corner barycentrics (72 B), setup (about
# 170 B), binning (about 8 B per tile touched, counted as 16 B).
BYTES_PER_TRIANGLE = 360
# Bytes per vertex: position, normal, colour front and back (4 x 24 B), clip coordinates (32 B).
BYTES_PER_VERTEX = 128


def available_bytes():
    """MemAvailable from /proc/meminfo, else physical memory, else None (unknown)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def estimate_bytes(width, height, triangles, vertices):
    return (width * height * BYTES_PER_PIXEL + triangles * BYTES_PER_TRIANGLE
            + vertices * BYTES_PER_VERTEX)


def check_fits(width, height, triangles, vertices, source, available=None):
    """Raise UserError with the figures when the render would not fit in available memory."""
    need = estimate_bytes(width, height, triangles, vertices)
    have = available_bytes() if available is None else available
    if have is not None and need > have:
        raise UserError(f"{source}: a {width}x{height} render of {triangles} triangles needs "
                        f"about {need / 2**30:.1f} GiB, but only {have / 2**30:.1f} GiB is "
                        "available; lower --width/--height")
