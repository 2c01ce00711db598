import numpy as np
import pytest

from lipsync_core import rig


def test_nine_parameters_nineteen_blendshapes():
    assert rig.PARAMETERS == ("mouth_open", "mouth_wide", "mouth_up", "mouth_frown", "jaw_forward",
                              "jaw_down", "tongue_up", "lower_lip_in", "upper_lip_in")
    assert len(rig.BLENDSHAPES) == 19  # the 17 of the pairs, then the seal's press and the tuck's lift
    assert "mouth_close" in rig.BLENDSHAPES and "upper_lip_out" in rig.BLENDSHAPES
    assert rig.BLENDSHAPES[-2:] == ("mouth_press", "lower_lip_lift")
    assert rig.value_range("mouth_frown") == (0.0, 1.0)
    assert rig.value_range("jaw_down") == (-1.0, 1.0)


def test_split_weights_opposing_pair_never_both_on():
    w = rig.split_weights("mouth_open", np.array([-0.3, 0.0, 0.7, 2.0]))
    assert np.allclose(w["mouth_open"], [0, 0, 0.7, 1.0])
    assert np.allclose(w["mouth_close"], [0.3, 0, 0, 0])
    assert np.all(w["mouth_open"] * w["mouth_close"] == 0)


def test_frown_has_one_weight_and_clips_negative():
    w = rig.split_weights("mouth_frown", np.array([-0.5, 0.4]))
    assert set(w) == {"mouth_frown"}
    assert np.allclose(w["mouth_frown"], [0.0, 0.4])


def test_weights_round_trip():
    rng = np.random.default_rng(3)
    values = {p: rng.uniform(*rig.value_range(p), 50) for p in rig.PARAMETERS}
    back = rig.combine_weights(rig.blendshape_weights(values))
    for p in rig.PARAMETERS:
        assert np.allclose(back[p], values[p])


def test_lip_aperture_is_mouth_open_plus_jaw():
    v = {"mouth_open": np.array([-0.25]), "jaw_down": np.array([0.2])}
    assert rig.measure("lip_aperture", v) == pytest.approx(-0.05)
