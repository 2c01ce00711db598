"""Speech front end: normalisation, espeak-ng TTS timing, pocketsphinx alignment, accuracy."""

import subprocess
import sys

import numpy as np
import pytest
import soundfile as sf

from conftest import ROOT
from lipsync_core.errors import InputError
from lipsync_core.speech.accuracy import evaluate_sentence, match_phones, summarize
from lipsync_core.speech.align import align, align_file, parse_dictionary
from lipsync_core.speech.espeak import synthesize
from lipsync_core.speech.normalize import normalize, number_words, ordinal_words, words_of
from lipsync_core.speech.tts import STOPS, say

sys.path.append(str(ROOT / "benchmarks"))
from sentences import sentences  # noqa: E402  (the benchmarks' sentences, numbered as there)


def test_sentence_set_is_big_enough():
    assert len(sentences()) >= 40


@pytest.mark.parametrize("n,words", [(0, "zero"), (15, "fifteen"), (42, "forty two"),
                                     (100, "one hundred"), (1250, "one thousand two hundred fifty"),
                                     (2000000, "two million")])
def test_number_words(n, words):
    assert " ".join(number_words(n)) == words


def test_ordinals_and_normalisation():
    assert ordinal_words(21) == ["twenty", "first"]
    assert ordinal_words(12) == ["twelfth"] and ordinal_words(40) == ["fortieth"]
    toks = normalize("Dr. Krejsa's 42 cats—can’t they? 3.5% of 1,000 in the 2nd row")
    assert words_of(toks) == ["doctor", "krejsa's", "forty", "two", "cats", "can't", "they",
                              "three", "point", "five", "percent", "of", "one", "thousand", "in",
                              "the", "second", "row"]
    assert toks[2].text == "42" and toks[2].words == ("forty", "two")


def test_say_exact_timing_and_words():
    text = "Please bring my brother a bowl of soup."
    sp = say(text)
    syn = synthesize(text)
    assert sp.sample_rate == 16000 and sp.audio.dtype == np.int16
    assert sp.tags.duration == pytest.approx(len(sp.audio) / 16000, abs=1e-3)
    assert sp.unknown == []
    # A second synthesis of the same text can start a few samples apart: compare within 2 ms.
    releases = np.array([e.sample / syn.sample_rate for e in syn.phonemes])
    for p in sp.phones:
        if p.phoneme in STOPS:
            # The tag starts at the closure: before the release, by at most 80 ms.
            later = releases[releases >= p.start - 0.002]
            assert later.size and later.min() - p.start <= 0.08 + 0.002
        elif p.phoneme not in ("R",):  # r-coloured diphthongs split their second half
            assert np.abs(releases - p.start).min() <= 0.002
    words = [t.word for t in sp.tags.tags if t.word]
    assert words[0] == "Please" and "brother" in words and words[-1] == "soup"
    ms = [t for t in sp.tags.tags if t.phoneme in ("P", "B", "M")]
    assert len(ms) == 6 and all(t.viseme == "PP" for t in ms)


def test_stop_closure_is_silent():
    sp = say("Keep a tap.")
    x = sp.audio.astype(float)
    loud = np.sqrt(np.mean(x**2))
    for p in sp.phones:
        if p.phoneme == "P":
            closure = x[int(p.start * 16000): int(p.start * 16000) + 160]  # first 10 ms
            assert np.sqrt(np.mean(closure**2)) < 0.2 * loud


def test_say_options():
    slow = say("Hello there, Anna.", rate=110, sample_rate=22050)
    fast = say("Hello there, Anna.", rate=250)
    assert slow.sample_rate == 22050
    assert slow.tags.duration > 1.5 * fast.tags.duration


@pytest.fixture(scope="module")
def accuracy():
    subset = sentences()[::5]  # 9 sentences, short to long
    return subset, [evaluate_sentence(s, snr_db=30.0, seed=i) for i, s in enumerate(subset)]


def test_alignment_accuracy_targets(accuracy):
    subset, results = accuracy
    s = summarize(results)
    assert s["recovery_rate"] >= 0.95, [r.error for r in results]
    assert s["onset_mae"] <= 0.030
    assert s["onset_p95"] <= 0.060
    assert s["phones_matched"] >= 0.9 * s["phones_truth"]


def test_match_phones():
    assert match_phones(list("ABCD"), list("AXCD")) == [(0, 0), (2, 2), (3, 3)]
    assert match_phones(list("ABC"), list("ABBC")) in ([(0, 0), (1, 1), (2, 3)], [(0, 0), (1, 2), (2, 3)])


