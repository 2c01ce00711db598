"""Transcript normalisation for alignment: case, punctuation, numbers, abbreviations.

``normalize("Dr. Krejsa has 42 cats!")`` gives tokens that keep the original word beside the
dictionary words it becomes: ``[("Dr.", ["doctor"]), ("Krejsa", ["krejsa"]),
("has", ["has"]), ("42", ["forty", "two"]), ("cats!", ["cats"])]``. Contractions keep their
apostrophe (``can't``, ``everything's``), as the CMU dictionary spells them.
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

_ONES = ("zero one two three four five six seven eight nine ten eleven twelve thirteen fourteen "
         "fifteen sixteen seventeen eighteen nineteen").split()
_TENS = "_ _ twenty thirty forty fifty sixty seventy eighty ninety".split()
_SCALES = [(10**12, "trillion"), (10**9, "billion"), (10**6, "million"), (1000, "thousand")]
_ORDINAL = {"one": "first", "two": "second", "three": "third", "five": "fifth", "eight": "eighth",
            "nine": "ninth", "twelve": "twelfth"}


@dataclass(frozen=True)
class Token:
    """A transcript word as written and the lower-case dictionary words it is spoken as."""

    text: str
    words: tuple[str, ...]


@lru_cache(maxsize=1)
def _tables() -> dict:
    text = resources.files("lipsync_core").joinpath("data/text_normalization.toml").read_text()
    return tomllib.loads(text)


def number_words(n: int) -> list[str]:
    """Cardinal English words for a non-negative integer: 42 -> ['forty', 'two']."""
    if n < 20:
        return [_ONES[n]]
    if n < 100:
        return [_TENS[n // 10]] + ([_ONES[n % 10]] if n % 10 else [])
    if n < 1000:
        return [_ONES[n // 100], "hundred"] + (number_words(n % 100) if n % 100 else [])
    for scale, name in _SCALES:
        if n >= scale:
            rest = n % scale
            return number_words(n // scale) + [name] + (number_words(rest) if rest else [])
    raise AssertionError(n)


def ordinal_words(n: int) -> list[str]:
    """Ordinal words: 21 -> ['twenty', 'first']."""
    words = number_words(n)
    last = words[-1]
    if last in _ORDINAL:
        words[-1] = _ORDINAL[last]
    elif last.endswith("y"):
        words[-1] = last[:-1] + "ieth"
    else:
        words[-1] = last + "th"
    return words


_NUMBER = re.compile(r"^(\d{1,3}(?:,\d{3})+|\d+)(?:\.(\d+))?$")
_ORD = re.compile(r"^(\d+)(st|nd|rd|th)$", re.IGNORECASE)
_PUNCTUATION = ".,;:!?\"()[]{}«»“”‘’…-–—"
_WORD_CHARS = re.compile(r"[^\w']+", re.UNICODE)


def _spoken(piece: str) -> list[str]:
    tables = _tables()
    low = piece.lower()
    if low in tables["abbreviations"]:
        return tables["abbreviations"][low].split()
    core = piece.strip(_PUNCTUATION)
    if not core:
        return []
    if core in tables["symbols"]:
        return tables["symbols"][core].split()
    suffix: list[str] = []
    if core.endswith("%"):
        core, suffix = core[:-1], tables["symbols"]["%"].split()
    m = _ORD.match(core)
    if m:
        return ordinal_words(int(m.group(1))) + suffix
    m = _NUMBER.match(core)
    if m:
        words = number_words(int(m.group(1).replace(",", "")))
        if m.group(2):
            words += ["point"] + [_ONES[int(d)] for d in m.group(2)]
        return words + suffix
    core = core.replace("’", "'").replace("‘", "'")
    out = []
    for part in _WORD_CHARS.split(core.lower()):
        part = part.strip("'_")
        if part:
            out.append(part)
    return out + suffix


def normalize(text: str) -> list[Token]:
    """Split a transcript into `Token`s: words as written and as the aligner's dictionary words.
    Tokens that say nothing (lone punctuation) are dropped."""
    tokens = []
    for piece in text.split():
        for sub in re.split(r"(?<=[A-Za-z])[-–—/](?=[A-Za-z0-9])|(?<=\d)[-–—/](?=[A-Za-z])", piece):
            words = _spoken(sub)
            if words:
                tokens.append(Token(sub, tuple(words)))
    return tokens


def bare_word(text: str) -> str:
    """A transcript word without the punctuation around it: ``"fine."`` -> ``"fine"``."""
    return text.strip(_PUNCTUATION)


def words_of(tokens: list[Token]) -> list[str]:
    """The flat word sequence of ``tokens``."""
    return [w for t in tokens for w in t.words]
