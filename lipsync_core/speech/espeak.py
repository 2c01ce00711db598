"""espeak-ng through its C API (ctypes): synthesis with phoneme and word events, and
text-to-phonemes for pronunciations.

The library and its voice data come from the PyPI package ``espeakng-loader`` (which bundles
libespeak-ng 1.52 and ``espeak-ng-data``), so no system package is needed. espeak-ng keeps global
state, so every call here holds one lock.
"""

from __future__ import annotations

import ctypes
import threading
from dataclasses import dataclass

import numpy as np

from lipsync_core.speech.forked import call_forked, can_fork

_EVENT_WORD, _EVENT_SENTENCE, _EVENT_END, _EVENT_PHONEME = 1, 2, 5, 7
_AUDIO_OUTPUT_SYNCHRONOUS = 2
_INIT_PHONEME_EVENTS, _INIT_PHONEME_IPA, _INIT_DONT_EXIT = 0x0001, 0x0002, 0x8000
_POS_CHARACTER, _CHARS_UTF8 = 1, 1
_RATE, _PITCH = 1, 3


class _Id(ctypes.Union):
    _fields_ = [("number", ctypes.c_int), ("name", ctypes.c_char_p), ("string", ctypes.c_char * 8)]


class _Event(ctypes.Structure):
    _fields_ = [("type", ctypes.c_int), ("unique_identifier", ctypes.c_uint),
                ("text_position", ctypes.c_int), ("length", ctypes.c_int),
                ("audio_position", ctypes.c_int), ("sample", ctypes.c_int),
                ("user_data", ctypes.c_void_p), ("id", _Id)]


_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.c_short), ctypes.c_int,
                             ctypes.POINTER(_Event))


@dataclass(frozen=True)
class PhonemeEvent:
    """An espeak phoneme (its mnemonic) starting at ``sample`` of the synthesized audio."""

    mnemonic: str
    sample: int


@dataclass(frozen=True)
class WordEvent:
    """A word starting at ``sample``; ``start``/``length`` locate it in the input text (chars)."""

    start: int
    length: int
    sample: int


@dataclass(frozen=True)
class Synthesis:
    audio: np.ndarray          # int16 samples, mono
    sample_rate: int           # Hz (22050 for espeak-ng's voices)
    phonemes: list[PhonemeEvent]
    words: list[WordEvent]


class EspeakError(RuntimeError):
    """espeak-ng could not be loaded or refused a request (unknown voice, ...)."""


class _Espeak:
    def __init__(self):
        try:
            import espeakng_loader
        except ImportError as e:  # pragma: no cover - installed with the kit
            raise EspeakError("espeak-ng is not installed (pip install espeakng-loader)") from e
        self.lib = ctypes.CDLL(espeakng_loader.get_library_path())
        self.lib.espeak_TextToPhonemes.restype = ctypes.c_char_p
        self.lib.espeak_TextToPhonemes.argtypes = [ctypes.POINTER(ctypes.c_char_p), ctypes.c_int,
                                                   ctypes.c_int]
        self._data = espeakng_loader.get_data_path().encode()
        self._chunks: list[np.ndarray] = []
        self._events: list[tuple[int, int, int, int, bytes]] = []
        self._cb = _CALLBACK(self._on_audio)  # kept alive as long as the library may call it
        self.lock = threading.Lock()
        self.ipa: bool | None = None
        self.used = False  # whether this process has synthesized (its voice source's state moved)
        self._start(ipa=False)

    def _start(self, ipa: bool) -> None:
        """(Re)initialise the library: phoneme events carry mnemonics, or IPA with ``ipa`` (a
        flag of the initialisation, so switching means starting again)."""
        if self.ipa is not None:
            self.lib.espeak_Terminate()
        flags = _INIT_PHONEME_EVENTS | _INIT_DONT_EXIT | (_INIT_PHONEME_IPA if ipa else 0)
        self.rate = self.lib.espeak_Initialize(_AUDIO_OUTPUT_SYNCHRONOUS, 0, self._data, flags)
        if self.rate <= 0:
            raise EspeakError("espeak-ng failed to initialise")
        self.lib.espeak_SetSynthCallback(self._cb)
        self.ipa, self.voice = ipa, None

    def _on_audio(self, wav, n, events) -> int:
        if n > 0:
            self._chunks.append(np.ctypeslib.as_array(wav, shape=(n,)).copy())
        i = 0
        while events[i].type != 0:
            e = events[i]
            name = bytes(e.id.string).split(b"\0")[0] if e.type == _EVENT_PHONEME else b""
            self._events.append((e.type, e.text_position, e.length, e.sample, name))
            i += 1
        return 0

    def set_voice(self, voice: str) -> None:
        if voice != self.voice:
            if self.lib.espeak_SetVoiceByName(voice.encode()) != 0:
                raise EspeakError(f"unknown espeak-ng voice {voice!r}")
            self.voice = voice


_engine: _Espeak | None = None
_engine_lock = threading.Lock()


