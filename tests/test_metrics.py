import math

import numpy as np
import pytest

from lipsync_core.clip import Clip
from lipsync_core.curves import Curve
from lipsync_core.methods import SolverOptions, animate
from lipsync_core.metrics import clip_metrics, curve_dynamics
from lipsync_core.rig import PARAMETERS
from lipsync_core.tags import build_track, read_tags


def flat_clip(duration, **curves):
    c = {p: Curve.from_keys([0.0], [0.0]) for p in PARAMETERS}
    c.update(curves)
    return Clip("test", duration, c)


def test_single_segment_dynamics_exact():
    # 0 -> 1 over 1 s with zero tangents: v(s) = 6 s (1 - s), peak 1.5 at s = 0.5;
    # a(s) = 6 - 12 s, peak 6; jerk -12 all along; RMS jerk over 2 s = sqrt(144 * 1 / 2).
    d = curve_dynamics(Curve.from_keys([0.0, 1.0], [0.0, 1.0]), 2.0)
    assert d["peak_velocity"] == pytest.approx(1.5)
    assert d["peak_acceleration"] == pytest.approx(6.0)
    assert d["rms_jerk"] == pytest.approx(math.sqrt(72))
    assert d["keys"] == 2 and d["c1"]


def test_c1_detects_a_kink():
    kink = Curve(np.array([0, 0.5, 1.0]), np.array([0, 0.5, 0]), np.array([0, 1.0, 0]),
                 np.array([0, -1.0, 0]))
    d = curve_dynamics(kink, 1.0)
    assert not d["c1"] and d["max_tangent_mismatch"] == pytest.approx(2.0)


def test_closure_and_labiodental_rates():
    tags = build_track([{"time": 0.2, "viseme": "PP"}, {"time": 0.5, "viseme": "PP"},
                        {"time": 0.8, "viseme": "FF"}], 1.0)
    # Lips sealed at 0.2 only; lower lip tucked at 0.8.
    mo = Curve.from_keys([0.2, 0.5, 0.8], [-0.3, 0.4, 0.0])
    lli = Curve.from_keys([0.5, 0.8], [0.0, 0.7])
    m = clip_metrics(flat_clip(1.0, mouth_open=mo, lower_lip_in=lli), tags)
    assert m["version"] == 2
    assert m["at_onset"]["bilabial_closure"] == {"tags": 2, "hits": 1, "rate": 0.5}
    assert m["at_onset"]["labiodental_contact"]["rate"] == 1.0
    assert m["constraints"]["violated"] > 0
    # tags with visemes only are scored over their sounds by their visemes' class
    assert m["contacts"]["bilabial_sealed"]["tags"] == 2 and m["contacts"]["labiodental_tucked"]["tags"] == 1


def test_methods_compared_on_example(example_path):
    tags = read_tags(example_path)
    con = clip_metrics(animate(tags, "constraint"), tags)
    base = clip_metrics(animate(tags, "baseline"), tags)
    dom = clip_metrics(animate(tags, "dominance"), tags)
    # the baseline keys full poses at the onsets: met there, not over the sounds' spans
    assert con["constraints"]["all_met"] and base["at_onset"]["constraints"]["all_met"]
    assert not base["constraints"]["all_met"]
    assert not dom["constraints"]["all_met"]
    assert con["c1"] and base["c1"] and not dom["c1"]
    # Co-articulation moves less than full poses: slower peak speed, fewer keys' worth of jerk
    # (at the onsets, the paper's reading; holding constraints over their spans leaves less time
    # to move between them, which is what the velocity limit is for)
    paper = clip_metrics(animate(tags, "constraint", options=SolverOptions(spans=False)), tags)
    assert paper["peak_velocity"] <= base["peak_velocity"]
    assert paper["rms_jerk"] < base["rms_jerk"]
    strict = clip_metrics(animate(tags, "constraint", options=SolverOptions(
        max_velocity=3.0, velocity_mode="strict")), tags)
    assert strict["peak_velocity"] <= 3.0 + 1e-9


