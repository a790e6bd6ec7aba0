"""An optional peer for the benchmarks: the same scene drawn by OpenGL (moderngl, headless EGL,
Mesa's llvmpipe) with GLSL Gouraud and Phong shaders written to this renderer's conventions.

Install (Debian): `apt-get install libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri` and
`pip install -e ".[peers]"`. Nothing else in the project imports this module; moderngl is
imported when a context is created, and a missing module or EGL display raises PeerUnavailable
with a one-line reason.

Conventions matched (README "Conventions", renderer/shading.py `blinn_phong`):
- Geometry: the vertex shader multiplies world positions by our camera's clip_from_world
  (camera.clip_from_view @ camera.view_from_world, as pipeline.render builds it), so GL's
  clipping, perspective divide and viewport (x = (ndc_x + 1) / 2 * W) land vertices where ours
  do. GL's window row 0 is the bottom: the image is flipped on read-back so row 0 is the top.
- Visibility: depth test GL_LESS (ours: less-than, on a tie a front face wins over a back
  face, then the earlier triangle, which is GL's draw order), cleared to 1; a depth24 attachment (ours compares float NDC z, so
  near-coplanar ties may resolve differently). No face culling unless asked (bench_peer
  --cull). Front = counter-clockwise in NDC, GL's default glFrontFace(GL_CCW) in window space,
  which has the same handedness.
- Lighting: the GLSL `blinn_phong` below is a line-by-line port of shading.blinn_phong:
  ambient ka*Ia*albedo + per light Il*(kd*albedo*N.L + ks*specular_color*max(0, N.H)^n),
  specular only where N.L > 0, N.L clamped to 1, N.H clamped to [0, 1], 0^0 = 1, local viewer,
  directional lights store the unit vector towards the light, point lights their position (no
  falloff), radiance = colour * intensity. Gouraud lights vertices (both sides when the
  material is two-sided) and interpolates colours; Phong interpolates world position and normal
  (perspective-correct, GL's default `smooth`) and renormalizes per fragment. Two-sided
  materials light back faces (gl_FrontFacing false) with -N, one-sided ones with N.
- Differences: GLSL computes in float32 (ours float64); llvmpipe's rasterizer has its own
  sub-pixel snapping and fill rule, so silhouette pixels can differ (compare with
  `interior_mask`). Ours falls back to the face normal where interpolated vertex normals cancel
  to zero length; this peer does not (a degenerate case no benchmark scene has).

Colour attachment: RGBA32F by default, for timing as well as for the correctness image, because
our renderer's product is a linear float32 image: the peer then writes as many bytes per pixel
(16 vs our 12) and does no quantization we skip. `color_format="rgba8"` (8-bit unorm, llvmpipe's
fast path) is available to measure what the format costs. Alpha is 1 where a triangle was drawn
and 0 elsewhere (the coverage mask).
"""
import os
import time
from typing import NamedTuple

import numpy as np

# Fixed sizes of the uniform arrays; scenes with more are refused with a clear error.
MAX_LIGHTS = 8
MAX_MATERIALS = 16

COLOR_FORMATS = {"rgba32f": "f4", "rgba8": "f1"}

