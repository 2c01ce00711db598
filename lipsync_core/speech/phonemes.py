"""Phoneme symbol tables: espeak-ng mnemonics and IPA to ARPAbet (``data/*_arpabet.toml``), and
IPA of any language to our visemes (``data/ipa_visemes.toml``)."""

from __future__ import annotations

import tomllib
import unicodedata
from functools import cache
from importlib import resources

#: Marks removed from IPA labels before lookup: stress, length, syllabicity and other diacritics.
_IPA_STRIP = set("ˈˌːˑ̩̯̃ʰʷʲˠˤ̚ʼ̥̬̪̺̻.")


@cache
def _table(name: str) -> dict:
    text = resources.files("lipsync_core").joinpath(f"data/{name}.toml").read_text(encoding="utf-8")
    return tomllib.loads(text)


def espeak_split() -> float:
    """Share of an espeak phoneme's duration its first ARPAbet phoneme gets when it maps to two."""
    return float(_table("espeak_arpabet")["split"])


def espeak_to_arpabet(mnemonic: str) -> list[str] | None:
    """ARPAbet phonemes of an espeak-ng mnemonic (stress marks ignored); ``["SIL"]`` for a pause,
    ``[]`` for a zero-length marker, None when unknown."""
    m = mnemonic.strip().lstrip("',%=")
    table = _table("espeak_arpabet")["map"]
    if m in table:
        return table[m].split()
    if m in ("", "_", ";", "||", "|"):
        return []
    # Variants such as "I2" or "t#": try without the trailing decoration.
    base = m.rstrip("0123456789#-")
    return table[base].split() if base in table else None


def ipa_to_arpabet(label: str) -> list[str]:
    """ARPAbet phonemes of an IPA label (a phone, or a run of phones), longest symbol first.
    Raises KeyError naming the first unknown symbol."""
    table = _table("ipa_arpabet")["map"]
    s = "".join(ch for ch in unicodedata.normalize("NFD", label) if ch not in _IPA_STRIP)
    s = unicodedata.normalize("NFC", s)
    longest = max(len(k) for k in table)
    out, i = [], 0
    while i < len(s):
        for n in range(min(longest, len(s) - i), 0, -1):
            if s[i:i + n] in table:
                out.extend(table[s[i:i + n]].split())
                i += n
                break
        else:
            raise KeyError(s[i])
    return out


#: Combining marks and modifier letters dropped before an IPA viseme lookup (tone letters too).
_IPA_MODIFIERS = set("ˈˌːˑʰʷʲˠˤʼ˞ˀ˥˦˧˨˩ⁿˡ‿.-")  # "-": espeak marks a syllable edge


@cache
def ipa_viseme_table() -> dict[str, str]:
    """IPA symbol -> viseme, from ``data/ipa_visemes.toml`` (every class of both sections)."""
    data = _table("ipa_visemes")
    out: dict[str, str] = {}
    for section in ("consonants", "vowels"):
        for name, entry in data[section].items():
            for sym in entry["symbols"]:
                if sym in out:
                    raise ValueError(f"ipa_visemes.toml: {sym!r} is in two classes ({name})")
                out[unicodedata.normalize("NFC", sym)] = entry["viseme"]
    return out


def ipa_visemes(label: str) -> list[tuple[str, str]]:
    """(segment, viseme) for each IPA segment of ``label`` (any language), longest symbol first;
    stress, length, tone and diacritics ignored. Raises KeyError naming the first unknown
    symbol; ``[]`` for a label of marks only."""
    table = ipa_viseme_table()
    s = "".join(ch for ch in unicodedata.normalize("NFD", label.strip())
                if not unicodedata.combining(ch) and ch not in _IPA_MODIFIERS and ch != "\u0361")
    s = unicodedata.normalize("NFC", s)
    longest = max(len(k) for k in table)
    out, i = [], 0
    while i < len(s):
        if s[i].isspace():
            i += 1
            continue
        for n in range(min(longest, len(s) - i), 0, -1):
            if s[i:i + n] in table:
                out.append((s[i:i + n], table[s[i:i + n]]))
                i += n
                break
        else:
            raise KeyError(s[i])
    return out