def test_interval_rates_score_the_whole_sound_not_the_onset():
    """A P sealed only in the middle of its sound, an F tucked only at its end and a vowel
    sealed at its midpoint: at the onsets all three miss, within their sounds they hit."""
    tags = build_track([{"time": 0.0, "phoneme": "SIL", "end": 0.2},
                        {"time": 0.2, "phoneme": "P", "end": 0.3},
                        {"time": 0.3, "phoneme": "AA", "end": 0.5},
                        {"time": 0.5, "phoneme": "F", "end": 0.6},
                        {"time": 0.6, "phoneme": "SIL", "end": 0.8}], 0.8)
    mo = Curve.from_keys([0.2, 0.25, 0.3, 0.4, 0.5], [0.3, -0.3, 0.3, -0.3, 0.0])
    lli = Curve.from_keys([0.5, 0.59], [0.0, 0.8])
    m = clip_metrics(flat_clip(0.8, mouth_open=mo, lower_lip_in=lli), tags)
    onset = m["at_onset"]
    assert onset["bilabial_closure"]["rate"] == 0.0 and onset["labiodental_contact"]["rate"] == 0.0
    iv = m["contacts"]
    assert {k: iv["bilabial_sealed"][k] for k in ("tags", "hits", "rate")} == {"tags": 1, "hits": 1, "rate": 1.0}
    assert iv["labiodental_tucked"]["rate"] == 1.0
    assert iv["vowel_sealed_midpoint"] == {"tags": 1, "hits": 1, "rate": 1.0}
    assert iv["vowel_open_nucleus"]["rate"] == 0.0
    # the curve dips through the seal and back: shut over about half of the sound
    assert 0.3 < iv["bilabial_sealed"]["median_share"] < 0.7
    # without ends the sounds run to the next tag: the rates are reported all the same
    bare = build_track([{"time": t.time, "phoneme": t.phoneme} for t in tags.tags], 0.8)
    assert clip_metrics(flat_clip(0.8, mouth_open=mo), bare)["contacts"]["bilabial_sealed"]["hits"] == 1


def test_a_seal_held_over_the_sound_shows_in_its_share():
    """A P shut from 10% to 90% of its sound: rate 1, shut over about 0.8 of it, over half."""
    tags = build_track([{"time": 0.0, "phoneme": "SIL", "end": 0.2},
                        {"time": 0.2, "phoneme": "P", "end": 0.3},
                        {"time": 0.3, "phoneme": "SIL", "end": 0.5}], 0.5)
    mo = Curve.from_keys([0.2, 0.209, 0.291, 0.3], [0.3, -0.3, -0.3, 0.3])
    s = clip_metrics(flat_clip(0.5, mouth_open=mo), tags)["contacts"]["bilabial_sealed"]
    assert s["rate"] == 1.0 and 0.75 < s["median_share"] < 0.95 and s["held_half"]["hits"] == 1
    # sealed only near one instant: reached (rate 1) but not seen (a small share, not over half)
    mo = Curve.from_keys([0.2, 0.25, 0.3], [0.3, 0.015, 0.3])
    s = clip_metrics(flat_clip(0.5, mouth_open=mo), tags)["contacts"]["bilabial_sealed"]
    assert s["rate"] == 1.0 and s["median_share"] < 0.2 and s["held_half"]["hits"] == 0


def test_requirements_are_counted_apart_and_the_limit_named(example_path):
    """Under a speed limit the contact mode keeps every requirement and trades the rest: the
    report says which is which and under what limit."""
    tags = read_tags(example_path)
    m = clip_metrics(animate(tags, "constraint", options=SolverOptions(max_velocity=5.0)), tags)
    c = m["constraints"]
    assert c["requirements"]["checked"] > 0 and c["requirements"]["met"] == c["requirements"]["checked"]
    assert c["others"]["met"] < c["others"]["checked"]
    assert c["requirements"]["checked"] + c["others"]["checked"] == c["checked"]
    assert c["velocity_limit"]["mode"] == "contact" and set(c["velocity_limit"]["per_parameter"].values()) == {5.0}
    assert clip_metrics(animate(tags, "constraint"), tags)["constraints"]["velocity_limit"] is None
