"""The stimulus spec's ``[voice]``: which engine speaks the phrases that have no recording.

A spec names an ``engine`` (espeak or festival) and may name a ``fallback`` for a machine that
lacks it; each engine's settings sit in its own table (``[voice.festival] name = "slt"``,
``[voice.espeak] name, speed, pitch``) or, for the main engine, flat in ``[voice]`` (the layout
of version-1 specs, which spoke espeak-ng). `resolve` turns that into the one engine and voice
this build uses, with the versions that made the audio: the manifest records it, and it is part
of every synthesized phrase's input hash, so a change of voice or engine rebuilds the audio.
"""

from __future__ import annotations

from lipsync_core.errors import InputError
from lipsync_core.speech import festival
from lipsync_core.speech.espeak import version

ENGINES = ("espeak", "festival")
#: Settings each engine takes, with their defaults (rate, Hz, applies to both).
SETTINGS = {"espeak": {"name": "en-us", "speed": 160, "pitch": 50}, "festival": {"name": "slt"}}
RATE = 16000
#: The spec keys of [voice] (toml_schema.check_keys form).
KEYS = {"engine": None, "fallback": None, "name": None, "speed": None, "pitch": None, "rate": None,
        **{e: dict.fromkeys(SETTINGS[e]) for e in ENGINES}}


def check(voice: dict, src: str) -> None:
    """Static checks of a spec's [voice] (names and types); availability is `resolve`'s."""
    engine = voice.get("engine", "espeak")
    if engine not in ENGINES:
        raise InputError(f"expected one of {', '.join(ENGINES)}, got {engine!r}", src, "voice.engine")
    fallback = voice.get("fallback")
    if fallback is not None and (fallback not in ENGINES or fallback == engine):
        raise InputError(f"expected the other engine ({', '.join(e for e in ENGINES if e != engine)}),"
                         f" got {fallback!r}", src, "voice.fallback")
    for e in filter(None, (engine, fallback)):
        settings(voice, e, src)
    rate = voice.get("rate", RATE)
    if isinstance(rate, bool) or not isinstance(rate, int) or not 8000 <= rate <= 192000:
        raise InputError(f"expected a sample rate in Hz from 8000 to 192000, got {rate!r}", src, "voice.rate")


def settings(voice: dict, engine: str, src: str = "spec") -> dict:
    """``engine``'s settings from [voice]: its defaults, the flat keys when it is the main
    engine, then its own table."""
    flat = {k: voice[k] for k in ("name", "speed", "pitch") if k in voice}
    own = voice.get(engine, {})
    if not isinstance(own, dict):
        raise InputError("expected a table of voice settings", src, f"voice.{engine}")
    given = {**(flat if engine == voice.get("engine", "espeak") else {}), **own}
    extra = set(given) - set(SETTINGS[engine])
    if extra:
        raise InputError("applies to engine espeak only (a Festival voice keeps its own pace and "
                         "pitch)", src, f"voice.{sorted(extra)[0]}")
    out = {**SETTINGS[engine], **given}
    if not isinstance(out["name"], str) or not out["name"]:
        raise InputError(f"expected a voice name, got {out['name']!r}", src, "voice.name")
    for k in ("speed", "pitch"):
        if k in out and (isinstance(out[k], bool) or not isinstance(out[k], int)):
            raise InputError(f"expected an integer, got {out[k]!r}", src, f"voice.{k}")
    return out


def _unavailable(engine: str, name: str) -> tuple[str, str] | None:
    """Why ``engine`` cannot speak with voice ``name`` here, and the spec key at fault
    (``engine`` when the engine is missing, ``ENGINE.name`` when the voice is), or None."""
    if engine == "espeak":
        try:
            version()
        except Exception as e:  # noqa: BLE001 - any failure to load the library is "unavailable"
            return f"espeak-ng cannot be loaded ({e})", "engine"
        return None

    if festival.version() is None:
        return "Festival is not installed (Debian: festival festvox-us-slt-hts festvox-kallpc16k)", "engine"
    try:
        wanted = festival.voice_name(name)
    except InputError as e:
        return e.message, f"{engine}.name"
    installed = festival.installed_voices()
    if wanted not in installed:
        package = festival.package_of(name)
        hint = f"; Debian package {package}" if package else ""
        return (f"Festival has no voice {name!r} (installed: {', '.join(installed) or 'none'}{hint})",
                f"{engine}.name")
    return None


def _versions(engine: str, name: str) -> dict:
    if engine == "espeak":
        return {"espeak-ng": version()}

    return {"festival": festival.version(), "voice": festival.voice_version(name)}


def resolve(voice: dict, src: str = "spec") -> dict:
    """The engine, voice and settings this machine speaks the spec's phrases with: the main
    engine, or the fallback (with the reason) where the main one is missing. Raises
    `InputError` naming what to install when neither can speak."""
    check(voice, src)
    engine = voice.get("engine", "espeak")
    fallback = voice.get("fallback")
    chosen, why = engine, _unavailable(engine, settings(voice, engine, src)["name"])
    reason = why[0] if why else None
    if why is not None:
        if fallback is None:
            raise InputError(reason, src, f"voice.{why[1]}")
        second = _unavailable(fallback, settings(voice, fallback, src)["name"])
        if second is not None:
            raise InputError(f"{reason}; the fallback too: {second[0]}", src, "voice.fallback")
        chosen = fallback
    own = settings(voice, chosen, src)
    return {"engine": chosen, **own, "rate": voice.get("rate", RATE), "requested": engine,
            "fallback_reason": reason, "versions": _versions(chosen, own["name"])}

