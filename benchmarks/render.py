"""Frames per second of the stimulus renderer at 1280x720 and 640x480, against pyrender's own
scene renderer drawing the same character in the same run, and the whole video path (render,
H.264 encode, AAC mux) on a phrase. Target: stimulus videos at least as fast as real time
(30 fps at 720p) on this machine's two CPU cores.

    .venv/bin/python benchmarks/render.py [--frames N]

Both draw the frames of one spoken phrase (espeak-ng, exact timing; the constraint method), so
the mouth moves in every frame: morph weights applied, vertex buffers updated, the frame drawn
offscreen with EGL (Mesa llvmpipe without a GPU) and read back to an array.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from lipsync_core.methods import animate
from lipsync_core.speech.audio import write_wav
from lipsync_core.speech.tts import say
from stimuli.character import MATERIALS, build_character, pose_vertices, vertex_normals
from stimuli.render import AMBIENT, BACKGROUND, FOV_Y, LIGHTS, FaceRenderer, look_at
from stimuli.video import frame_weights, render_video

PHRASE = "I can't believe I let you talk me into this!"  # the paper's longest phrase


class PyrenderPeer:
    """The same character, lights and camera through pyrender's Scene and OffscreenRenderer
    (its PBR shader, 4x multisampling), vertex buffers updated per frame: the renderer this
    kit used before its own draw pass."""

    def __init__(self, character, width, height, distance=0.42, target=(0.0, -0.005, 0.03)):
        import pyrender
        from OpenGL import GL

        self.GL = GL
        self.scene = pyrender.Scene(bg_color=[*BACKGROUND, 1.0], ambient_light=list(AMBIENT))
        self.prims = []
        for part in character.parts:
            m = MATERIALS[part.material]
            mat = pyrender.MetallicRoughnessMaterial(baseColorFactor=list(m.color), metallicFactor=m.metallic,
                                                     roughnessFactor=m.roughness)
            v = part.vertices.astype(np.float32)
            prim = pyrender.Primitive(positions=v, normals=vertex_normals(v, part.faces).astype(np.float32),
                                      indices=part.faces.astype(np.uint32), material=mat)
            self.scene.add(pyrender.Mesh([prim]))
            self.prims.append((part, prim, any(np.any(d) for d in part.deltas.values())))
        target = np.asarray(target, float)
        eye = target + distance * np.array([0.0, 0.05, 1.0])
        self.scene.add(pyrender.PerspectiveCamera(yfov=np.radians(FOV_Y), aspectRatio=width / height),
                       pose=look_at(eye, target))
        for direction, intensity, color in LIGHTS:
            self.scene.add(pyrender.DirectionalLight(color=color, intensity=intensity),
                           pose=look_at(target + np.array(direction), target))
        self.renderer = pyrender.OffscreenRenderer(width, height)

    def render(self, weights):
        GL = self.GL
        for part, prim, moves in self.prims:
            if not moves:
                continue
            v = pose_vertices(part, weights).astype(np.float32)
            n = vertex_normals(v, part.faces).astype(np.float32)
            prim.positions, prim.normals = v, n
            if prim._in_context():
                data = np.ascontiguousarray(np.hstack([v, n]), dtype=np.float32)
                GL.glBindBuffer(GL.GL_ARRAY_BUFFER, prim._buffers[0])
                GL.glBufferSubData(GL.GL_ARRAY_BUFFER, 0, data.nbytes, data)
        color, _ = self.renderer.render(self.scene)
        return color

    def close(self):
        self.renderer.delete()


def fps(make, clip, n: int) -> float:
    """Frames per second drawing the clip's first ``n`` frames at 30 fps, one by one."""
    r = make()
    try:
        r.render({})  # warm-up: shaders, buffers
        t0 = time.perf_counter()
        for k in range(n):
            r.render(frame_weights(clip, k / 30))
        return n / (time.perf_counter() - t0)
    finally:
        r.close()


def peer_fps(w: int, h: int, n: int) -> float:
    """pyrender's fps in a process of its own: its renderer tears down the EGL display on
    delete, which would take this process's context with it."""
    out = subprocess.run([sys.executable, __file__, "--peer", f"{w}x{h}", "--frames", str(n)],
                         capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def video_fps(clip, wav: Path, seconds: float, character, size) -> tuple[float, float]:
    """(frames per second, times real time) of the whole render_video call."""
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        n = render_video(clip, wav, Path(d) / "v.mp4", size, 30.0, character=character)
        dt = time.perf_counter() - t0
    return n / dt, seconds / dt


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--no-peer", action="store_true", help="skip pyrender's scene renderer")
    ap.add_argument("--peer", metavar="WxH", help=argparse.SUPPRESS)  # one peer measurement
    args = ap.parse_args()
    speech = say(PHRASE)
    seconds = len(speech.audio) / speech.sample_rate
    clip = animate(speech.tags, "constraint")
    character = build_character()
    if args.peer:
        w, h = (int(v) for v in args.peer.split("x"))
        print(fps(lambda: PyrenderPeer(character, w, h), clip, args.frames))
        return 0
    FaceRenderer(character, 64, 64).close()  # the EGL context: once per process, not timed
    args.frames = min(args.frames, int(seconds * 30))
    print(f"character: {character.triangles} triangles; phrase: {seconds:.2f} s, "
          f"{args.frames} frames per row")
    print(f"{'renderer':<34} {'size':>10} {'fps':>7} {'ms/frame':>9}")
    rows = []
    for w, h in ((1280, 720), (640, 480)):
        cases = [("this kit (no MSAA, the default)", lambda w=w, h=h: FaceRenderer(character, w, h)),
                 ("this kit, --msaa 4", lambda w=w, h=h: FaceRenderer(character, w, h, msaa=4))]
        if not args.no_peer:
            cases.append(("pyrender Scene (PBR, 4x MSAA)", None))
        for name, make in cases:
            f = fps(make, clip, args.frames) if make else peer_fps(w, h, args.frames)
            rows.append((name, w, h, f))
            print(f"{name:<34} {f'{w}x{h}':>10} {f:7.1f} {1000 / f:9.1f}")
    with tempfile.TemporaryDirectory() as d:
        wav = Path(d) / "phrase.wav"
        write_wav(wav, speech.audio, speech.sample_rate)
        f, rt = video_fps(clip, wav, seconds, character, (1280, 720))
    print(f"{'video: render + H.264 + AAC mux':<34} {'1280x720':>10} {f:7.1f} {1000 / f:9.1f}"
          f"   ({rt:.2f}x real time, the whole phrase)")
    ours = next(r[3] for r in rows if r[1] == 1280 and r[0].startswith("this kit (no"))
    if not args.no_peer:
        peer = next(r[3] for r in rows if r[1] == 1280 and r[0].startswith("pyrender"))
        print(f"1280x720: this kit draws {ours / peer:.1f}x as many frames per second as pyrender's Scene")
    print(f"target: >= 30 fps at 1280x720 (renderer {ours:.1f}, whole video {f:.1f})")
    return 0


if __name__ == "__main__":
    np.seterr(all="ignore")
    sys.exit(main())
