import csv
import io
import json

import numpy as np
import pytest

from lipsync_core import rig
from lipsync_core.clip import parse_clip, read_clip, sampled_csv, write_clip
from lipsync_core.errors import InputError
from lipsync_core.methods import animate
from lipsync_core.tags import read_tags


@pytest.fixture
def clip(example_path):
    return animate(read_tags(example_path), "constraint")


def test_json_round_trip(tmp_path, clip):
    write_clip(tmp_path / "c.json", clip)
    obj = json.loads((tmp_path / "c.json").read_text())
    assert obj["format"] == "lipsync.clip" and obj["version"] == 1
    assert list(obj["parameters"]) == list(rig.PARAMETERS)
    assert all(len(k) == 4 for k in obj["parameters"]["jaw_down"])
    back = read_clip(tmp_path / "c.json")
    x = np.linspace(0, 1, 101)
    for p in rig.PARAMETERS:
        assert np.array_equal(back.curves[p](x), clip.curves[p](x))
    assert back.meta == clip.meta


def test_sampled_csv_with_weights(clip):
    rows = list(csv.reader(io.StringIO(sampled_csv(clip, 30, weights=True))))
    header = rows[0]
    assert header[:10] == ["time", *rig.PARAMETERS]
    assert header[10:] == [f"w_{b}" for b in rig.BLENDSHAPES]
    assert len(rows) == 1 + 31  # 0 .. 1 s at 30 fps
    last = dict(zip(header, map(float, rows[25]), strict=True))  # t = 24 / 30
    assert last["time"] == pytest.approx(0.8)
    closing, jaw = max(0, -last["mouth_open"]), max(0, last["jaw_down"])
    assert last["w_mouth_close"] == pytest.approx(min(closing, jaw), abs=1e-6)  # at most the jaw's opening
    assert last["w_mouth_press"] == pytest.approx(closing - min(closing, jaw), abs=1e-6)
    assert last["w_mouth_open"] == 0.0


def test_write_is_atomic(tmp_path, clip, monkeypatch):
    target = tmp_path / "c.json"
    target.write_text("previous")

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr("lipsync_core.fileio.os.replace", boom)
    with pytest.raises(RuntimeError):
        write_clip(target, clip)
    assert target.read_text() == "previous"
    assert list(tmp_path.iterdir()) == [target]


def good(clip):
    return json.loads(json.dumps(clip.to_json()))


@pytest.mark.parametrize("mutate,needle", [
    (lambda o: o["parameters"].pop("jaw_down"), "parameters.jaw_down"),
    (lambda o: o["parameters"]["jaw_down"].__setitem__(1, [0.0, 0.1, 0, 0]), "strictly increase"),
    (lambda o: o["parameters"]["jaw_down"].__setitem__(1, [0.12, 3.0, 0, 0]), "outside"),
    (lambda o: o["parameters"]["jaw_down"].__setitem__(1, [0.12, 0.1, 0]), "[t, value"),
    (lambda o: o["parameters"].__setitem__("nose", []), "unknown parameter"),
    (lambda o: o.__setitem__("version", 3), "unsupported version"),
    (lambda o: o.__setitem__("duration", -1), "duration"),
])
def test_parse_errors_name_the_field(clip, mutate, needle):
    obj = good(clip)
    mutate(obj)
    with pytest.raises(InputError) as e:
        parse_clip(obj, "c.json")
    assert needle in str(e.value)
