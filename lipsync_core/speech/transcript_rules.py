"""The transcript checks' rules as a table (`data/transcript_rules.toml`): each a name, a
threshold, the threshold's unit and one line of why. `transcript_checks` reads its limits from
`LIMIT`; docs/speech-measurements.md says what each was read from and what it refuses."""

from __future__ import annotations

import tomllib
from importlib import resources
from typing import NamedTuple

from lipsync_core.errors import InputError

FORMAT = "lipsync.transcript-rules"


class Rule(NamedTuple):
    name: str
    threshold: float | int | tuple
    unit: str
    why: str


def _frozen(value):
    """TOML arrays as tuples (the thresholds are constants)."""
    return tuple(_frozen(v) for v in value) if isinstance(value, list) else value


def load_rules(text: str, source: str = "transcript_rules.toml") -> dict[str, Rule]:
    """The rules of a ``lipsync.transcript-rules`` file, by name, in file order."""
    doc = tomllib.loads(text)
    if doc.get("format") != FORMAT or doc.get("version") != 1:
        raise InputError(f'expected format = "{FORMAT}", version = 1', source, "format")
    rules: dict[str, Rule] = {}
    for i, r in enumerate(doc.get("rule", [])):
        keys = set(r)
        if keys != set(Rule._fields):
            raise InputError(f"a rule has exactly {', '.join(Rule._fields)} (got {', '.join(sorted(keys))})",
                             source, f"rule[{i}]")
        if r["name"] in rules:
            raise InputError(f"rule {r['name']!r} given twice", source, f"rule[{i}]")
        rules[r["name"]] = Rule(r["name"], _frozen(r["threshold"]), r["unit"], r["why"])
    return rules


RULES = load_rules(resources.files("lipsync_core").joinpath("data/transcript_rules.toml").read_text())
#: Each rule's threshold by name: ``LIMIT["pause_fit"]``.
LIMIT = {name: rule.threshold for name, rule in RULES.items()}
