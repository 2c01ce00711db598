"""Alignment of other languages' recordings by DTW against espeak-ng (`lipsync align --lang`):
the warping against a brute-force reference, times carried across a known stretch, and the
whole path on espeak voices the rendering does not use (another variant and speed)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lipsync_core.errors import InputError
from lipsync_core.speech.accuracy import add_noise, match_phones
from lipsync_core.speech.audio import write_wav
from lipsync_core.speech.dtw import carry_times, dtw_path, mfcc
from lipsync_core.speech.tts import say

LIPSYNC = Path(sys.executable).with_name("lipsync")
FR = "Le petit chat dort tranquillement sur le canapé du salon."
FR_OTHER = "Pierre boit du vin avec une fourchette bleue."


def brute_force(a, b) -> float:
    """The textbook recursion, one cell at a time: the optimal path's total distance."""
    n, m = len(a), len(b)
    acc = np.full((n + 1, m + 1), np.inf)
    acc[0, 0] = 0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            d = float(np.linalg.norm(a[i - 1] - b[j - 1]))
            acc[i, j] = d + min(acc[i - 1, j - 1], acc[i - 1, j], acc[i, j - 1])
    return acc[n, m]


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 12), st.integers(1, 12), st.integers(0, 10_000))
def test_the_path_is_optimal_monotone_and_spans_both(n, m, seed):
    rng = np.random.default_rng(seed)
    a, b = rng.normal(size=(n, 3)), rng.normal(size=(m, 3))
    path, mean = dtw_path(a, b)
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (n - 1, m - 1)
    steps = np.diff(path, axis=0)
    assert ((steps >= 0) & (steps <= 1)).all() and (steps.sum(axis=1) >= 1).all()
    total = float(np.linalg.norm(a[path[:, 0]] - b[path[:, 1]], axis=1).sum())
    assert total == pytest.approx(brute_force(a, b), rel=1e-9, abs=1e-9)
    assert mean == pytest.approx(total / len(path))


def test_times_cross_a_known_stretch():
    """A signal slowed to 1.5x in its second half: times carried through the match land where
    the stretch put them (to a frame)."""
    rng = np.random.default_rng(1)
    base = np.cumsum(rng.normal(size=(200, 4)), axis=0)  # smooth, distinct frames
    slow = np.vstack([base[:100], np.repeat(base[100:], 3, axis=0)[::2]])
    path, _ = dtw_path(slow, base)
    hop = 0.01
    t = np.array([0.3, 0.8, 1.2, 1.6])  # on base's clock
    want = np.where(t < 1.0, t, 1.0 + (t - 1.0) * 1.5)
    assert np.abs(carry_times(path, t, hop) - want).max() <= 0.015


def test_cepstra_are_normalized_per_utterance():
    sp = say("Hallo Welt, wie geht es dir?", voice="de")
    f = mfcc(sp.audio, sp.sample_rate)
    assert f.shape[1] == 8 and abs(len(f) - len(sp.audio) / sp.sample_rate / 0.01) <= 3
    assert np.allclose(f.mean(axis=0), 0, atol=1e-9) and np.allclose(f.std(axis=0), 1, atol=1e-6)


def test_cepstra_can_end_below_a_band_edge():
    """With ``top`` the filterbank ends there: what lies above it changes nothing."""
    sr = 16000
    t = np.arange(sr) / sr
    spec = np.fft.rfft(np.random.default_rng(1).standard_normal(sr))
    spec[np.fft.rfftfreq(sr, 1 / sr) > 3400] = 0
    low = np.fft.irfft(spec, sr) * (1 + 0.5 * np.sin(2 * np.pi * 3 * t))  # speech-like: under 3.4 kHz
    high = 0.05 * np.sin(2 * np.pi * 6500 * t) * (1 + np.sin(2 * np.pi * 5 * t))
    assert np.abs(mfcc(low, sr, top=3600.0) - mfcc(low + high, sr, top=3600.0)).max() < 0.05
    assert np.abs(mfcc(low, sr) - mfcc(low + high, sr)).max() > 0.5


