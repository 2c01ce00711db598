"""lipsync batch and the aligner's checks: min_confidence by line, speaker or run, doubtful lines
kept and flagged, a run's pronunciations, and --calibrate's per-speaker settings, which a batch
then takes and which pass every line they were made from."""

import csv
import json
import tomllib

import pytest
from test_batch import SENTENCES, batch

from lipsync_core.speech.audio import write_wav
from lipsync_core.speech.tts import say


@pytest.fixture(scope="module")
def takes(tmp_path_factory):
    """espeak-ng recordings: the batch sentences, 'Help!' and a line with an invented name."""
    folder = tmp_path_factory.mktemp("takes")
    for i, text in enumerate(SENTENCES[:7]):
        sp = say(text)
        write_wav(folder / f"s{i}.wav", sp.audio, sp.sample_rate)
    for name, text in (("help", "Help!"), ("zorblax", "Where is Zorblax going?")):
        sp = say(text)
        write_wav(folder / f"{name}.wav", sp.audio, sp.sample_rate)
    return folder


def report(out):
    return {r["id"]: r for r in csv.DictReader((out / "report.csv").open())}


def test_min_confidence_by_line_speaker_and_run_and_doubtful_lines_kept(tmp_path, takes):
    m = tmp_path / "lines.csv"
    m.write_text("id,text,audio,speaker,min_confidence,doubtful\n"
                 f"strict,Help!,{takes / 'help.wav'},ann,,\n"
                 f"eased,Help!,{takes / 'help.wav'},ann,0.3,\n"
                 f"free,Help!,{takes / 'help.wav'},bo,,\n"
                 f"wrong,Run!,{takes / 'help.wav'},bo,,\n"
                 f"kept,Run!,{takes / 'help.wav'},bo,,keep\n")
    (tmp_path / "lines.toml").write_text('[batch]\nplots = "none"\n[speakers.ann]\nmin_confidence = 1.0\n')
    out = tmp_path / "out"
    r = batch(m, "-o", out, "--jobs", "2", "-q")
    assert r.returncode == 1, r.stderr
    rows = report(out)
    assert {k: v["status"] for k, v in rows.items()} == {
        "strict": "failed", "eased": "ok", "free": "ok", "wrong": "failed", "kept": "ok"}
    # ann's table refuses any real line; her line's own cell, and bo's run default, pass it
    assert "at --min-confidence 1" in rows["strict"]["reason"]
    assert rows["free"]["speaker"] == "bo" and 0.5 < float(rows["free"]["confidence"]) <= 1
    # a wrong one-word line is refused, with the batch's way to keep it; kept, it is flagged
    assert 'doubtful = "keep"' in rows["wrong"]["reason"] and "--force" not in rows["wrong"]["reason"]
    assert "kept though doubtful: the line does not fit the audio" in rows["kept"]["flags"]
    a = json.loads((out / "free" / "free.metrics.json").read_text())["alignment"]
    assert a["min_confidence"] == 0.5 and a["doubtful"] == [] and 0 < a["passes_up_to"] <= a["confidence"]
    # the setting is part of a line's key: easing ann's table redoes her line only
    (tmp_path / "lines.toml").write_text('[batch]\nplots = "none"\n[speakers.ann]\nmin_confidence = 0.2\n')
    r = batch(m, "-o", out, "--jobs", "2", "-q")
    assert "1 made, 3 up to date, 1 failed" in r.stderr and report(out)["strict"]["status"] == "ok"


def test_a_runs_pronunciations_reach_every_aligned_line(tmp_path, takes):
    m = tmp_path / "lines.csv"
    m.write_text(f'id,text,audio\nz,"Where is Zorblax going?",{takes / "zorblax.wav"}\n')
    r = batch(m, "-o", tmp_path / "o1", "-q")
    assert r.returncode == 0 and "pronounced by rules: zorblax" in report(tmp_path / "o1")["z"]["flags"]
    (tmp_path / "names.dict").write_text("zorblax  Z AO R B L AE K S\n")
    (tmp_path / "lines.toml").write_text('[batch]\ndict = "names.dict"\n')
    r = batch(m, "-o", tmp_path / "o2", "-q")
    assert r.returncode == 0 and "pronounced by rules" not in report(tmp_path / "o2")["z"]["flags"], r.stderr
    tags = json.loads((tmp_path / "o2" / "z" / "z.tags.json").read_text())["tags"]
    assert [t["phoneme"] for t in tags if t.get("word") == "Zorblax"][:4] == ["Z", "AO", "R", "B"]