_LIGHTING_GLSL = """
#define MAX_LIGHTS %(max_lights)d
#define MAX_MATERIALS %(max_materials)d
uniform vec3 eye;
uniform vec3 ambient;                       // ambient colour * intensity
uniform int n_lights;
uniform int light_kind[MAX_LIGHTS];         // 0 directional, 1 point (shading.LIGHT_*)
uniform vec3 light_vector[MAX_LIGHTS];      // unit vector towards the light, or its position
uniform vec3 light_radiance[MAX_LIGHTS];    // colour * intensity
uniform vec3 m_albedo[MAX_MATERIALS];
uniform float m_ka[MAX_MATERIALS];
uniform float m_kd[MAX_MATERIALS];
uniform float m_ks[MAX_MATERIALS];
uniform float m_shininess[MAX_MATERIALS];
uniform vec3 m_specular[MAX_MATERIALS];
uniform int m_two_sided[MAX_MATERIALS];

// shading.unit3: zero for a zero length (the float32 guard is 1e-30, ours 1e-300).
vec3 unit3(vec3 v) {
    float d = length(v);
    return d > 1e-30 ? v / d : vec3(0.0);
}

// shading.specular_power: max(0, c)^n, c clamped to 1, 0^0 = 1 (GLSL's pow(0, 0) is undefined).
float specular_power(float c, float n) {
    c = clamp(c, 0.0, 1.0);
    if (n == 0.0) return 1.0;
    if (c == 0.0) return 0.0;
    return pow(c, n);
}

// shading.blinn_phong, term for term.
vec3 blinn_phong(vec3 p, vec3 n, int m) {
    vec3 albedo = m_albedo[m];
    vec3 rgb = m_ka[m] * ambient * albedo;
    vec3 v = unit3(eye - p);
    for (int j = 0; j < n_lights; ++j) {
        vec3 l = light_kind[j] == 0 ? light_vector[j] : unit3(light_vector[j] - p);
        float ndl = dot(n, l);
        if (ndl <= 0.0) continue;
        ndl = min(ndl, 1.0);
        float s = 0.0;
        if (m_ks[m] > 0.0) {
            vec3 h = unit3(l + v);
            s = m_ks[m] * specular_power(dot(n, h), m_shininess[m]);
        }
        rgb += light_radiance[j] * (m_kd[m] * ndl * albedo + s * m_specular[m]);
    }
    return rgb;
}
""" % dict(max_lights=MAX_LIGHTS, max_materials=MAX_MATERIALS)

_HEADER = "#version 330 core\n"

_GOURAUD_VS = _HEADER + _LIGHTING_GLSL + """
uniform mat4 clip_from_world;
in vec3 in_position;
in vec3 in_normal;
in int in_material;
out vec3 v_front;
out vec3 v_back;
flat out int v_material;
void main() {
    gl_Position = clip_from_world * vec4(in_position, 1.0);
    v_front = blinn_phong(in_position, in_normal, in_material);
    v_back = m_two_sided[in_material] != 0 ? blinn_phong(in_position, -in_normal, in_material)
                                           : v_front;
    v_material = in_material;
}
"""

_GOURAUD_FS = _HEADER + """
in vec3 v_front;
in vec3 v_back;
flat in int v_material;
out vec4 frag;
void main() {
    frag = vec4(gl_FrontFacing ? v_front : v_back, 1.0);
}
"""

_PHONG_VS = _HEADER + """
uniform mat4 clip_from_world;
in vec3 in_position;
in vec3 in_normal;
in int in_material;
out vec3 v_position;
out vec3 v_normal;
flat out int v_material;
void main() {
    gl_Position = clip_from_world * vec4(in_position, 1.0);
    v_position = in_position;
    v_normal = in_normal;
    v_material = in_material;
}
"""

_PHONG_FS = _HEADER + _LIGHTING_GLSL + """
in vec3 v_position;
in vec3 v_normal;
flat in int v_material;
out vec4 frag;
void main() {
    vec3 n = unit3(v_normal);
    if (!gl_FrontFacing && m_two_sided[v_material] != 0) n = -n;
    frag = vec4(blinn_phong(v_position, n, v_material), 1.0);
}
"""

SHADERS = {"gouraud": (_GOURAUD_VS, _GOURAUD_FS), "phong": (_PHONG_VS, _PHONG_FS)}


class PeerUnavailable(RuntimeError):
    """moderngl is not installed or no headless EGL context could be created."""


class GLFrame(NamedTuple):
    ms: float                  # clear + draw + glFinish, wall time (perf_counter)
    image: np.ndarray | None   # (H, W, 3) float32 linear RGB, row 0 at the top (if read)
    covered: np.ndarray | None  # (H, W) bool: a triangle was drawn there (if read)
    read_ms: float | None      # the read-back's own time (if read), not in ms


