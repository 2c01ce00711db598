"""Offscreen rendering of the character: an EGL context from pyrender's platform layer (Mesa
llvmpipe here, a GPU where present), our own small draw pass (one draw call per material,
three-point lighting, a camera framed on the face), morph weights applied on the CPU and only
the vertices the targets move re-uploaded each frame.

Why not pyrender's scene renderer: on two CPU cores it drew 5-7 frames/s at 1280x720, most of
it in its per-fragment PBR shader and 4x multisampling; this pass draws about 50 (see
``benchmarks/render.py``). Frames are RGB uint8 arrays, top row first.
"""

from __future__ import annotations

import ctypes
import functools
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from importlib import resources

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np  # noqa: E402

np.infty = np.inf  # pyrender 0.1.45 still uses the alias numpy 2 removed

from lipsync_core import rotations  # noqa: E402
from stimuli.character import (  # noqa: E402
    PIVOTS,
    TARGETS,
    Character,
    by_material,
    normal_sums,
)

BACKGROUND = (0.17, 0.18, 0.21)
AMBIENT = (0.18, 0.17, 0.17)
#: (direction towards the light, intensity, colour): key, fill, rim.
LIGHTS = (((0.6, 0.35, 1.0), 3.2, (1.0, 0.96, 0.9)),
          ((-0.8, 0.1, 0.8), 1.2, (0.85, 0.9, 1.0)),
          ((0.0, 0.6, -1.0), 2.5, (1.0, 1.0, 1.0)))
#: Rougher than this, a material's broad highlight is lit per vertex (skin, hair: most pixels);
#: smoother (lips, teeth, tongue, eyes), per fragment.
GLOSSY_BELOW = 0.52
#: Inside the mouth: (z with the least light, z with all of it, the least light), metres.
MOUTH_SHADE = (0.045, 0.08, 0.22)
_INSIDE = ("cavity", "teeth", "tongue")
FOV_Y = 24.0  # degrees
# Big occluders first, so the rasterizer's early depth test skips what they hide (the hair
# before the scalp it covers).
_DRAW_ORDER = ("hair", "skin", "lips", "sclera", "iris", "brows", "teeth", "tongue", "cavity")


@functools.cache
def _views_toml() -> dict[str, dict]:
    import tomllib

    return tomllib.loads(resources.files("stimuli").joinpath("views.toml").read_text())["views"]


def views() -> dict[str, dict]:
    """The named camera views (``stimuli/views.toml``): name -> distance (m), yaw (rad),
    target (m) and doc."""
    return {name: dict(v) for name, v in _views_toml().items()}


def camera(view: str) -> dict:
    """The `FaceRenderer` keyword arguments of view ``view``; KeyError names the views."""
    all_views = views()
    if view not in all_views:
        raise KeyError(f"no view {view!r}; views are {', '.join(all_views)}")
    v = all_views[view]
    return {"distance": float(v["distance"]), "yaw": float(v.get("yaw", 0.0)),
            "target": tuple(float(c) for c in v["target"])}


def look_at(eye, target, up=(0, 1, 0)) -> np.ndarray:
    """Camera-to-world matrix (4 x 4) of a camera at ``eye`` looking at ``target`` (metres)."""
    eye, target, up = (np.asarray(a, float) for a in (eye, target, up))
    f = target - eye
    f /= np.linalg.norm(f)
    s = np.cross(f, up)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = s, u, -f, eye
    return m


def perspective(fov_y: float, aspect: float, near: float = 0.02, far: float = 5.0) -> np.ndarray:
    """OpenGL projection matrix; ``fov_y`` in degrees."""
    f = 1.0 / np.tan(np.radians(fov_y) / 2)
    return np.array([[f / aspect, 0, 0, 0], [0, f, 0, 0],
                     [0, 0, (far + near) / (near - far), 2 * far * near / (near - far)],
                     [0, 0, -1, 0]])


_CONTEXT = None


def _context():
    """The process's one EGL context (several in one process fail to make themselves current
    with Mesa), current on return."""
    global _CONTEXT
    if _CONTEXT is None:
        from pyrender.platforms.egl import EGLPlatform

        _CONTEXT = EGLPlatform(16, 16)
        _CONTEXT.init_context()
    _CONTEXT.make_current()
    return _CONTEXT


