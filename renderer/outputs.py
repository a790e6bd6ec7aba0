"""The extra outputs besides colour (depth, normals, debug splits, error map), each made only when
the plan lists it."""
import numpy as np

# Outputs drawn from the frame-sized visibility buffer (rasterized only when one is asked for).
VISIBILITY_OUTPUTS = ("debug_splits", "depth", "normals")


def needs_visibility(plan):
    """True if an output the plan writes reads the frame's visibility buffer."""
    return any(kind in plan.outputs for kind in VISIBILITY_OUTPUTS)


def pixel_normals(vis, world):
    """(H, W, 3) float32 unit world-space normals as Phong interpolates them; 0 on background."""
    out = np.zeros(vis.face.shape + (3,), np.float32)
    covered = vis.face >= 0
    b1 = vis.b1[covered].astype(np.float64)
    b2 = vis.b2[covered].astype(np.float64)
    bary = np.stack([1.0 - b1 - b2, b1, b2], axis=1)
    n = np.einsum("nj,njc->nc", bary, world.normals[world.faces[vis.face[covered]]])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    out[covered] = np.divide(n, length, out=np.zeros_like(n), where=length > 0)
    return out


def camera_depth(vis, world, camera):
    """(H, W) float32 linear camera-space depth: the distance of each pixel's surface point
    from the eye along the view axis (unit(target - eye)), in world units, as pyrender, Blender
    and PyTorch3D write it; 0 on background. Depth is affine in position, so interpolating the
    corners' depths with the perspective-correct barycentrics gives the point's exact depth."""
    out = np.zeros(vis.face.shape, np.float32)
    covered = vis.face >= 0
    eye = np.asarray(camera.eye, np.float64)
    forward = np.asarray(camera.target, np.float64) - eye
    forward /= np.linalg.norm(forward)   # non-zero: the scene parser refuses target == eye
    vertex_depth = (world.positions - eye) @ forward
    b1 = vis.b1[covered].astype(np.float64)
    b2 = vis.b2[covered].astype(np.float64)
    corners = vertex_depth[world.faces[vis.face[covered]]]
    out[covered] = (1.0 - b1 - b2) * corners[:, 0] + b1 * corners[:, 1] + b2 * corners[:, 2]
    return out


def window_depth(vis):
    """(H, W) float32 OpenGL window depth: NDC z mapped to [0, 1], 1 where nothing was drawn."""
    return np.where(np.isfinite(vis.depth), (vis.depth + 1.0) * 0.5, 1.0).astype(np.float32)


def extra_outputs(plan, scene, image, vis, world, split, reference, camera=None):
    """RenderResult.extras: {kind: image array} for each output the plan lists besides colour,
    plus "world" (the mesh rendered), "vis" (the VisBuffer, when made) and "split" (the
    SplitResult, when split). reference: the Phong image, given when the error map is listed;
    camera: the Camera rendered with (needed for camera-space depth)."""
    extras = {}
    if "debug_splits" in plan.outputs:
        from .debug_view import split_debug_image

        unsplit = np.zeros(len(world.faces), np.int8)
        face_class = unsplit if split is None else split.face_class
        face_depth = unsplit if split is None else split.face_depth
        extras["debug_splits"] = split_debug_image(vis.face, face_class, face_depth, image,
                                                   scene.background)
    if "depth" in plan.outputs:
        depth = (window_depth(vis) if scene.render.depth_kind == "window"
                 else camera_depth(vis, world, camera))
        extras["depth"] = depth[..., None]
    if "normals" in plan.outputs:
        extras["normals"] = pixel_normals(vis, world)
    if "error" in plan.outputs:
        from .debug_view import error_map

        extras["error"] = error_map(image, reference)
    extras["world"] = world
    if vis is not None:
        extras["vis"] = vis
    if split is not None:
        extras["split"] = split
    return extras