class PeerInputs(NamedTuple):
    """What the peer needs from a scene, derived exactly as pipeline.render derives it."""
    clip_from_world: np.ndarray  # (4, 4) float64
    eye: np.ndarray              # (3,) float64
    materials: np.ndarray        # (M, MAT_COLUMNS) float64: kernels/lighting.py's table
    lights: np.ndarray           # (L, LIGHT_COLUMNS) float64
    ambient: np.ndarray          # (3,) float64
    background: tuple
    width: int
    height: int


def peer_inputs(scene, world):
    """PeerInputs for a validated Scene and its WorldMesh (pipeline.render's camera and arrays)."""
    from gouraud.geometry import camera as cam
    from gouraud.world import frame_camera, scene_arrays

    camera = frame_camera(scene, world)
    clip_from_world = (cam.clip_from_view(camera.fov_y, scene.width / scene.height, camera.near,
                                          camera.far)
                       @ cam.view_from_world(camera.eye, camera.target, camera.up))
    materials, lights, ambient = scene_arrays(scene)
    return PeerInputs(clip_from_world, np.asarray(camera.eye, np.float64), materials, lights,
                      ambient, tuple(scene.background), scene.width, scene.height)


def create_context():
    """A headless moderngl context on EGL; PeerUnavailable with the reason if there is none."""
    try:
        import moderngl
    except ImportError as e:
        raise PeerUnavailable(f"moderngl is not installed ({e}); pip install -e \".[peers]\"")
    try:
        return moderngl.create_standalone_context(backend="egl")
    except Exception as e:  # glcontext raises plain Exceptions for a missing libEGL or display
        raise PeerUnavailable(f"no headless EGL context ({type(e).__name__}: {e}); on Debian: "
                              "apt-get install libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri") from e


