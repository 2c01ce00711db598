"""Festival speech with its own segment times: a second synthetic voice family, unlike espeak-ng.

Festival (Debian ``festival``; voices ``festvox-us-slt-hts``, an HTS voice trained on a human
speaker, and ``festvox-kallpc16k``, a diphone voice) synthesizes the audio and reports every
segment's end in its Segment relation, so the phone times are exact for its audio. Its US phone
set maps to ARPAbet by ``data/festival_arpabet.toml``. Festival runs as a subprocess (``festival
-b``) on a Scheme script of ours; times are seconds.
"""

from __future__ import annotations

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

#: Short names of the voices the kit knows, and Festival's voice procedures for them.
VOICES = {"slt": "voice_cmu_us_slt_arctic_hts", "kal": "voice_kal_diphone"}


@dataclass(frozen=True)
class Segment:
    """A Festival segment as an ARPAbet phone: onset and end (s), and its word (None: silence)."""

    phoneme: str
    start: float
    end: float
    word: str | None


@lru_cache(maxsize=1)
def phone_map() -> dict[str, str]:
    raw = tomllib.loads(resources.files("lipsync_core").joinpath("data/festival_arpabet.toml")
                        .read_text(encoding="utf-8"))
    return dict(raw["phones"])


def _scheme_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def version() -> str | None:
    """Festival's version (e.g. ``2.5.0``), or None where it is not installed."""
    exe = shutil.which("festival")
    if exe is None:
        return None
    try:
        out = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=20).stdout
    except (OSError, subprocess.TimeoutExpired):
        return None
    parts = out.strip().split(":")  # "festival: Festival Speech Synthesis System: 2.5.0:release ..."
    return parts[2].strip() if len(parts) > 2 else (out.strip() or None)


def synthesize(text: str, voice: str = "slt") -> tuple[np.ndarray, int, list[Segment]]:
    """Speak ``text`` with Festival: float audio (mono, [-1, 1]), its sample rate (Hz), and its
    segments as ARPAbet phones. Raises `InputError` if Festival or the voice is missing, or on a
    phone the map does not know."""
    import soundfile as sf

    if voice not in VOICES:
        raise InputError(f"unknown Festival voice {voice!r} (expected one of {', '.join(VOICES)})",
                         "--voice")
    exe = shutil.which("festival")
    if exe is None:
        raise InputError("festival is not installed (Debian: festival festvox-us-slt-hts "
                         "festvox-kallpc16k)", "festival")
    with tempfile.TemporaryDirectory(prefix="lipsync-festival-") as tmp:
        wav = Path(tmp) / "out.wav"
        script = Path(tmp) / "say.scm"
        script.write_text(
            f"({VOICES[voice]})\n"
            f"(set! utt (utt.synth (Utterance Text {_scheme_string(text)})))\n"
            f"(utt.save.wave utt {_scheme_string(str(wav))} 'riff)\n"
            "(mapcar (lambda (s) (format t \"SEG %s %f %s\\n\" (item.name s) (item.feat s \"end\")"
            " (item.feat s \"R:SylStructure.parent.parent.name\"))) (utt.relation.items utt 'Segment))\n",
            encoding="utf-8")
        r = subprocess.run([exe, "-b", str(script)], capture_output=True, text=True, timeout=120)
        if r.returncode != 0 or not wav.exists():
            raise InputError(f"festival failed: {(r.stderr or r.stdout).strip()[:300]}", "festival")
        audio, sr = sf.read(str(wav), dtype="float64", always_2d=False)
    mapping = phone_map()
    segments, start = [], 0.0
    for line in r.stdout.splitlines():
        if not line.startswith("SEG "):
            continue
        _, name, end, word = line.split(" ", 3)
        if name not in mapping:
            raise InputError(f"Festival phone {name!r} is not in data/festival_arpabet.toml", "festival")
        end_s = float(end)
        arpa = mapping[name]
        segments.append(Segment(arpa, start, end_s, None if arpa == "SIL" or word == "0" else word))
        start = end_s
    if audio.ndim > 1:
        audio = audio.mean(axis=1)
    return audio, int(sr), segments
