"""The transcript checks' rules table: every rule is read by the checks and documented, every limit
the code reads is a rule, and a malformed table is refused naming the field."""

from __future__ import annotations

import re

import pytest

from conftest import ROOT
from lipsync_core.errors import InputError
from lipsync_core.speech.transcript_rules import LIMIT, RULES, Rule, load_rules

CHECKS = ROOT / "lipsync_core" / "speech"
MEASUREMENTS = ROOT / "docs" / "speech-measurements.md"


def _read_names() -> set[str]:
    """The rule names the speech code reads: ``LIMIT["name"]`` literals, and the ``held_*``
    family the checks read by manner (``LIMIT[f"held_{manner}"]``)."""
    names = set()
    for path in CHECKS.glob("*.py"):
        text = path.read_text(encoding="utf-8")
        names |= set(re.findall(r"""LIMIT\[["'](\w+)["']\]""", text))
        if 'LIMIT[f"held_{manner}"]' in text:
            names |= {f"held_{m}" for m in ("stop", "sonorant", "fricative", "vowel", "aspiration")}
    return names


def test_every_rule_is_read_and_every_limit_read_is_a_rule():
    read = _read_names()
    assert read - set(RULES) == set(), "the code reads limits the table lacks"
    assert set(RULES) - read == set(), "rules nothing reads"


def test_each_rule_has_a_threshold_a_unit_and_one_line_of_why():
    for rule in RULES.values():
        assert isinstance(rule, Rule) and rule.unit.strip() and rule.why.strip(), rule.name
        assert "\n" not in rule.why and len(rule.why) <= 140, rule.name
        assert LIMIT[rule.name] == rule.threshold


def test_the_measurements_page_lists_every_rule_as_the_table_has_it():
    text = MEASUREMENTS.read_text(encoding="utf-8")
    rows = {m.group(1): m.group(2) for m in re.finditer(r"^\| `(\w+)` \| ([^|]+) \|", text, re.M)}
    assert set(rows) == set(RULES)
    for name, shown in rows.items():
        th = RULES[name].threshold
        first = th[0][0] if isinstance(th, tuple) and isinstance(th[0], tuple) else \
            th[0] if isinstance(th, tuple) else th
        assert str(first) in shown, (name, shown)


def test_no_measurement_is_left_in_the_checks_comments():
    """The ROC counts live in the docs, not beside the code where they drift: no comment line of
    the checks cites the ROC's right or wrong lines."""
    text = (CHECKS / "transcript_checks.py").read_text(encoding="utf-8")
    comments = [line for line in text.splitlines() if line.lstrip().startswith("#")]
    assert not [c for c in comments if re.search(r"right (lines|transcripts)|ROC", c)], comments


@pytest.mark.parametrize("text, field", [
    ('format = "x"\nversion = 1\n', "format"),
    ('format = "lipsync.transcript-rules"\nversion = 1\n[[rule]]\nname = "a"\nthreshold = 1\nunit = "s"\n',
     "rule[0]"),
    ('format = "lipsync.transcript-rules"\nversion = 1\n'
     '[[rule]]\nname = "a"\nthreshold = 1\nunit = "s"\nwhy = "w"\n'
     '[[rule]]\nname = "a"\nthreshold = 2\nunit = "s"\nwhy = "w"\n', "rule[1]"),
])
def test_a_malformed_table_is_refused_naming_the_field(text, field):
    with pytest.raises(InputError) as e:
        load_rules(text, "rules.toml")
    assert e.value.where == field and "rules.toml" in str(e.value)
