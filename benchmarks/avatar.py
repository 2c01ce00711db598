"""Users' avatars: export into a 20 MB avatar, and render a skinned, textured one at 1280x720.

    .venv/bin/python benchmarks/avatar.py

The avatar is our head as the skinned, textured ARKit sample (`lipsync character sample arkit
--skinned`: 43k triangles, 52 morph targets) with a torso of 8k triangles under it (50k in all)
and a 2048 x 2048 RGBA noise texture on the torso, bringing the file over 20 MB; the clip is 10
s of synthetic speech (benchmarks/solver.py's timing).
Export: the whole `export_to_avatar` (read, retarget 600 frames, write). Render: frames per second
of `AvatarRenderer` at 1280x720 over the clip's first 90 frames (posing and drawing, no encoding).
"""

from __future__ import annotations

import io
import sys
import time
from pathlib import Path

import numpy as np
from scratch import scratch_dir

sys.path.insert(0, str(Path(__file__).resolve().parent))

from solver import synthetic_phones, to_tags  # noqa: E402

from lipsync_core.methods import animate  # noqa: E402
from stimuli.avatars.export import export_to_avatar  # noqa: E402
from stimuli.avatars.render import AvatarRenderer  # noqa: E402
from stimuli.avatars.samples import add_torso, make_skinned, sample_avatar_builder  # noqa: E402
from stimuli.video import frame_weights  # noqa: E402


def big_avatar(path: Path) -> int:
    from PIL import Image

    b = sample_avatar_builder("arkit")
    make_skinned(b)
    v = add_torso(b)
    noise = np.random.default_rng(0).integers(0, 255, (2048, 2048, 4), dtype=np.uint8)
    buf = io.BytesIO()
    Image.fromarray(noise).save(buf, format="PNG", compress_level=1)
    b.doc["images"].append({"bufferView": b._view(buf.getvalue()), "mimeType": "image/png"})
    b.doc["textures"].append({"sampler": 0, "source": len(b.doc["images"]) - 1})
    b.doc["materials"][-1]["pbrMetallicRoughness"]["baseColorTexture"] = {"index": len(b.doc["textures"]) - 1}
    uv = np.column_stack([np.arctan2(v[:, 0], v[:, 2]) / (2 * np.pi) + 0.5, (v[:, 1] + 0.75) / 0.6])
    attributes = b.doc["meshes"][-1]["primitives"][0]["attributes"]
    attributes["TEXCOORD_0"] = b.accessor(uv.astype(np.float32), "VEC2")
    b.write(path)
    return path.stat().st_size


def main() -> int:
    tmp = scratch_dir("lipsync-avatar-")
    avatar = tmp / "avatar.glb"
    size = big_avatar(avatar)
    clip = animate(to_tags(synthetic_phones(10.0)), "constraint")
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        export_to_avatar([("line", clip)], avatar, tmp / "out.glb")
        times.append(time.perf_counter() - t0)
    r = AvatarRenderer(avatar, 1280, 720)
    weights = [frame_weights(clip, k / 30) for k in range(90)]
    list(r.frames(weights[:5]))  # warm-up
    t0 = time.perf_counter()
    n = sum(1 for _ in r.frames(weights))
    fps = n / (time.perf_counter() - t0)
    tris = r.triangles
    r.close()
    print("| measure | value | target |")
    print("|---|---|---|")
    print(f"| export 10 s of clip into a {size / 1e6:.1f} MB avatar | {min(times):.2f} s | < 1 s |")
    print(f"| render {tris:,} skinned, textured triangles at 1280x720 | {fps:.1f} frames/s | >= 30 |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
