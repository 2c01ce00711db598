"""Video of clips (H.264 + AAC, exactly as long as the audio) and the viseme contact sheet."""

from __future__ import annotations

import math
import os
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from lipsync_core import rig
from lipsync_core.clip import Clip
from lipsync_core.errors import InputError
from lipsync_core.visemes import VisemeSet, default_visemes
from stimuli.character import Character, build_character


def frame_weights(clip: Clip, t: float) -> dict[str, float]:
    """Blendshape weights of ``clip`` at time ``t`` (s): frame k shows the curves at k / fps."""
    values = clip.evaluate(np.array([t]))
    return {k: float(v[0]) for k, v in rig.blendshape_weights(values).items()}


def _font(size: int):
    for name in ("DejaVuSans-Bold.ttf", "/usr/share/fonts/truetype/dejavu/DejaVuSans-Bold.ttf"):
        try:
            return ImageFont.truetype(name, size)
        except OSError:
            continue
    return ImageFont.load_default(size=size)


def label(img: np.ndarray, text: str, size: int = 28) -> np.ndarray:
    """``img`` with ``text`` in its top-left corner, white on a dark band."""
    im = Image.fromarray(img)
    d = ImageDraw.Draw(im)
    f = _font(size)
    box = d.textbbox((0, 0), text, font=f)
    d.rectangle([0, 0, box[2] + 24, box[3] + 16], fill=(0, 0, 0))
    d.text((12, 6), text, fill=(255, 255, 255), font=f)
    return np.asarray(im)


def parse_size(text: str, source: str = "--size") -> tuple[int, int]:
    """``"1280x720"`` -> (1280, 720)."""
    try:
        w, h = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise InputError(f"expected WIDTHxHEIGHT, got {text!r}", source) from None
    return w, h


def audio_duration(path: str | Path) -> float:
    import soundfile as sf

    try:
        info = sf.info(str(path))
    except (RuntimeError, OSError) as e:
        raise InputError(f"cannot read audio ({e})", str(path)) from None
    return info.frames / info.samplerate


def render_video(clip: Clip, audio: str | Path, out: str | Path, size: tuple[int, int] = (1280, 720),
                 fps: float = 30.0, compare: Clip | None = None, labels: tuple[str, str] | None = None,
                 character: Character | None = None,
                 progress: Callable[[int, int], None] | None = None) -> int:
    """Render ``clip`` (and ``compare`` beside it) with ``audio`` to an mp4. Returns the frames.

    The video has round(duration x fps) frames, the audio is muxed in a second ffmpeg pass as
    AAC, and the file appears only when complete (temp file, then rename)."""
    import imageio_ffmpeg

    from stimuli.render import FaceRenderer

    duration = audio_duration(audio)
    width, height = size
    if width % 2 or height % 2 or width < 64 or height < 64:
        raise InputError(f"size {width}x{height}: width and height must be even and >= 64", "--size")
    character = character or build_character()
    tile_w = width // 2 if compare is not None else width
    r = FaceRenderer(character, tile_w, height)
    n = max(1, int(round(duration * fps)))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, silent = tempfile.mkstemp(suffix=".mp4", dir=out.parent)
    os.close(fd)
    fd, final = tempfile.mkstemp(suffix=".mp4", dir=out.parent)
    os.close(fd)
    try:
        writer = imageio_ffmpeg.write_frames(silent, (width, height), fps=fps, codec="libx264",
                                             pix_fmt_out="yuv420p", quality=8, macro_block_size=2,
                                             ffmpeg_log_level="error")
        writer.send(None)
        names = labels or ((clip.method, compare.method) if compare is not None else None)
        for k in range(n):
            t = k / fps
            frame = r.render(frame_weights(clip, t))
            if compare is not None:
                other = r.render(frame_weights(compare, t))
                frame = np.hstack([label(frame, names[0]), label(other, names[1])])
            writer.send(np.ascontiguousarray(frame))
            if progress:
                progress(k + 1, n)
        writer.close()
        ffmpeg = imageio_ffmpeg.get_ffmpeg_exe()
        # A second pass adds the audio; -shortest would cut the last frame, so none is given.
        cmd = [ffmpeg, "-y", "-loglevel", "error", "-i", silent, "-i", str(audio), "-map", "0:v:0",
               "-map", "1:a:0", "-c:v", "copy", "-c:a", "aac", "-b:a", "160k", final]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            raise InputError(f"ffmpeg could not add the audio: {res.stderr.strip()[:300]}", str(audio))
        os.chmod(final, 0o644)
        os.replace(final, out)
    finally:
        r.close()
        for p in (silent, final):
            if os.path.exists(p):
                os.unlink(p)
    return n


def visemes_sheet(visemes: VisemeSet | None = None, tile: tuple[int, int] = (320, 260),
                  columns: int = 5, character: Character | None = None) -> np.ndarray:
    """A labelled contact sheet of every viseme's baseline (full) pose, as an RGB array."""
    from lipsync_core.methods.baseline import poses
    from lipsync_core.tags import build_track
    from stimuli.render import FaceRenderer

    visemes = visemes or default_visemes()
    character = character or build_character()
    r = FaceRenderer(character, tile[0], tile[1], distance=0.27, target=(0.0, -0.02, 0.04))
    tiles = []
    try:
        for name in visemes.visemes:
            tags = build_track([{"time": 0.0, "viseme": name}], 0.0, visemes)
            pose = {p: np.array([v[0]]) for p, v in poses(tags, visemes).items()}
            w = {k: float(v[0]) for k, v in rig.blendshape_weights(pose).items()}
            phon = " ".join(visemes[name].phonemes[:4])
            tiles.append(label(r.render(w), f"{name}  {phon}".strip(), 18))
    finally:
        r.close()
    rows = math.ceil(len(tiles) / columns)
    blank = np.zeros_like(tiles[0])
    tiles += [blank] * (rows * columns - len(tiles))
    return np.vstack([np.hstack(tiles[i * columns:(i + 1) * columns]) for i in range(rows)])


def png_bytes(img: np.ndarray) -> bytes:
    import io

    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="PNG")
    return buf.getvalue()
