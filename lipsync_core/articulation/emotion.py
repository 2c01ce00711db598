"""Emotions (``data/emotions.toml``): soft mouth targets under the visemes, face levels, posture.

A tag's ``emotion`` holds from that tag until a tag names another; ``intensity`` (0-1, default
1) scales it. The mouth targets act only where a tag's viseme leaves the parameter free, so the
visemes keep deciding the mouth (a smile keeps its seal on /b/).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

from lipsync_core import rig
from lipsync_core.errors import InputError


@dataclass(frozen=True)
class Emotion:
    name: str
    mouth: dict[str, float]  # articulator -> target (fractions of full travel)
    face: dict[str, float]   # expression channel -> level
    head: dict[str, float]   # head channel -> degrees


@lru_cache(maxsize=1)
def emotions() -> dict[str, Emotion]:
    """Every emotion of ``data/emotions.toml``, validated (an unknown parameter or channel, or a
    value outside its range, is an error naming the emotion)."""
    source = "lipsync_core/data/emotions.toml"
    raw = tomllib.loads(resources.files("lipsync_core").joinpath("data/emotions.toml").read_text())
    out = {}
    for name, e in raw.get("emotions", {}).items():
        parts = {}
        for part, names in (("mouth", rig.PARAMETERS), ("face", rig.EXPRESSION),
                            ("head", ("head_pitch", "head_yaw", "head_roll"))):
            values = {k: float(v) for k, v in e.get(part, {}).items()}
            for k, v in values.items():
                if k not in names:
                    raise InputError(f"unknown {part} channel {k!r}", source, f"emotions.{name}.{part}")
                lo, hi = rig.value_range(k)
                if not lo <= v <= hi:
                    raise InputError(f"{k} = {v} outside [{lo}, {hi}]", source,
                                     f"emotions.{name}.{part}.{k}")
            parts[part] = values
        out[name] = Emotion(name, **parts)
    return out


def emotion_names() -> tuple[str, ...]:
    return tuple(emotions())


def emotion_per_tag(tags) -> list[tuple[str, float]]:
    """(emotion, intensity) in force at each tag of a `TagTrack` (neutral, 0 before any)."""
    current, level, out = "neutral", 0.0, []
    for tag in tags.tags:
        if tag.emotion is not None:
            current = tag.emotion
            level = 1.0 if tag.intensity is None else tag.intensity
        elif tag.intensity is not None:
            level = tag.intensity
        out.append((current, level if current != "neutral" else 0.0))
    return out


def mouth_target(name: str, intensity: float, param: str) -> float | None:
    """The soft target an emotion puts on articulator ``param`` at ``intensity``, or None."""
    v = emotions()[name].mouth.get(param)
    return None if v is None or intensity <= 0 else v * intensity
