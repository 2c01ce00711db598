"""The study protocol (``protocols/*.toml``) and its questionnaires, validated on load."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from lipsync_core.errors import InputError
from lipsync_core.toml_schema import ANY, check_keys, close_matches
from study_app.contract import aspects, contract, tlx_dimensions, vrux_components
from study_app.design import SCHEMES

STEPS = ("consent", "demographics", "practice", "trials", "vrux", "tlx", "comments", "debrief", "done")
SCALES = {"likert7": 7, "slider": 101}
MESSAGE_KEYS = {"title": None, "body": None, "body_vr": None, "body_desktop": None, "button": None}
PROTOCOL_KEYS = {
    "format": None, "version": None, "name": None, "practice": None, "steps": None,
    "ordering": {"scheme": None},
    "rating": {"scale": None, "labels": None},
    "trials": {"require_play": None},
    "questionnaires": {ANY: None},
    "messages": {k: MESSAGE_KEYS for k in ("consent", "text", "debrief", "done")},
}
QUESTIONNAIRE_KEYS = {
    "format": None, "version": None, "id": None, "scale": {"min": None, "max": None},
    "anchors": None, "pairwise": None,
    "items": [{"id": None, "text": None, "text_desktop": None, "kind": None, "min": None, "max": None,
               "options": None, "anchors": None, "component": None, "reverse": None}],
    "dimensions": [{"id": None, "title": None, "text": None, "anchors": None}],
}


@dataclass
class Protocol:
    name: str
    steps: list[str]
    scheme: str
    scale: str
    scale_points: int
    labels: list[str]
    practice: str | None
    aspects: list[str]
    statements: dict[str, str]
    questionnaires: dict[str, dict] = field(default_factory=dict)
    require_play: bool = True  # the server refuses a trial's ratings before its phrase played
    messages: dict[str, dict] = field(default_factory=dict)  # page name -> title, body, ...
    sha256: str = ""  # of everything above (`content_sha256`): what a participant was given
    source: str = ""
    file_sha256: str = ""  # of the protocol file's bytes alone (what stores before 2026-12 kept)


def snapshot(p: Protocol) -> str:
    """The whole protocol as JSON, as a study's store records it at its first start."""
    return json.dumps(dataclasses.asdict(p), sort_keys=True)


def from_snapshot(raw: str) -> Protocol:
    """A protocol back from `snapshot`."""
    return Protocol(**json.loads(raw))


def content_sha256(p: Protocol) -> str:
    """SHA-256 of what a protocol shows and scores by (its steps, statements, scale, ordering,
    questionnaires with their wording, pages of text): the questionnaire and message files it
    reads count as much as its own file does."""
    body = {k: v for k, v in dataclasses.asdict(p).items() if k not in ("sha256", "source", "file_sha256")}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def _read_toml(path: Path, what: str, schema: dict | None = None) -> dict:
    try:
        text = path.read_text(encoding="utf-8")
        data = tomllib.loads(text)
    except OSError as e:
        raise InputError(f"cannot read {what} ({e.strerror})", str(path)) from None
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"invalid TOML: {e}", str(path)) from None
    if schema is not None:
        check_keys(data, schema, str(path), text)
    return data


def default_messages() -> dict[str, dict]:
    """The bundled pages of text (``messages.toml``), by page name."""
    path = Path(str(resources.files("study_app").joinpath("messages.toml")))
    raw = _read_toml(path, "messages", {"format": None, "version": None, **PROTOCOL_KEYS["messages"]})
    return {k: v for k, v in raw.items() if isinstance(v, dict)}


def _questionnaire(path: Path, expect: str) -> dict:
    q = _read_toml(path, "questionnaire", QUESTIONNAIRE_KEYS)
    src = str(path)
    if q.get("format") != "lipsync.questionnaire" or q.get("id") != expect:
        raise InputError(f'expected format = "lipsync.questionnaire" and id = "{expect}"', src, "format")
    if expect == "vrux":
        comps = set(vrux_components())
        items = q.get("items", [])
        for i, it in enumerate(items):
            if it.get("component") not in comps:
                raise InputError(f"unknown component {it.get('component')!r}", src, f"items[{i}]")
            if not isinstance(it.get("reverse"), bool):
                raise InputError("reverse must be true or false", src, f"items[{i}]")
        missing = comps - {it["component"] for it in items}
        if missing:
            raise InputError(f"no items for component(s) {', '.join(sorted(missing))}", src, "items")
    if expect == "tlx":
        ids = [d.get("id") for d in q.get("dimensions", [])]
        if ids != tlx_dimensions():
            raise InputError(f"dimensions must be {', '.join(tlx_dimensions())} in that order", src,
                             "dimensions")
    if expect == "demographics":
        ids = {it.get("id") for it in q.get("items", [])}
        if not {"age", "gender", "daily_computer_use"} <= ids:
            raise InputError("items must include age, gender and daily_computer_use", src, "items")
    return q


