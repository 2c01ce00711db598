"""A stop keeps its seal until its release, and a sound never runs into a pause: the tags'
``release``, the visemes' ``hold``, the aligner's bursts, and the pause logic."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import ROOT
from lipsync_core import rig
from lipsync_core.constraint_checks import check_constraints
from lipsync_core.errors import InputError
from lipsync_core.intervals import OPEN_SOUND, PAUSE_GAP, held_interval, sound_interval
from lipsync_core.methods import SolverOptions, animate
from lipsync_core.speech.align import align
from lipsync_core.speech.tts import say
from lipsync_core.tags import MIN_GAP, build_track
from lipsync_core.visemes import default_visemes, parse_visemes

VS = default_visemes()
TEXT = (ROOT / "lipsync_core" / "data" / "visemes.toml").read_text(encoding="utf-8")
SEAL = rig.CONTACTS["seal_max_aperture"]


def _aperture(clip, a: float, b: float) -> np.ndarray:
    return rig.measure("lip_aperture", clip.evaluate(np.linspace(a, b, 64)))


def _p_line(release: float | None) -> object:
    p = {"time": 0.3, "phoneme": "P", "end": 0.5}
    if release is not None:
        p["release"] = release
    return build_track([{"time": 0.0, "phoneme": "SIL", "end": 0.3}, p,
                        {"time": 0.5, "phoneme": "AA", "end": 0.7},
                        {"time": 0.7, "phoneme": "SIL", "end": 1.0}], 1.0)


def test_the_seal_holds_until_the_release_and_opens_after_it():
    tags = _p_line(release=0.42)
    a, b = held_interval(tags, 1, VS["PP"].span, VS["PP"].hold)
    assert a == pytest.approx(0.34) and b == pytest.approx(0.42)
    clip = animate(tags, "constraint", VS)
    assert (_aperture(clip, a, b) <= SEAL + 1e-9).all()
    # without a release the seal holds to the end of the sound (next tag less MIN_GAP)
    no_release = _p_line(release=None)
    assert held_interval(no_release, 1, VS["PP"].span, VS["PP"].hold)[1] == pytest.approx(0.5 - MIN_GAP)
    clip = animate(no_release, "constraint", VS)
    assert (_aperture(clip, 0.34, 0.5 - MIN_GAP) <= SEAL + 1e-9).all()
    # a fixed span would open the lips at 70% of the sound, before the release is heard
    fixed = parse_visemes(TEXT.replace('span = [0.2, 1.0]\nhold = "release"', "span = [0.2, 0.7]"))
    assert held_interval(no_release, 1, fixed["PP"].span, fixed["PP"].hold)[1] == pytest.approx(0.44)


def test_a_release_at_the_onset_tells_nothing():
    """A release at or before the span's start (no closure found) holds to the sound's end."""
    tags = _p_line(release=0.3)
    assert held_interval(tags, 1, VS["PP"].span, VS["PP"].hold)[1] == pytest.approx(0.5 - MIN_GAP)


@pytest.mark.parametrize("release, where", [(0.6, "tags[1]"), (0.2, "tags[1]")])
def test_a_release_outside_its_sound_is_refused(release, where):
    with pytest.raises(InputError) as e:
        _p_line(release)
    assert e.value.where == where and "release" in e.value.message


def test_a_release_after_the_next_tag_is_refused():
    with pytest.raises(InputError, match="release 0.55 is after"):
        build_track([{"time": 0.3, "viseme": "PP", "release": 0.55}, {"time": 0.5, "viseme": "aa"}], 1.0)


def test_an_unknown_hold_is_refused_naming_the_viseme():
    text = TEXT.replace('span = [0.2, 1.0]\nhold = "release"', 'span = [0.2, 1.0]\nhold = "forever"')
    with pytest.raises(InputError) as e:
        parse_visemes(text, "v.toml")
    assert "visemes.PP" in e.value.where and "hold" in e.value.message


def test_the_release_is_written_and_read_back(tmp_path):
    from lipsync_core.tags import read_tags, write_tags

    write_tags(tmp_path / "t.json", _p_line(0.42))
    assert read_tags(tmp_path / "t.json").tags[1].release == pytest.approx(0.42)


def _stop_releases(audio: np.ndarray, sr: int, text: str) -> list[tuple[str, float, float, float | None]]:
    tags = align(audio, sr, text).tags
    return [(t.phoneme, t.time, t.end, t.release) for t in tags.tags if t.phoneme in ("P", "B", "T", "D")]


def test_the_aligner_finds_the_bursts_espeak():
    """espeak-ng's stops: the burst lies inside each stop's aligned sound, most found."""
    sp = say("But Bob put the big box back by the door.")
    stops = _stop_releases(sp.audio / 32768.0, sp.sample_rate, "But Bob put the big box back by the door.")
    found = [s for s in stops if s[3] is not None]
    assert len(found) >= 0.6 * len(stops)
    assert all(start < rel <= end for _, start, end, rel in found)


@pytest.mark.skipif(not shutil.which("festival"), reason="Festival is not installed (make festival)")
def test_the_aligner_finds_the_bursts_festival():
    """The same on Festival's slt (an HTS voice trained on a human speaker), not espeak's audio."""
    sp = say("But Bob put the big box back by the door.", engine="festival", voice="slt")
    stops = _stop_releases(sp.audio / 32768.0, sp.sample_rate, "But Bob put the big box back by the door.")
    found = [s for s in stops if s[3] is not None]
    assert len(found) >= 0.5 * len(stops)
    assert all(start < rel <= end for _, start, end, rel in found)


def test_a_sound_without_end_stops_where_a_pause_begins():
    tags = build_track([{"time": 0.1, "viseme": "aa"}, {"time": 0.1 + PAUSE_GAP + 0.1, "viseme": "PP"},
                        {"time": 0.8, "viseme": "aa"}], 1.2)
    assert sound_interval(tags, 0) == pytest.approx((0.1, 0.1 + OPEN_SOUND))
    assert sound_interval(tags, 1) == pytest.approx((0.1 + PAUSE_GAP + 0.1, 0.8))  # no pause after it


def test_a_long_sound_keeps_its_constraint_through_the_pause_logic():
    """A held vowel of 1.2 s: its opening holds over its whole span; no rest keys inside it."""
    tags = build_track([{"time": 0.0, "phoneme": "SIL", "end": 0.3},
                        {"time": 0.3, "phoneme": "AA", "end": 1.5},
                        {"time": 1.5, "phoneme": "SIL", "end": 1.8}], 1.8)
    clip = animate(tags, "constraint", VS)
    assert clip.meta["constraints"]["all_met"], clip.meta["constraints"]["violations"]
    a, b = held_interval(tags, 1, VS["aa"].span)
    assert b - a > PAUSE_GAP
    assert (clip.evaluate(np.linspace(a, b, 200))["jaw_down"] >= VS["aa"].constraints["jaw_down"].lo - 1e-6).all()


@st.composite
def tags_with_pauses(draw):
    """Tags without ends, some followed by pauses of 0.45-0.6 s (no silence tag)."""
    names = [v for v in VS.visemes if v != "sil"]
    t, entries = draw(st.floats(0.0, 0.3)), []
    for _ in range(draw(st.integers(2, 25))):
        entries.append({"time": t, "viseme": draw(st.sampled_from(names))})
        t += draw(st.one_of(st.floats(0.03, 0.2), st.floats(0.45, 0.6), st.floats(0.6, 1.5)))
    return build_track(entries, entries[-1]["time"] + draw(st.floats(0.0, 0.5)))


@settings(max_examples=150, deadline=None)
@given(tags_with_pauses())
def test_no_held_constraint_is_broken_by_a_pause(tags):
    clip = animate(tags, "constraint", VS, SolverOptions())
    check = check_constraints(clip.curves, tags, VS)
    assert not check.violated.any(), check.summary(3)["violations"]
    for i, tag in enumerate(tags.tags):
        s, e = sound_interval(tags, i)
        nxt = tags.tags[i + 1].time if i + 1 < len(tags.tags) else tags.duration
        if nxt - tag.time > PAUSE_GAP:
            assert e == pytest.approx(min(tag.time + OPEN_SOUND, nxt))
