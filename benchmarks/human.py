"""The human head against the cartoon head in the same run (issue #43): the glb's size, the
offscreen renderer's frames per second at 1280x720, and the contact table: on every viseme's
full pose and over about a minute of speech (espeak-ng's exact timing, the paper's method and
the baseline), whether sealed lips meet (<= 0.5 mm over >= 80% of the mouth's width), whether
an F/V contact reaches the upper incisors (<= 1 mm), and the worst pass-through of the lips
through each other and the teeth (<= 1 mm). Measured on the exported glb, weights applied.
The client's frame time and first frame: benchmarks/client_frame.py.

    .venv/bin/python benchmarks/human.py [--fps 30] [--frames 150]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from lipsync_core import rig
from lipsync_core.methods import animate
from lipsync_core.speech.tts import say
from lipsync_core.visemes import default_visemes
from stimuli import contacts
from stimuli.export import write_character
from stimuli.heads import KINDS, build_head
from stimuli.render import FaceRenderer
from stimuli.video import frame_weights, viseme_weights

ROOT = Path(__file__).resolve().parent.parent
TEXT = " ".join(s for s in (ROOT / "benchmarks" / "sentences.txt").read_text().splitlines()[:30]
                if s and not s.startswith("#"))


def render_fps(head, clip, frames: int) -> float:
    r = FaceRenderer(head, 1280, 720)
    try:
        times = np.linspace(0, clip.duration, frames)
        weights = [frame_weights(clip, float(t)) for t in times]
        list(r.frames(weights[:10]))  # warm: shaders, first uploads
        t0 = time.perf_counter()
        n = sum(1 for _ in r.frames(weights))
        return n / (time.perf_counter() - t0)
    finally:
        r.close()


def viseme_rows(geom) -> dict[str, int | float]:
    sealed = fv = sealed_met = fv_met = 0
    worst_pass = 0.0
    for name in default_visemes().visemes:
        w = viseme_weights(name)
        values = rig.combine_weights({b: np.array([w.get(b, 0.0)]) for b in rig.BLENDSHAPES})
        kinds = contacts.classify(values)
        m = contacts.measure_pose(geom, w)
        if kinds["sealed"][0]:
            sealed += 1
            sealed_met += m["seal_share"] >= contacts.SEAL_WIDTH_SHARE
        if kinds["fv"][0]:
            fv += 1
            fv_met += m["tuck_mm"] <= contacts.TUCK_MM
        worst_pass = max(worst_pass, m["cross_mm"], m["teeth_mm"])
    return {"sealed": sealed, "sealed_met": sealed_met, "fv": fv, "fv_met": fv_met, "pass_mm": worst_pass}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fps", type=float, default=30.0, help="clip frames per second measured (default 30)")
    ap.add_argument("--frames", type=int, default=150, help="frames rendered per head (default 150)")
    args = ap.parse_args()
    speech = say(TEXT)
    clips = {m: animate(speech.tags, m) for m in ("constraint", "baseline")}
    print(f"speech: {clips['constraint'].duration:.1f} s of espeak-ng, poses at {args.fps:g} fps\n")
    with tempfile.TemporaryDirectory() as tmp:
        rows = []
        for kind in KINDS:
            t0 = time.perf_counter()
            head = build_head(kind)
            built = time.perf_counter() - t0
            glb = Path(tmp) / f"{kind}.glb"
            write_character(glb, head)
            geom = contacts.read_mouth(glb)
            summaries = {}
            for method, clip in clips.items():
                _, frames, values = contacts.clip_weights(clip, args.fps)
                summaries[method] = contacts.contact_summary(geom, frames, contacts.classify(values))
            fps = render_fps(head, clips["constraint"], args.frames)
            rows.append((kind, head, glb.stat().st_size, built, fps, viseme_rows(geom), summaries))
    print("head      triangles   glb MB  build s  render fps 1280x720   targets: glb <= 15 MB, >= 30 fps")
    for kind, head, size, built, fps, _, _ in rows:
        ok = "met" if size <= 15e6 and fps >= 30 else "NOT MET"
        print(f"{kind:8s} {head.triangles:10d} {size / 1e6:8.2f} {built:8.2f} {fps:20.1f}   {ok}")
    print("\ncontacts (on the glb)     sealed met   F/V reach the teeth   worst pass-through mm   "
          "targets: all met, <= 1 mm")
    for kind, _, _, _, _, vis, summaries in rows:
        print(f"{kind:8s} every viseme  {vis['sealed_met']:3d}/{vis['sealed']:<3d}      "
              f"{vis['fv_met']:3d}/{vis['fv']:<3d}               {vis['pass_mm']:5.2f}")
        for method, s in summaries.items():
            worst = max(s["cross_mm"], s["teeth_mm"])
            print(f"{'':8s} {method:12s} {s['sealed_met']:4d}/{s['sealed']:<4d}    "
                  f"{s['fv_met']:4d}/{s['fv']:<4d}            {worst:5.2f} "
                  f"(lips {s['cross_mm']:.2f}, teeth {s['teeth_mm']:.2f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
