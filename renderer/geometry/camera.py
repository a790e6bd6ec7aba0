"""Camera and object matrices in OpenGL's conventions (right-handed world, camera looks down
-Z), and the automatic framing of a bare mesh."""
import math

import numpy as np

from ..types import Camera, Framing


def cross3(a, b):
    """(3,) float64 a x b of two 3-vectors: np.cross's products and differences in its order
    (the same bits) in plain floats, without np.cross's per-call overhead (most of an empty
    frame's preparation)."""
    a0, a1, a2 = (float(c) for c in a)
    b0, b1, b2 = (float(c) for c in b)
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def view_from_world(eye, target, up):
    """(4, 4) float64 look-at matrix, as gluLookAt. Caller guarantees eye != target and up not
    parallel to the view direction (the scene parser checks)."""
    eye = np.asarray(eye, np.float64)
    f = np.asarray(target, np.float64) - eye
    f /= np.linalg.norm(f)
    s = cross3(f, up)
    s /= np.linalg.norm(s)
    u = cross3(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def clip_from_view(fov_y_deg, aspect, near, far):
    """(4, 4) float64 perspective matrix, as gluPerspective: NDC z in [-1, 1], w = -z_view."""
    f = 1.0 / np.tan(np.radians(fov_y_deg) / 2.0)
    m = np.zeros((4, 4))
    m[0, 0] = f / aspect
    m[1, 1] = f
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2.0 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def world_from_object(translate=(0, 0, 0), rotate_deg=(0, 0, 0), scale=(1, 1, 1)):
    """(4, 4) float64: scale, then rotate about X, then Y, then Z (degrees), then translate."""
    rx, ry, rz = np.radians(np.asarray(rotate_deg, np.float64))
    cx, sx, cy, sy, cz, sz = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry), np.cos(rz), np.sin(rz)
    rot_x = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    rot_y = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rot_z = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    m = np.eye(4)
    m[:3, :3] = rot_z @ rot_y @ rot_x @ np.diag(np.broadcast_to(np.asarray(scale, np.float64), 3))
    m[:3, 3] = translate
    return m


def framing_basis(framing):
    """(toward_eye, right, up) unit (3,) float64 vectors of the camera `framing` describes: the
    direction from the target to the eye, the screen's right and up. With azimuth = elevation
    = 0 the eye looks along the world axis in front of `up`: for an up axis mostly along Z
    (Z-up scans, CAD) from -Y, otherwise from +Z (so +Y up gives OpenGL's default view).
    Caller guarantees a non-zero `up` and |elevation| < 90 (the scene parser checks)."""
    up = np.asarray(framing.up, np.float64)
    up = up / np.linalg.norm(up)
    reference = (np.array([0.0, -1.0, 0.0]) if abs(up[2]) > max(abs(up[0]), abs(up[1]))
                 else np.array([0.0, 0.0, 1.0]))
    front = reference - (reference @ up) * up      # never zero: reference is off the up axis
    front /= np.linalg.norm(front)
    right0 = cross3(up, front)
    az, el = math.radians(framing.azimuth), math.radians(framing.elevation)
    toward_eye = math.cos(el) * (math.cos(az) * front + math.sin(az) * right0) + math.sin(el) * up
    right = cross3(up, toward_eye)
    right /= np.linalg.norm(right)
    return toward_eye, right, cross3(toward_eye, right)


def key_light_direction(framing):
    """(3,) float64 direction a bare mesh's default key light travels: from the upper left, in
    front of the object as the camera sees it ((1, -1, -1) for the default framing)."""
    toward_eye, right, up = framing_basis(framing)
    return right - up - toward_eye


def auto_camera(lo, hi, aspect, framing=Framing()):
    """Camera looking at the bounding-sphere centre of the box [lo, hi] from the direction
    `framing` gives, far enough that the sphere fits the narrower field of view."""
    centre = (np.asarray(lo) + np.asarray(hi)) / 2.0
    radius = max(float(np.linalg.norm(np.asarray(hi) - np.asarray(lo))) / 2.0, 1e-12)
    half = math.radians(framing.fov_y) / 2.0
    half_narrow = min(half, math.atan(math.tan(half) * aspect))
    distance = radius / math.sin(half_narrow) * 1.05  # a 5% margin around the sphere
    toward_eye, _, up = framing_basis(framing)
    eye = centre + distance * toward_eye
    return Camera(tuple(eye), tuple(centre), tuple(up), framing.fov_y,
                  near=max(distance - radius * 1.5, distance * 1e-3), far=distance + radius * 1.5)
