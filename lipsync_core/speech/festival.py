"""Festival speech with its own segment times: a second synthetic voice family, unlike espeak-ng.

Festival (Debian ``festival``; voices ``festvox-us-slt-hts``, an HTS voice trained on a human
speaker, and ``festvox-kallpc16k``, a diphone voice) synthesizes the audio and reports every
segment's end in its Segment relation, so the phone times are exact for its audio. Its US phone
set maps to ARPAbet by ``data/festival_arpabet.toml``. Festival runs as a subprocess (``festival
-b``) on a Scheme script of ours; times are seconds.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
import tomllib
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np

from lipsync_core.errors import InputError

#: Short names of the voices the kit knows: Festival's voice name and the Debian package holding it.
VOICES = {"slt": ("cmu_us_slt_arctic_hts", "festvox-us-slt-hts"),
          "kal": ("kal_diphone", "festvox-kallpc16k")}
_INSTALL = "Debian: apt-get install festival festvox-us-slt-hts festvox-kallpc16k"


@dataclass(frozen=True)
class Segment:
    """A Festival segment as an ARPAbet phone: onset and end (s), its word as Festival spoke it
    (None: silence), and the index of the whitespace-separated input token it came from (so
    "3rd" or "$5" can be labelled with the transcript's own word)."""

    phoneme: str
    start: float
    end: float
    word: str | None
    token: int | None = None


@lru_cache(maxsize=1)
def phone_map() -> dict[str, str]:
    raw = tomllib.loads(resources.files("lipsync_core").joinpath("data/festival_arpabet.toml")
                        .read_text(encoding="utf-8"))
    return dict(raw["phones"])


def _scheme_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _executable() -> str:
    exe = shutil.which("festival")
    if exe is None:
        raise InputError(f"festival is not installed ({_INSTALL})", "festival")
    return exe


def _run_scheme(exe: str, script: str, tmp: str | Path, timeout: float) -> subprocess.CompletedProcess:
    """``festival -b`` on a Scheme script of ours, written into the temp folder ``tmp``."""
    path = Path(tmp) / "script.scm"
    path.write_text(script, encoding="utf-8")
    return subprocess.run([exe, "-b", str(path)], capture_output=True, text=True, timeout=timeout)


def package_of(voice: str) -> str | None:
    """The Debian package of a known voice, by its short or its Festival name."""
    return next((pkg for short, (name, pkg) in VOICES.items() if voice in (short, name)), None)


def version() -> str | None:
    """Festival's version (e.g. ``2.5.0``), or None where it is not installed."""
    exe = shutil.which("festival")
    return None if exe is None else _version_of(exe)


@lru_cache(maxsize=4)
def _version_of(exe: str) -> str | None:
    try:
        out = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=20).stdout
    except (OSError, subprocess.TimeoutExpired):
        return None
    parts = out.strip().split(":")  # "festival: Festival Speech Synthesis System: 2.5.0:release ..."
    return parts[2].strip() if len(parts) > 2 else (out.strip() or None)


def voice_name(voice: str) -> str:
    """Festival's name for ``voice``: a short name of `VOICES`, or an installed voice's own name
    (``cmu_us_slt_arctic_hts``). Raises `InputError` for anything else."""
    if voice in VOICES:
        return VOICES[voice][0]
    if re.fullmatch(r"[a-z0-9_]+", voice or ""):
        return voice
    raise InputError(f"unknown Festival voice {voice!r} (expected one of {', '.join(VOICES)}, or "
                     "an installed voice's name, e.g. cmu_us_slt_arctic_hts)", "--voice")


def installed_voices() -> list[str]:
    """The voices this machine's Festival has (its ``voice.list``); empty without Festival."""
    exe = shutil.which("festival")
    if exe is None:
        return []
    with tempfile.TemporaryDirectory(prefix="lipsync-festival-") as tmp:
        try:
            out = _run_scheme(exe, '(format t "VOICES %l\\n" (voice.list))\n', tmp, 60).stdout
        except (OSError, subprocess.TimeoutExpired):
            return []
    m = re.search(r"VOICES \((.*)\)", out)
    return m.group(1).split() if m else []


