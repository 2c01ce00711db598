"""Video of clips (H.264 + AAC, exactly as long as the audio) and the viseme contact sheet."""

from __future__ import annotations

import contextlib
import math
import os
import queue
import subprocess
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from lipsync_core import rig, rotations
from lipsync_core.clip import Clip
from lipsync_core.errors import InputError
from lipsync_core.fileio import usual_mode
from lipsync_core.methods.baseline import poses
from lipsync_core.tags import build_track
from lipsync_core.visemes import VisemeSet, default_visemes
from stimuli.avatars.weights import weights_at
from stimuli.character import Character, build_character, expression_target_weights
from stimuli.render import FaceRenderer, camera


def parse_size(text: str, source: str = "--size") -> tuple[int, int]:
    """``"1280x720"`` -> (1280, 720), in pixels."""
    try:
        w, h = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise InputError(f"expected WIDTHxHEIGHT, got {text!r}", source) from None
    return w, h


def frame_weights(clip: Clip, t: float) -> dict[str, float]:
    """Our head's pose for ``clip`` at time ``t`` (s): frame k shows the curves at k / fps.
    Blendshape weights by target name, an expressive clip's face channels as the head's targets
    (`stimuli.character.FACE_CHANNELS`), and its rotation channels (degrees) by rig name."""
    at = np.array([t])
    out = {k: float(v[0]) for k, v in rig.blendshape_weights(clip.evaluate(at)).items()}
    out.update({k: float(v[0]) for k, v in expression_target_weights(clip, at).items()})
    for part in rotations.rotating_parts(clip):
        names = rotations.PARTS[part]
        for name, value in zip(names, rotations.clip_angles(clip, at, part), strict=True):
            if name is not None:
                out[name] = float(value[0])
    return out


def _font(size: int):
    for name in ("DejaVuSans-Bold.ttf", "/usr/share/fonts/truetype/dejavu/DejaVuSans-Bold.ttf"):
        try:
            return ImageFont.truetype(name, size)
        except OSError:
            continue
    return ImageFont.load_default(size=size)


def label_band(text: str, size: int = 28) -> np.ndarray:
    """``text`` white on a dark band, as an RGB array (made once, pasted on many frames)."""
    f = _font(size)
    box = ImageDraw.Draw(Image.new("RGB", (1, 1))).textbbox((0, 0), text, font=f)
    band = Image.new("RGB", (box[2] + 24, box[3] + 16), (0, 0, 0))
    ImageDraw.Draw(band).text((12, 6), text, fill=(255, 255, 255), font=f)
    return np.asarray(band)


def paste_band(frame: np.ndarray, band: np.ndarray) -> np.ndarray:
    """``frame`` with ``band`` in its top-left corner (in place; returned)."""
    h, w = min(band.shape[0], frame.shape[0]), min(band.shape[1], frame.shape[1])
    frame[:h, :w] = band[:h, :w]
    return frame


def label(img: np.ndarray, text: str, size: int = 28) -> np.ndarray:
    """A copy of ``img`` with ``text`` in its top-left corner, white on a dark band."""
    return paste_band(np.array(img), label_band(text, size))


def check_msaa(value, source: str = "--msaa", where: str | None = None) -> int:
    """``value`` as a multisample count the renderer takes: 0 (off) or 4."""
    if value not in (0, 4):
        raise InputError(f"msaa must be 0 (off) or 4, got {value!r}", source, where)
    return int(value)


def audio_duration(path: str | Path) -> float:
    import soundfile as sf

    try:
        info = sf.info(str(path))
    except (RuntimeError, OSError) as e:
        raise InputError(f"cannot read audio ({e})", str(path)) from None
    return info.frames / info.samplerate


class EncodeError(RuntimeError):
    """ffmpeg could not encode the frames (its own message goes to standard error)."""


