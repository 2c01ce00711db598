"""Speaking styles (``data/styles.toml``) and the articulation effort they and the voice give each
tag: JALI's jaw and lip axes, on our constraints (`lipsync_core.articulation.effort`)."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, replace
from functools import lru_cache
from importlib import resources

import numpy as np

#: How much a syllable's loudness and pitch (robust z-scores against the line's own) move the
#: jaw's and the lips' effort at dynamics 1. As in JALI the jaw follows loudness alone (volume
#: opens the jaw: with pitch mixed in, the jaw's added opening followed loudness at r 0.16-0.46
#: on our three synthetic voices, without it 0.35-0.50, `benchmarks/prosody.py`); the lips
#: follow both, pitch less.
JAW_PER_Z, LIP_PER_Z = 0.35, 0.2
LIP_LOUDNESS_SHARE = 0.7  # of the lips' z-score, the rest is pitch


@dataclass(frozen=True)
class Style:
    name: str
    jaw: float
    lip: float
    dynamics: float
    motion: float


@lru_cache(maxsize=1)
def _styles() -> tuple[dict[str, Style], str]:
    raw = tomllib.loads(resources.files("lipsync_core").joinpath("data/styles.toml").read_text())
    return ({name: Style(name, float(s["jaw"]), float(s["lip"]), float(s["dynamics"]),
                         float(s["motion"])) for name, s in raw["styles"].items()}, raw["default"])


def style_names() -> tuple[str, ...]:
    return tuple(_styles()[0])


def get_style(name: str | None) -> Style:
    """The style called ``name`` (None: the default); ValueError naming the styles otherwise."""
    styles, default = _styles()
    name = default if name is None else name
    if name not in styles:
        raise ValueError(f"unknown style {name!r} (expected one of {', '.join(styles)})")
    return styles[name]


def _robust_z(x: np.ndarray) -> np.ndarray:
    ok = np.isfinite(x)
    if ok.sum() < 2:
        return np.zeros_like(x)
    med = np.median(x[ok])
    mad = 1.4826 * np.median(np.abs(x[ok] - med))
    z = (x - med) / max(mad, 1e-6)
    return np.where(ok, np.clip(z, -2.5, 2.5), 0.0)


def with_effort(tags, style: Style, nuclei=None):
    """``tags`` (a `TagTrack`) with each tag's ``articulation`` (jaw, lip) from ``style`` and,
    when ``nuclei`` (from `prosody.nuclei`) are given, from its syllable's loudness (the jaw)
    and loudness and pitch (the lips): a consonant takes the effort of the nearest nucleus. A
    style whose every effort comes out 0 leaves the tags as they are (neutral: today's clip)."""
    from lipsync_core.tags import TagTrack  # off start-up: 26 ms

    n = len(tags.tags)
    jaw = np.full(n, style.jaw)
    lip = np.full(n, style.lip)
    if nuclei and style.dynamics:
        loud = np.array([x.loudness for x in nuclei])
        pitch = np.array([x.pitch for x in nuclei])
        z_jaw = _robust_z(loud)
        z_lip = LIP_LOUDNESS_SHARE * z_jaw + (1 - LIP_LOUDNESS_SHARE) * _robust_z(pitch)
        at = np.array([x.start for x in nuclei])
        times = np.array(tags.times)
        # each tag's nucleus: the nearest in time (a pause is longer than a syllable, so it is
        # the tag's own phrase's)
        k = np.clip(np.searchsorted(at, times), 0, len(at) - 1)
        prev = np.clip(k - 1, 0, len(at) - 1)
        k = np.where(np.abs(at[prev] - times) < np.abs(at[k] - times), prev, k)
        jaw = jaw + style.dynamics * JAW_PER_Z * z_jaw[k]
        lip = lip + style.dynamics * LIP_PER_Z * z_lip[k]
    jaw, lip = np.clip(jaw, -1.0, 1.0), np.clip(lip, -1.0, 1.0)
    if not (jaw.any() or lip.any()):
        return tags
    return TagTrack(tags.duration, tuple(replace(t, articulation=(float(a), float(b)))
                                         for t, a, b in zip(tags.tags, jaw, lip, strict=True)))
