"""Camera and object matrices in OpenGL's conventions (right-handed world, camera looks down
-Z), and the automatic framing of a bare mesh."""
import math

import numpy as np

from ..types import Camera


def view_from_world(eye, target, up):
    """(4, 4) float64 look-at matrix, as gluLookAt. Caller guarantees eye != target and up not
    parallel to the view direction (the scene parser checks)."""
    eye = np.asarray(eye, np.float64)
    f = np.asarray(target, np.float64) - eye
    f /= np.linalg.norm(f)
    s = np.cross(f, np.asarray(up, np.float64))
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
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


def auto_camera(lo, hi, aspect, fov_y=40.0):
    """Camera on +Z looking at the bounding-sphere centre of the box [lo, hi], far enough that the
    sphere fits the narrower field of view."""
    centre = (np.asarray(lo) + np.asarray(hi)) / 2.0
    radius = max(float(np.linalg.norm(np.asarray(hi) - np.asarray(lo))) / 2.0, 1e-12)
    half = math.radians(fov_y) / 2.0
    half_narrow = min(half, math.atan(math.tan(half) * aspect))
    distance = radius / math.sin(half_narrow) * 1.05  # a 5% margin around the sphere
    eye = centre + np.array([0.0, 0.0, distance])
    return Camera(tuple(eye), tuple(centre), (0.0, 1.0, 0.0), fov_y,
                  near=max(distance - radius * 1.5, distance * 1e-3), far=distance + radius * 1.5)
