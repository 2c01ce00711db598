import contextlib
import json

import pytest
from hypothesis import given
from hypothesis import strategies as st

from lipsync_core.errors import InputError
from lipsync_core.importers import (
    import_file,
    parse_audacity,
    parse_rhubarb,
    parse_textgrid,
    rhubarb_shapes,
)

LONG = '''File type = "ooTextFile"
Object class = "TextGrid"

xmin = 0
xmax = 1.2
tiers? <exists>
size = 2
item []:
    item [1]:
        class = "IntervalTier"
        name = "words"
        xmin = 0
        xmax = 1.2
        intervals: size = 3
        intervals [1]:
            xmin = 0
            xmax = 0.2
            text = ""
        intervals [2]:
            xmin = 0.2
            xmax = 0.7
            text = "moon"
        intervals [3]:
            xmin = 0.7
            xmax = 1.2
            text = ""
    item [2]:
        class = "IntervalTier"
        name = "phones"
        xmin = 0
        xmax = 1.2
        intervals: size = 5
        intervals [1]:
            xmin = 0
            xmax = 0.2
            text = "sil"
        intervals [2]:
            xmin = 0.2
            xmax = 0.3
            text = "M"
        intervals [3]:
            xmin = 0.3
            xmax = 0.55
            text = "UW1"
        intervals [4]:
            xmin = 0.55
            xmax = 0.7
            text = "N"
        intervals [5]:
            xmin = 0.7
            xmax = 1.2
            text = ""
'''

SHORT_IPA = '''File type = "ooTextFile"
Object class = "TextGrid"

0
0.9
<exists>
1
"IntervalTier"
"phones"
0
0.9
4
0
0.1
""
0.1
0.3
"tʃ"
0.3
0.6
"iː"
0.6
0.9
"z"
'''


def test_long_textgrid_arpabet_with_words():
    tr = parse_textgrid(LONG)
    assert [(t.time, t.viseme, t.phoneme, t.word) for t in tr.tags] == [
        (0.0, "sil", "SIL", None), (0.2, "PP", "M", "moon"), (0.3, "ou", "UW", "moon"),
        (0.55, "nn", "N", "moon"), (0.7, "sil", "SIL", None)]
    assert tr.duration == 1.2


def test_short_textgrid_ipa():
    tr = parse_textgrid(SHORT_IPA)
    assert [(t.viseme, t.phoneme) for t in tr.tags] == [("sil", "SIL"), ("CH", "CH"), ("ih", "IY"),
                                                        ("SS", "Z")]


def test_textgrid_errors_name_the_line():
    with pytest.raises(InputError, match=r"line 1: not a Praat TextGrid"):
        parse_textgrid("hello")
    bad = LONG.replace('text = "UW1"', 'text = "Q!"')
    line = next(i for i, s in enumerate(bad.splitlines(), 1) if '"Q!"' in s)
    with pytest.raises(InputError, match=f"line {line}: label 'Q!'"):
        parse_textgrid(bad, "x.TextGrid")
    bad = LONG.replace("xmax = 0.55\n", "xmax = oops\n", 1)
    with pytest.raises(InputError, match="line"):
        parse_textgrid(bad)
    with pytest.raises(InputError, match="no tier named 'phonez'"):
        parse_textgrid(LONG, tier="phonez")


def test_rhubarb_tsv_and_json():
    tsv = "0.00\tX\n0.05\tA\n0.27\tF\n0.41\tX\n"
    tr = parse_rhubarb(tsv)
    assert [(t.time, t.viseme) for t in tr.tags] == [(0.0, "sil"), (0.05, "PP"), (0.27, "ou"),
                                                     (0.41, "sil")]
    js = json.dumps({"metadata": {"duration": 0.6}, "mouthCues": [
        {"start": 0.0, "end": 0.05, "value": "X"}, {"start": 0.05, "end": 0.3, "value": "G"},
        {"start": 0.3, "end": 0.6, "value": "X"}]})
    tr = parse_rhubarb(js)
    assert [t.viseme for t in tr.tags] == ["sil", "FF", "sil"] and tr.duration == 0.6
    assert set(rhubarb_shapes()) == set("ABCDEFGHX")
    with pytest.raises(InputError, match="line 2: unknown mouth shape 'Q'"):
        parse_rhubarb("0.0\tX\n0.1\tQ\n")
    with pytest.raises(InputError, match=r"mouthCues\[0\]"):
        parse_rhubarb('{"mouthCues": [{"start": "a"}]}')


def test_audacity_labels():
    txt = "0.100000\t0.200000\tM\n\\\t100.0\t2000.0\n0.2\t0.35\tuː\n0.35\t0.35\taa\n"
    tr = parse_audacity(txt)
    assert [(t.time, t.viseme, t.phoneme) for t in tr.tags] == [(0.1, "PP", "M"), (0.2, "ou", "UW"),
                                                                (0.35, "aa", None)]
    with pytest.raises(InputError, match="line 1: expected start, end and label"):
        parse_audacity("0.1 0.2 M\n")
    with pytest.raises(InputError, match="line 2: start/end must be seconds"):
        parse_audacity("0.1\t0.2\tM\nx\t0.3\tB\n")


