"""A speaker's own --min-confidence: `passes_up_to` is where a real alignment starts to be refused,
and `suggest_min_confidence` never refuses a line it was given."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lipsync_core.errors import InputError
from lipsync_core.speech.align import align
from lipsync_core.speech.calibration import (
    MIN_LINES,
    MIN_SPREAD,
    suggest_min_confidence,
    tolerance_factor,
)
from lipsync_core.speech.transcript_checks import MIN_CONFIDENCE
from lipsync_core.speech.tts import say


def test_the_tolerance_factor_matches_the_published_table():
    # one-sided normal tolerance factors, 99% coverage at 90% confidence (NIST/SEMATECH tables)
    for n, k in ((5, 4.666), (10, 3.532), (20, 3.052), (50, 2.733)):
        assert tolerance_factor(n) == pytest.approx(k, abs=0.005)
    assert tolerance_factor(10, 0.95, 0.90) < tolerance_factor(10) < tolerance_factor(10, 0.99, 0.95)


limits = st.lists(st.floats(0.05, 1.0), min_size=MIN_LINES, max_size=60)


@settings(max_examples=300, deadline=None)
@given(limits)
def test_the_suggestion_never_refuses_a_known_good_line(values):
    s = suggest_min_confidence(values)
    assert s.min_confidence <= min(values) + 1e-12
    assert s.lines == len(values) and s.lowest == min(values)
    assert s.refused_by_default == sum(v < MIN_CONFIDENCE for v in values)
    if not s.refused_by_default:  # no reason to be laxer than the default
        assert s.min_confidence >= MIN_CONFIDENCE
    assert s.min_confidence == round(s.min_confidence, 2)


@settings(max_examples=100, deadline=None)
@given(limits)
def test_more_lines_like_these_tighten_the_bound(values):
    # the same spread of values, known from twice as many lines, gives a narrower tolerance bound
    assert suggest_min_confidence(values * 2).bound >= suggest_min_confidence(values).bound - 1e-9


def test_identical_lines_still_leave_a_spread():
    s = suggest_min_confidence([1.0] * 10)
    expected = math.exp(-tolerance_factor(10) * MIN_SPREAD / 50)
    assert s.bound == pytest.approx(expected) and s.min_confidence == math.floor(expected * 100) / 100


def test_too_few_lines_or_a_value_out_of_range_is_an_error():
    with pytest.raises(ValueError, match=f"at least {MIN_LINES}"):
        suggest_min_confidence([0.9] * (MIN_LINES - 1))
    with pytest.raises(ValueError, match="in \\(0, 1\\]"):
        suggest_min_confidence([0.9] * MIN_LINES + [0.0])


@pytest.mark.parametrize("text", ["Help!", "Maybe the baby kept a map."])
def test_passes_up_to_is_where_the_aligner_starts_to_refuse(text):
    sp = say(text)
    a = align(sp.audio, sp.sample_rate, text, force=True, min_confidence=0.0)
    assert not a.flagged and 0.0 < a.passes_up_to < 1.0
    if len(text.split()) <= 2:
        assert a.all_senones is not None
    below = align(sp.audio, sp.sample_rate, text, min_confidence=a.passes_up_to - 0.005)
    assert below.passes_up_to == pytest.approx(a.passes_up_to)
    with pytest.raises(InputError, match="does not fit the audio"):
        align(sp.audio, sp.sample_rate, text, min_confidence=a.passes_up_to + 0.005)
