"""Shared strategies and helpers for the test suite."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from lipsync_core.tags import build_track
from lipsync_core.visemes import STANDARD_VISEMES

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "lipsync_core" / "data" / "examples" / "nice_job.tags.json"

settings.register_profile("default", max_examples=150, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
# CI (CI=true) runs as many examples as a developer's run: at 300 the property tests took a
# minute more of CI's 30, and a failure there prints the blob that reproduces it.
settings.register_profile("ci", max_examples=150, deadline=None, print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("ci" if os.environ.get("CI") else "default")


@st.composite
def tag_tracks(draw, min_tags: int = 1, max_tags: int = 40, min_gap: float = 0.02,
               max_gap: float = 0.6):
    """Random tag tracks: strictly increasing times, any of the 15 visemes."""
    n = draw(st.integers(min_tags, max_tags))
    t = draw(st.floats(0.0, 0.5))
    entries = []
    for _ in range(n):
        entries.append({"time": t, "viseme": draw(st.sampled_from(STANDARD_VISEMES))})
        t += draw(st.floats(min_gap, max_gap))
    duration = entries[-1]["time"] + draw(st.floats(0.0, 0.5))
    return build_track(entries, duration)


@st.composite
def tag_tracks_with_end(draw, min_tags: int = 1, max_tags: int = 30):
    """Random tag tracks whose tags carry ``end`` (each sound ends at or before the next tag),
    as the speech front end writes them."""
    n = draw(st.integers(min_tags, max_tags))
    t = draw(st.floats(0.0, 0.5))
    entries = []
    for _ in range(n):
        gap = draw(st.floats(0.02, 0.5))
        entries.append({"time": t, "viseme": draw(st.sampled_from(STANDARD_VISEMES)),
                        "end": t + gap * draw(st.floats(0.3, 1.0))})
        t += gap
    return build_track(entries, t + draw(st.floats(0.0, 0.3)))


@pytest.fixture
def example_path() -> Path:
    return EXAMPLE


@pytest.fixture(scope="session")
def stimuli_set(tmp_path_factory):
    """The paper's stimulus set without videos (wav, tags, clips, character, manifest)."""
    from stimuli.build import build_set

    out = tmp_path_factory.mktemp("stimuli")
    build_set(None, out, render=False)
    return out