@pytest.fixture(scope="module")
def secret():
    text = "Can you keep a secret? Doctor Krejsa has 42 cats!"
    sp = say(text)
    return text, sp.audio / 32768.0


def test_align_reports_oov_and_user_dict(secret):
    text, audio = secret
    a = align(audio, 16000, text)
    assert "krejsa" in a.oov
    assert [w for w, _, _ in a.words][:3] == ["Can", "you", "keep"]
    b = align(audio, 16000, text, {"krejsa": "K R EY JH S AH"})
    assert "krejsa" not in b.oov
    assert [t.phoneme for t in b.tags.tags if t.word == "Krejsa"][:4] == ["K", "R", "EY", "JH"]


@pytest.mark.parametrize("wrong", ["Nothing like what was said at all, really.",
                                   "Can you keep a secret?",
                                   "Can you keep a secret? Doctor Krejsa has 42 cats and 7 dogs!"])
def test_align_mismatch_is_loud(secret, wrong):
    _, audio = secret
    with pytest.raises(InputError, match="transcript|implausible|failed"):
        align(audio, 16000, wrong, source="x.wav")


def test_align_any_format_rate_and_channels(tmp_path, secret):
    text, audio = secret
    from scipy.signal import resample_poly
    up = resample_poly(audio, 441, 160)  # 44.1 kHz
    stereo = np.column_stack([up, 0.5 * up])
    for name in ("a.flac", "a.ogg", "a.wav"):
        sf.write(tmp_path / name, stereo, 44100)
        result = align_file(tmp_path / name, text)
        assert [w for w, _, _ in result.words][-1] == "cats"


def test_integer_pcm_aligns_as_its_float_and_integer_scaled_floats_are_refused(secret):
    """`say` gives int16: once clipped to [-1, 1] as if float, it aligned as noise (a right
    espeak-ng line was refused); integers are now scaled, and floats far past full scale refused."""
    text, audio = secret
    pcm = np.round(audio * 32768.0).clip(-32768, 32767).astype(np.int16)
    a, b = align(audio, 16000, text), align(pcm, 16000, text)
    assert [(p.phoneme, p.start, p.end) for p in a.phones] == [(p.phoneme, p.start, p.end) for p in b.phones]
    assert a.passes_up_to == pytest.approx(b.passes_up_to, abs=0.01)
    with pytest.raises(ValueError, match="peak at .*expected \\[-1, 1\\]"):
        align(pcm.astype(np.float64), 16000, text)


def test_resample_is_band_limited_exact_in_length_and_undelayed():
    """Recordings mostly come at 44.1 or 48 kHz; the aligner works at 16 kHz."""
    from lipsync_core.speech.audio import resample

    for sr in (44100, 48000, 22050, 8000):
        t = np.arange(int(2.0 * sr)) / sr
        y = resample(0.5 * np.sin(2 * np.pi * 1000 * t), sr, 16000)
        assert abs(len(y) - 2.0 * 16000) <= 1
        ref = 0.5 * np.sin(2 * np.pi * 1000 * np.arange(len(y)) / 16000)
        mid = slice(800, len(y) - 800)  # away from the ends' transients
        err = np.sum((y[mid] - ref[mid]) ** 2) / np.sum(ref[mid] ** 2)
        assert err < 1e-5, (sr, err)  # in phase (no delay) and in level: under -50 dB
    # a 10 kHz tone is above 16 kHz audio's 8 kHz Nyquist: removed, not folded down to 6 kHz
    t = np.arange(2 * 44100) / 44100
    y = resample(0.5 * np.sin(2 * np.pi * 10000 * t), 44100, 16000)
    assert np.sqrt(np.mean(y[800:-800] ** 2)) < 0.5 / np.sqrt(2) * 1e-3
    assert resample(np.zeros(0), 44100, 16000).size == 0
    click = np.zeros(44100)
    click[22050] = 1.0
    assert abs(int(np.argmax(resample(click, 44100, 16000))) - 8000) <= 1


