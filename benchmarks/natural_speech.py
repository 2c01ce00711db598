"""Natural human recordings for the speech checks: the test recordings shipped in pocketsphinx's
source distribution on PyPI (five LibriVox sentences read by a human, public domain; "go forward
ten meters"; five card-game phrases), each with its transcript.

    .venv/bin/python benchmarks/natural_speech.py     # fetch into .cache/natural-speech (make does)

The sdist is fetched once by its pinned URL and checked against its SHA-256; only the recordings
and their transcripts are kept.
"""

from __future__ import annotations

import hashlib
import io
import sys
import tarfile
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CACHE = ROOT / ".cache" / "natural-speech"
SDIST = ("https://files.pythonhosted.org/packages/61/e7/13e0e787ff467218de880310d79cba14424f13b87171"
         "ac44af0bde1e428c/pocketsphinx-5.1.1.tar.gz")
SHA256 = "675778b309a22dfc9b7d37f7621976bba491d2a5f8c59696bd77fd6d07271355"
PREFIX = "pocketsphinx-5.1.1/test/data/"
CARDS = {"001": "ten of clubs", "002": "four queen of clubs", "003": "seven of clubs",
         "004": "five five", "005": "eight of spades four of clubs seven of hearts"}


def fetch(dest: Path = CACHE) -> Path:
    """The recordings folder, fetched first if it is not there. Raises OSError when offline."""
    if (dest / "done").exists():
        return dest
    with urllib.request.urlopen(SDIST, timeout=120) as r:
        data = r.read()
    if hashlib.sha256(data).hexdigest() != SHA256:
        raise OSError(f"{SDIST}: SHA-256 differs from the pinned one")
    tmp = dest.with_name(dest.name + ".tmp")
    tmp.mkdir(parents=True, exist_ok=True)
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
        for m in tar.getmembers():
            name = m.name.removeprefix(PREFIX)
            keep = (name.startswith("librivox/") and name.endswith((".wav", ".txt"))
                    or name.startswith("cards/") and name.endswith(".wav") or name == "goforward.raw")
            if m.isfile() and m.name.startswith(PREFIX) and keep:
                out = tmp / name.replace("/", "_")
                out.write_bytes(tar.extractfile(m).read())
    (tmp / "done").write_text("pocketsphinx-5.1.1 test data\n")
    if dest.exists():  # a half-made folder from an interrupted fetch
        import shutil

        shutil.rmtree(dest)
    tmp.replace(dest)
    return dest


def clips(dest: Path = CACHE) -> list[tuple[str, object, int, str]]:
    """(name, float samples, sample rate, transcript) for every recording, fetched if needed."""
    import numpy as np
    import soundfile as sf

    folder = fetch(dest)
    out = []
    for wav in sorted(folder.glob("librivox_*.wav")):
        x, sr = sf.read(wav)
        out.append((wav.stem.removeprefix("librivox_"), x, sr,
                    wav.with_suffix(".txt").read_text(encoding="utf-8").strip()))
    raw = np.frombuffer((folder / "goforward.raw").read_bytes(), dtype="<i2") / 32768.0
    out.append(("goforward", raw, 16000, "go forward ten meters"))
    for key, text in CARDS.items():
        x, sr = sf.read(folder / f"cards_{key}.wav")
        out.append((f"cards-{key}", x, sr, text))
    return out


if __name__ == "__main__":
    try:
        print(f"{len(clips())} recordings in {CACHE}")
    except OSError as e:
        print(f"warning: natural recordings not fetched ({e})", file=sys.stderr)
        sys.exit(0)