def _shader(gl, kind, name: str) -> int:
    src = resources.files("stimuli").joinpath(f"shaders/{name}").read_text()
    s = gl.glCreateShader(kind)
    gl.glShaderSource(s, src)
    gl.glCompileShader(s)
    if not gl.glGetShaderiv(s, gl.GL_COMPILE_STATUS):
        raise RuntimeError(f"{name}: {gl.glGetShaderInfoLog(s).decode(errors='replace')}")
    return s


def _program(gl, fragment: str, vertex: str = "face.vert") -> int:
    prog = gl.glCreateProgram()
    shaders = (_shader(gl, gl.GL_VERTEX_SHADER, vertex), _shader(gl, gl.GL_FRAGMENT_SHADER, fragment))
    for s in shaders:
        gl.glAttachShader(prog, s)
    gl.glLinkProgram(prog)
    for s in shaders:
        gl.glDeleteShader(s)
    if not gl.glGetProgramiv(prog, gl.GL_LINK_STATUS):
        raise RuntimeError(f"{fragment}: {gl.glGetProgramInfoLog(prog).decode(errors='replace')}")
    return prog


@dataclass
class _Group:
    """The parts of one material, merged: one vertex buffer, one draw call."""

    material: str
    vertices: np.ndarray  # rest positions (n x 3), float64
    normals: np.ndarray  # rest normals (n x 3)
    faces: np.ndarray  # (m x 3)
    rest: np.ndarray  # the vertex buffer at rest: (n x 6) float32, position then normal
    names: list[str]  # targets that move this group
    deltas: np.ndarray  # (len(names) x 3 len(moved)): each target's deltas of the moved vertices
    ring_vertices: np.ndarray  # the vertices of every face touching a moved vertex's face
    ring_faces: np.ndarray  # those faces, indices local to ``ring_vertices``
    moved_local: np.ndarray  # where the moved vertices are in ``ring_vertices``
    ring: np.ndarray  # vertices whose normal a move can change (moved ones and their neighbours)
    ring_local: np.ndarray  # where the ``ring`` vertices are in ``ring_vertices``
    node: str = "head"  # which node's turn moves it (`stimuli.character.PIVOTS`)
    vao: int = 0
    vbo: int = 0
    ebo: int = 0

    @property
    def moves(self) -> bool:
        return len(self.names) > 0


def _groups(character: Character) -> list[_Group]:
    order = {m: k for k, m in enumerate(_DRAW_ORDER)}
    out = []
    for mesh in sorted(by_material(character, nodes=True), key=lambda m: order.get(m.material, len(order))):
        v, f = mesh.vertices, mesh.faces
        names = [name for name in TARGETS if np.any(mesh.deltas[name])]
        moved = np.flatnonzero(np.any([np.any(mesh.deltas[k] != 0, axis=1) for k in names], axis=0)) \
            if names else np.zeros(0, int)
        deltas = np.stack([mesh.deltas[k][moved].reshape(-1) for k in names]) if names else np.zeros((0, 0))
        is_moved = np.zeros(len(v), bool)
        is_moved[moved] = True
        ring = np.unique(f[is_moved[f].any(axis=1)])
        in_ring = np.zeros(len(v), bool)
        in_ring[ring] = True
        ring_vertices, local = np.unique(f[in_ring[f].any(axis=1)], return_inverse=True)
        rest = np.ascontiguousarray(np.hstack([v, mesh.normals]), dtype=np.float32)
        out.append(_Group(mesh.material, v, mesh.normals, f, rest, names, deltas, ring_vertices,
                          local.reshape(-1, 3), np.searchsorted(ring_vertices, moved), ring,
                          np.searchsorted(ring_vertices, ring), mesh.node))
    return out


def _about(pivot: np.ndarray, turn: np.ndarray) -> np.ndarray:
    """The 4 x 4 transform turning by ``turn`` (3 x 3) about ``pivot`` (m)."""
    m = np.eye(4)
    m[:3, :3] = turn
    m[:3, 3] = pivot - turn @ pivot
    return m


