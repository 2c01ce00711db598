"""lipsync_core, the ground floor: the constraint solver (Krejsa & Liarokapis) and its baselines,
viseme data, the tags and clip formats, metrics, and the speech front end (alignment, TTS, importers).
Pure library: arrays and dataclasses in and out, no printing, no network; it imports no other part."""

from lipsync_core.errors import InputError

__version__ = "0.1.0"

__all__ = ["InputError", "__version__"]
