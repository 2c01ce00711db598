"""Offscreen rendering of a user's avatar: every mesh node at the file's rest pose (skinned
meshes through their joints and inverse bind matrices), base colour factors and textures, the
face framed automatically, morph weights from our rig through the avatar's retarget. The GL
context and framebuffers are the face renderer's (`stimuli.render`).

What is posed on the CPU: the rest pose once (skinning is a fixed matrix per vertex at rest), and
each frame only the vertices the face's morph targets move, added in world space.
"""

from __future__ import annotations

import ctypes
import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lipsync_core.errors import InputError
from stimuli.avatars.conventions import detect_conventions
from stimuli.avatars.face import AvatarFace, morph_weights
from stimuli.avatars.reading import accessor_data, binary_of, check_decodable, read_avatar, world_matrices
from stimuli.avatars.retarget import Retarget, retarget_weights
from stimuli.render import (
    AMBIENT,
    FOV_Y,
    LIGHTS,
    OffscreenRenderer,
    _context,
    _program,
    look_at,
    perspective,
)

#: The mouth (what the articulators' targets move: `face_bounds`) fills this share of the
#: frame's height, the frame's centre this share of the mouth's extent above the mouth's
#: centre: on our head, the framing of `stimuli/views.toml`'s face, mouth and 3/4 views.
FACE_SHARE = {"face": 0.329, "mouth": 0.665, "three-quarter": 0.391}


FACE_ABOVE_MOUTH = 0.266


#: A mouth region (what the articulators' targets move) larger than this (m) is more than a
#: face: the default framing then shows the avatar small, and `framing_note` says why.
MOUTH_EXTENT_MAX = 0.2


def framing_note(extent: float, view: str) -> str | None:
    """Why an avatar's frame is wide, and what to do, or None when its mouth region is a face's."""
    if extent <= MOUTH_EXTENT_MAX or view != "face":
        return None
    return (f"the avatar's mouth targets move vertices over {extent:.2f} m (more than a face), and the "
            f"view frames all of it, so the head is small in the frame; --view mouth frames closer")


class MorphFrame(dict):
    """mesh index -> {morph target index: weight}: the avatar's own weights for one frame
    (`stimuli.avatars.weights.weights_at`), drawn as they are, with no retarget."""


@dataclass
class _Item:
    """One primitive of one mesh node, in world space at rest."""

    mesh: int
    positions: np.ndarray  # (n x 3) float32, world metres
    normals: np.ndarray
    uvs: np.ndarray  # (n x 2) float32 (zeros without TEXCOORD_0)
    indices: np.ndarray  # (m x 3) uint32
    color: np.ndarray  # base colour factor, RGBA linear
    image: np.ndarray | None  # base colour texture, RGBA uint8, top row first
    double_sided: bool = False  # glTF's default: back faces culled
    material: str = ""
    moved: np.ndarray = field(default_factory=lambda: np.zeros(0, int))  # vertices the targets move
    deltas: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))  # (targets x 3 len(moved))
    vao: int = 0
    buffers: list = field(default_factory=list)
    texture: int = 0


def _image(gltf, blob: bytes, material) -> np.ndarray | None:
    from PIL import Image

    info = material.pbrMetallicRoughness.baseColorTexture if material.pbrMetallicRoughness else None
    if info is None:
        return None
    tex = gltf.textures[info.index]
    # EXT_texture_webp keeps its image in the extension (``source`` is then a fallback or none)
    source = (tex.extensions or {}).get("EXT_texture_webp", {}).get("source", tex.source)
    if source is None:
        return None
    img = gltf.images[source]
    if img.bufferView is not None:
        view = gltf.bufferViews[img.bufferView]
        buf = blob[view.buffer or 0] if isinstance(blob, list) else blob
        data = buf[(view.byteOffset or 0):(view.byteOffset or 0) + view.byteLength]
    elif img.uri and img.uri.startswith("data:"):
        import base64

        data = base64.b64decode(img.uri.split(",", 1)[1])
    else:
        base = Path(getattr(gltf, "_path", "") or ".")
        data = (base / img.uri).read_bytes()
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGBA"))


