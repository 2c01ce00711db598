"""Reading and writing audio: any WAV/FLAC/OGG (libsndfile via soundfile), resampled to mono."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import soundfile as sf

from lipsync_core.errors import InputError
from lipsync_core.fileio import write_atomic


def read_audio(path: str | Path) -> tuple[np.ndarray, int]:
    """Samples as float64 in [-1, 1] (frames x channels) and the sample rate (Hz)."""
    try:
        data, sr = sf.read(str(path), dtype="float64", always_2d=True)
    except (sf.LibsndfileError, RuntimeError, OSError) as e:
        raise InputError(f"cannot read audio ({e})", str(path)) from None
    if data.shape[0] == 0:
        raise InputError("the audio has no samples", str(path))
    return data, int(sr)


def resample(x: np.ndarray, sr: int, target: int) -> np.ndarray:
    """Mono ``x`` from ``sr`` to ``target`` Hz (float64): libsoxr's band-limited, linear-phase
    conversion (its "high quality": passband to 91% of the lower Nyquist frequency, no delay).

    Not scipy.signal: importing it costs a one-line command ~1.5 s here, where most recordings
    (44.1 and 48 kHz) need this; soxr imports in ~6 ms. Against scipy's polyphase filter the two
    differ only above 7 kHz at 16 kHz out (under -46 dB below that), past the top of the
    aligner's filterbank (6.9 kHz)."""
    x = np.asarray(x, dtype=np.float64)
    if int(sr) == int(target) or x.size == 0:
        return x
    import soxr

    return soxr.resample(x, int(sr), int(target), quality="HQ")


#: Float samples may overshoot full scale a little (a mix, a filter's ringing) but not this much.
FLOAT_PEAK = 4.0


def as_float(data: np.ndarray) -> np.ndarray:
    """Samples as float64 in [-1, 1]: integer PCM (int16 from `say`, a WAV read as integers) is
    scaled by its type's full scale. Raises `ValueError` for float samples far outside [-1, 1],
    which are integer PCM cast to float: clipped to [-1, 1] they would align as noise."""
    data = np.asarray(data)
    if np.issubdtype(data.dtype, np.integer):
        info = np.iinfo(data.dtype)
        return (data.astype(np.float64) - (info.max + 1 + info.min) / 2) / ((info.max - info.min + 1) / 2)
    x = np.asarray(data, dtype=np.float64)
    peak = float(np.max(np.abs(x))) if x.size else 0.0
    if peak > FLOAT_PEAK:
        raise ValueError(f"float samples peak at {peak:g}: expected [-1, 1] (integer PCM? pass its "
                         "integer array, or divide by its full scale)")
    return x


def to_mono(data: np.ndarray, sr: int, target: int = 16000) -> np.ndarray:
    """Mix channels down and resample to ``target`` Hz (`resample`). float64 in [-1, 1]
    (`as_float`: integer PCM is scaled)."""
    x = as_float(data)
    x = x.mean(axis=1) if x.ndim == 2 else x
    return resample(x, sr, target)


#: A recording resampled to 16 kHz from a narrower band (a telephone line, 8 or 11 kHz audio) has
#: nothing above its old band edge, where the acoustic model (trained on 16 kHz speech) always
#: saw at least a room's noise: the band from the lowest frequency (Hz, at most EMPTY_BAND[1])
#: above which it holds under EMPTY_BAND[0] of the recording's energy (-50 dB; a 16 kHz
#: recording's top 2 kHz hold -23 to -36 dB, a telephone line's above 4 kHz -57) is filled with
#: noise FILL_LEVEL under the recording's level (-40 dB). Through a telephone line
#: (`benchmarks/alignment.py --roc --conditions tel`, docs/speech.md) right lines at 220 wpm or
#: pitch 30/70 fit 36-41 per frame worse than the free decode unfilled and were refused: 7 of
#: 137 before, 3 after (a final S squeezed to 30 ms, which rule `out_of_band` then spares),
#: with every wrong, truncated and extra-word line refused (2 let through before); the
#: recognizer finds labiodentals again (slt's F/V 0.25 -> 0.86).
#: A band that empties only above 5.5 kHz is left as it is: every resampling empties the top of
#: the band, and a low-bitrate codec can end at 6 kHz (one of the natural recordings does), where
#: the 16 kHz model is on home ground; of the ROC's 333 recordings under its six conditions, none
#: is filled, and all 333 through a telephone line are (from 3.6-3.8 kHz).
EMPTY_BAND = (1e-5, 5500.0)
FILL_LEVEL = 0.01