def test_import_file_and_unsorted(tmp_path):
    p = tmp_path / "x.TextGrid"
    p.write_text(LONG, encoding="utf-16")
    assert len(import_file(p, "textgrid").tags) == 5
    q = tmp_path / "c.txt"
    q.write_text("0.5\t0.6\tM\n0.2\t0.3\tB\n")
    with pytest.raises(InputError, match="sorted"):
        import_file(q, "audacity")


@given(st.text(max_size=300))
def test_fuzz_textgrid(text):
    with contextlib.suppress(InputError):
        parse_textgrid('File type = "ooTextFile"\nObject class = "TextGrid"\n' + text)


@given(st.text(alphabet="0123456789.\tABCDEFGHXQ \n{}[]\":,mouthCues", max_size=120))
def test_fuzz_rhubarb(text):
    with contextlib.suppress(InputError):
        parse_rhubarb(text)


# The IPA chart's pulmonic consonants and vowels, each with what its class must look like on
# the face; a future edit of data/ipa_visemes.toml that breaks one fails here.
IPA_EXPECTED = {
    "PP": "p b m ɸ β ʙ", "FF": "f v ɱ ʋ", "TH": "θ ð", "DD": "t d ʈ ɖ",
    "SS": "s z", "CH": "ʃ ʒ ʂ ʐ ɕ ʑ", "nn": "n ɳ l ɭ ʎ ɲ", "RR": "r ɾ ɹ ɻ ʀ",
    "kk": "k g c ɟ q ɢ x ɣ χ ʁ ç ʝ ŋ ɴ h ɦ ʔ ħ ʕ",
    "ou": "w y ʏ ʉ u ʊ", "oh": "ø œ o ɔ ɒ", "ih": "j i ɪ ɨ ɯ", "E": "e ɛ",
    "aa": "ə ɐ ʌ æ a ɑ",
}


def test_every_ipa_symbol_maps_by_its_class():
    from lipsync_core.speech.phonemes import ipa_viseme_table, ipa_visemes

    for viseme, symbols in IPA_EXPECTED.items():
        for sym in symbols.split():
            got = ipa_visemes(sym)
            assert len(got) == 1 and got[0][1] == viseme, sym
    table = ipa_viseme_table()
    rounded = set("y ʏ ʉ u ʊ ø œ ɵ ɞ o ɔ ɶ ɒ w ɥ".split())
    for sym, viseme in table.items():
        if sym in rounded:
            assert viseme in ("ou", "oh"), sym        # rounded sounds narrow
        elif viseme in ("ou", "oh"):
            assert sym in rounded or sym == "ʍ", sym  # and nothing else does
    # diacritics, length, stress, tone and tie bars do not change the class
    for label, viseme in (("bʲ", "PP"), ("ˈaː", "aa"), ("ɛ̃", "E"), ("t͡ʃ", "CH"), ("pʰ", "PP"),
                          ("ɔ̃", "oh"), ("a˥˩", "aa"), ("m̩", "PP"), ("v̥", "FF")):
        assert ipa_visemes(label)[0][1] == viseme, label
    with pytest.raises(KeyError):
        ipa_visemes("ǃ")  # a click: not in the table, named


def _textgrid(labels: list[str], step: float = 0.1) -> str:
    n = len(labels)
    rows = []
    for i, lab in enumerate(labels):
        rows += [f"{i * step:.3f}", f"{(i + 1) * step:.3f}", f'"{lab}"']
    return ("File type = \"ooTextFile\"\nObject class = \"TextGrid\"\n\n0\n"
            f"{n * step:.3f}\n<exists>\n1\n\"IntervalTier\"\n\"phones\"\n0\n{n * step:.3f}\n{n}\n"
            + "\n".join(rows) + "\n")


@pytest.mark.parametrize("labels, visemes", [
    # French "bonjour, une fenêtre" as Montreal Forced Aligner's French IPA model writes it
    (["", "b", "ɔ̃", "ʒ", "u", "ʁ", "y", "n", "f", "ə", "n", "ɛ", "t", "ʁ", ""],
     ["sil", "PP", "oh", "CH", "ou", "kk", "ou", "nn", "FF", "aa", "nn", "E", "DD", "kk", "sil"]),
    # German "schöne Pfeife"
    (["ʃ", "øː", "n", "ə", "pf", "aɪ̯", "f", "ə"],
     ["CH", "oh", "nn", "aa", "PP", "aa", "FF", "aa"]),
])
def test_ipa_textgrids_of_other_languages_import(labels, visemes):
    tr = parse_textgrid(_textgrid(labels))
    got = [t.viseme for t in tr.tags]
    # neighbours with the same viseme merge into one tag
    want = [v for i, v in enumerate(visemes) if i == 0 or v != visemes[i - 1]]
    assert got == want
    with pytest.raises(InputError, match="unknown symbol"):
        parse_textgrid(_textgrid(["b", "ǃ"]))