def _skin_matrices(gltf, blob, node, world) -> np.ndarray:
    skin = gltf.skins[node.skin]
    ibm = (accessor_data(gltf, blob, skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
           if skin.inverseBindMatrices is not None else np.tile(np.eye(4), (len(skin.joints), 1, 1)))
    return np.stack([world[j] @ ibm[i] for i, j in enumerate(skin.joints)])


def load_items(gltf, face_meshes: set[int]) -> list[_Item]:
    """Every primitive of every mesh node, posed at rest in world space; the morph target
    deltas of the face meshes' primitives kept (world space) for the vertices they move."""
    blob = binary_of(gltf)
    world = world_matrices(gltf)
    items = []
    for k, node in enumerate(gltf.nodes or []):
        if node.mesh is None or k not in world:
            continue
        mesh = gltf.meshes[node.mesh]
        joints = _skin_matrices(gltf, blob, node, world) if node.skin is not None else None
        for prim in mesh.primitives:
            if prim.mode not in (None, 4):
                continue  # lines and points: not part of a face
            a = prim.attributes
            pos = accessor_data(gltf, blob, a.POSITION).astype(float)
            n = len(pos)
            if joints is not None and a.JOINTS_0 is not None and a.WEIGHTS_0 is not None:
                jw = accessor_data(gltf, blob, a.WEIGHTS_0).astype(float)
                jw /= np.maximum(jw.sum(axis=1, keepdims=True), 1e-12)
                ji = accessor_data(gltf, blob, a.JOINTS_0).astype(int)
                per_vertex = np.einsum("nk,nkij->nij", jw, joints[ji])
            else:
                per_vertex = np.broadcast_to(world[k], (n, 4, 4))
            lin = per_vertex[:, :3, :3]
            wpos = np.einsum("nij,nj->ni", lin, pos) + per_vertex[:, :3, 3]
            idx = (accessor_data(gltf, blob, prim.indices).astype(np.uint32).reshape(-1, 3)
                   if prim.indices is not None else np.arange(n, dtype=np.uint32).reshape(-1, 3))
            if a.NORMAL is not None:
                nrm = np.einsum("nij,nj->ni", np.linalg.inv(lin).transpose(0, 2, 1),
                                accessor_data(gltf, blob, a.NORMAL).astype(float))
            else:  # glTF says flat normals then; smooth ones light a face better, from trimesh
                import trimesh

                nrm = trimesh.Trimesh(wpos, idx.astype(np.int64), process=False).vertex_normals.copy()
            nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
            uv = (accessor_data(gltf, blob, a.TEXCOORD_0).astype(np.float32)
                  if a.TEXCOORD_0 is not None else np.zeros((n, 2), np.float32))
            material = gltf.materials[prim.material] if prim.material is not None else None
            pbr = material.pbrMetallicRoughness if material else None
            color = np.array(pbr.baseColorFactor if pbr and pbr.baseColorFactor else (0.8, 0.8, 0.8, 1.0),
                             np.float32)
            item = _Item(node.mesh, wpos.astype(np.float32), nrm.astype(np.float32), uv, idx, color,
                         _image(gltf, blob, material) if material else None,
                         bool(material and material.doubleSided), (material.name or "") if material else "")
            if node.mesh in face_meshes and prim.targets:
                deltas = [np.einsum("nij,nj->ni", lin, accessor_data(gltf, blob, t["POSITION"]).astype(float))
                          if t.get("POSITION") is not None else np.zeros((n, 3)) for t in prim.targets]
                moved = np.flatnonzero(np.any([np.any(d != 0, axis=1) for d in deltas], axis=0))
                item.moved = moved
                item.deltas = np.stack([d[moved].reshape(-1) for d in deltas])
            items.append(item)
    # big occluders first, so the rasterizer's early depth test skips what they hide
    return sorted(items, key=lambda it: -len(it.indices))


#: A vertex counts as part of the face when some target moves it by this share of the largest
#: move of any: the far tails of smooth displacement fields (and whether a file quantizes them
#: to zero) do not widen the bounds.
FACE_SHARE_OF_MOVE = 0.1


def face_bounds(items: list[_Item], driven: dict[int, np.ndarray] | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(min, max, front), world metres: the bounds of what the face's morph targets move (only
    the ``driven`` ones, mesh index -> target indices, if given; all vertices of the face
    meshes if none moves), and the level direction its surface faces."""
    pts, nrm = [], []

    def move(it: _Item) -> np.ndarray:  # per moved vertex, its largest move by a counted target
        rows = it.deltas if driven is None else it.deltas[driven.get(it.mesh, np.zeros(0, int))]
        if not len(rows):
            return np.zeros(it.moved.size)
        return np.linalg.norm(rows.reshape(len(rows), -1, 3), axis=2).max(axis=0)

    moving = [(it, move(it)) for it in items if it.moved.size]
    largest = max((float(m.max()) for _, m in moving), default=0.0)
    for it, m in moving:
        keep = it.moved[(m >= FACE_SHARE_OF_MOVE * largest) & (m > 0)]
        if keep.size:
            pts.append(it.positions[keep])
            nrm.append(it.normals[keep])
    if not pts:
        pts = [it.positions for it in items]
        nrm = [it.normals for it in items]
    p, n = np.concatenate(pts), np.concatenate(nrm)
    front = n.mean(axis=0)
    front[1] = 0.0  # a level camera
    length = np.linalg.norm(front)
    front = front / length if length > 1e-6 else np.array([0.0, 0.0, 1.0])
    return p.min(axis=0), p.max(axis=0), front


def face_items(gltf, meshes) -> list[_Item]:
    """`load_items` with the meshes that carry the detected face set (all with morph targets
    when none is detected) as the face."""

    names = {n for d in detect_conventions(gltf, meshes) for n in d["meshes"]}
    face = {m.index for m in meshes if m.name in names} or {m.index for m in meshes if m.targets}
    return load_items(gltf, face)


def placement(face) -> dict:
    """Where an avatar's mouth is, for a viewer that places it (the study client, the editor):
    the bounds of what the targets lipsync drives move (`face_bounds`; not blinks or brows,
    which some conventions have and some not), the direction the face looks, and the whole
    avatar's bounds at rest; world metres, glTF axes (+y up). ``face``: an `AvatarFace`."""
    items = face_items(face.gltf, face.meshes)
    if not items:
        raise InputError("no triangle meshes to draw", "character")
    lo, hi, front = face_bounds(items, face.driven())
    every = np.concatenate([it.positions for it in items])
    r = lambda v: [round(float(x), 6) for x in v]  # noqa: E731
    return {"mouth_min": r(lo), "mouth_max": r(hi), "front": r(front),
            "min": r(every.min(axis=0)), "max": r(every.max(axis=0))}


class AvatarRenderer(OffscreenRenderer):
    """Renders a user's avatar posed by our blendshape weights (name -> 0..1, as `FaceRenderer`
    takes them) to RGB frames; ``retarget`` and ``kind`` as `stimuli.avatars.face` chooses them
    (default: from the detected convention); ``view`` sets how much of the frame the face fills;
    ``colors`` replaces materials' base colours and textures by name (linear RGB), e.g. to mark
    the inside of the mouth in a frame."""

    def __init__(self, avatar: str | Path, width: int = 1280, height: int = 720,
                 retarget: Retarget | None = None, view: str = "face",
                 colors: dict[str, tuple[float, float, float]] | None = None):
        from OpenGL import GL


        self.gl = GL
        self.width, self.height, self.msaa = int(width), int(height), 0
        self.gltf = read_avatar(avatar)
        check_decodable(self.gltf, avatar)
        face = AvatarFace.of(self.gltf, retarget)  # binds resolved once, used every frame
        self.meshes, self.retarget, self.kind, self._binds = face.meshes, face.retarget, face.kind, face.binds
        self._driven = face.driven()
        self.items = face_items(self.gltf, self.meshes)
        if not self.items:
            raise InputError("no triangle meshes to draw", str(avatar))
        for it in self.items:
            if it.material in (colors or {}):
                it.color = np.array([*colors[it.material], 1.0], np.float32)
                it.image = None
        _context()
        self.program = _program(GL, "avatar.frag", "avatar.vert")
        self._locations: dict[str, int] = {}
        self._create_buffers()
        self._framebuffers()
        self._frame(view)
        self._last: tuple | None = None

    # --- set-up ---------------------------------------------------------------------------

    def _loc(self, name: str) -> int:
        if name not in self._locations:
            self._locations[name] = self.gl.glGetUniformLocation(self.program, name)
        return self._locations[name]

    def _create_buffers(self) -> None:
        GL = self.gl
        for it in self.items:
            it.vao = GL.glGenVertexArrays(1)
            GL.glBindVertexArray(it.vao)
            it.buffers = list(GL.glGenBuffers(4))
            for loc, (data, size) in enumerate(((it.positions, 3), (it.normals, 3), (it.uvs, 2))):
                GL.glBindBuffer(GL.GL_ARRAY_BUFFER, it.buffers[loc])
                arr = np.ascontiguousarray(data, np.float32)
                GL.glBufferData(GL.GL_ARRAY_BUFFER, arr.nbytes, arr,
                                GL.GL_DYNAMIC_DRAW if loc == 0 and it.moved.size else GL.GL_STATIC_DRAW)
                GL.glVertexAttribPointer(loc, size, GL.GL_FLOAT, False, 0, ctypes.c_void_p(0))
                GL.glEnableVertexAttribArray(loc)
            GL.glBindBuffer(GL.GL_ELEMENT_ARRAY_BUFFER, it.buffers[3])
            idx = np.ascontiguousarray(it.indices, np.uint32)
            GL.glBufferData(GL.GL_ELEMENT_ARRAY_BUFFER, idx.nbytes, idx, GL.GL_STATIC_DRAW)
            if it.image is not None:
                it.texture = GL.glGenTextures(1)
                GL.glBindTexture(GL.GL_TEXTURE_2D, it.texture)
                img = np.ascontiguousarray(it.image)
                GL.glPixelStorei(GL.GL_UNPACK_ALIGNMENT, 1)
                GL.glTexImage2D(GL.GL_TEXTURE_2D, 0, GL.GL_RGBA8, img.shape[1], img.shape[0], 0,
                                GL.GL_RGBA, GL.GL_UNSIGNED_BYTE, img)
                GL.glGenerateMipmap(GL.GL_TEXTURE_2D)
                GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_MIN_FILTER, GL.GL_LINEAR_MIPMAP_LINEAR)
                GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_MAG_FILTER, GL.GL_LINEAR)
        GL.glBindVertexArray(0)

    def face_bounds(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(min, max, front): `face_bounds` of this renderer's avatar's mouth."""
        return face_bounds(self.items, self._driven)

    def _frame(self, view: str) -> None:
        lo, hi, front = self.face_bounds()
        extent = max(hi[1] - lo[1], hi[0] - lo[0], 1e-3)
        self.mouth_extent = float(extent)  # m: what the framing is made from (`framing_note`)
        center = (lo + hi) / 2 + np.array([0.0, FACE_ABOVE_MOUTH * extent, 0.0])
        share = FACE_SHARE.get(view, FACE_SHARE["face"])
        distance = extent / share / (2 * np.tan(np.radians(FOV_Y) / 2))
        eye = center + distance * (front + np.array([0.0, 0.05, 0.0]))
        proj = perspective(FOV_Y, self.width / self.height, near=distance * 0.05, far=distance * 20)
        proj[1] *= -1  # draw upside down, so the rows read back top row first
        vp = (proj @ np.linalg.inv(look_at(eye, center))).astype(np.float32)
        # the lights turn with the camera: key from the camera's upper right
        cam = look_at(eye, center)[:3, :3]
        dirs = np.array([cam @ (np.asarray(d, float) / np.linalg.norm(d)) for d, _, _ in LIGHTS])
        cols = np.array([np.asarray(c) * i for _, i, c in LIGHTS], float)
        GL = self.gl
        GL.glUseProgram(self.program)
        GL.glUniformMatrix4fv(self._loc("view_projection"), 1, True, vp)
        GL.glUniform3fv(self._loc("ambient"), 1, np.asarray(AMBIENT, np.float32))
        GL.glUniform3fv(self._loc("light_dir"), 3, dirs.astype(np.float32))
        GL.glUniform3fv(self._loc("light_color"), 3, cols.astype(np.float32))
        GL.glUniform1i(self._loc("base_texture"), 0)
        GL.glUseProgram(0)

    # --- per frame ------------------------------------------------------------------------

    def morph_weights(self, weights: dict[str, float]) -> dict[int, np.ndarray]:
        """mesh index -> its morph target weights for our blendshape ``weights``."""

        ours = {k: np.array([float(v)]) for k, v in weights.items()}
        if not ours:
            ours = {"mouth_open": np.zeros(1)}
        tw, _ = retarget_weights(ours, self.retarget)
        return {k: v[0] for k, v in morph_weights(self.meshes, tw, self._binds, 1).items()}

    def _pose(self, weights: dict) -> list[tuple[int, int, np.ndarray]]:
        """``weights``: our blendshape weights (name -> 0..1), retargeted here, or a
        `MorphFrame` of the avatar's own weights (an avatar-weights document's frame)."""
        morphs = isinstance(weights, MorphFrame)
        key = (morphs, tuple(sorted((k, round(float(v), 9)) for k, v in weights.items())) if not morphs
               else tuple((k, tuple(sorted(v.items()))) for k, v in sorted(weights.items())))
        if key == self._last:
            return []
        self._last = key
        per_mesh = self._dense(weights) if morphs else self.morph_weights(weights)
        out = []
        for it in self.items:
            if not it.moved.size:
                continue
            w = per_mesh.get(it.mesh)
            lo, hi = int(it.moved[0]), int(it.moved[-1]) + 1  # only the span the targets move
            pos = it.positions[lo:hi].copy()
            if w is not None:
                w = w[:len(it.deltas)]
                on = np.flatnonzero(w)  # most targets rest at 0 in any one frame
                if on.size:
                    pos[it.moved - lo] += (w[on] @ it.deltas[on]).reshape(-1, 3).astype(np.float32)
            out.append((it.buffers[0], lo * 12, pos))
        return out

    def _dense(self, frame: MorphFrame) -> dict[int, np.ndarray]:
        out = {}
        for mesh, weights in frame.items():
            if mesh < len(self.meshes):
                w = out[mesh] = np.zeros(len(self.meshes[mesh].targets))
                for j, v in weights.items():
                    if j < len(w):
                        w[j] = v
        return out

    def _draw(self, uploads: list[tuple[int, int, np.ndarray]]) -> None:
        GL = self.gl
        self._begin_frame(uploads)
        GL.glUseProgram(self.program)
        for it in self.items:
            (GL.glDisable if it.double_sided else GL.glEnable)(GL.GL_CULL_FACE)
            GL.glUniform4fv(self._loc("base_color"), 1, it.color)
            GL.glUniform1i(self._loc("textured"), int(it.texture != 0))
            if it.texture:
                GL.glActiveTexture(GL.GL_TEXTURE0)
                GL.glBindTexture(GL.GL_TEXTURE_2D, it.texture)
            GL.glBindVertexArray(it.vao)
            GL.glDrawElements(GL.GL_TRIANGLES, it.indices.size, GL.GL_UNSIGNED_INT, None)
        GL.glBindVertexArray(0)
        GL.glFlush()

    @property
    def triangles(self) -> int:
        return sum(len(it.indices) for it in self.items)

    def close(self) -> None:
        GL = self.gl
        if not self.items:
            return
        _context()
        for it in self.items:
            GL.glDeleteBuffers(4, it.buffers)
            GL.glDeleteVertexArrays(1, [it.vao])
            if it.texture:
                GL.glDeleteTextures([it.texture])
        GL.glDeleteRenderbuffers(len(self._rbs), self._rbs)
        GL.glDeleteFramebuffers(1, [self._draw_fb])
        GL.glDeleteProgram(self.program)
        self.items = []