def node_transforms(pose: dict[str, float],
                    pivots: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """Node name -> its 4 x 4 transform for a pose's rotation channels (rig names, degrees;
    absent ones 0): the head turns about the top of the neck, each eye about its centre inside
    the turned head, the neck stays."""
    pivots = PIVOTS if pivots is None else pivots
    head = _about(pivots["head"], rotations.matrices(
        *(pose.get(n, 0.0) for n in rotations.PARTS["head"]))[0])
    gaze = rotations.matrices(pose.get("eye_yaw", 0.0), pose.get("eye_pitch", 0.0))[0]
    return {"head": head, "neck": np.eye(4),
            "eye_l": head @ _about(pivots["eye_l"], gaze), "eye_r": head @ _about(pivots["eye_r"], gaze)}


class OffscreenRenderer:
    """What the renderers share: offscreen framebuffers of ``width`` x ``height`` (``msaa``
    samples, resolved into a plain one to read), reading a frame back, and pipelined frames.
    A subclass gives ``_pose(weights) -> posed`` (pure numpy) and ``_draw(posed)``."""

    width: int
    height: int
    msaa: int = 0

    def _framebuffers(self) -> None:
        GL = self.gl
        w, h, s = self.width, self.height, self.msaa

        def fbo(samples):
            fb = GL.glGenFramebuffers(1)
            GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, fb)
            rbs = GL.glGenRenderbuffers(2)
            for rb, fmt, attach in zip(rbs, (GL.GL_RGBA8, GL.GL_DEPTH_COMPONENT24),
                                       (GL.GL_COLOR_ATTACHMENT0, GL.GL_DEPTH_ATTACHMENT), strict=True):
                GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, rb)
                if samples:
                    GL.glRenderbufferStorageMultisample(GL.GL_RENDERBUFFER, samples, fmt, w, h)
                else:
                    GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, fmt, w, h)
                GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, attach, GL.GL_RENDERBUFFER, rb)
            if GL.glCheckFramebufferStatus(GL.GL_FRAMEBUFFER) != GL.GL_FRAMEBUFFER_COMPLETE:
                raise RuntimeError(f"offscreen framebuffer {w}x{h} (msaa {samples}) is incomplete")
            return fb, list(rbs)

        self._draw_fb, self._rbs = fbo(s)
        self._read_fb = self._draw_fb
        if s:
            self._read_fb, more = fbo(0)
            self._rbs += more

    def _begin_frame(self, uploads: list[tuple[int, int, np.ndarray]]) -> None:
        """Upload (buffer, byte offset, data) of each posed part, then bind and clear the frame:
        depth test and back-face culling on."""
        GL = self.gl
        _context()
        for vbo, offset, data in uploads:
            GL.glBindBuffer(GL.GL_ARRAY_BUFFER, vbo)
            GL.glBufferSubData(GL.GL_ARRAY_BUFFER, offset, data.nbytes, data)
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self._draw_fb)
        GL.glViewport(0, 0, self.width, self.height)
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glEnable(GL.GL_CULL_FACE)
        GL.glFrontFace(GL.GL_CW)  # the projection flips y, which flips the winding
        GL.glClearColor(*BACKGROUND, 1.0)
        GL.glClear(GL.GL_COLOR_BUFFER_BIT | GL.GL_DEPTH_BUFFER_BIT)

    def _read(self) -> np.ndarray:
        """The drawn frame (waits for the rasterizer), a new array."""
        GL = self.gl
        _context()
        frame = np.empty((self.height, self.width, 3), np.uint8)
        GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self._read_fb)
        GL.glPixelStorei(GL.GL_PACK_ALIGNMENT, 1)
        GL.glReadPixels(0, 0, self.width, self.height, GL.GL_RGB, GL.GL_UNSIGNED_BYTE, frame)
        return frame

    def render(self, weights: dict[str, float]) -> np.ndarray:
        """One frame with the morph target ``weights`` (name -> 0..1; our head also takes the
        rig's rotation channels, degrees, by name); unknown names are ignored."""
        self._draw(self._pose(weights))
        return self._read()

    def frames(self, weights: Iterable[dict[str, float]]) -> Iterator[np.ndarray]:
        """The frames of a sequence of weights, as `render` would give them one by one, with
        the next frame's posing (and whatever produces ``weights``) overlapping the
        rasterizer's drawing of the current one."""
        drawn = False
        for w in weights:
            uploads = self._pose(w)
            if drawn:
                yield self._read()
            self._draw(uploads)
            drawn = True
        if drawn:
            yield self._read()