def test_an_empty_upper_band_is_filled_with_quiet_noise_and_only_there():
    """A telephone or 8 kHz recording resampled to 16 kHz has nothing above ~3.6 kHz, which the
    16 kHz acoustic model never saw: that band gets noise 40 dB under the recording, the band
    below is left as it was, and a recording that is full-band (or ends only at 6 kHz, as a
    low-bitrate codec can) is not touched."""
    from lipsync_core.speech.audio import empty_above, fill_empty_band, resample, speech_input

    rng = np.random.default_rng(3)
    wide = rng.standard_normal(3 * 16000) * 0.1
    assert empty_above(wide) is None and fill_empty_band(wide) is wide
    assert empty_above(resample(resample(wide, 16000, 12000), 12000, 16000)) is None  # ends at 5.5-6
    narrow = resample(resample(wide, 16000, 8000), 8000, 16000)
    edge = empty_above(narrow)
    assert edge is not None and 3500 <= edge <= 4000
    filled = fill_empty_band(narrow)
    spec = np.abs(np.fft.rfft(filled - narrow)) ** 2
    freqs = np.fft.rfftfreq(len(narrow), 1 / 16000)
    assert spec[freqs < edge - 50].sum() < 1e-9 * spec.sum()  # the band below: as it was
    added = np.mean((filled - narrow) ** 2) / np.mean(narrow ** 2)
    assert 10 ** -4.2 < added < 10 ** -3.8  # -40 dB
    assert np.array_equal(fill_empty_band(narrow), filled)  # the same noise every time
    assert speech_input(filled, 16000) is filled  # filled once: nothing left empty
    assert empty_above(np.zeros(16000)) is None and empty_above(np.ones(100)) is None


