"""Frames per second of the stimulus renderer at 1280x720 and 640x480 (target: 30 fps at 720p,
real time for the study's videos, on this machine's two CPU cores).

    .venv/bin/python benchmarks/render.py

Times the animation frames of the example clip: morph weights applied on the CPU, vertex
buffers updated, the frame rendered offscreen (EGL; Mesa llvmpipe without a GPU) and read back.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from lipsync_core.methods import animate
from lipsync_core.tags import read_tags
from stimuli.character import build_character
from stimuli.render import FaceRenderer
from stimuli.video import frame_weights

EXAMPLE = Path(__file__).resolve().parent.parent / "lipsync_core/data/examples/nice_job.tags.json"


def main() -> int:
    clip = animate(read_tags(EXAMPLE), "constraint")
    character = build_character()
    print(f"character: {character.triangles} triangles")
    print(f"{'size':>10} {'frames':>7} {'fps':>7} {'ms/frame':>9} {'of which CPU morph ms':>22}")
    for w, h in ((1280, 720), (640, 480)):
        r = FaceRenderer(character, w, h)
        r.render({})  # warm-up: shaders, buffers
        n = 60
        t0 = time.perf_counter()
        morph = 0.0
        for k in range(n):
            wts = frame_weights(clip, (k % 30) / 30)
            m0 = time.perf_counter()
            for part, _, moves in r.prims:
                if moves:
                    from stimuli.character import pose_vertices
                    pose_vertices(part, wts)
            morph += time.perf_counter() - m0
            r.render(wts)
        dt = time.perf_counter() - t0 - morph  # the morph timing pass is extra work: take it out
        fps = n / dt
        print(f"{w}x{h:<5} {n:7d} {fps:7.1f} {1000 / fps:9.1f} {1000 * morph / n:22.1f}")
        r.close()
    print("target: >= 30 fps at 1280x720")
    return 0


if __name__ == "__main__":
    np.seterr(all="ignore")
    sys.exit(main())
