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


def to_mono(data: np.ndarray, sr: int, target: int = 16000) -> np.ndarray:
    """Mix channels down and resample to ``target`` Hz (`resample`). float64."""
    x = data.mean(axis=1) if data.ndim == 2 else np.asarray(data, dtype=np.float64)
    return resample(x, sr, target)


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