def test_a_recording_at_44k_aligns_without_scipy_signal(tmp_path, secret):
    """Importing scipy.signal cost a one-line `lipsync align` of a 44.1 kHz recording ~1.5 s
    here (2.8 s against 0.9 s at 16 kHz); `say` at another rate than espeak-ng's paid it too."""
    text, audio = secret
    from lipsync_core.speech.audio import resample

    sf.write(tmp_path / "a.wav", resample(audio, 16000, 44100), 44100)
    code = ("import sys; from lipsync_core.entry import main\n"
            f"code = main(['align', {str(tmp_path / 'a.wav')!r}, '--text', {text!r}, "
            f"'-o', {str(tmp_path / 't.json')!r}])\n"
            f"code += main(['say', 'Hello there.', '-o', {str(tmp_path / 's.wav')!r}, "
            "'--rate', '44100'])\n"
            "print(code, 'scipy.signal' in sys.modules, 'scipy' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[-3:] == ["0", "False", "False"], r.stdout + r.stderr
    assert sf.info(tmp_path / "s.wav").samplerate == 44100


def test_unreadable_audio(tmp_path):
    bad = tmp_path / "x.wav"
    bad.write_bytes(b"RIFF0000WAVEjunk")
    with pytest.raises(InputError, match="x.wav: cannot read audio"):
        align_file(bad, "hello")


def test_dictionary_parse():
    d = parse_dictionary(";;; comment\nKREJSA  K R EY1 S AH0\nkrejsa(2) K R EH S AH\n")
    assert d == {"krejsa": "K R EY S AH"}
    with pytest.raises(InputError, match="line 2: unknown ARPAbet"):
        parse_dictionary("a AH\nb QQ\n", "my.dict")


def test_long_recording_aligns_in_one_pass():
    """About 40 s of speech, many sentences, pauses between them. With ``force``: espeak-ng's
    audio for a text depends on what the process synthesized before (its noise source and
    timing carry over: the same line twice differs), and in some of those states the aligner
    scores one short word of the 111 ('it') far under the rest, which the checks refuse; this
    test is about the alignment, the checks have their own."""
    text = " ".join(sentences()[:16])
    sp = say(text)
    assert sp.tags.duration > 30
    result = align(sp.audio / 32768.0, 16000, text, force=True)
    assert len(result.flagged) <= 1
    words = [w for w, _, _ in result.words]
    assert len(words) == len(words_of(normalize(text)))
    truth = [p for p in sp.phones if p.phoneme != "SIL"]
    hyp = [p for p in result.phones if p.phoneme != "SIL"]
    pairs = match_phones([p.phoneme for p in truth], [p.phoneme for p in hyp])
    err = np.array([abs(hyp[j].start - truth[i].start) for i, j in pairs])
    assert len(pairs) > 0.9 * len(truth) and err.mean() < 0.03


@pytest.mark.parametrize("text, pause", [
    ("Nobody knows where the old map came from.", None),
    ("Before you leave the office, please make sure that all the computers are switched off.",
     (1.35, 1.49)),
])
def test_speech_parked_in_a_pause_is_aligned_again(tmp_path, monkeypatch, text, pause):
    """pocketsphinx's defaults put a pause over "came" / "make" in these (espeak-ng, a fresh
    process, so the audio is the same every run) and squeeze the word into 30 ms phones; the
    aligner then tries again with pauses made unlikely. Real pauses stay."""
    import json

    import lipsync_core.speech.align as aligner

    wav, tags = tmp_path / "a.wav", tmp_path / "a.json"
    subprocess.run([sys.executable, "-m", "lipsync_core", "say", text, "-o", str(wav),
                    "--tags", str(tags)], check=True, capture_output=True)
    truth = [t for t in json.loads(tags.read_text())["tags"] if t.get("phoneme") not in (None, "SIL")]
    with monkeypatch.context() as m:
        m.setattr(aligner, "PAUSE_PROBS", aligner.PAUSE_PROBS[:1])
        # the pause that took the word, or the word squeezed into 30 ms phones
        with pytest.raises(InputError, match="aligned as a pause|far under the recording"):
            align_file(wav, text)
    # espeak-ng's formant voice fits the acoustic model loosely: the confidence checks are not
    # what this test is about
    result = align_file(wav, text, force=True)
    speech = [p for p in result.phones if p.phoneme != "SIL"]
    errors = [abs(speech[j].start - truth[i]["time"])
              for i, j in match_phones([t["phoneme"] for t in truth], [p.phoneme for p in speech])]
    assert len(errors) >= 0.9 * len(truth)
    assert np.mean(errors) < 0.025 and max(errors) < 0.12
    pauses = [(p.start, p.end) for p in result.phones[1:-1] if p.phoneme == "SIL"]
    if pause:
        assert any(s < pause[1] and e > pause[0] for s, e in pauses)


def test_the_cmu_lookup_finds_what_a_scan_finds():
    """The aligner finds a transcript's words in pocketsphinx's CMU dictionary by bisection,
    which holds only while the file is sorted by word: both are checked, and the lookup gives
    every variant line a full scan gives, for words at the ends, in the middle, with variants,
    with apostrophes, and for words the dictionary lacks."""
    from lipsync_core.speech.align import _cmu_text, cmu_lines

    text = _cmu_text()
    lines = [line for line in text.split("\n") if line]
    heads = [line.split(" ", 1)[0].split("(", 1)[0] for line in lines]
    assert heads == sorted(heads), "the CMU dictionary is no longer sorted by word"
    rng = np.random.default_rng(3)
    words = {heads[0], heads[-1], "read", "the", "a", "don't", "zzzzzz", "aaaaaa-not", "mother-in-law",
             *(heads[i] for i in rng.integers(0, len(heads), 300))}
    scan: dict[str, list[str]] = {}
    for head, line in zip(heads, lines, strict=True):
        scan.setdefault(head, []).append(line)
    for w in words:
        assert cmu_lines(text, w) == scan.get(w, []), w
    assert len(cmu_lines(text, "read")) >= 2 and cmu_lines(text, "zzzzzz") == []


_SAME_CALL = """
import hashlib
from lipsync_core.speech.forked import can_fork
from lipsync_core.speech.espeak import EspeakError, synthesize, text_to_phonemes

def key(s):
    return hashlib.sha256(s.audio.tobytes()).hexdigest(), [(p.mnemonic, p.sample) for p in s.phonemes]

text = "Can you keep a secret?"
first = key(synthesize(text))
synthesize(text, pitch=70)
synthesize("Guten Morgen", voice="de", ipa=True)
text_to_phonemes("hello world")
again = key(synthesize(text))
try:
    synthesize(text, voice="xx-no-such-voice")
    refused = False
except EspeakError as e:
    refused = "xx-no-such-voice" in str(e)
print(can_fork(), first == again, refused, first[0])
"""


def test_the_same_espeak_call_gives_the_same_samples_whatever_came_before():
    """espeak-ng's voice source carries its state from one utterance to the next (the same line
    said twice in one process came out a few samples longer or shorter, a phone's end up to 1 ms
    apart): each synthesis starts from a process that has synthesized nothing, so a line comes
    out the same after other lines, another pitch or another language as first in a fresh
    process, and an unknown voice is still refused (checked in a fresh, single-threaded
    process: a test runner's threads rightly stop the fork)."""
    runs = [subprocess.run([sys.executable, "-c", _SAME_CALL], capture_output=True, text=True,
                           timeout=120) for _ in range(2)]
    for r in runs:
        assert r.returncode == 0, r.stderr[-2000:]
    out = [r.stdout.split() for r in runs]
    can = sys.platform.startswith("linux")
    assert out[0][:3] == [str(can), str(can), "True"]
    assert out[0][3] == out[1][3]  # the first call of two processes