class FaceRenderer(OffscreenRenderer):
    """Renders ``character`` posed by target weights to RGB frames (height x width x 3, uint8).

    ``distance`` (m) and ``yaw`` (rad, + turns the camera to the character's left) place the
    camera around ``target`` (m), each from the ``face`` view (`camera`) unless given; ``msaa``
    is 0 or a multisample count (4 smooths the edges at about twice the cost on a CPU
    rasterizer); ``colors`` overrides materials' base colours (linear RGB), e.g. to mark one
    part in a frame."""

    def __init__(self, character: Character, width: int = 1280, height: int = 720,
                 distance: float | None = None, yaw: float | None = None, target=None, msaa: int = 0,
                 colors: dict[str, tuple[float, float, float]] | None = None):
        from OpenGL import GL

        self.gl = GL
        self.width, self.height, self.msaa = int(width), int(height), int(msaa)
        self.colors = dict(colors or {})
        self.material_table = character.materials
        self.pivots = character.pivots
        unknown = set(self.colors) - set(self.material_table)
        if unknown:
            raise ValueError(f"colors: no material {sorted(unknown)}; "
                             f"materials are {sorted(self.material_table)}")
        _context()
        self.programs = {"matte": _program(GL, "matte.frag"), "glossy": _program(GL, "glossy.frag")}
        self._locations: dict[tuple[int, str], int] = {}
        self.groups = _groups(character)
        self._weights: tuple | None = None
        self._create_buffers()
        self._framebuffers()
        face = camera("face")
        distance = face["distance"] if distance is None else float(distance)
        yaw = face["yaw"] if yaw is None else float(yaw)
        target = np.asarray(face["target"] if target is None else target, dtype=float)
        eye = target + distance * np.array([np.sin(yaw), 0.05, np.cos(yaw)])
        proj = perspective(FOV_Y, self.width / self.height)
        proj[1] *= -1  # draw upside down, so the rows read back top row first
        self._view_projection = (proj @ np.linalg.inv(look_at(eye, target))).astype(np.float32)
        self._eye = eye.astype(np.float32)
        self._set_constant_uniforms()
        self._materials = [self._material_uniforms(g.material) for g in self.groups]

    # --- set-up ---------------------------------------------------------------------------

    def _create_buffers(self) -> None:
        GL = self.gl
        for g in self.groups:
            g.vao = GL.glGenVertexArrays(1)
            GL.glBindVertexArray(g.vao)
            g.vbo = GL.glGenBuffers(1)
            GL.glBindBuffer(GL.GL_ARRAY_BUFFER, g.vbo)
            GL.glBufferData(GL.GL_ARRAY_BUFFER, g.rest.nbytes, g.rest,
                            GL.GL_DYNAMIC_DRAW if g.moves else GL.GL_STATIC_DRAW)
            for loc in (0, 1):
                GL.glVertexAttribPointer(loc, 3, GL.GL_FLOAT, False, 24, ctypes.c_void_p(12 * loc))
                GL.glEnableVertexAttribArray(loc)
            g.ebo = GL.glGenBuffers(1)
            GL.glBindBuffer(GL.GL_ELEMENT_ARRAY_BUFFER, g.ebo)
            idx = np.ascontiguousarray(g.faces, dtype=np.uint32)
            GL.glBufferData(GL.GL_ELEMENT_ARRAY_BUFFER, idx.nbytes, idx, GL.GL_STATIC_DRAW)
        GL.glBindVertexArray(0)

    # --- per frame ------------------------------------------------------------------------

    def _pose(self, weights: dict[str, float]) -> tuple[list[tuple[int, int, np.ndarray]], dict]:
        """The vertex data the weights change since the last frame, (buffer, byte offset, data)
        per group that moves, and the nodes' transforms (`node_transforms`: ``weights`` may
        carry the rotation channels, degrees). Pure numpy, so it can run while the rasterizer
        draws."""
        models = node_transforms(weights, self.pivots)
        key = tuple(float(weights.get(k, 0.0)) for k in TARGETS)
        if key == self._weights:
            return [], models
        self._weights = key
        out = []
        for g in self.groups:
            if not g.moves:
                continue
            w = np.array([weights.get(k, 0.0) for k in g.names], dtype=float)
            v = g.vertices[g.ring_vertices].copy()
            if np.any(w):
                v[g.moved_local] += (w @ g.deltas).reshape(-1, 3)
            n = normal_sums(v, g.ring_faces)[g.ring_local]
            length = np.linalg.norm(n, axis=1)
            flat = length < 1e-12  # a grid's pole: keep its rest normal
            n[flat] = g.normals[g.ring][flat]
            n /= np.where(flat, 1.0, length)[:, None]
            lo, hi = int(g.ring_vertices[0]), int(g.ring_vertices[-1]) + 1
            data = g.rest[lo:hi].copy()
            data[g.ring_vertices - lo, :3] = v
            data[g.ring - lo, 3:] = n
            out.append((g.vbo, lo * 24, data))
        return out, models

    def _loc(self, program: int, name: str) -> int:
        key = (program, name)
        if key not in self._locations:
            self._locations[key] = self.gl.glGetUniformLocation(program, name)
        return self._locations[key]

    def _set_constant_uniforms(self) -> None:
        """Camera and lights: the same every frame, so set once in each program."""
        GL, loc = self.gl, self._loc
        dirs = np.array([d for d, _, _ in LIGHTS], float)
        dirs /= np.linalg.norm(dirs, axis=1)[:, None]
        cols = np.array([np.asarray(c) * i for _, i, c in LIGHTS], float)
        for kind, program in self.programs.items():
            GL.glUseProgram(program)
            GL.glUniformMatrix4fv(loc(program, "view_projection"), 1, True, self._view_projection)
            GL.glUniform3fv(loc(program, "eye"), 1, self._eye)
            GL.glUniform3fv(loc(program, "ambient"), 1, np.asarray(AMBIENT, np.float32))
            GL.glUniform3fv(loc(program, "light_dir"), 3, dirs.astype(np.float32))
            GL.glUniform3fv(loc(program, "light_color"), 3, cols.astype(np.float32))
            GL.glUniform3fv(loc(program, "key_dir"), 1, dirs[0].astype(np.float32))
            GL.glUniform3fv(loc(program, "key_color"), 1, cols[0].astype(np.float32))
            GL.glUniform1i(loc(program, "matte"), int(kind == "matte"))
        GL.glUseProgram(0)

    def _material_uniforms(self, material: str) -> tuple[int, tuple]:
        """(program, (base colour, shininess, specular, depth shade)) of one material."""
        m = self.material_table[material]
        rough = max(float(m.roughness), 0.05)
        shininess = 2.0 / rough**4 - 2.0
        color = np.asarray(self.colors.get(material, m.color[:3]), np.float32)
        shade = np.asarray(MOUTH_SHADE if material in _INSIDE else (0.0, 1.0, 1.0), np.float32)
        program = self.programs["matte" if rough >= GLOSSY_BELOW else "glossy"]
        return program, (color, shininess, 0.04 * (shininess + 8.0) / (8.0 * np.pi), shade)

    def _draw(self, posed: tuple[list[tuple[int, int, np.ndarray]], dict]) -> None:
        """Upload the posed vertices, issue the frame's draw calls and flush: the rasterizer
        (llvmpipe's threads) draws while the caller goes on."""
        GL = self.gl
        uploads, models = posed
        self._begin_frame(uploads)
        for g, (program, uniforms) in zip(self.groups, self._materials, strict=True):
            color, shininess, specular, shade = uniforms
            GL.glUseProgram(program)
            model = models[g.node]
            GL.glUniformMatrix4fv(self._loc(program, "model"), 1, True, model.astype(np.float32))
            GL.glUniformMatrix3fv(self._loc(program, "normal_model"), 1, True,
                                  np.ascontiguousarray(model[:3, :3], np.float32))
            GL.glUniform3fv(self._loc(program, "base_color"), 1, color)
            GL.glUniform1f(self._loc(program, "shininess"), shininess)
            GL.glUniform1f(self._loc(program, "specular"), specular)
            GL.glUniform3fv(self._loc(program, "depth_shade"), 1, shade)
            GL.glBindVertexArray(g.vao)
            GL.glDrawElements(GL.GL_TRIANGLES, g.faces.size, GL.GL_UNSIGNED_INT, None)
        GL.glBindVertexArray(0)
        if self.msaa:
            GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self._draw_fb)
            GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, self._read_fb)
            w, h = self.width, self.height
            GL.glBlitFramebuffer(0, 0, w, h, 0, 0, w, h, GL.GL_COLOR_BUFFER_BIT, GL.GL_NEAREST)
        GL.glFlush()

    def close(self) -> None:
        """Release this renderer's buffers and program (the GL context itself is shared)."""
        GL = self.gl
        if not self.groups:
            return
        _context()
        for g in self.groups:
            GL.glDeleteBuffers(2, [g.vbo, g.ebo])
            GL.glDeleteVertexArrays(1, [g.vao])
        GL.glDeleteRenderbuffers(len(self._rbs), self._rbs)
        GL.glDeleteFramebuffers(2 if self.msaa else 1,
                                [self._draw_fb, self._read_fb] if self.msaa else [self._draw_fb])
        for program in self.programs.values():
            GL.glDeleteProgram(program)
        self.groups = []
