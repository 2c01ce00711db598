"""Retargeting to ARKit's 52 blendshapes (``arkit.toml``) and Unreal Live Link Face CSV."""

from __future__ import annotations

import io
import tomllib
from functools import lru_cache
from importlib import resources

import numpy as np

from lipsync_core import rig
from lipsync_core.clip import Clip
from lipsync_core.curves import sample_times


@lru_cache(maxsize=1)
def table() -> dict:
    return tomllib.loads(resources.files("stimuli").joinpath("arkit.toml").read_text())


def arkit_weights(weights: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """ARKit blendshape values (all 52, clipped to 0..1) from our blendshape weights."""
    t = table()
    n = len(next(iter(weights.values())))
    out = {name: np.zeros(n) for name in t["arkit"]}
    for ours, targets in t["map"].items():
        if ours in weights:
            for name, factor in targets.items():
                out[name] += factor * np.asarray(weights[ours], dtype=float)
    return {k: np.clip(v, 0.0, 1.0) for k, v in out.items()}


def expression_arkit(clip: Clip, times: np.ndarray) -> dict[str, np.ndarray]:
    """ARKit blendshape values (0..1) driven by the clip's expression channels (rig version 2:
    ``rig.toml`` names each channel's positive and negative shapes; a rotation channel's shapes
    reach 1 at the end of its range). Empty for a clip without expression channels."""
    out: dict[str, np.ndarray] = {}
    for name, values in clip.expression(times).items():
        ch = rig.channel(name)
        scale = max(abs(ch.lo), abs(ch.hi)) if ch.unit == "degrees" else 1.0
        for shapes, part in ((ch.positive, np.maximum(values, 0.0)),
                             (ch.negative, np.maximum(-values, 0.0))):
            for shape in shapes:
                out[shape] = out.get(shape, 0.0) + part / scale
    return {k: np.clip(v, 0.0, 1.0) for k, v in out.items()}


def _timecode(seconds: float, fps: float) -> str:
    frames = seconds * fps
    whole = int(np.floor(frames + 1e-9))
    total_s, ff = divmod(whole, int(round(fps)))
    hh, rem = divmod(total_s, 3600)
    mm, ss = divmod(rem, 60)
    sub = int(round((frames - whole) * 1000)) % 1000
    return f"{hh:02d}:{mm:02d}:{ss:02d}:{ff:02d}.{sub:03d}"


def livelink_rotations(clip: Clip, times: np.ndarray) -> dict[str, np.ndarray]:
    """Live Link Face rotation columns (radians) an expressive clip fills: each rotation
    channel's ``livelink`` columns in `rig.toml` (the head's three, both eyes' yaw and pitch),
    with the rig's signs (+ yaw to the character's left, + pitch down, + roll top to its left).
    Empty for a clip without them."""
    out: dict[str, np.ndarray] = {}
    for name, values in clip.expression(times).items():
        for column in rig.channel(name).livelink:
            out[column] = np.radians(values)
    return out


def livelink_csv(clip: Clip, fps: float = 60.0) -> str:
    """Unreal Live Link Face CSV: ``Timecode,BlendShapeCount`` then the 52 ARKit shapes in the
    app's order (capitalised as it writes them) and its 9 head/eye rotations. An expressive
    clip's brows, cheeks, blinks and gaze fill their ARKit shapes, and its head and eye turns
    the rotation columns, in radians (`livelink_rotations`; the eyes' roll stays 0)."""
    t = table()
    times = sample_times(clip.duration, fps)
    ours = rig.blendshape_weights(clip.evaluate(times))
    ark = arkit_weights(ours)
    for shape, values in expression_arkit(clip, times).items():
        ark[shape] = np.clip(ark[shape] + values, 0.0, 1.0)
    turns = livelink_rotations(clip, times)
    zero = np.zeros(len(times))
    names = [n[0].upper() + n[1:] for n in t["arkit"]] + list(t["rotations"])
    buf = io.StringIO()
    buf.write(",".join(["Timecode", "BlendShapeCount", *names]) + "\n")
    for i, s in enumerate(times):
        row = [_timecode(float(s), fps), str(len(names))]
        row += [f"{ark[n][i]:.6f}" for n in t["arkit"]]
        row += [f"{turns.get(n, zero)[i]:.6f}" for n in t["rotations"]]
        buf.write(",".join(row) + "\n")
    return buf.getvalue()
