"""The one answer validation (study_app/answers.py): whatever the server accepts, the analysis
reads. Hypothesis throws numbers of every kind at every unit; what the study stores must export
and load without a single refusal from the analysis side."""

import math
import tempfile
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from study_driver import CONDITIONS, answer_for, played

from analysis.load import load_export
from study_app.export import write_export
from study_app.protocol import load_protocol
from study_app.sessions import Study, StudyError
from study_app.store import Store

PROTOCOL = load_protocol()

numbers = st.one_of(
    st.integers(-5, 120), st.integers(), st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(), st.none(), st.text(max_size=4), st.just(10 ** 401), st.just(30.5),
    st.lists(st.integers(), max_size=2),
)


def mutate(answer, draw):
    """The valid answer with one leaf (a number, or any value) replaced by a drawn one."""
    leaves = []

    def walk(obj, path):
        if isinstance(obj, dict):
            for k, v in obj.items():
                walk(v, (*path, k))
        elif isinstance(obj, list):
            for i, v in enumerate(obj):
                walk(v, (*path, i))
        else:
            leaves.append(path)

    walk(answer, ())
    if not leaves:
        return answer
    path = leaves[draw(st.integers(0, len(leaves) - 1))]
    target = answer
    for k in path[:-1]:
        target = target[k]
    target[path[-1]] = draw(numbers)
    if draw(st.booleans()) and isinstance(target, dict):  # and sometimes a field nobody asked for
        target[draw(st.sampled_from(["extra", "mode", "value", "replays"]))] = draw(numbers)
    return answer


@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.data())
def test_whatever_the_study_accepts_the_analysis_reads(data):
    with tempfile.TemporaryDirectory() as tmp:
        study = Study(PROTOCOL, Store(tmp), CONDITIONS, "abc")
        accepted = 0
        for _ in range(2):
            token = study.enrol()["token"]
            while (u := study.next_unit(token)) is not None:
                played(study, token, u)
                try:
                    study.submit(token, f"{token[:6]}-{u.name}-m", u.name, mutate(answer_for(u), data.draw))
                    accepted += 1
                except StudyError as e:
                    assert e.status == 422, e
                    study.submit(token, f"{token[:6]}-{u.name}", u.name, answer_for(u))
        write_export(study, Path(tmp) / "export")
        loaded = load_export(Path(tmp) / "export")  # raises on anything the analysis cannot read
        assert len(loaded.participants) == 2
        for col in ("age", "daily_computer_use"):
            assert all(isinstance(v, int) or (isinstance(v, float) and math.isnan(v))
                       for v in loaded.participants[col].astype(object).where(loaded.participants[col].notna(),
                                                                              float("nan")))
        study.store.close()


def test_huge_and_odd_numbers_are_refused_not_crashed():
    """What hypothesis found once: a 401-digit trial_seconds overflowed math.isfinite."""
    import pytest

    from study_app.answers import AnswerError, check_answer

    base = {"ratings": {a: {"value": 3, "touched": True} for a in PROTOCOL.aspects}, "mode": "vr"}
    for key, bad in [("trial_seconds", 10 ** 401), ("replays", 10 ** 401), ("trial_seconds", float("nan")),
                     ("trial_seconds", True), ("replays", 1.5), ("mode", "headset")]:
        with pytest.raises(AnswerError, match=f"answer.{key}"):
            check_answer("trial", {}, {**base, key: bad}, aspects=PROTOCOL.aspects, scale_points=7)
    check_answer("trial", {}, {**base, "trial_seconds": 12.5, "replays": 2}, aspects=PROTOCOL.aspects,
                 scale_points=7)
