"""The baseline and dominance methods."""

import numpy as np
import pytest

from lipsync_core import rig
from lipsync_core.curves import evaluate
from lipsync_core.methods import METHODS, SolverOptions, animate
from lipsync_core.methods.baseline import poses
from lipsync_core.methods.dominance import DEFAULTS, dominance_settings
from lipsync_core.tags import build_track, read_tags
from lipsync_core.visemes import default_visemes

VS = default_visemes()


def track(*pairs, duration=None):
    return build_track([{"time": t, "viseme": v} for t, v in pairs], duration)


def test_baseline_full_poses():
    tags = track((0.0, "sil"), (0.2, "PP"), (0.35, "ih"), (0.5, "ih"), (0.7, "aa"), (0.9, "sil"))
    pose = poses(tags, VS)
    assert pose["mouth_open"][1] == -0.25           # absolute -> value
    assert pose["jaw_down"][1] == 0.2               # max -> bound
    assert pose["jaw_down"][2] == pytest.approx(0.15)  # range [0.05, 0.25] -> midpoint
    assert pose["jaw_down"][4] == 0.55              # min -> bound
    assert pose["mouth_up"][2:4] == pytest.approx([0.1, 0.2])  # relative -> previous + d
    assert pose["mouth_wide"][1] == 0.0             # unconstrained -> neutral
    clip = animate(tags, "baseline")
    for i, t in enumerate(tags.times):
        for p in rig.PARAMETERS:
            assert clip.curves[p](t) == pytest.approx(pose[p][i])


def test_baseline_has_no_velocity_pass():
    tags = read_tags(__import__("conftest").EXAMPLE)
    a = animate(tags, "baseline").to_json()
    b = animate(tags, "baseline", options=SolverOptions(max_velocity=1.0)).to_json()
    assert a == b


def test_constraint_coarticulates_where_baseline_does_not():
    """'moo': PP leaves the lips' width free, so the constraint method lets them narrow for the
    /u/ during the /m/ (Fig. 2 of the paper); the baseline keys them back to neutral."""
    tags = track((0.0, "sil"), (0.3, "PP"), (0.42, "ou"), (0.8, "sil"))
    con = animate(tags, "constraint")
    base = animate(tags, "baseline")
    # late in the /m/'s closure (its span [0, 0.7] of 0.3-0.42 s) the lips are still sealed
    # and already rounding for the /u/
    assert con.curves["mouth_open"](0.38) == pytest.approx(-0.25)
    assert con.curves["mouth_wide"](0.38) < -0.1
    assert base.curves["mouth_wide"](0.3) == 0.0
    # Both keep the lips sealed on the /m/.
    for clip in (con, base):
        v = clip.evaluate([0.3])
        assert rig.measure("lip_aperture", v)[0] <= rig.CONTACTS["seal_max_aperture"]


def test_dominance_is_weighted_mean_of_targets():
    tags = track((0.2, "aa"), (0.5, "sil"), duration=0.8)
    clip = animate(tags, "dominance")
    s = DEFAULTS
    # jaw_down at t=0.3: segments at 0.0 (rest), 0.2 (aa, target 0.55), 0.5 (sil), 0.7 (rest).
    centres = np.array([0.0, 0.2, 0.5, 0.7])
    alpha = np.array([1.0, s["alpha_bound"], s["alpha_absolute"], 1.0])
    target = np.array([0.0, 0.55, 0.0, 0.0])
    tau = 0.3 - centres
    theta = np.where(tau < 0, s["theta_anticipation"], s["theta_carryover"])
    d = alpha * np.exp(-theta * np.abs(tau))
    expected = (d * target).sum() / d.sum()
    assert clip.curves["jaw_down"](0.3) == pytest.approx(expected, rel=1e-3)


def test_dominance_is_c0_not_c1_at_tags():
    tags = read_tags(__import__("conftest").EXAMPLE)
    clip = animate(tags, "dominance")
    jaw = clip.curves["jaw_down"]
    i = int(np.flatnonzero(np.isclose(jaw.t, 0.2))[0])
    assert abs(jaw.tin[i] - jaw.tout[i]) > 0.1
    # The Hermite keys follow the model between tags: derivative from the keys' tangents matches
    # finite differences of the value.
    x = np.linspace(0.25, 0.35, 11)
    h = 1e-6
    fd = (evaluate(jaw, x + h) - evaluate(jaw, x - h)) / (2 * h)
    assert np.allclose(evaluate(jaw, x, 1), fd, atol=1e-3)


def test_dominance_settings_validated():
    assert dominance_settings({"theta_carryover": 30})["theta_carryover"] == 30.0
    with pytest.raises(ValueError, match="unknown dominance setting"):
        dominance_settings({"theta": 3})
    with pytest.raises(ValueError, match="positive"):
        dominance_settings({"alpha_free": 0})


def test_all_methods_same_io():
    tags = read_tags(__import__("conftest").EXAMPLE)
    for m in METHODS:
        clip = animate(tags, m)
        assert clip.method == m and clip.duration == tags.duration
        assert set(clip.curves) == set(rig.PARAMETERS)
    with pytest.raises(ValueError, match="unknown method"):
        animate(tags, "magic")


def test_golden_purple_opens_the_lips_on_er():
    """'purple' (P ER P AH L): the lips seal for each P and open for the ER between them. With
    constraints only at the onsets, and nothing opening the lips on ER, the lips stayed shut
    through the vowel (aperture -0.05 from 0.90 to 1.03 s in the issue's clip)."""
    from lipsync_core.tags import build_track

    tags = build_track([
        {"time": 0.0, "phoneme": "SIL", "end": 0.80}, {"time": 0.80, "phoneme": "P", "end": 0.90},
        {"time": 0.90, "phoneme": "ER", "end": 1.03}, {"time": 1.03, "phoneme": "P", "end": 1.11},
        {"time": 1.11, "phoneme": "AH", "end": 1.16}, {"time": 1.16, "phoneme": "L", "end": 1.25},
        {"time": 1.25, "phoneme": "SIL", "end": 1.6}], 1.6)
    seal = rig.CONTACTS["seal_max_aperture"]
    nucleus = np.linspace(0.9 + 0.25 * 0.13, 0.9 + 0.75 * 0.13, 50)
    for opts in (SolverOptions(), SolverOptions(max_velocity=5.0)):
        clip = animate(tags, "constraint", options=opts)
        assert (rig.measure("lip_aperture", clip.evaluate(nucleus)) > seal).all(), opts
        for start, end in ((0.81, 0.87), (1.038, 1.086)):  # each P sealed over its closure span
            x = np.linspace(start, end, 30)
            assert (rig.measure("lip_aperture", clip.evaluate(x)) <= seal).all(), (opts, start)
