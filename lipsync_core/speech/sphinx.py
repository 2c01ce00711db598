"""pocketsphinx decoders, made fresh for each utterance."""

from __future__ import annotations

from pathlib import Path

FRAME = 0.01  # s, pocketsphinx's frame shift


def new_decoder(dictionary_text: str, **config):
    """A fresh pocketsphinx decoder (``config``: its options) over ``dictionary_text`` (CMU
    format). Fresh every time: a decoder carries feature state from one utterance to the next
    (the same audio aligned after another gave another path, measured), and with a small
    dictionary it loads in ~30 ms."""
    import tempfile

    import pocketsphinx

    with tempfile.NamedTemporaryFile("w", suffix=".dict", delete=False, encoding="utf-8") as f:
        f.write(dictionary_text)
    try:
        return pocketsphinx.Decoder(loglevel="FATAL", dict=f.name, **config)
    finally:
        Path(f.name).unlink(missing_ok=True)
