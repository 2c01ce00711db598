"""Offscreen rendering of the character with pyrender (EGL: Mesa llvmpipe here, a GPU where
present): three-point lighting, a camera framed on the face, morph weights applied on the CPU
and streamed to the vertex buffers each frame."""

from __future__ import annotations

import os

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np  # noqa: E402

np.infty = np.inf  # pyrender 0.1.45 still uses the alias numpy 2 removed

from stimuli.character import MATERIALS, Character, pose_vertices, vertex_normals  # noqa: E402


def _look_at(eye, target, up=(0, 1, 0)) -> np.ndarray:
    eye, target, up = (np.asarray(a, float) for a in (eye, target, up))
    f = target - eye
    f /= np.linalg.norm(f)
    s = np.cross(f, up)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = s, u, -f, eye
    return m


_RENDERER = None


def _offscreen(width: int, height: int):
    """The process's one offscreen renderer, resized as asked: several EGL contexts in one
    process fail to make themselves current with Mesa."""
    import pyrender

    global _RENDERER
    if _RENDERER is None:
        _RENDERER = pyrender.OffscreenRenderer(width, height)
    else:
        _RENDERER.viewport_width, _RENDERER.viewport_height = width, height
    return _RENDERER


class FaceRenderer:
    """Renders ``character`` posed by target weights to RGB frames (height x width x 3, uint8)."""

    def __init__(self, character: Character, width: int = 1280, height: int = 720,
                 distance: float = 0.42, yaw: float = 0.0, target=(0.0, -0.005, 0.03)):
        import pyrender

        self.pr = pyrender
        self.character = character
        self.scene = pyrender.Scene(bg_color=[0.17, 0.18, 0.21, 1.0], ambient_light=[0.18, 0.17, 0.17])
        self.prims = []
        for part in character.parts:
            m = MATERIALS[part.material]
            mat = pyrender.MetallicRoughnessMaterial(baseColorFactor=list(m.color),
                                                     metallicFactor=m.metallic,
                                                     roughnessFactor=m.roughness, doubleSided=False)
            v = part.vertices.astype(np.float32)
            prim = pyrender.Primitive(positions=v, normals=vertex_normals(v, part.faces).astype(np.float32),
                                      indices=part.faces.astype(np.uint32), material=mat)
            self.scene.add(pyrender.Mesh([prim]))
            self.prims.append((part, prim, bool(any(np.any(d) for d in part.deltas.values()))))
        target = np.asarray(target, dtype=float)
        eye = target + distance * np.array([np.sin(yaw), 0.05, np.cos(yaw)])
        cam = pyrender.PerspectiveCamera(yfov=np.radians(24), aspectRatio=width / height)
        self.scene.add(cam, pose=_look_at(eye, target))
        for direction, intensity, color in (((0.6, 0.35, 1.0), 3.2, (1.0, 0.96, 0.9)),     # key
                                            ((-0.8, 0.1, 0.8), 1.2, (0.85, 0.9, 1.0)),     # fill
                                            ((0.0, 0.6, -1.0), 2.5, (1.0, 1.0, 1.0))):     # rim
            light = pyrender.DirectionalLight(color=color, intensity=intensity)
            self.scene.add(light, pose=_look_at(target + np.array(direction), target))
        self.renderer = _offscreen(width, height)
        self.width, self.height = width, height

    def render(self, weights: dict[str, float]) -> np.ndarray:
        """One frame with the morph target ``weights`` (name -> 0..1)."""
        from OpenGL import GL

        self.renderer.viewport_width, self.renderer.viewport_height = self.width, self.height
        self.renderer._platform.make_current()
        for part, prim, moves in self.prims:
            if not moves:
                continue
            v = pose_vertices(part, weights).astype(np.float32)
            n = vertex_normals(v, part.faces).astype(np.float32)
            prim.positions, prim.normals = v, n
            if prim._in_context():
                data = np.ascontiguousarray(np.hstack([v, n]).astype(np.float32))
                GL.glBindBuffer(GL.GL_ARRAY_BUFFER, prim._buffers[0])
                GL.glBufferSubData(GL.GL_ARRAY_BUFFER, 0, data.nbytes, data)
        color, _ = self.renderer.render(self.scene)
        return np.ascontiguousarray(color)

    def close(self) -> None:
        """Release the scene's GPU buffers (the GL context itself is shared and stays)."""
        for _, prim, _ in self.prims:
            if prim._in_context():
                prim._remove_from_context()
