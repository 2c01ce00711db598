"""What the voice does: loudness and pitch per 10 ms, and per syllable nucleus of the tags, with
pitch accents and phrase boundaries.

Pitch is Praat's autocorrelation tracker (praat-parselmouth), chosen by measurement
(``benchmarks/prosody.py``: on harmonic signals of known contour at 30 and 10 dB SNR it found
99% of voiced frames, called 1-2% of unvoiced ones voiced, no octave errors, ~3 cents median
error, at a real-time factor of 0.008-0.010; WORLD's harvest was as accurate but 50x slower and
called 20-27% of unvoiced frames voiced; WORLD's dio missed 2-3% of voiced frames). Loudness is
the RMS level in dB of 30 ms windows. Times in seconds, pitch in Hz (NaN unvoiced), levels in dB
re full scale, pitch relative to the speaker in semitones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lipsync_core.visemes import default_visemes, phoneme_classes

#: Analysis step and loudness window (s).
STEP = 0.01
WINDOW = 0.03
#: Pitch search range (Hz): covers adult and children's speaking voices.
PITCH_FLOOR, PITCH_CEILING = 60.0, 500.0
#: A pause that ends a phrase (s): a rest tag at least this long, or a gap between sounds.
PHRASE_PAUSE = 0.15
#: A nucleus is accented when its pitch stands this far above its phrase's trend (semitones)
#: and it is not quieter than the phrase's median; each phrase of three or more nuclei has at
#: least one (its nuclear accent), the nucleus that stands out most.
ACCENT_SEMITONES = 1.5


@dataclass(frozen=True)
class Prosody:
    """Per analysis frame: ``times`` (s), ``loudness`` (dB re full scale), ``pitch`` (Hz, NaN
    where unvoiced)."""

    times: np.ndarray
    loudness: np.ndarray
    pitch: np.ndarray

    @property
    def median_pitch(self) -> float:
        voiced = self.pitch[np.isfinite(self.pitch)]
        return float(np.median(voiced)) if voiced.size else float("nan")


def analyse(audio: np.ndarray, sample_rate: int) -> Prosody:
    """Loudness and pitch of mono ``audio`` (floats in [-1, 1]) every `STEP` s."""
    import parselmouth

    x = np.asarray(audio, dtype=np.float64)
    if x.ndim != 1:
        raise ValueError("audio must be mono (one channel)")
    n = len(x)
    times = np.arange(int(np.floor(n / sample_rate / STEP)) + 1) * STEP
    half = max(1, int(round(WINDOW * sample_rate / 2)))
    power = np.concatenate([[0.0], np.cumsum(x * x)])
    centre = np.clip(np.round(times * sample_rate).astype(int), 0, n)
    lo, hi = np.clip(centre - half, 0, n), np.clip(centre + half, 0, n)
    mean = (power[hi] - power[lo]) / np.maximum(hi - lo, 1)
    loudness = 10.0 * np.log10(np.maximum(mean, 1e-12))
    pitch = np.full(len(times), np.nan)
    if n / sample_rate > 3 / PITCH_FLOOR:  # Praat needs three periods of the lowest pitch
        p = parselmouth.Sound(x, sampling_frequency=sample_rate).to_pitch_ac(
            time_step=STEP, pitch_floor=PITCH_FLOOR, pitch_ceiling=PITCH_CEILING)
        f = p.selected_array["frequency"]
        f = np.where(f > 0, f, np.nan)
        pitch = np.interp(times, p.xs(), f, left=np.nan, right=np.nan)
        # interpolation must not invent pitch across an unvoiced frame
        voiced = np.interp(times, p.xs(), np.isfinite(f).astype(float), left=0, right=0) >= 0.999
        pitch[~voiced] = np.nan
    return Prosody(times, loudness, pitch)


@dataclass(frozen=True)
class Nucleus:
    """A syllable nucleus (a vowel tag): its tag index, time span (s), loudness (dB, the
    loudest frame), pitch (semitones re the speaker's median, NaN if unvoiced), phrase index,
    and whether it carries a pitch accent, with its strength (0-1)."""

    tag: int
    start: float
    end: float
    loudness: float
    pitch: float
    phrase: int
    accent: bool = False
    strength: float = 0.0


def _is_nucleus(tag, vowels: set[str], vowel_visemes: set[str]) -> bool:
    if tag.phoneme:
        return tag.phoneme.upper().rstrip("012") in vowels
    return tag.viseme in vowel_visemes


def phrases(tags, rest: str = "sil") -> list[tuple[float, float]]:
    """(start, end) of each stretch of speech between pauses (`PHRASE_PAUSE`), in seconds."""
    out, start, last_end = [], None, None
    for i, tag in enumerate(tags.tags):
        end = tags.tags[i + 1].time if i + 1 < len(tags.tags) else tags.duration
        if tag.end is not None:
            end = min(end, tag.end)
        if tag.viseme == rest:
            if start is not None and end - tag.time >= PHRASE_PAUSE:
                out.append((start, tag.time))
                start = None
            continue
        if start is not None and last_end is not None and tag.time - last_end >= PHRASE_PAUSE:
            out.append((start, last_end))
            start = None
        if start is None:
            start = tag.time
        last_end = end
    if start is not None:
        out.append((start, last_end))
    return out


def nuclei(tags, prosody: Prosody, visemes=None) -> list[Nucleus]:
    """Every vowel tag's nucleus with its loudness and pitch, phrase and accent."""
    visemes = visemes or default_visemes()
    vowels = set(phoneme_classes()["vowel"])
    vowel_visemes = {v for v, vis in visemes.visemes.items()
                     if vis.phonemes and all(p in vowels for p in vis.phonemes)}
    spans = phrases(tags)
    ref = prosody.median_pitch
    out = []
    for i, tag in enumerate(tags.tags):
        if not _is_nucleus(tag, vowels, vowel_visemes):
            continue
        end = tags.tags[i + 1].time if i + 1 < len(tags.tags) else tags.duration
        if tag.end is not None:
            end = min(end, tag.end)
        sel = (prosody.times >= tag.time) & (prosody.times <= max(end, tag.time + STEP))
        loud = float(np.max(prosody.loudness[sel])) if sel.any() else float("-inf")
        f = prosody.pitch[sel]
        f = f[np.isfinite(f)]
        pitch = float(12.0 * np.log2(np.median(f) / ref)) if f.size and np.isfinite(ref) else np.nan
        phrase = next((k for k, (a, b) in enumerate(spans) if a - 1e-9 <= tag.time <= b + 1e-9), -1)
        out.append(Nucleus(i, tag.time, end, loud, pitch, phrase))
    return _accents(out)


def _accents(nuc: list[Nucleus]) -> list[Nucleus]:
    """Mark pitch accents: per phrase, a nucleus whose pitch stands `ACCENT_SEMITONES` above
    the phrase's linear trend (declination) and whose loudness is not under the phrase median;
    the phrase's most prominent nucleus in any case once it has three or more."""
    from dataclasses import replace

    out = list(nuc)
    for k in sorted({n.phrase for n in nuc}):
        idx = [i for i, n in enumerate(nuc) if n.phrase == k]
        t = np.array([nuc[i].start for i in idx])
        p = np.array([nuc[i].pitch for i in idx])
        loud = np.array([nuc[i].loudness for i in idx])
        ok = np.isfinite(p)
        if ok.sum() >= 2:
            slope, icpt = np.polyfit(t[ok], p[ok], 1)
            rise = np.where(ok, p - (slope * t + icpt), -np.inf)
        else:
            rise = np.where(ok, 0.0, -np.inf)
        med = float(np.median(loud))
        prominence = rise + 0.25 * (loud - med)  # 4 dB louder counts as a semitone higher
        accent = (rise >= ACCENT_SEMITONES) & (loud >= med)
        if len(idx) >= 3 and np.isfinite(prominence).any():
            accent[int(np.argmax(prominence))] = True
        for j, i in enumerate(idx):
            if accent[j]:
                strength = float(np.clip(prominence[j] / (2 * ACCENT_SEMITONES), 0.3, 1.0))
                out[i] = replace(nuc[i], accent=True, strength=strength)
    return out