def test_a_telephone_recording_in_another_language_than_lang_is_refused(monkeypatch):
    """Spanish through a telephone line aligned with --lang fi: compared with the renderings
    over the full band (where the recording has nothing above 3.6 kHz), Spanish's reading won
    too narrowly and the alignment passed; within the recording's band both sides are alike
    and it is refused, naming Spanish. The right --lang still passes."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from confidence import telephone

    import lipsync_core.speech.audio as audio_module
    from lipsync_core.speech.dtw import align_dtw

    text = "Pablo fuma en Madrid y bebe vino con su madre."
    rec = say(text, voice="es+m3", rate=130)
    audio = telephone(add_noise(rec.audio / 32768.0, 30.0), rec.sample_rate)
    assert align_dtw(audio, rec.sample_rate, text, "es").ratio < 0.95
    with pytest.raises(InputError, match="--lang.*read as es"):
        align_dtw(audio, rec.sample_rate, text, "fi")
    monkeypatch.setattr(audio_module, "empty_above", lambda *a, **k: None)  # the full band
    align_dtw(audio, rec.sample_rate, text, "fi")  # passed


@pytest.fixture(scope="module")
def french():
    rec = say(FR, voice="fr+m3", rate=130)  # not the rendering's voice or pace
    return rec, add_noise(rec.audio.astype(np.float64), 30.0)


def test_a_french_recording_aligns_and_wrong_transcripts_are_refused(french):
    from lipsync_core.speech.dtw import align_dtw

    rec, audio = french
    a = align_dtw(audio, rec.sample_rate, FR, "fr")
    truth = [t for t in rec.tags.tags if t.viseme != "sil"]
    got = [t for t in a.tags.tags if t.viseme != "sil"]
    pairs = match_phones([t.phoneme for t in truth], [t.phoneme for t in got])
    assert len(pairs) == len(truth)
    err = np.array([abs(truth[i].time - got[j].time) for i, j in pairs])
    assert err.mean() < 0.015 and np.percentile(err, 95) < 0.04, err
    assert [t.viseme for t in got] == [t.viseme for t in truth]  # the phones' visemes kept
    with pytest.raises(InputError, match="--text.*backwards"):
        align_dtw(audio, rec.sample_rate, FR_OTHER, "fr")
    with pytest.raises(InputError, match="--lang.*read as fr"):
        align_dtw(audio, rec.sample_rate, FR, "de")
    kept = align_dtw(audio, rec.sample_rate, FR_OTHER, "fr", force=True)
    assert kept.ratio > a.ratio


def test_align_lang_command(french, tmp_path):
    rec, audio = french
    wav = tmp_path / "fr.wav"
    write_wav(wav, np.clip(np.round(audio), -32768, 32767).astype(np.int16), rec.sample_rate)
    out = tmp_path / "fr.tags.json"
    r = subprocess.run([LIPSYNC, "align", wav, "--text", FR, "--lang", "fr", "-o", out],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    tags = json.loads(out.read_text())
    assert tags["format"] == "lipsync.tags" and sum(t["viseme"] == "PP" for t in tags["tags"]) >= 2
    for args, field in ((["--text", FR, "--lang", "xx"], "--lang"), (["--text", FR_OTHER, "--lang", "fr"], "--text"),
                        (["--text", FR, "--lang", "fr", "--dict", wav], "--dict")):
        bad = tmp_path / "bad.json"
        r = subprocess.run([LIPSYNC, "align", wav, *args, "-o", bad], capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and field in r.stderr and not bad.exists(), (args, r.stderr)
    assert "fr-fr" in subprocess.run([LIPSYNC, "align", wav, "--text", FR, "--lang", "xx", "-o", tmp_path / "x.json"],
                                     capture_output=True, text=True).stderr  # the voices listed
