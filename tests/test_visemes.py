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
    ('version = 1', 'version = 1\nverison = 1', "line 39 verison: unknown key 'verison' in the top level (did you "
                                                 "mean version?)"),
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


def _bounds(v, param):
    """The (lo, hi) a viseme allows a parameter: its constraint's, or the parameter's range."""
    c = v.constraints.get(param)
    lo_p, hi_p = rig.value_range(param)
    if c is None or c.kind == "relative":
        return lo_p, hi_p
    return max(c.lo, lo_p), min(c.hi, hi_p)


def _aperture(v):
    (a, b), (c, d) = _bounds(v, "mouth_open"), _bounds(v, "jaw_down")
    return a + c, b + d


@pytest.mark.parametrize("phoneme", CMU_PHONEMES)
def test_every_phoneme_gets_what_its_class_needs(phoneme):
    """Walks all 39 phonemes: each class's phonetic expectation holds for whatever values its
    viseme's constraints allow (the worst case), so an edit of the data that breaks one fails."""
    from lipsync_core.visemes import phoneme_classes

    vs, cls, c = default_visemes(), phoneme_classes(), rig.CONTACTS
    v = vs[vs.viseme_for_phoneme(phoneme)]
    lo, hi = _aperture(v)
    member = {name for name, ps in cls.items() if phoneme in ps}
    assert member or phoneme in ("K", "G", "NG", "HH", "CH", "JH", "SH", "ZH"), phoneme
    if "bilabial" in member:
        assert hi <= c["seal_max_aperture"], "bilabials seal"
        assert {"mouth_open", "jaw_down"} <= set(v.requires) and v.span[1] > v.span[0]
    if "labiodental" in member:
        assert _bounds(v, "lower_lip_in")[0] >= c["labiodental_min_lower_lip_in"], "F/V tuck"
        assert hi <= c["labiodental_max_aperture"]
        assert "lower_lip_in" in v.requires and v.span[1] > v.span[0]
    if member & {"vowel", "approximant"}:
        assert lo > c["seal_max_aperture"] + 0.02, "vowels and approximants keep the lips apart"
        assert "mouth_open" in v.requires
        assert 0 < v.span[0] < 0.5 < v.span[1] < 1, "held over the nucleus"
    if "coronal" in member:
        assert lo > c["seal_max_aperture"], "the tongue closes, not the lips"
    if "rounded" in member:
        assert _bounds(v, "mouth_wide")[1] < 0, "rounded: the lips narrow"
    if "spread" in member:
        assert _bounds(v, "mouth_wide")[0] > 0, "spread"
    if "open" in member:
        assert _bounds(v, "jaw_down")[0] >= 0.4, "open vowels drop the jaw"


def test_the_class_test_can_fail():
    """The check above fails on data that breaks a class (ER without an opening, as it was)."""
    from lipsync_core.visemes import phoneme_classes

    broken = parse_visemes(edit("constraints.mouth_open = { min = 0.05 }\nspan = [0.25, 0.75]\n"
                                'requires = ["mouth_open"]\n\n[visemes.aa]',
                                "span = [0.25, 0.75]\n\n[visemes.aa]"), "broken.toml")
    assert "ER" in phoneme_classes()["vowel"]
    assert _aperture(broken["RR"])[0] <= rig.CONTACTS["seal_max_aperture"]


PP_SPAN = 'span = [0.2, 1.0]\nhold = "release"\nrequires = ["mouth_open", "jaw_down"]'


@pytest.mark.parametrize("new,needle", [
    ('span = [0.6, 0.2]\nrequires = ["mouth_open", "jaw_down"]', "contradicts itself"),
    ('span = [-0.2, 0.5]\nrequires = ["mouth_open", "jaw_down"]', "reaches outside its own sound"),
    ('span = [0.0, 1.4]\nrequires = ["mouth_open", "jaw_down"]', "reaches outside its own sound"),
    ('span = "all"\nrequires = ["mouth_open", "jaw_down"]', "span must be [start, end]"),
    ('span = [0.0, 0.7]\nrequires = ["tongue_up"]', "no absolute/min/max/range constraint on it"),
])
def test_bad_spans_exit_2_naming_the_viseme_and_line(tmp_path, new, needle):
    import subprocess
    import sys
    from pathlib import Path

    text = edit(PP_SPAN, new)
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    key = "requires =" if "constraint on it" in needle else "span ="
    start = text.splitlines().index("[visemes.PP]")
    line = next(i + 1 for i, s in enumerate(text.splitlines()) if s.startswith(key) and i > start)
    r = subprocess.run([Path(sys.executable).with_name("lipsync"), "visemes", bad], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2
    assert needle in r.stderr and f"line {line}" in r.stderr and "visemes.PP" in r.stderr, r.stderr