class _Encoder:
    """H.264 encoding by ffmpeg, fed from a thread of its own: writing a frame into ffmpeg's pipe
    waits on the encoder, and meanwhile the next frame can be drawn."""

    def __init__(self, path: str, size: tuple[int, int], fps: float, crf: int, preset: str):
        import imageio_ffmpeg

        self._writer = imageio_ffmpeg.write_frames(
            path, size, fps=fps, codec="libx264", pix_fmt_out="yuv420p", quality=None,
            macro_block_size=2, ffmpeg_log_level="error",
            output_params=["-crf", str(crf), "-preset", preset])
        self._writer.send(None)
        self._queue: queue.Queue = queue.Queue(maxsize=3)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="h264", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while (frame := self._queue.get()) is not None:
            if self._error is None:
                try:
                    self._writer.send(frame)
                except Exception as e:  # noqa: BLE001 - handed to the caller's thread
                    first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
                    self._error = EncodeError(f"the H.264 encoder (ffmpeg) stopped: {first}")

    def send(self, frame: np.ndarray) -> None:
        if self._error is not None:
            raise self._error
        self._queue.put(np.ascontiguousarray(frame))

    def close(self) -> None:
        """Wait for every frame to be encoded, then finish the file."""
        self._queue.put(None)
        self._thread.join()
        if self._error is not None:
            raise self._error
        try:
            self._writer.close()
        except Exception as e:  # noqa: BLE001
            raise EncodeError(f"the H.264 encoder (ffmpeg) failed to finish: {e}") from None

    def abort(self) -> None:
        if self._thread.is_alive():
            self._error = self._error or RuntimeError("aborted")
            self._queue.put(None)
            self._thread.join()
        with contextlib.suppress(Exception):  # the error that got us here is the one to report
            self._writer.close()


def render_video(clip: Clip, audio: str | Path, out: str | Path, size: tuple[int, int] = (1280, 720),
                 fps: float = 30.0, compare: Clip | None = None, labels: tuple[str, str] | None = None,
                 character: Character | None = None,
                 progress: Callable[[int, int], None] | None = None, msaa: int = 0,
                 crf: int = 18, preset: str = "veryfast", view: str = "face",
                 avatar: str | Path | None = None, retarget=None, morphs: dict | None = None,
                 notes: list[str] | None = None) -> int:
    """Render ``clip`` (and ``compare`` beside it) with ``audio`` to an mp4. Returns the frames.
    ``notes`` collects what a person should know of the result (an avatar framed wide, and why).

    The video has round(duration x fps) frames, frame k showing the curves at k / fps; H.264 at
    constant quality ``crf`` (18: visually lossless) with x264's ``preset``; ``msaa`` 4 smooths
    edges at about half the speed; ``view`` names a camera of ``stimuli/views.toml`` (on a user's
    ``avatar``, how much of the frame the face fills: `AvatarRenderer`, retargeted by
    ``retarget`` or its detected convention; or, with ``morphs``, an avatar-weights document of
    ``clip`` played as it is, `stimuli.avatars.weights`, so the video shows the numbers the study
    client plays). The audio
    is muxed in a second ffmpeg pass as AAC, and the file appears only when complete (temp
    file, then rename)."""
    try:
        cam = camera(view)
    except KeyError as e:
        raise InputError(e.args[0], "--view") from None
    duration = audio_duration(audio)
    width, height = size
    if width % 2 or height % 2 or width < 64 or height < 64:
        raise InputError(f"size {width}x{height}: width and height must be even and >= 64", "--size")
    msaa = check_msaa(msaa)
    tile_w = width // 2 if compare is not None else width
    r = _renderer(character or build_character(), avatar, retarget, view, cam, tile_w, height, msaa, notes)
    n = max(1, int(round(duration * fps)))
    clips = [clip] if compare is None else [clip, compare]
    names = (labels or (clip.method, compare.method)) if compare is not None else ()
    bands = [label_band(name, 28) for name in names]
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, silent = tempfile.mkstemp(suffix=".mp4", dir=out.parent)
    os.close(fd)
    fd, final = tempfile.mkstemp(suffix=".mp4", dir=out.parent)
    os.close(fd)
    encoder = None
    try:
        encoder = _Encoder(silent, (width, height), fps, crf, preset)
        if morphs is not None:
            if avatar is None or compare is not None:
                raise ValueError("morphs plays one clip on an avatar")
            from stimuli.avatars.render import MorphFrame  # off start-up: 16 ms

            weights = (MorphFrame(weights_at(morphs, k / fps)) for k in range(n))
        else:
            weights = (frame_weights(c, k / fps) for k in range(n) for c in clips)
        _encode(r.frames(weights), encoder, bands, len(clips), n, progress)
        encoder.close()
        encoder = None
        _add_audio(silent, audio, final)
        usual_mode(final)
        os.replace(final, out)
    finally:
        if encoder is not None:
            encoder.abort()
        r.close()
        for p in (silent, final):
            if os.path.exists(p):
                os.unlink(p)
    return n