def empty_above(x: np.ndarray, sr: int = 16000) -> float | None:
    """The lowest frequency (Hz, up to `EMPTY_BAND`'s) above which mono ``x`` holds under
    `EMPTY_BAND`'s share of its energy, or None when it has no such empty band."""
    n = 512
    frames = np.asarray(x, dtype=np.float64)[: len(x) // n * n].reshape(-1, n)
    if not len(frames):
        return None
    power = (np.abs(np.fft.rfft(frames * np.hanning(n), axis=1)) ** 2).sum(axis=0)
    total = power.sum()
    if total <= 0:
        return None
    above = np.cumsum(power[::-1])[::-1] / total  # the share at and above each bin
    freqs = np.fft.rfftfreq(n, 1 / sr)
    empty = np.nonzero((above < EMPTY_BAND[0]) & (freqs <= EMPTY_BAND[1]) & (freqs > 0))[0]
    return float(freqs[empty[0]]) if empty.size else None


def fill_empty_band(x: np.ndarray, sr: int = 16000, seed: int = 0) -> np.ndarray:
    """Mono ``x`` with `empty_above`'s band filled with noise `FILL_LEVEL` under its RMS
    (seeded: the same recording gets the same noise); ``x`` itself when it has no empty band."""
    return _filled_above(x, empty_above(x, sr), sr, seed)


def _filled_above(x: np.ndarray, edge: float | None, sr: int, seed: int) -> np.ndarray:
    if edge is None:
        return x
    noise = np.fft.rfft(np.random.default_rng(seed).standard_normal(len(x)))
    noise[np.fft.rfftfreq(len(x), 1 / sr) < edge] = 0
    noise = np.fft.irfft(noise, len(x))
    rms = float(np.sqrt(np.mean(x * x)))
    return x + noise / max(float(np.sqrt(np.mean(noise * noise))), 1e-12) * rms * FILL_LEVEL


def speech_input(data: np.ndarray, sr: int) -> np.ndarray:
    """What the aligner and the recognizer hear of a recording: 16 kHz mono (`to_mono`), an
    empty upper band filled (`fill_empty_band`). Applied again it changes nothing."""
    return speech_band(data, sr)[0]


def speech_band(data: np.ndarray, sr: int) -> tuple[np.ndarray, float | None]:
    """`speech_input` and where the recording's own band ended before the fill (Hz,
    `empty_above`; None for a full band), which the transcript checks ask."""
    x = to_mono(data, sr, 16000)
    edge = empty_above(x)
    return _filled_above(x, edge, 16000, 0), edge


def to_int16(x: np.ndarray, seed: int = 0) -> np.ndarray:
    """Float samples in [-1, 1] to int16 with +-1 LSB triangular dither, so digital silence is
    never exactly zero (pocketsphinx's feature extraction misbehaves on all-zero frames)."""
    rng = np.random.default_rng(seed)
    d = rng.uniform(-0.5, 0.5, x.shape) + rng.uniform(-0.5, 0.5, x.shape)
    return np.clip(np.round(x * 32767.0 + d), -32768, 32767).astype(np.int16)


def write_wav(path: str | Path, audio: np.ndarray, sample_rate: int) -> None:
    """Write 16-bit PCM WAV atomically (int16 samples, or floats in [-1, 1])."""
    buf = io.BytesIO()
    sf.write(buf, audio, sample_rate, format="WAV", subtype="PCM_16")
    write_atomic(path, buf.getvalue())


def pad_wav(src: str | Path, dst: str | Path, lead_in: float, tail: float) -> float:
    """Copy a WAV with ``lead_in`` and ``tail`` seconds of digital silence added (sample for
    sample otherwise: PCM stays PCM of the same width). Returns the lead-in actually added
    (whole samples), the offset to shift the recording's timings by."""
    try:
        info = sf.info(str(src))
        dtype = {"PCM_16": "int16", "PCM_32": "int32"}.get(info.subtype, "float64")
        data, sr = sf.read(str(src), dtype=dtype, always_2d=True)
    except (sf.LibsndfileError, RuntimeError, OSError) as e:
        raise InputError(f"cannot read audio ({e})", str(src)) from None
    lead, end = round(lead_in * sr), round(tail * sr)
    out = np.concatenate([np.zeros((lead, data.shape[1]), data.dtype), data,
                          np.zeros((end, data.shape[1]), data.dtype)])
    buf = io.BytesIO()
    sf.write(buf, out, sr, format="WAV", subtype=info.subtype if info.format == "WAV" else "PCM_16")
    write_atomic(dst, buf.getvalue())
    return lead / sr