def voice_version(voice: str) -> str | None:
    """The Debian package version of a known voice (`VOICES`), where dpkg knows it."""
    package = package_of(voice)
    if package is None or shutil.which("dpkg-query") is None:
        return None
    try:
        r = subprocess.run(["dpkg-query", "-W", "-f", "${Version}", package],
                           capture_output=True, text=True, timeout=20)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return (r.stdout.strip() or None) if r.returncode == 0 else None


def voice_phones(voice: str) -> list[str]:
    """Every phone of ``voice``'s phone set, as Festival names them (the phone map must cover
    them all)."""
    name = voice_name(voice)
    exe = _executable()
    with tempfile.TemporaryDirectory(prefix="lipsync-festival-") as tmp:
        r = _run_scheme(exe, f"(voice_{name})\n(format t \"PHONES %l\\n\" (mapcar car (car (cdr (assoc "
                             "'phones (PhoneSet.description '(phones)))))))\n", tmp, 120)
    m = re.search(r"PHONES \((.*)\)", r.stdout)
    if m is None:
        raise InputError(f"cannot read the phone set of Festival voice {name}: "
                         f"{(r.stderr or r.stdout).strip()[:200]}", "--voice")
    return m.group(1).split()


# Top-level tokens are numbered before synthesis reads them out, so each segment can name the
# input token it came from (item.feat paths reach it through Word -> Token).
_SCRIPT = """({voice})
(set! utt (utt.synth (Utterance Text {text})))
(utt.save.wave utt {wav} 'riff)
(set! lsn 1)
(define (ls_number tok)
  (if tok (begin (item.set_feat tok "lsidx" lsn) (set! lsn (+ lsn 1)) (ls_number (item.next tok)))))
(ls_number (utt.relation.first utt 'Token))
(mapcar (lambda (s) (format t "SEG %s %f %s %s\\n" (item.name s) (item.feat s "end")
   (item.feat s "R:SylStructure.parent.parent.R:Token.parent.lsidx")
   (item.feat s "R:SylStructure.parent.parent.name")))
 (utt.relation.items utt 'Segment))
"""


def synthesize(text: str, voice: str = "slt") -> tuple[np.ndarray, int, list[Segment]]:
    """Speak ``text`` with Festival: float audio (mono, [-1, 1]), its sample rate (Hz, the
    voice's own: 32000 for slt, 16000 for kal), and its segments as ARPAbet phones. Raises
    `InputError` if Festival or the voice is missing (naming the package to install), or on a
    phone the map does not know."""
    import soundfile as sf

    name = voice_name(voice)
    exe = _executable()
    with tempfile.TemporaryDirectory(prefix="lipsync-festival-") as tmp:
        wav = Path(tmp) / "out.wav"
        script = _SCRIPT.format(voice=f"voice_{name}", text=_scheme_string(text),
                                wav=_scheme_string(str(wav)))
        try:
            r = _run_scheme(exe, script, tmp, 300)
        except subprocess.TimeoutExpired:
            raise InputError("festival did not finish in 300 s", "festival") from None
        if f"unbound variable : voice_{name}" in r.stdout + r.stderr:
            package = package_of(name)
            have = ", ".join(installed_voices()) or "none"
            hint = f"install the Debian package {package}" if package else _INSTALL
            raise InputError(f"Festival has no voice {name!r} ({hint}; installed: {have})", "--voice")
        if r.returncode != 0 or not wav.exists():
            raise InputError(f"festival failed: {(r.stderr or r.stdout).strip()[:300]}", "festival")
        audio, sr = sf.read(str(wav), dtype="float64", always_2d=False)
    mapping = phone_map()
    segments, start = [], 0.0
    for line in r.stdout.splitlines():
        if not line.startswith("SEG "):
            continue
        _, phone, end, token, word = line.split(" ", 4)
        if phone not in mapping:
            raise InputError(f"Festival phone {phone!r} of voice {name} is not in "
                             "data/festival_arpabet.toml", "festival")
        end_s = float(end)
        arpa = mapping[phone]
        silent = arpa == "SIL" or word == "0"
        segments.append(Segment(arpa, start, end_s, None if silent else word,
                                None if silent or token == "0" else int(token) - 1))
        start = end_s
    if audio.ndim > 1:
        audio = audio.mean(axis=1)
    return audio, int(sr), segments