def load_protocol(path: str | Path | None = None) -> Protocol:
    """Load and validate a protocol (default: the bundled ``protocols/paper.toml``)."""
    path = Path(path) if path else Path(str(resources.files("study_app").joinpath("protocols/paper.toml")))
    raw_bytes = path.read_bytes() if path.exists() else b""
    raw = _read_toml(path, "protocol", PROTOCOL_KEYS)
    src = str(path)
    if raw.get("format") != "lipsync.protocol" or raw.get("version") != 1:
        raise InputError('expected format = "lipsync.protocol", version = 1', src, "format")
    steps = raw.get("steps", list(STEPS))
    if not isinstance(steps, list):
        raise InputError("steps must be a list of step names", src, "steps")
    for i, s in enumerate(steps):
        if s not in STEPS:
            raise InputError(f"unknown step {s!r}{close_matches(s, STEPS)}; steps are drawn from "
                             f"{', '.join(STEPS)}", src, f"steps[{i}]")
        if s in steps[:i]:
            raise InputError(f"step {s!r} appears twice", src, f"steps[{i}]")
    if steps[-1:] != ["done"]:
        raise InputError("steps must end with done", src, "steps")
    if "trials" not in steps:
        raise InputError("steps must include trials", src, "steps")
    scheme = raw.get("ordering", {}).get("scheme", "random")
    if scheme not in SCHEMES:
        raise InputError(f"unknown scheme {scheme!r} (expected one of {', '.join(SCHEMES)})", src,
                         "ordering.scheme")
    rating = raw.get("rating", {})
    scale = rating.get("scale", "likert7")
    if scale not in SCALES:
        raise InputError(f"unknown scale {scale!r} (expected likert7 or slider)", src, "rating.scale")
    labels = rating.get("labels", [])
    if scale == "likert7" and len(labels) != 7:
        raise InputError("a likert7 scale needs 7 labels", src, "rating.labels")
    qs = {}
    qdir = Path(str(resources.files("study_app").joinpath("questionnaires")))
    for key, fname in raw.get("questionnaires", {}).items():
        if key.endswith("_wording"):
            continue
        qpath = (path.parent / fname) if (path.parent / fname).exists() else qdir / fname
        qs[key] = _questionnaire(qpath, key)
        wording = raw["questionnaires"].get(f"{key}_wording")
        if wording:  # the experimenter's licensed wording, by item id
            texts = _read_toml(path.parent / wording, "wording",
                               {"items": {ANY: None}}).get("items", {})
            known = {it["id"] for it in qs[key].get("items", [])}
            unknown = set(texts) - known
            if unknown:
                raise InputError(f"wording for unknown item(s) {', '.join(sorted(unknown))}",
                                 str(path.parent / wording), "items")
            for it in qs[key].get("items", []):
                it["text"] = texts.get(it["id"], it["text"])
    for needed in ("demographics", "vrux", "tlx"):
        if needed in steps and needed not in qs:
            raise InputError(f"step {needed} needs questionnaires.{needed}", src, "questionnaires")
    require_play = raw.get("trials", {}).get("require_play", True)
    if not isinstance(require_play, bool):
        raise InputError("require_play must be true or false", src, "trials.require_play")
    messages = default_messages()
    for name, own in raw.get("messages", {}).items():
        for k, v in own.items():
            if not isinstance(v, str):
                raise InputError("expected text", src, f"messages.{name}.{k}")
        base = messages[name]
        if "body" in own:  # the protocol's own words replace the defaults' per-mode variants
            base = {k: v for k, v in base.items() if k not in ("body_vr", "body_desktop")}
        messages[name] = {**base, **own}
    statements = {a: d["statement"] for a, d in contract()["aspects"].items()}
    protocol = Protocol(raw.get("name", path.stem), steps, scheme, scale, SCALES[scale], labels,
                        raw.get("practice"), aspects(), statements, qs, require_play, messages,
                        source=src, file_sha256=hashlib.sha256(raw_bytes).hexdigest())
    protocol.sha256 = content_sha256(protocol)
    return protocol