def engine() -> _Espeak:
    global _engine
    with _engine_lock:
        if _engine is None:
            _engine = _Espeak()
        return _engine


def synthesize(text: str, voice: str = "en-us", rate: int = 160, pitch: int = 50,
               ipa: bool = False) -> Synthesis:
    """Speak ``text``: int16 audio and the phoneme and word events espeak-ng produced.

    ``rate`` in words per minute (80-450), ``pitch`` 0-100. Phoneme events name espeak's
    mnemonics, or with ``ipa`` the phonemes in IPA (pauses as ""). Word events' text positions are
    0-based character offsets into ``text``.

    The same call gives the same samples and events: espeak-ng carries its voice source's state
    from one utterance to the next (no call of its API resets it; restarting the library does
    not), which moved a phone's end by up to 1 ms and the length by a few samples from one call to
    the next, so each synthesis runs in a forked child of a process that has synthesized nothing
    (~15 ms more here). Where this process cannot fork (`lipsync_core.speech.forked.can_fork`: another thread
    running, not Linux) it synthesizes here, and from then on depends on what came before.
    """
    e = engine()  # loaded and initialised here, once, so that each child starts from this state
    if can_fork() and not e.used:
        return call_forked(_synthesize, e, text, voice, rate, pitch, ipa)
    e.used = True
    return _synthesize(e, text, voice, rate, pitch, ipa)


def _synthesize(e: _Espeak, text: str, voice: str, rate: int, pitch: int, ipa: bool) -> Synthesis:
    with e.lock:
        if e.ipa != ipa:
            e._start(ipa)
        e.set_voice(voice)
        e.lib.espeak_SetParameter(_RATE, int(rate), 0)
        e.lib.espeak_SetParameter(_PITCH, int(pitch), 0)
        e._chunks, e._events = [], []
        data = text.encode("utf-8")
        err = e.lib.espeak_Synth(data, len(data) + 1, 0, _POS_CHARACTER, 0, _CHARS_UTF8, None, None)
        e.lib.espeak_Synchronize()
        if err != 0:
            raise EspeakError(f"espeak_Synth failed (error {err})")
        chunks, events = e._chunks, e._events
    audio = np.concatenate(chunks) if chunks else np.zeros(0, dtype=np.int16)
    # espeak counts text positions in characters from 1.
    phonemes = [PhonemeEvent(name.decode("utf-8", "replace"), s)
                for typ, _, _, s, name in events if typ == _EVENT_PHONEME]
    words = [WordEvent(pos - 1, length, s) for typ, pos, length, s, _ in events if typ == _EVENT_WORD]
    return Synthesis(audio, e.rate, phonemes, words)


def text_to_phonemes(text: str, voice: str = "en-us") -> list[str]:
    """espeak-ng's phoneme mnemonics for ``text`` (one clause), stress marks kept."""
    e = engine()
    with e.lock:
        if e.ipa:
            e._start(False)
        e.set_voice(voice)
        buf = ctypes.c_char_p(text.encode("utf-8"))
        out: list[str] = []
        # phonememode: bits 0-3 = 0 for mnemonics; bits 8-23 hold a separator character, here a
        # space, so the mnemonics come out one by one instead of run together.
        mode = ord(" ") << 8
        while buf.value:
            res = e.lib.espeak_TextToPhonemes(ctypes.byref(buf), _CHARS_UTF8, mode)
            if res:
                out.extend(res.decode("utf-8", "replace").split())
    return out


class _Voice(ctypes.Structure):
    _fields_ = [("name", ctypes.c_char_p), ("languages", ctypes.c_char_p),
                ("identifier", ctypes.c_char_p), ("gender", ctypes.c_ubyte), ("age", ctypes.c_ubyte),
                ("variant", ctypes.c_ubyte), ("xx1", ctypes.c_ubyte), ("score", ctypes.c_int),
                ("spare", ctypes.c_void_p)]


def voices() -> list[str]:
    """The language names of every espeak-ng voice (``en-us``, ``fr-fr``, ``de`` ...), sorted:
    what ``--voice`` accepts."""
    e = engine()
    with e.lock:
        e.lib.espeak_ListVoices.restype = ctypes.POINTER(ctypes.POINTER(_Voice))
        e.lib.espeak_ListVoices.argtypes = [ctypes.c_void_p]
        arr = e.lib.espeak_ListVoices(None)
        out, i = set(), 0
        while arr[i]:
            langs = arr[i].contents.languages  # a priority byte, then the language name
            if langs and len(langs) > 1:
                out.add(langs[1:].decode("utf-8", "replace"))
            i += 1
    return sorted(out)


def version() -> str:
    """The loaded libespeak-ng's version string (e.g. ``1.52.0``)."""
    e = engine()
    with e.lock:
        e.lib.espeak_Info.restype = ctypes.c_char_p
        e.lib.espeak_Info.argtypes = [ctypes.c_void_p]
        return e.lib.espeak_Info(None).decode("ascii", "replace")