class GLPeer:
    """One GL context, one uploaded world mesh, one framebuffer per (size, format).

    LP_NUM_THREADS (llvmpipe's rasterizer threads; 0 = rasterize on the calling thread) is read
    when the context's screen is created, so set it in the environment before constructing a
    GLPeer (the benchmark runs one process per thread count)."""

    def __init__(self):
        self.ctx = create_context()
        self.info = dict(self.ctx.info)
        self.renderer = self.info.get("GL_RENDERER", "?")
        self.lp_num_threads = os.environ.get("LP_NUM_THREADS")
        self._programs = {name: self.ctx.program(vertex_shader=vs, fragment_shader=fs)
                          for name, (vs, fs) in SHADERS.items()}
        self._vaos = {}
        self._fbos = {}
        self._buffers = []
        self.n_faces = 0

    def release(self):
        for obj in list(self._vaos.values()) + self._buffers:
            obj.release()
        for fbo, color, depth in self._fbos.values():
            fbo.release()
            color.release()
            depth.release()
        self._vaos, self._fbos, self._buffers = {}, {}, []
        self.ctx.release()

    def upload(self, positions, normals, faces, vertex_material):
        """Upload a world mesh once: positions, normals (V, 3) float (stored float32), faces
        (F, 3) int, vertex_material (V,) int. Replaces any mesh uploaded before."""
        for obj in list(self._vaos.values()) + self._buffers:
            obj.release()
        positions = np.asarray(positions)
        vertices = np.empty(len(positions), dtype=[("p", "<f4", 3), ("n", "<f4", 3),
                                                   ("m", "<i4")])
        vertices["p"] = positions
        vertices["n"] = normals
        vertices["m"] = vertex_material
        vbo = self.ctx.buffer(vertices.tobytes())
        ibo = self.ctx.buffer(np.ascontiguousarray(faces, "<u4").tobytes())
        self._buffers = [vbo, ibo]
        self._vaos = {name: self.ctx.vertex_array(
            prog, [(vbo, "3f 3f 1i", "in_position", "in_normal", "in_material")],
            index_buffer=ibo, index_element_size=4) for name, prog in self._programs.items()}
        self.n_faces = len(faces)

    def upload_world(self, world):
        """upload() a gouraud.pipeline.WorldMesh."""
        self.upload(world.positions, world.normals, world.faces, world.vertex_material)

    def _framebuffer(self, width, height, color_format):
        key = (width, height, color_format)
        if key not in self._fbos:
            color = self.ctx.renderbuffer((width, height), 4, dtype=COLOR_FORMATS[color_format])
            depth = self.ctx.depth_renderbuffer((width, height))  # GL_DEPTH_COMPONENT24
            fbo = self.ctx.framebuffer(color_attachments=[color], depth_attachment=depth)
            self._fbos[key] = (fbo, color, depth)
        return self._fbos[key][0]

    def _set_uniforms(self, prog, clip_from_world, eye, materials, lights, ambient):
        from gouraud.kernels import lighting as L

        n_mat = len(materials)
        n_lights = len(lights)
        if n_mat > MAX_MATERIALS:
            raise ValueError(f"{n_mat} materials; the GL peer takes at most {MAX_MATERIALS}")
        if n_lights > MAX_LIGHTS:
            raise ValueError(f"{n_lights} lights; the GL peer takes at most {MAX_LIGHTS}")

        def put(name, values, dtype, rows, width=1):
            uniform = prog.get(name, None)
            if uniform is None:  # optimized out of this program (e.g. unused by a stage)
                return
            padded = np.zeros((rows, width), dtype)
            values = np.asarray(values, dtype).reshape(-1, width)
            padded[:len(values)] = values
            uniform.write(padded.tobytes())

        # GLSL matrices are column-major: the bytes of M.T in C order are M's columns.
        put("clip_from_world", np.asarray(clip_from_world, np.float64).T, "f4", 4, 4)
        put("eye", eye, "f4", 1, 3)
        put("ambient", ambient, "f4", 1, 3)
        put("n_lights", n_lights, "i4", 1)
        put("light_kind", lights[:, L.LIGHT_KIND], "i4", MAX_LIGHTS)
        put("light_vector", lights[:, L.LIGHT_VECTOR:L.LIGHT_VECTOR + 3], "f4", MAX_LIGHTS, 3)
        put("light_radiance", lights[:, L.LIGHT_RADIANCE:L.LIGHT_RADIANCE + 3], "f4", MAX_LIGHTS,
            3)
        put("m_albedo", materials[:, L.MAT_ALBEDO:L.MAT_ALBEDO + 3], "f4", MAX_MATERIALS, 3)
        put("m_ka", materials[:, L.MAT_KA], "f4", MAX_MATERIALS)
        put("m_kd", materials[:, L.MAT_KD], "f4", MAX_MATERIALS)
        put("m_ks", materials[:, L.MAT_KS], "f4", MAX_MATERIALS)
        put("m_shininess", materials[:, L.MAT_SHININESS], "f4", MAX_MATERIALS)
        put("m_specular", materials[:, L.MAT_SPECULAR:L.MAT_SPECULAR + 3], "f4", MAX_MATERIALS, 3)
        put("m_two_sided", materials[:, L.MAT_TWO_SIDED], "i4", MAX_MATERIALS)

    def render(self, shading, clip_from_world, eye, materials, lights, ambient, background,
               width, height, read=False, color_format="rgba32f", cull=False):
        """Draw the uploaded mesh once; GLFrame. shading: "gouraud" | "phong"; clip_from_world
        (4, 4); eye (3,); materials, lights: kernels/lighting.py's tables; ambient (3,)
        colour * intensity; background linear RGB; cull: GL_CULL_FACE on back faces
        (counter-clockwise is front, as ours). Timed: clear + draw + ctx.finish() (uniforms
        are set before the clock starts); the read-back, if asked for, is timed apart."""
        import moderngl

        if shading not in self._programs:
            raise ValueError(f"shading {shading!r}: the GL peer has {sorted(self._programs)}")
        if not self._vaos:
            raise RuntimeError("upload() a mesh first")
        prog = self._programs[shading]
        self._set_uniforms(prog, clip_from_world, eye, materials, lights, ambient)
        fbo = self._framebuffer(width, height, color_format)
        fbo.use()
        self.ctx.enable(moderngl.DEPTH_TEST)
        if cull:
            self.ctx.enable(moderngl.CULL_FACE)
            self.ctx.front_face = "ccw"
            self.ctx.cull_face = "back"
        else:
            self.ctx.disable(moderngl.CULL_FACE)
        self.ctx.depth_func = "<"
        bg = tuple(float(c) for c in background)
        vao = self._vaos[shading]

        t = time.perf_counter()
        fbo.clear(bg[0], bg[1], bg[2], 0.0, depth=1.0)
        vao.render(moderngl.TRIANGLES)
        self.ctx.finish()
        ms = (time.perf_counter() - t) * 1e3

        if not read:
            return GLFrame(ms, None, None, None)
        t = time.perf_counter()
        dtype = COLOR_FORMATS[color_format]
        raw = fbo.read(components=4, dtype=dtype)
        read_ms = (time.perf_counter() - t) * 1e3
        rgba = np.frombuffer(raw, np.float32 if dtype == "f4" else np.uint8)
        rgba = rgba.reshape(height, width, 4)[::-1]  # GL row 0 is the bottom; ours the top
        if dtype == "f1":
            rgba = rgba.astype(np.float32) / 255.0
        image = np.ascontiguousarray(rgba[..., :3], np.float32)
        return GLFrame(ms, image, rgba[..., 3] > 0.5, read_ms)

    def render_inputs(self, shading, inputs, read=False, color_format="rgba32f", cull=False):
        """render() with a PeerInputs."""
        return self.render(shading, inputs.clip_from_world, inputs.eye, inputs.materials,
                           inputs.lights, inputs.ambient, inputs.background, inputs.width,
                           inputs.height, read=read, color_format=color_format, cull=cull)


