"""The benchmarks' English test sentences (`sentences.txt`), shared by the alignment, quality
and prosody benchmarks so that their sentence numbers (``--skip``, ``--limit``) agree."""

from __future__ import annotations

from pathlib import Path

TEXT = Path(__file__).resolve().with_name("sentences.txt")
SHORT = TEXT.with_name("short_lines.txt")


def sentences(path: Path = TEXT) -> list[str]:
    """The sentences (of ``path``: `TEXT`, or `SHORT`, lines of one or two words) in file order,
    blank lines and ``#`` comments left out."""
    lines = path.read_text(encoding="utf-8").splitlines()
    return [s.strip() for s in lines if s.strip() and not s.startswith("#")]
