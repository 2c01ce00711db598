"""Speech front end: forced alignment (pocketsphinx), TTS with exact timing (espeak-ng) and
importers of other tools' timing files, all producing `lipsync.tags`."""
