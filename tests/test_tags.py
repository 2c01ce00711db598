import contextlib
import json

import pytest
from hypothesis import given
from hypothesis import strategies as st

from lipsync_core.errors import InputError
from lipsync_core.tags import (
    build_track,
    parse_tags_csv,
    parse_tags_json,
    read_tags,
    write_tags,
)


def doc(tags, duration=1.0, **kw):
    return {"format": "lipsync.tags", "version": 1, "duration": duration, "tags": tags, **kw}


def test_read_example(example_path):
    tr = read_tags(example_path)
    assert tr.duration == 1.0
    assert [t.viseme for t in tr.tags] == ["sil", "nn", "aa", "SS", "CH", "aa", "PP", "sil"]
    assert tr.tags[6].phoneme == "B" and tr.tags[6].word == "job"


def test_phoneme_instead_of_viseme():
    tr = parse_tags_json(doc([{"time": 0.1, "phoneme": "M"}, {"time": 0.3, "phoneme": "UW1"}]))
    assert [t.viseme for t in tr.tags] == ["PP", "ou"]


@pytest.mark.parametrize("tags,needle,where", [
    ([{"time": 0.5, "viseme": "aa"}, {"time": 0.2, "viseme": "PP"}], "sorted", "tags[1]"),
    ([{"time": -0.1, "viseme": "aa"}], "negative", "tags[0]"),
    ([{"time": 0.2, "viseme": "aa"}, {"time": 0.2, "viseme": "PP"}], "duplicate", "tags[1]"),
    ([{"time": 0.2, "viseme": "zz"}], "unknown viseme 'zz'", "tags[0]"),
    ([{"time": 0.2, "phoneme": "QX"}], "unknown phoneme 'QX'", "tags[0]"),
    ([{"viseme": "aa"}], "missing time", "tags[0]"),
    ([{"time": "soon", "viseme": "aa"}], "finite number", "tags[0]"),
    ([{"time": float("nan"), "viseme": "aa"}], "finite number", "tags[0]"),
    ([{"time": 0.2}], "needs a viseme or a phoneme", "tags[0]"),
    ([{"time": 0.2, "viseme": "aa", "end": 0.1}], "before time", "tags[0]"),
    ([{"time": 2.0, "viseme": "aa"}], "before the last tag", "duration"),
    ([], "no tags", "tags"),
])
def test_bad_entries_are_named(tags, needle, where):
    with pytest.raises(InputError) as e:
        parse_tags_json(doc(tags), "x.json")
    assert needle in str(e.value)
    assert e.value.where == where and e.value.source == "x.json"


@pytest.mark.parametrize("obj,needle", [
    ({"format": "lipsync.clip", "version": 1}, "format"),
    ({"format": "lipsync.tags", "version": 2, "duration": 1, "tags": []}, "unsupported version"),
    ([1, 2], "JSON object"),
])
def test_bad_headers(obj, needle):
    with pytest.raises(InputError, match=needle):
        parse_tags_json(obj)


def test_csv_forms():
    tr = parse_tags_csv("0.0,sil\n0.12,PP\n0.3,aa\n")
    assert tr.times == [0.0, 0.12, 0.3] and tr.duration == 0.3
    tr = parse_tags_csv("time,phoneme,word,end\n0.1,M,moo,0.2\n0.2,UW,moo,0.45\n")
    assert [t.viseme for t in tr.tags] == ["PP", "ou"] and tr.duration == 0.45


def test_csv_errors_name_the_line():
    with pytest.raises(InputError) as e:
        parse_tags_csv("time,viseme\n0.0,sil\n# comment\n0.x,aa\n", "t.csv")
    assert str(e.value).startswith("t.csv: line 4")
    with pytest.raises(InputError, match="line 3: duplicate"):
        parse_tags_csv("0.0,sil\n0.1,aa\n0.1,PP\n")


def test_round_trip_json_and_csv(tmp_path, example_path):
    tr = read_tags(example_path)
    for name in ("t.json", "t.csv"):
        write_tags(tmp_path / name, tr)
        back = read_tags(tmp_path / name)
        assert back.tags == tr.tags
    assert read_tags(tmp_path / "t.json").duration == tr.duration


def test_invalid_json_names_line(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text('{"format": "lipsync.tags",\n "version": 1,,\n}')
    with pytest.raises(InputError, match=r"bad.json: line 2 column"):
        read_tags(p)


json_values = st.recursive(
    st.none() | st.booleans() | st.floats(allow_nan=True) | st.integers() | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=5),
    max_leaves=20,
)


@given(st.dictionaries(st.sampled_from(["time", "viseme", "phoneme", "word", "end", "x"]),
                       json_values, max_size=5), json_values)
def test_fuzz_tag_entries_fail_only_with_input_error(entry, duration):
    """Arbitrary JSON in the tags: either a valid track or an InputError, never a crash."""
    with contextlib.suppress(InputError):
        parse_tags_json(doc([entry], duration))


@given(st.text(alphabet="0123456789.,-eE \n#aPSMilnfx", max_size=80))
def test_fuzz_csv_fails_only_with_input_error(text):
    try:
        tr = parse_tags_csv(text)
    except InputError:
        return
    assert all(b.time > a.time for a, b in zip(tr.tags, tr.tags[1:], strict=False))


def test_build_track_duration_defaults_to_last_end():
    tr = build_track([{"time": 0.0, "viseme": "sil", "end": 0.4}], None)
    assert tr.duration == 0.4
    assert json.loads(json.dumps(tr.to_json()))["tags"][0]["end"] == 0.4


def test_a_viseme_that_is_not_a_string_is_an_input_error():
    # found by the fuzz test above: a list as the viseme used to raise TypeError
    with pytest.raises(InputError, match="viseme must be a string"):
        parse_tags_json(doc([{"time": 0.1, "viseme": [None]}]))