def _renderer(character: Character, avatar, retarget, view: str, cam: dict, width: int, height: int,
              msaa: int, notes: list[str] | None):
    """The renderer of one tile: a user's ``avatar`` (framed by ``view``; a note when it frames
    the face wide) or our ``character`` from camera ``cam``."""
    if avatar is None:
        return FaceRenderer(character, width, height, msaa=msaa, **cam)
    from stimuli.avatars.render import AvatarRenderer, framing_note  # off start-up: 16 ms

    r = AvatarRenderer(avatar, width, height, retarget=retarget, view=view)
    if notes is not None and (note := framing_note(r.mouth_extent, view)):
        notes.append(note)
    return r


def _encode(tiles_in, encoder, bands: list, per_frame: int, n: int, progress) -> None:
    """Each frame's tiles (labelled when compared side by side) into the encoder."""
    tiles: list[np.ndarray] = []
    done = 0
    for tile in tiles_in:
        tiles.append(paste_band(tile, bands[len(tiles)]) if bands else tile)
        if len(tiles) < per_frame:
            continue
        encoder.send(tiles[0] if len(tiles) == 1 else np.hstack(tiles))
        tiles = []
        done += 1
        if progress:
            progress(done, n)


def _add_audio(silent: str, audio: str | Path, final: str) -> None:
    """The silent video with ``audio`` as AAC, in a second ffmpeg pass (-shortest would cut the
    last frame, so none is given)."""
    import imageio_ffmpeg

    cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-loglevel", "error", "-i", silent, "-i", str(audio),
           "-map", "0:v:0", "-map", "1:a:0", "-c:v", "copy", "-c:a", "aac", "-b:a", "160k", final]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise InputError(f"ffmpeg could not add the audio: {res.stderr.strip()[:300]}", str(audio))


def viseme_weights(name: str, visemes: VisemeSet | None = None) -> dict[str, float]:
    """Target weights (0..1) of viseme ``name``'s baseline (full) pose."""
    visemes = visemes or default_visemes()
    tags = build_track([{"time": 0.0, "viseme": name}], 0.0, visemes)
    pose = {p: np.array([v[0]]) for p, v in poses(tags, visemes).items()}
    return {k: float(v[0]) for k, v in rig.blendshape_weights(pose).items()}


def visemes_sheet(visemes: VisemeSet | None = None, tile: tuple[int, int] = (320, 260),
                  columns: int = 5, character: Character | None = None, side: bool = False) -> np.ndarray:
    """A labelled contact sheet of every viseme's baseline (full) pose, as an RGB array; with
    ``side`` each front view has a three-quarter close-up of the mouth beside it (protrusion,
    the lower lip under the teeth, the tongue)."""
    visemes = visemes or default_visemes()
    character = character or build_character()
    views = [FaceRenderer(character, tile[0], tile[1], **camera("mouth"))]
    if side:
        views.append(FaceRenderer(character, tile[0], tile[1], **camera("three-quarter")))
        columns = max(1, columns // 2)
    tiles = []
    try:
        for name in visemes.visemes:
            w = viseme_weights(name, visemes)
            phon = " ".join(visemes[name].phonemes[:4])
            images = [v.render(w) for v in views]
            images[0] = label(images[0], f"{name}  {phon}".strip(), 18)
            tiles.append(np.hstack(images))
    finally:
        for v in views:
            v.close()
    rows = math.ceil(len(tiles) / columns)
    blank = np.zeros_like(tiles[0])
    tiles += [blank] * (rows * columns - len(tiles))
    return np.vstack([np.hstack(tiles[i * columns:(i + 1) * columns]) for i in range(rows)])


def png_bytes(img: np.ndarray) -> bytes:
    import io

    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="PNG")
    return buf.getvalue()