@pytest.mark.parametrize("toml, needle", [
    ('[batch]\nmin_confidence = 2\n', "lines.toml: batch.min_confidence: expected a number from 0 to 1"),
    ('[speakers.ann]\nmin_confidence = "high"\n', "speakers.ann.min_confidence: expected a number"),
    ('[speakers.ann]\nvelocity = 3\n', "speakers.ann.velocity"),
    ('[batch]\ndoubtful = "maybe"\n', "batch.doubtful: expected one of fail, keep"),
    ('[batch]\ndict = "missing.dict"\n', "batch.dict: cannot read the pronunciations file missing.dict"),
    ('[batch]\ndict = "bad.dict"\n', "bad.dict: line 2: unknown ARPAbet phoneme(s) QQ"),
])
def test_bad_settings_exit_2_naming_file_and_key(tmp_path, toml, needle):
    (tmp_path / "bad.dict").write_text("ok  OW K EY\nzork  Z QQ R K\n")
    (tmp_path / "lines.csv").write_text("id,text\na,Hi\n")
    (tmp_path / "lines.toml").write_text(toml)
    r = batch(tmp_path / "lines.csv", "-o", tmp_path / "out")
    assert r.returncode == 2 and needle in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()


def test_bad_cells_fail_their_line_alone(tmp_path, takes):
    m = tmp_path / "lines.csv"
    m.write_text("id,text,audio,min_confidence,doubtful\n"
                 f"a,Help!,{takes / 'help.wav'},abc,\n"
                 f"b,Help!,{takes / 'help.wav'},,perhaps\n"
                 f"c,Help!,{takes / 'help.wav'},0.4,fail\n")
    r = batch(m, "-o", tmp_path / "out", "-q")
    rows = report(tmp_path / "out")
    assert r.returncode == 1 and rows["c"]["status"] == "ok"
    assert "line 2 column min_confidence: expected a number from 0 to 1, got 'abc'" in rows["a"]["reason"]
    assert "line 3 column doubtful: expected one of fail, keep" in rows["b"]["reason"]


def test_calibrate_suggests_what_passes_its_own_lines_and_a_batch_takes_it(tmp_path, takes):
    m = tmp_path / "known.csv"
    rows = [f'k{i},"{SENTENCES[i]}",{takes / f"s{i}.wav"},Mary Ann' for i in range(6)]
    rows += [f'short,"Help!",{takes / "help.wav"},Mary Ann',
             f'misread,"Help me now!",{takes / "help.wav"},Mary Ann',   # refused whatever the setting
             f'z,"Where is Zorblax going?",{takes / "zorblax.wav"},bo',  # too few lines for bo
             'said,"Hello there.",,bo']                                  # no recording: not used
    m.write_text("id,text,audio,speaker\n" + "\n".join(rows) + "\n")
    out = tmp_path / "cal"
    r = batch(m, "-o", out, "--calibrate", "--jobs", "2", "-q")
    assert r.returncode == 1, r.stderr  # bo has no suggestion
    assert "misread (manifest line 9) is refused whatever the setting" in r.stderr
    lines = {row["id"]: row for row in csv.DictReader((out / "calibration.csv").open())}
    assert lines["said"]["not_used"] == "no recording to align" and lines["misread"]["passes_up_to"] == ""
    known = [float(lines[k]["passes_up_to"]) for k in [f"k{i}" for i in range(6)] + ["short"]]
    text = (out / "calibration.toml").read_text()
    table = tomllib.loads(text)
    setting = table["speakers"]["Mary Ann"]["min_confidence"]
    assert 0.5 <= setting <= min(known) and "7 lines" in text and "# [speakers.bo]: no suggestion" in text
    assert not (out / "k0").exists()  # calibrating makes nothing else
    # the suggestion, copied into the defaults, passes every line it was made from
    (tmp_path / "known.toml").write_text(text + '\n[batch]\nplots = "none"\n')
    r = batch(m, "-o", tmp_path / "out", "--jobs", "2", "-q")
    got = report(tmp_path / "out")
    assert all(got[k]["status"] == "ok" for k in [f"k{i}" for i in range(6)] + ["short", "z", "said"]), r.stderr
    assert got["misread"]["status"] == "failed"
    # a manifest with nothing to align says so and writes nothing
    said = tmp_path / "said.csv"
    said.write_text('id,text\nsaid,"Hello there."\n')
    r = batch(said, "-o", tmp_path / "cal2", "--calibrate")
    assert r.returncode == 1 and "no recordings to align" in r.stderr and not (tmp_path / "cal2").exists()
