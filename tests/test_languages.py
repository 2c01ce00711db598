"""`lipsync say --voice LANG` for languages other than English: espeak-ng's IPA phoneme events
through the language-independent table (data/ipa_visemes.toml)."""

import json
import subprocess
import sys

import pytest

from lipsync_core.speech.phonemes import ipa_visemes
from lipsync_core.speech.tts import say

# one sentence each with bilabials, labiodentals and rounded vowels
SENTENCES = {
    "de": "Peter findet zwei Vögel und ein Buch über Wien.",
    "fr": "Pierre boit du vin avec une fourchette bleue.",
    "es": "Pablo fuma en Madrid y bebe vino con su madre.",  # no /v/: "vino" starts with b
    "it": "Paolo vuole bere un buon vino con sua madre.",
    "pt": "Paulo bebe vinho e fala com a mãe no Brasil.",
    "cs": "Petr vidí modrou vodu a malou fialovou knihu.",
    "pl": "Piotr bardzo lubi wodę i mówi po polsku.",
    "nl": "Peter woont in een mooi huis bij de fiets.",
    "fi": "Pekka ui vesissä ja puhuu suomea hyvin.",
    "el": "Ο Πέτρος βλέπει τη θάλασσα και μιλάει πολύ φωναχτά.",
}
BILABIAL = set("p b m ɸ β".split())
LABIODENTAL = set("f v ɱ ʋ".split())
ROUNDED = set("y ʏ ʉ u ʊ ø œ ɵ o ɔ ɒ".split())


@pytest.mark.parametrize("lang", sorted(SENTENCES))
def test_every_phone_of_ten_languages_maps_and_each_class_looks_right(lang):
    sp = say(SENTENCES[lang], voice=lang)
    assert sp.unknown == [], sp.unknown
    speech = [p for p in sp.phones if p.phoneme != "SIL"]
    assert len(speech) >= 15
    firsts = [(p, ipa_visemes(p.phoneme)[0][0]) for p in speech]
    seen = {"PP": 0, "FF": 0, "round": 0}
    for p, first in firsts:
        if first in BILABIAL:
            assert p.viseme == "PP", p
            seen["PP"] += 1
        elif first in LABIODENTAL:
            assert p.viseme == "FF", p
            seen["FF"] += 1
        elif first in ROUNDED:
            assert p.viseme in ("ou", "oh"), p
            seen["round"] += 1
    assert all(seen.values()), seen
    # the tags carry the IPA and the viseme, and every speech tag a word of the transcript
    tagged = [t for t in sp.tags.tags if t.viseme != "sil"]
    assert all(t.word for t in tagged)
    assert {t.word for t in tagged} <= {w.strip(".,") for w in SENTENCES[lang].split()}


def test_a_bilabial_starts_at_its_closure_in_another_language():
    sp = say("Papa bebe.", voice="es")
    x = sp.audio.astype(float)
    loud = (x * x).mean() ** 0.5
    for p in sp.phones:
        if p.phoneme in ("p",):
            first_10ms = x[int(p.start * 16000): int(p.start * 16000) + 160]
            assert (first_10ms * first_10ms).mean() ** 0.5 < 0.2 * loud


def test_unknown_voice_exits_2_with_the_list(tmp_path):
    r = subprocess.run([sys.executable, "-m", "lipsync_core", "say", "Hallo", "--voice", "xx-nope",
                        "-o", str(tmp_path / "a.wav")], capture_output=True, text=True)
    assert r.returncode == 2 and "--voice" in r.stderr and "fr" in r.stderr and "de" in r.stderr
    assert not (tmp_path / "a.wav").exists()


def test_say_in_french_writes_tags_with_ipa(tmp_path):
    out, tags = tmp_path / "a.wav", tmp_path / "a.json"
    r = subprocess.run([sys.executable, "-m", "lipsync_core", "say", "Bonjour Pierre.", "--voice",
                        "fr", "-o", str(out), "--tags", str(tags)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    entries = json.loads(tags.read_text())["tags"]
    assert [e["phoneme"] for e in entries if e["viseme"] == "PP"][:2] == ["b", "p"]
