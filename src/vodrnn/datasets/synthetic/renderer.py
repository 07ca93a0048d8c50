"""Offscreen rasterisation with moderngl on a headless EGL context.

Two passes.  The scene pass draws textured triangles with an ideal pinhole camera
(the TRUE intrinsics) into a float image slightly larger than the output, so that
lens distortion and blur can look beyond the frame edge.  The post pass maps each
output pixel through the radial distortion, averages the scene along the image
motion during the exposure (from the camera depth that the scene pass stores next
to the luminance, and the camera's velocity),
applies gain and vignetting, adds sensor noise (a counter-based hash of seed,
frame and pixel, so it is reproducible) and quantises to 8 bits.

Pixel convention: OpenCV/KITTI, pixel (u, v) = (column, row) with integer
coordinates at pixel centres; row 0 is the top image row.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vodrnn.datasets.synthetic.world import VERTEX_FLOATS
from vodrnn.errors import InputError
from vodrnn.geometry import inverse_pose

#: The Debian/Ubuntu packages that provide headless EGL rendering with Mesa.
INSTALL_COMMAND = "apt-get install -y libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri"


class RendererUnavailableError(InputError):
    """No EGL/OpenGL library: the message is one line with the install command."""


def create_context():
    """A headless moderngl context (EGL), or :class:`RendererUnavailableError`."""
    import moderngl

    try:
        return moderngl.create_standalone_context(backend="egl")
    except Exception as exc:  # moderngl/glcontext raise plain Exceptions for missing libraries
        reason = " ".join(str(exc).split())
        raise RendererUnavailableError(
            f"no EGL/OpenGL library found ({reason}); install it with: {INSTALL_COMMAND}") from None


def require_renderer() -> None:
    """Check that a headless GL context can be made; raise :class:`RendererUnavailableError` if not."""
    create_context().release()


_SCENE_VS = """
#version 330
uniform mat4 mvp;
in vec3 in_pos; in vec2 in_uv; in float in_layer; in float in_shade;
out vec2 uv; flat out float layer; out float shade; out float depth_m;
void main() {
    gl_Position = mvp * vec4(in_pos, 1.0);
    uv = in_uv; layer = in_layer; shade = in_shade;
    depth_m = gl_Position.w;  // the projection puts the camera depth Z [m] in w
}
"""
_SCENE_FS = """
#version 330
uniform sampler2DArray tex;  // with a negative LOD bias (set on the texture, see _set_lod_bias)
uniform float haze_per_m;   // extinction of aerial perspective [1/m] (0 = clear air)
uniform float sky;          // luminance of the sky, which the haze tends to
in vec2 uv; flat in float layer; in float shade; in float depth_m;
layout(location = 0) out vec2 lum_depth;  // luminance, camera depth Z [m] (for the motion blur)
void main() {
    vec2 t = texture(tex, vec3(uv, layer)).rg;
#if CUTOUT
    if (t.g < 0.5) discard;
#endif
#if HAZE
    lum_depth = vec2(mix(sky, t.r * shade, exp(-haze_per_m * depth_m)), depth_m);
#else
    lum_depth = vec2(t.r * shade, depth_m);
#endif
}
"""
_POST_VS = """
#version 330
in vec2 in_xy;
void main() { gl_Position = vec4(in_xy, 0.0, 1.0); }
"""
_POST_FS = """
#version 330
// Compiled per camera with DISTORT (0/1), MAX_TAPS (>= 1) and NOISE (0/1) defined before this.
uniform sampler2D scene;
uniform sampler2D ideal;    // normalised pinhole coordinates of each output pixel (undistorted)
uniform vec4 intr;          // fx, fy, cx, cy of the true camera (output pixels)
uniform vec2 pad;           // scene image margin [px]
uniform vec2 scene_size;    // scene image size [px]
uniform vec3 vel;           // camera linear velocity in the camera frame [m/s]
uniform vec3 omega;         // camera angular velocity in the camera frame [rad/s]
uniform float t_exp;        // exposure time [s]
uniform float gain;
uniform float vignetting;
uniform float corner2;      // squared distance principal point -> farthest corner [px^2]
uniform vec2 noise;         // read noise [DN], shot-noise variance per DN
uniform uint noise_key;     // frame_key(seed, frame): the noise is a function of key and pixel
layout(location = 0) out float lum;

uint pcg(uint v) {
    uint state = v * 747796405u + 2891336453u;
    uint word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}
vec2 tc(vec2 p) { return (p + pad + 0.5) / scene_size; }

