import pytest

from lipsync_core import rig
from lipsync_core.errors import InputError
from lipsync_core.visemes import (
    CMU_PHONEMES,
    STANDARD_VISEMES,
    default_visemes,
    parse_visemes,
)


def bundled_text() -> str:
    from importlib import resources
    return resources.files("lipsync_core").joinpath("data/visemes.toml").read_text()


def test_bundled_set_has_the_fifteen_visemes_and_all_cmu_phonemes():
    vs = default_visemes()
    assert tuple(vs.visemes) == STANDARD_VISEMES
    assert len(CMU_PHONEMES) == 39
    for p in CMU_PHONEMES:
        assert vs.viseme_for_phoneme(p) in STANDARD_VISEMES
    assert vs.viseme_for_phoneme("ah1") == "aa"
    assert vs.viseme_for_phoneme("M") == "PP"
    assert vs.viseme_for_phoneme("uw0") == "ou"
    for v in vs.visemes.values():
        assert v.rationale


def test_phonetic_design():
    vs = default_visemes()
    # Bilabials seal the lips whatever the jaw does (within its max).
    pp = vs["PP"].constraints
    assert pp["mouth_open"].lo + pp["jaw_down"].hi <= rig.CONTACTS["seal_max_aperture"]
    assert "mouth_wide" not in pp  # free: the lips may pucker for a following /u/
    assert vs["FF"].constraints["lower_lip_in"].lo >= rig.CONTACTS["labiodental_min_lower_lip_in"]
    assert vs["ou"].constraints["mouth_wide"].hi < 0
    assert vs["ou"].constraints["lower_lip_in"].hi < 0
    assert vs["aa"].constraints["jaw_down"].lo >= 0.5
    assert all(c.kind == "absolute" and c.lo == 0 for c in vs["sil"].constraints.values())
    # Every viseme but silence leaves something free.
    for name, v in vs.visemes.items():
        if name != "sil":
            assert len(v.constraints) < len(rig.PARAMETERS), name


def edit(old: str, new: str) -> str:
    text = bundled_text()
    assert old in text
    return text.replace(old, new, 1)


@pytest.mark.parametrize("old,new,needle", [
    ("constraints.jaw_down = { min = 0.55 }", "constraints.jaw_dwn = { min = 0.55 }",
     "unknown parameter 'jaw_dwn'"),
    ("constraints.jaw_down = { min = 0.55 }", "constraints.jaw_down = { least = 0.55 }",
     "unknown constraint kind 'least'"),
    ("constraints.jaw_down = { min = 0.55 }", "constraints.jaw_down = { min = 1.55 }",
     "outside the parameter's range"),
    ("constraints.jaw_down = { min = 0.55 }", "constraints.jaw_down = { min = 0.5, max = 0.9 }",
     "must be one of"),
    ("constraints.jaw_down = { range = [0.25, 0.45] }",
     "constraints.jaw_down = { range = [0.45, 0.25] }", "lo must not exceed hi"),
    ('phonemes = ["P", "B", "M"]', 'phonemes = ["P", "B", "M", "F"]', "already mapped"),
    ('phonemes = ["P", "B", "M"]', 'phonemes = ["P", "B"]', "not mapped to any viseme: M"),
    ('version = 1', 'version = 7', "unsupported version"),
    ("constraints.jaw_down = { min = 0.55 }", "constraints.jaw_down = { min = 'x' }",
     "must be a finite number"),
])
def test_validation_errors_name_the_problem(old, new, needle):
    with pytest.raises(InputError) as e:
        parse_visemes(edit(old, new), "my.toml")
    msg = str(e.value)
    assert needle in msg
    assert msg.startswith("my.toml")


def test_error_names_the_line_and_viseme():
    text = edit("constraints.jaw_down = { min = 0.55 }", "constraints.jaw_down = { min = 9 }")
    line = next(i + 1 for i, s in enumerate(text.splitlines()) if "{ min = 9 }" in s)
    with pytest.raises(InputError) as e:
        parse_visemes(text, "my.toml")
    assert f"line {line}" in str(e.value) and "visemes.aa" in str(e.value)


def test_toml_syntax_error_names_line():
    with pytest.raises(InputError, match=r"my.toml: invalid TOML.*line 2"):
        parse_visemes('format = "lipsync.visemes"\nversion = = 1\n', "my.toml")


def test_edit_changes_the_solution():
    """An animator's edit shows up in the animation."""
    from lipsync_core.methods import animate
    from lipsync_core.tags import build_track

    vs2 = parse_visemes(edit("constraints.jaw_down = { min = 0.55 }",
                             "constraints.jaw_down = { min = 0.8 }"))
    tags = build_track([{"time": 0.0, "viseme": "sil"}, {"time": 0.2, "viseme": "aa"},
                        {"time": 0.4, "viseme": "sil"}], 0.5, vs2)
    a = animate(tags, "constraint", default_visemes())
    b = animate(tags, "constraint", vs2)
    # over the vowel's nucleus (its span [0.25, 0.75] of 0.2-0.4 s)
    assert a.curves["jaw_down"](0.3) == pytest.approx(0.55)
    assert b.curves["jaw_down"](0.3) == pytest.approx(0.8)
    assert a.meta["visemes_sha256"] != b.meta["visemes_sha256"]
