"""Stop onsets refined from the audio (lipsync_core.speech.boundaries), and Festival as a second,
non-espeak voice family (lipsync_core.speech.festival)."""

import shutil

import numpy as np
import pytest

from lipsync_core.speech.align import AlignedPhone, align
from lipsync_core.speech.boundaries import frame_energy, refine_stops
from lipsync_core.speech.tts import MAX_CLOSURE

SR = 16000


def vowel(seconds: float, f0: float = 120.0, amp: float = 0.3) -> np.ndarray:
    t = np.arange(int(seconds * SR)) / SR
    return amp * sum(np.sin(2 * np.pi * f0 * k * t) / k ** 0.5 for k in range(1, 34)) / 6


def closure(seconds: float, murmur: float = 0.0) -> np.ndarray:
    """Silence (with a little noise), or a voiced closure's low murmur (a 120 Hz voice bar)."""
    t = np.arange(int(seconds * SR)) / SR
    rng = np.random.default_rng(0)
    return murmur * np.sin(2 * np.pi * 120 * t) + 1e-4 * rng.standard_normal(t.size)


def phones(*rows):
    return [AlignedPhone(p, a, b, None) for p, a, b in rows]


@pytest.mark.parametrize("murmur", [0.0, 0.05])
def test_an_early_stop_moves_to_its_closure(murmur):
    """The aligner put B 30 ms early, in the vowel; the closure (silent, or voiced with a murmur
    below the band that marks it) starts at 0.30 s."""
    x = np.concatenate([vowel(0.30), closure(0.06, murmur), vowel(0.24)])
    out = refine_stops(phones(("AH", 0.0, 0.27), ("B", 0.27, 0.40), ("AH", 0.40, 0.60)), x, SR)
    assert out[1].start == pytest.approx(0.30, abs=0.006)
    assert out[0].end == out[1].start and out[2].start == 0.40


def test_after_a_pause_the_closure_is_a_stops_length():
    x = np.concatenate([closure(0.30), vowel(0.3)])
    out = refine_stops(phones(("SIL", 0.0, 0.16), ("B", 0.16, 0.40), ("AH", 0.40, 0.6)), x, SR)
    assert out[1].start == pytest.approx(0.30 - MAX_CLOSURE, abs=0.006)


def test_no_closure_in_the_audio_leaves_the_onset():
    x = vowel(0.6)
    rows = (("AH", 0.0, 0.27), ("B", 0.27, 0.40), ("AH", 0.40, 0.60))
    assert refine_stops(phones(*rows), x, SR) == phones(*rows)
    # and a quiet run that ends after the stop's own sound is not its closure
    x = np.concatenate([vowel(0.30), closure(0.2), vowel(0.1)])
    assert refine_stops(phones(*rows), x, SR)[1].start == 0.27


def test_band_energy_ignores_the_voice_bar():
    e = frame_energy(np.concatenate([vowel(0.1), closure(0.1, 0.1)]), SR)
    assert e[2:18].min() > 20 * e[22:38].max()


festival = pytest.mark.skipif(shutil.which("festival") is None, reason="festival not installed")


@festival
@pytest.mark.parametrize("voice", ["slt", "kal"])
def test_festival_speech_aligns_within_targets(voice):
    """Audio that is not espeak's: Festival's voices, truth from its own segments."""
    from lipsync_core.speech.accuracy import match_phones
    from lipsync_core.speech.festival import synthesize

    text = "Peter and the purple printer never swim in cream, Jim."
    audio, sr, segs = synthesize(text, voice)
    assert sr in (16000, 32000) and len(audio) / sr == pytest.approx(segs[-1].end, abs=0.05)
    assert [s.word for s in segs if s.word][:2] == ["Peter", "Peter"]
    assert {s.phoneme for s in segs} >= {"P", "ER", "SIL", "M"}
    r = align(audio, sr, text)
    truth = [s for s in segs if s.phoneme != "SIL"]
    hyp = [p for p in r.phones if p.phoneme != "SIL"]
    pairs = match_phones([p.phoneme for p in truth], [p.phoneme for p in hyp])
    errors = np.array([abs(hyp[j].start - truth[i].start) for i, j in pairs])
    assert len(pairs) >= 0.9 * len(truth)
    assert errors.mean() <= 0.030 and np.percentile(errors, 95) <= 0.060