void main() {
    vec2 px = gl_FragCoord.xy - 0.5;
#if DISTORT
    vec2 xu = texelFetch(ideal, ivec2(gl_FragCoord.xy), 0).xy;
#else
    vec2 xu = (px - intr.zw) / intr.xy;
#endif
    vec2 pu = xu * intr.xy + intr.zw;
#if MAX_TAPS > 1
    // Average the scene along the image path of this pixel's point during the exposure.
    float Z = texelFetch(scene, ivec2(pu + pad + 0.5), 0).g;
    vec3 X = vec3(xu * Z, Z);
    vec3 dX = -vel - cross(omega, X);
    vec3 Xa = X - 0.5 * t_exp * dX, Xb = X + 0.5 * t_exp * dX;
    vec2 pa = Xa.xy / Xa.z * intr.xy + intr.zw, pb = Xb.xy / Xb.z * intr.xy + intr.zw;
    // Samples at the midpoints of equal parts of the path (a box filter over the exposure): one per
    // half pixel of path, at most MAX_TAPS (most of a frame moves less than a pixel in 2 ms).
    int taps = clamp(int(ceil(2.0 * distance(pa, pb))), 1, MAX_TAPS);
    float c = 0.0;
    for (int i = 0; i < MAX_TAPS; i++) {
        if (i >= taps) break;
        c += texture(scene, tc(mix(pa, pb, (float(i) + 0.5) / float(taps)))).r;
    }
    c /= float(taps);
#else
    float c = texture(scene, tc(pu)).r;
#endif
    vec2 q = px - intr.zw;
    float dn = 255.0 * c * gain * (1.0 - vignetting * dot(q, q) / corner2);
#if NOISE
    // Unit normal deviate, approximated by the sum of the four bytes of one hash (Irwin-Hall, n = 4).
    uvec2 ip = uvec2(gl_FragCoord.xy);
    uint h = pcg((ip.x + (ip.y << 16u)) ^ noise_key);
    float gauss = (float((h & 255u) + ((h >> 8u) & 255u) + ((h >> 16u) & 255u) + (h >> 24u)) - 510.0) / 147.8;
    dn += sqrt(noise.x * noise.x + noise.y * max(dn, 0.0)) * gauss;
#endif
    lum = dn / 255.0;   // the R8 target rounds to the nearest DN and saturates
}
"""


def _pcg(v: int) -> int:
    """The PCG hash of the post shader, on 32-bit unsigned integers."""
    state = (v * 747796405 + 2891336453) & 0xFFFFFFFF
    word = (((state >> ((state >> 28) + 4)) ^ state) * 277803737) & 0xFFFFFFFF
    return ((word >> 22) ^ word) & 0xFFFFFFFF


def frame_key(seed: int, frame: int) -> int:
    """32-bit key of the sensor noise of ``frame`` under ``seed`` (distinct frames, distinct noise)."""
    return _pcg((seed & 0xFFFFFFFF) ^ _pcg(frame & 0xFFFFFFFF))


def undistorted_coordinates(K: NDArray[np.float64], width: int, height: int, k1: float,
                            k2: float) -> NDArray[np.float32]:
    """Normalised pinhole coordinates (h, w, 2) seen by each pixel of a camera with radial k1, k2.

    Inverts x_d = x_u (1 + k1 r^2 + k2 r^4) (OpenCV's radial model) by fixed-point iteration
    (at most 20 steps; it stops where a step no longer changes any value).
    """
    xd = np.broadcast_to((np.arange(width, dtype=np.float64) - K[0, 2]) / K[0, 0], (height, width))
    yd = np.broadcast_to(((np.arange(height, dtype=np.float64) - K[1, 2]) / K[1, 1])[:, None], (height, width))
    xu, yu = xd, yd
    for _ in range(20):
        r2 = xu * xu + yu * yu
        scale = 1.0 + k1 * r2 + k2 * r2 ** 2
        x_next, y_next = xd / scale, yd / scale
        if np.array_equal(x_next, xu) and np.array_equal(y_next, yu):
            break
        xu, yu = x_next, y_next
    return np.stack([xu, yu], axis=-1).astype(np.float32)


@dataclass(frozen=True)
class TrueCamera:
    """The camera that forms the images: pinhole ``K`` (3, 3) [px], radial k1, k2, size (w, h) [px]."""

    K: NDArray[np.float64]
    width: int
    height: int
    k1: float = 0.0
    k2: float = 0.0


#: Largest side [px] of the scene image (the frame and its margin on each side) the renderer
#: draws: within the texture and framebuffer limits of Mesa's llvmpipe (16384) and of the
#: common GPU drivers (8192 or more; OpenGL 3.3 itself promises only 1024).
MAX_SCENE_SIDE = 8192


def scene_margin(camera: TrueCamera) -> int:
    """How far [px] beyond the frame the lens distortion (at the frame's corners) and the blur
    may look: the margin of the scene image on each side."""
    corners = np.array([[0, 0], [camera.width, camera.height], [0, camera.height], [camera.width, 0]])
    x = (corners - camera.K[:2, 2]) / np.diag(camera.K)[:2]
    r2 = np.sum(x ** 2, axis=1)
    shift = np.max(np.abs(camera.k1 * r2 + camera.k2 * r2 ** 2) * np.sqrt(r2)) * camera.K[0, 0]
    return int(np.ceil(shift)) + 8


#: Longest focal length [px] the renderer takes: a field of view of about 0.02 deg across
#: 4096 px (longer is a unit mistake, not a lens).
MAX_FOCAL_PX = 1e7


def check_camera(camera: TrueCamera) -> None:
    """InputError when ``camera`` cannot form an image: a focal length outside 1 to
    :data:`MAX_FOCAL_PX` px, or a scene image (the frame and the margin its distortion needs)
    beyond :data:`MAX_SCENE_SIDE`: a field of view so wide (a short focal length, a frame far off
    the principal point) that the radial distortion polynomial runs away at the corners.  (A
    principal point outside the frame is an off-centre crop of a wider camera, which it allows.)"""
    fx, fy = np.diag(camera.K)[:2]
    if not (1.0 <= fx <= MAX_FOCAL_PX and 1.0 <= fy <= MAX_FOCAL_PX):
        raise InputError(f"the rendering camera's focal length ({fx:g}, {fy:g}) px is outside 1 to "
                         f"{MAX_FOCAL_PX:g} px (the intrinsics times the nuisances' focal_scale)")
    pad = scene_margin(camera)
    side = max(camera.width, camera.height) + 2 * pad
    if side > MAX_SCENE_SIDE:
        raise InputError(f"a {camera.width}x{camera.height} px image with focal length {camera.K[0, 0]:g} px "
                         f"needs a {pad} px margin for the lens distortion at its corners: a scene of {side} px, "
                         f"above the renderer's {MAX_SCENE_SIDE}; give a smaller image (--size) or a longer "
                         "focal length (--intrinsics)")


@dataclass(frozen=True)
class Exposure:
    """Per-frame exposure: camera velocities in the camera frame [m/s, rad/s], exposure time [s],
    gain, vignetting, sensor noise (read noise [DN], shot-noise variance per DN) and the noise key."""

    velocity: NDArray[np.float64]
    omega: NDArray[np.float64]
    time_s: float = 0.0
    gain: float = 1.0
    vignetting: float = 0.0
    read_noise_dn: float = 0.0
    shot_noise: float = 0.0
    noise_key: tuple[int, int] = (0, 0)


def gl_projection(K: NDArray[np.float64], width: int, height: int, near: float,
                  far: float) -> NDArray[np.float64]:
    """4x4 clip matrix for camera coordinates (x right, y down, z forward) and OpenCV pixels.

    Window row v holds image row v (no flip), and the OpenCV pixel centre (u, v)
    lands on the GL pixel centre (u + 0.5, v + 0.5).
    """
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    return np.array([
        [2 * fx / width, 0.0, (2 * cx + 1) / width - 1, 0.0],
        [0.0, 2 * fy / height, (2 * cy + 1) / height - 1, 0.0],
        [0.0, 0.0, (far + near) / (far - near), -2 * far * near / (far - near)],
        [0.0, 0.0, 1.0, 0.0],
    ])


_GL_TEXTURE_2D_ARRAY, _GL_TEXTURE_LOD_BIAS = 0x8C1A, 0x8501


def _set_lod_bias(texture, bias: float) -> None:
    """Set a texture array's LOD bias (``GL_TEXTURE_LOD_BIAS``), which moderngl does not expose.

    The same bias given to ``texture()`` in the shader gives the same image (to the bit on the
    frames compared), but llvmpipe's scene pass then takes about 16 % more time.
    """
    import ctypes
    import ctypes.util

    egl = ctypes.CDLL(ctypes.util.find_library("EGL"))
    egl.eglGetProcAddress.restype = ctypes.c_void_p
    egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
    address = egl.eglGetProcAddress(b"glTexParameterf")
    if not address:
        raise RendererUnavailableError(f"the EGL library has no glTexParameterf; install Mesa: {INSTALL_COMMAND}")
    texture.use(0)  # binds it to GL_TEXTURE_2D_ARRAY of unit 0, which glTexParameterf then sets
    ctypes.CFUNCTYPE(None, ctypes.c_uint, ctypes.c_uint, ctypes.c_float)(address)(
        _GL_TEXTURE_2D_ARRAY, _GL_TEXTURE_LOD_BIAS, bias)


class Mesh:
    """Triangles uploaded to the GPU (vertex rows as in :mod:`.world`).

    A ``cutout`` mesh is drawn with alpha testing (foliage), after the opaque ones:
    alpha testing disables early depth rejection, so it is kept to the few
    triangles that need it.
    """

    def __init__(self, ctx, program, vertices: NDArray[np.float32], reserve: int = 0,
                 cutout: bool = False) -> None:
        self.cutout = cutout
        data = np.ascontiguousarray(vertices, dtype=np.float32).tobytes()
        if reserve or not data:  # GL buffers cannot be empty
            self.vbo = ctx.buffer(reserve=max(reserve, len(data), 4 * VERTEX_FLOATS), dynamic=True)
            self.vbo.write(data)
        else:
            self.vbo = ctx.buffer(data)
        self.vao = ctx.vertex_array(program, [(self.vbo, "3f 2f 1f 1f", "in_pos", "in_uv",
                                               "in_layer", "in_shade")])
        self.count = len(data) // (4 * VERTEX_FLOATS)  # vertices

    def release(self) -> None:
        """Free the mesh's GPU buffers (its vertex array and vertex buffer)."""
        self.vao.release()
        self.vbo.release()


class Renderer:
    """Renders meshes seen from a pose T_wc through the true camera.

    Parameters
    ----------
    camera : TrueCamera
    textures : (L, S, S, 2) uint8 texture layers (luminance, alpha).
    near, far : clip distances [m].
    sky : luminance of the background in [0, 1].
    lod_bias : mipmap level bias (negative = sharper, more aliasing).
    max_taps : most samples along the motion-blur path (1 = no blur).
    noise : compile the sensor-noise code.
    haze_m : distance [m] over which haze lowers contrast by 1/e (0 = clear air).
    cull : skip the triangles seen from behind (see :mod:`.world`: the side the front faces
        hide); False draws both sides of everything, which gives the same image more slowly
        (the attribute of that name may be changed between frames).
    """

    def __init__(self, camera: TrueCamera, textures: NDArray[np.uint8], near: float = 0.3,
                 far: float = 400.0, sky: float = 0.85, lod_bias: float = -0.5,
                 max_taps: int = 1, noise: bool = False, haze_m: float = 0.0, cull: bool = True) -> None:
        import moderngl

        self.camera, self.near, self.far, self.sky, self.cull = camera, near, far, sky, cull
        self.ctx = create_context()
        ctx = self.ctx
        # A triangle wound counter-clockwise seen from its visible side is clockwise in the window,
        # whose rows run down the image (see gl_projection).
        ctx.front_face, ctx.cull_face = "cw", "back"
        check_camera(camera)
        self.pad = scene_margin(camera)
        self.scene_size = (camera.width + 2 * self.pad, camera.height + 2 * self.pad)
        corners = np.array([[0, 0], [camera.width, camera.height], [0, camera.height], [camera.width, 0]])
        Kp = camera.K.copy()
        Kp[:2, 2] += self.pad
        self.projection = gl_projection(Kp, *self.scene_size, near, far)

        # Clear air (haze_m = 0) compiles the aerial perspective out of the per-fragment work.
        self.scene_progs = {cut: ctx.program(vertex_shader=_SCENE_VS, fragment_shader=_SCENE_FS.replace(
            "#version 330\n", f"#version 330\n#define CUTOUT {int(cut)}\n#define HAZE {int(haze_m > 0)}\n", 1))
            for cut in (False, True)}
        distort = camera.k1 != 0.0 or camera.k2 != 0.0
        defines = f"#define DISTORT {int(distort)}\n#define MAX_TAPS {max(int(max_taps), 1)}\n" \
                  f"#define NOISE {int(noise)}\n"
        self.post_prog = ctx.program(vertex_shader=_POST_VS,
                                     fragment_shader=_POST_FS.replace("#version 330\n", "#version 330\n" + defines, 1))
        n_layers, size = textures.shape[0], textures.shape[1]
        self.textures = ctx.texture_array((size, size, n_layers), 2,
                                          np.ascontiguousarray(textures).tobytes())
        self.textures.build_mipmaps()
        self.textures.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
        _set_lod_bias(self.textures, lod_bias)
        self.color = ctx.texture(self.scene_size, 2, dtype="f2")
        self.color.repeat_x = self.color.repeat_y = False
        self.scene_fbo = ctx.framebuffer([self.color], ctx.depth_renderbuffer(self.scene_size))
        self.out = ctx.renderbuffer((camera.width, camera.height), 1, dtype="f1")
        self.out_fbo = ctx.framebuffer([self.out])
        tri = np.array([[-1, -1], [3, -1], [-1, 3]], np.float32)
        self.post_vbo = ctx.buffer(tri.tobytes())
        self.post_vao = ctx.vertex_array(self.post_prog, [(self.post_vbo, "2f", "in_xy")])

        for prog in self.scene_progs.values():
            prog["tex"].value = 0
            if haze_m > 0:
                prog["sky"].value = sky
                prog["haze_per_m"].value = 1.0 / haze_m
        self.ideal = ctx.texture((camera.width, camera.height), 2, undistorted_coordinates(
            camera.K, camera.width, camera.height, camera.k1, camera.k2).tobytes(), dtype="f4")
        self.ideal.filter = (moderngl.NEAREST, moderngl.NEAREST)
        K = camera.K
        uniforms = {"scene": 0, "ideal": 2, "intr": (K[0, 0], K[1, 1], K[0, 2], K[1, 2]),
                    "pad": (self.pad, self.pad), "scene_size": self.scene_size,
                    "corner2": float(np.max(np.sum((corners - K[:2, 2]) ** 2, axis=1)))}
        for name, value in uniforms.items():
            self._set(name, value)

    def _set(self, name: str, value: object) -> None:
        """Set a post-pass uniform if the compiled variant uses it (unused ones are optimised away)."""
        if name in self.post_prog:
            self.post_prog[name].value = value

    def mesh(self, vertices: NDArray[np.float32], reserve: int = 0, cutout: bool = False) -> Mesh:
        """Upload vertices; ``reserve`` [bytes] makes a dynamic buffer for :meth:`update`."""
        return Mesh(self.ctx, self.scene_progs[cutout], vertices, reserve, cutout)

    def update(self, mesh: Mesh, vertices: NDArray[np.float32]) -> Mesh:
        """Rewrite a dynamic mesh (grows the buffer if needed)."""
        data = np.ascontiguousarray(vertices, dtype=np.float32).tobytes()
        if len(data) > mesh.vbo.size:
            mesh.release()
            return self.mesh(vertices, reserve=2 * len(data), cutout=mesh.cutout)
        if data:
            mesh.vbo.write(data)
        mesh.count = len(vertices)
        return mesh

    def render(self, T_wc: NDArray[np.float64], meshes: list[Mesh], exposure: Exposure) -> NDArray[np.uint8]:
        """Image (h, w) uint8 seen from pose ``T_wc`` (with the exposure's blur, gain and noise)."""
        import moderngl

        ctx = self.ctx
        mvp = self.projection @ inverse_pose(T_wc)
        self.scene_fbo.use()
        scene_flags = moderngl.DEPTH_TEST | (moderngl.CULL_FACE if self.cull else 0)
        ctx.enable(scene_flags)
        self.scene_fbo.clear(self.sky, self.far, 0.0, 1.0, depth=1.0)
        mvp_bytes = mvp.T.astype(np.float32).tobytes()
        for prog in self.scene_progs.values():
            prog["mvp"].write(mvp_bytes)
        self.textures.use(0)
        # Opaque first, in the caller's (near-to-far) order, so that depth testing rejects early.
        for m in sorted(meshes, key=lambda m: m.cutout):
            if m.count:
                m.vao.render(moderngl.TRIANGLES, vertices=m.count)
        ctx.disable(scene_flags)
        self.out_fbo.use()
        self.color.use(0)
        self.ideal.use(2)
        for name, value in (("vel", tuple(map(float, exposure.velocity))),
                            ("omega", tuple(map(float, exposure.omega))),
                            ("t_exp", float(exposure.time_s)), ("gain", float(exposure.gain)),
                            ("vignetting", float(exposure.vignetting)),
                            ("noise", (float(exposure.read_noise_dn), float(exposure.shot_noise))),
                            ("noise_key", frame_key(*exposure.noise_key))):
            self._set(name, value)
        self.post_vao.render(moderngl.TRIANGLES, vertices=3)
        data = self.out_fbo.read(components=1, dtype="f1")
        return np.frombuffer(data, np.uint8).reshape(self.camera.height, self.camera.width).copy()

    def close(self) -> None:
        """Release the OpenGL context and everything made in it."""
        self.ctx.release()
