"""What an alignment is: its phones with times and scores, the tags built from them, its words.
Data only, so that the aligner (`align`) and the transcript checks (`transcript_checks`) that
judge its result both import it and neither imports the other."""

from __future__ import annotations

from dataclasses import dataclass, field

from lipsync_core.tags import TagTrack


@dataclass(frozen=True)
class AlignedPhone:
    phoneme: str
    start: float  # s
    end: float    # s
    word: str | None
    confidence: float | None = None  # the word's (0-1)
    gop: float | None = None         # this phone's (a pause's too)
    word_index: int | None = None    # which word of the transcript
    release: float | None = None     # a stop's burst (s), where the audio shows one


@dataclass
class Alignment:
    """Phones with times (s), the tags built from them, the words with their times and
    confidence (0-1), the words that needed a pronunciation from espeak-ng (``oov``: word ->
    ARPAbet), and, with ``force``, what the checks would have refused (``flagged``)."""

    phones: list[AlignedPhone]
    tags: TagTrack
    words: list[tuple[str, float, float]]
    oov: dict[str, str] = field(default_factory=dict)
    confidence: list[float] = field(default_factory=list)
    flagged: list[str] = field(default_factory=list)
    #: a short line's phones aligned again with every senone scored (rule `short_line_words`)
    all_senones: list[AlignedPhone] | None = None
    #: the highest ``--min-confidence`` the transcript passes (`transcript_checks.passes_up_to`): what a
    #: known-good line tells `lipsync_core.speech.calibration`
    passes_up_to: float = 1.0