# ---- Comparing the peer's image with ours ---------------------------------------------------

def render_ours_with_coverage(scene, world):
    """(image (H, W, 3) float32, covered (H, W) bool, stats) from our renderer. Coverage comes
    from the documented depth output (window depth, 1 = empty), not from pipeline internals, so
    it survives changes to the visibility buffer; asking for it may add work, so time renders
    without it."""
    from gouraud.pipeline import render
    from gouraud.io.scene import with_overrides

    outputs = tuple(dict.fromkeys(tuple(scene.render.outputs) + ("color", "depth")))
    result = render(with_overrides(scene, outputs=outputs, depth_kind="window"), world=world)
    depth = np.asarray(result.extras["depth"])
    return result.image, depth.reshape(depth.shape[:2]) < 1.0, result.stats


def silhouette_mask(*coverages):
    """(H, W) bool: pixels whose 3x3 neighbourhood (clamped at the border) is not uniformly
    covered or uniformly empty in at least one of the (H, W) bool coverage masks."""
    out = None
    for covered in coverages:
        c = np.pad(np.asarray(covered, bool), 1, mode="edge")
        h, w = covered.shape
        windows = [c[dy:dy + h, dx:dx + w] for dy in range(3) for dx in range(3)]
        mixed = np.logical_or.reduce(windows) & ~np.logical_and.reduce(windows)
        out = mixed if out is None else out | mixed
    return out


def interior_mask(covered_a, covered_b):
    """Pixels covered in both images and on no silhouette of either: where the two renderers
    must agree up to shading precision."""
    return covered_a & covered_b & ~silhouette_mask(covered_a, covered_b)


def coverage_mismatch_off_silhouette(covered_a, covered_b):
    """Number of pixels whose coverage differs between the two masks and that lie on no
    silhouette of either (must be 0 when both renderers rasterize the same geometry)."""
    return int(((covered_a != covered_b) & ~silhouette_mask(covered_a, covered_b)).sum())


def masked_psnr(a, b, mask, peak=1.0):
    """PSNR in dB (peak 1 = display white, as gouraud.metrics.psnr) of (H, W, 3) images over
    the mask's pixels; inf for identical pixels, nan for an empty mask."""
    from gouraud.metrics import rmse

    e = rmse(a, b, mask)
    if not np.isfinite(e):
        return float("nan")
    if e == 0.0:
        return float("inf")
    return float(20.0 * np.log10(peak / e))
