"""The exporters' table: today's formats byte for byte through it, `lipsync export --format` and
`--list`, what a format cannot show (once, or refused with --strict), and Rhubarb's mouth cues
read back by `lipsync import`."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import EXAMPLE
from lipsync_core.clip import write_clip
from lipsync_core.errors import InputError
from lipsync_core.importers import parse_rhubarb
from lipsync_core.methods import animate
from lipsync_core.speech.tts import say
from lipsync_core.visemes import default_visemes
from stimuli.arkit import livelink_csv
from stimuli.export import export_clips, write_character
from stimuli.exporters import EXPORTERS, by_suffix, export, find
from stimuli.exporters.rhubarb import json_text, mouth_cues, tsv, xml

LIPSYNC = Path(sys.executable).with_name("lipsync")
VS = default_visemes()


def run(*args):
    return subprocess.run([LIPSYNC, *map(str, args)], capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def line():
    sp = say("Bob, maybe you could bring a bigger bowl of soup?")
    return sp.tags, animate(sp.tags, "constraint", VS)


def test_todays_formats_are_the_same_bytes_through_the_table(tmp_path, line):
    tags, clip = line
    export("clip", clip, tmp_path / "a.clip.json")
    write_clip(tmp_path / "b.clip.json", clip)
    export("csv", clip, tmp_path / "a.csv", fps=30.0)
    write_clip(tmp_path / "b.csv", clip, 30.0, weights=True)
    export("livelink", clip, tmp_path / "a.livelink.csv", fps=60.0)
    (tmp_path / "b.livelink.csv").write_text(livelink_csv(clip, 60.0), encoding="utf-8")
    write_character(tmp_path / "head.glb")
    export("glb", clip, tmp_path / "a.glb", character=tmp_path / "head.glb", audio_name="x.wav")
    export_clips([clip], tmp_path / "head.glb", tmp_path / "b.glb", audio="x.wav")
    for name in ("clip.json", "csv", "livelink.csv", "glb"):
        assert (tmp_path / f"a.{name}").read_bytes() == (tmp_path / f"b.{name}").read_bytes(), name


def test_formats_by_name_and_by_suffix():
    assert by_suffix("x.csv").name == "livelink"  # as `lipsync export -o x.csv` always meant
    assert by_suffix("cues.rhubarb.json").name == "rhubarb-json"
    assert by_suffix("anim.glb").name == "glb" and by_suffix("a.vrm").name == "glb"
    assert find("rhubarb-xml", "whatever.txt").name == "rhubarb-xml"
    assert by_suffix("x.fbx") is None
    for e in EXPORTERS.values():
        assert e.suffixes and e.what, e.name


def test_the_cues_seal_every_bilabial_and_read_back(line):
    tags, _ = line
    cues = mouth_cues(tags)
    assert [c[0] for c in cues] == sorted(c[0] for c in cues) and cues[-1][1] == round(tags.duration, 2)
    for t in tags.tags:
        if t.viseme == "PP":  # A over the whole sound, to Rhubarb's hundredths
            at = [c for c in cues if c[0] <= round(t.time, 2) < c[1]]
            assert at and at[0][2] == "A", (t, at)
    for text in (tsv(cues), xml(cues, "line.wav", tags.duration), json_text(cues, "line.wav", tags.duration)):
        back = parse_rhubarb(text, "cues")
        again = mouth_cues(back)
        assert [c[2] for c in again] == [c[2] for c in cues]
        assert [c[0] for c in again] == [c[0] for c in cues]
    assert json.loads(json_text(cues, "line.wav", tags.duration))["metadata"]["soundFile"] == "line.wav"


def test_export_command_lists_writes_and_says_what_is_lost(tmp_path):
    r = run("export", "--list")
    assert r.returncode == 0
    for name in EXPORTERS:
        assert f"\n{name} " in "\n" + r.stdout, name
    assert run("animate", EXAMPLE, "-o", tmp_path / "c.json", "-q").returncode == 0
    r = run("export", tmp_path / "c.json", "--tags", EXAMPLE, "-o", tmp_path / "cues.rhubarb.xml")
    assert r.returncode == 0, r.stderr
    assert r.stderr.count("cannot show") == 1 and "tongue" in r.stderr
    back = parse_rhubarb((tmp_path / "cues.rhubarb.xml").read_text(), "x")
    assert any(t.viseme == "PP" for t in back.tags)
    r = run("import", tmp_path / "cues.rhubarb.xml", "--format", "rhubarb", "-o", tmp_path / "t.json")
    assert r.returncode == 0, r.stderr
    r = run("export", tmp_path / "c.json", "--tags", EXAMPLE, "--format", "rhubarb-tsv", "--strict",
            "-o", tmp_path / "s.tsv")
    assert r.returncode == 2 and "cannot show" in r.stderr and not (tmp_path / "s.tsv").exists()
    r = run("export", tmp_path / "c.json", "--format", "moho", "-o", tmp_path / "m.dat")
    assert r.returncode == 2 and "rhubarb-json" in r.stderr  # the error lists the table
    r = run("export", tmp_path / "c.json", "-o", tmp_path / "m.fbx")
    assert r.returncode == 2 and "--format" in r.stderr
    r = run("export", tmp_path / "c.json", "-o", tmp_path / "cues.rhubarb.json")
    assert r.returncode == 2 and "needs tags" in r.stderr  # mouth cues are built on the sounds


def test_a_batch_line_asks_for_any_format_of_the_table():
    from stimuli.batch.line import Job, process

    res = process(Job(id="hi", text="Bob bought a boat.", exports=("clip", "rhubarb-json", "rhubarb-tsv")))
    assert res.status == "ok", res.reason
    cues = json.loads(res.files["hi.rhubarb.json"])["mouthCues"]
    assert "A" in {c["value"] for c in cues} and "hi.rhubarb.tsv" in res.files and "hi.clip.json" in res.files


def test_moho_switches_read_back_strictly_and_keep_every_seal(line, tmp_path):
    from stimuli.exporters.moho import dat, read_dat, switches

    tags, clip = line
    rows = switches(tags, fps=24.0)
    assert rows[0][0] == 1 and [f for f, _ in rows] == sorted({f for f, _ in rows})
    assert read_dat(dat(rows)) == rows
    bilabials = [t for t in tags.tags if t.viseme == "PP"]
    assert sum(1 for _, n in rows if n == "MBP") >= len({round(t.time * 24) for t in bilabials}) - 1 > 0
    export("moho-dat", clip, tmp_path / "s.dat", tags=tags, fps=24.0)
    assert read_dat((tmp_path / "s.dat").read_text()) == rows
    for bad, where in (("Moho\n1 rest\n", "line 1"), ("MohoSwitch1\n1 rest\n1 AI\n", "line 3"),
                       ("MohoSwitch1\n1 yawn\n", "line 2")):
        with pytest.raises(InputError) as e:
            read_dat(bad, "x.dat")
        assert e.value.where == where
