"""The `lipsync` command, run as a real process."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import EXAMPLE

LIPSYNC = shutil.which("lipsync", path=str(Path(sys.executable).parent)) or "lipsync"


def run(*args, cwd=None):
    return subprocess.run([LIPSYNC, *map(str, args)], capture_output=True, text=True, cwd=cwd,
                          timeout=120)


def test_animate_json_and_csv(tmp_path):
    r = run("animate", EXAMPLE, "--max-velocity", "5,jaw_down=3", "--velocity-mode", "strict",
            "-o", tmp_path / "c.json")
    assert r.returncode == 0, r.stderr
    clip = json.loads((tmp_path / "c.json").read_text())
    assert clip["method"] == "constraint"
    assert clip["meta"]["options"]["max_velocity"]["jaw_down"] == 3.0
    assert clip["meta"]["options"]["velocity_mode"] == "strict"
    assert "constraints" in r.stderr
    r = run("animate", EXAMPLE, "--method", "baseline", "--fps", "25", "--weights",
            "-o", tmp_path / "c.csv")
    assert r.returncode == 0, r.stderr
    lines = (tmp_path / "c.csv").read_text().splitlines()
    assert lines[0].startswith("time,mouth_open") and "w_mouth_close" in lines[0]
    assert len(lines) == 1 + 26


def one_line_error(r, *needles):
    assert r.returncode == 2
    err = r.stderr.strip()
    assert "\n" not in err and "Traceback" not in err, err
    for n in needles:
        assert n in err, err


def test_bad_tags_exit_2_and_write_nothing(tmp_path):
    bad = tmp_path / "bad.json"
    obj = json.loads(EXAMPLE.read_text())
    obj["tags"][3]["viseme"] = "XX"
    bad.write_text(json.dumps(obj))
    out = tmp_path / "out.json"
    r = run("animate", bad, "-o", out)
    one_line_error(r, "bad.json", "tags[3]", "unknown viseme 'XX'")
    assert not out.exists()
    out.write_text("keep me")
    run("animate", bad, "-o", out)
    assert out.read_text() == "keep me"


def test_malformed_json_and_missing_file(tmp_path):
    bad = tmp_path / "broken.json"
    bad.write_text('{"format": ')
    one_line_error(run("animate", bad, "-o", tmp_path / "o.json"), "broken.json", "line 1")
    one_line_error(run("animate", tmp_path / "nope.json", "-o", tmp_path / "o.json"), "nope.json")


@pytest.mark.parametrize("value,needle", [("fast", "not a number"), ("0", "must be > 0"),
                                          ("jaw=3", "unknown parameter 'jaw'")])
def test_bad_velocity_option(tmp_path, value, needle):
    one_line_error(run("animate", EXAMPLE, "--max-velocity", value, "-o", tmp_path / "o.json"),
                   "--max-velocity", needle)


def test_bad_pause_threshold(tmp_path):
    one_line_error(run("animate", EXAMPLE, "--pause-threshold", "0.1", "-o", tmp_path / "o.json"),
                   "twice the ramp")


def test_custom_visemes_file(tmp_path):
    from importlib import resources
    text = resources.files("lipsync_core").joinpath("data/visemes.toml").read_text()
    mine = tmp_path / "mine.toml"
    mine.write_text(text.replace("constraints.jaw_down = { min = 0.55 }",
                                 "constraints.jaw_down = { min = 0.9 }"))
    r = run("animate", EXAMPLE, "--visemes", mine, "-o", tmp_path / "c.json")
    assert r.returncode == 0, r.stderr
    keys = json.loads((tmp_path / "c.json").read_text())["parameters"]["jaw_down"]
    assert 0.9 in [k[1] for k in keys]
    broken = tmp_path / "broken.toml"
    broken.write_text(text.replace('phonemes = ["F", "V"]', 'phonemes = ["F"]'))
    one_line_error(run("animate", EXAMPLE, "--visemes", broken, "-o", tmp_path / "d.json"),
                   "broken.toml", "not mapped to any viseme: V")
    one_line_error(run("visemes", broken), "broken.toml")
    r = run("visemes")
    assert r.returncode == 0 and "PP" in r.stdout and "15 visemes" in r.stdout


def test_metrics_and_plot(tmp_path):
    for m in ("constraint", "baseline"):
        assert run("animate", EXAMPLE, "--method", m, "-o", tmp_path / f"{m}.json").returncode == 0
    r = run("metrics", tmp_path / "constraint.json", "--tags", EXAMPLE)
    assert r.returncode == 0, r.stderr
    # met over their spans (the solver's reading); the onset view is printed beside it
    assert "requirements met     4/4" in r.stdout and "other constraints    37/37 over their spans" in r.stdout
    assert "at the tags' onsets" in r.stdout and "(the paper's instants)" in r.stdout
    # tags without end are scored over their sounds all the same, with how long each seal is held
    assert "P/B/M sealed         1/1 (100%), held a median" in r.stdout
    m = json.loads((tmp_path / "constraint.metrics.json").read_text())
    assert m["format"] == "lipsync.metrics" and m["constraints"]["all_met"]
    r = run("plot", tmp_path / "constraint.json", tmp_path / "baseline.json", "--tags", EXAMPLE,
            "-o", tmp_path / "curves.png")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    one_line_error(run("metrics", EXAMPLE, "--tags", EXAMPLE), "expected \"format\": \"lipsync.clip\"")


def test_demo(tmp_path):
    r = run("demo", "-o", tmp_path / "d")
    assert r.returncode == 0, r.stderr
    names = {p.name for p in (tmp_path / "d").iterdir()}
    for m in ("constraint", "baseline", "dominance"):
        assert {f"nice_job.{m}.json", f"nice_job.{m}.csv", f"nice_job.{m}.metrics.json"} <= names
    assert "nice_job.curves.png" in names
    assert not [n for n in names if n.endswith(".tmp")]


def test_say_align_import_round_trip(tmp_path):
    wav, truth = tmp_path / "s.wav", tmp_path / "s.tags.json"
    r = run("say", "Oh yeah, everything's fine.", "-o", wav, "--tags", truth, "--rate", "22050")
    assert r.returncode == 0, r.stderr
    import soundfile as sf
    info = sf.info(str(wav))
    assert info.samplerate == 22050 and info.channels == 1 and info.subtype == "PCM_16"
    tags = json.loads(truth.read_text())
    assert tags["format"] == "lipsync.tags" and tags["tags"][0]["word"] == "Oh"
    out = tmp_path / "a.tags.json"
    r = run("align", wav, "--text", "Oh yeah, everything's fine.", "-o", out)
    assert r.returncode == 0, r.stderr
    aligned = json.loads(out.read_text())
    assert [t.get("word") for t in aligned["tags"] if t.get("word")][-1] == "fine"
    assert all({"phoneme", "end"} <= set(t) for t in aligned["tags"])
    # The aligned tags animate like any others.
    assert run("animate", out, "-o", tmp_path / "c.json").returncode == 0


def test_align_failure_writes_nothing(tmp_path):
    wav = tmp_path / "s.wav"
    assert run("say", "Can you keep a secret?", "-o", wav).returncode == 0
    out = tmp_path / "a.json"
    one_line_error(run("align", wav, "--text", "Nothing like this at all, honestly.", "-o", out),
                   "s.wav")
    assert not out.exists()
    bad = tmp_path / "my.dict"
    bad.write_text("secret S IY K R AH T\nfoo QX\n")
    one_line_error(run("align", wav, "--text", "Can you keep a secret?", "--dict", bad, "-o", out),
                   "my.dict", "line 2")
    one_line_error(run("align", tmp_path / "none.wav", "--text", "x", "-o", out), "none.wav")
    # refused after the free phone decode has begun beside it: the decode is ended, not waited on
    one_line_error(run("align", wav, "--text", "?! ...", "-o", out), "--text", "no words")
    assert not out.exists()


def test_align_warns_about_oov(tmp_path):
    wav = tmp_path / "s.wav"
    assert run("say", "Krejsa is here.", "-o", wav).returncode == 0
    r = run("align", wav, "--text", "Krejsa is here.", "-o", tmp_path / "a.json")
    assert r.returncode == 0, r.stderr
    assert "warning" in r.stderr and "krejsa" in r.stderr


def test_import_cli(tmp_path):
    tg = tmp_path / "x.TextGrid"
    from test_importers import LONG
    tg.write_text(LONG)
    out = tmp_path / "t.json"
    r = run("import", tg, "--format", "textgrid", "-o", out)
    assert r.returncode == 0, r.stderr
    assert json.loads(out.read_text())["tags"][1]["viseme"] == "PP"
    bad = tmp_path / "c.tsv"
    bad.write_text("0.0\tX\n0.1\tZ\n")
    one_line_error(run("import", bad, "--format", "rhubarb", "-o", out), "c.tsv", "line 2")


def test_help_names_commands_as_typed_and_suggests(tmp_path):
    """Usage lines start `lipsync render`, not the root's usage; an unknown option or command
    gets a "did you mean" and never an internal name; a command lists its multi-word siblings;
    every (sub)command's help opens with its description; defaults are shown."""
    r = run("render", "c.json", "--audio", "a.wav", "-o", "x.mp4", "--resolution", "640x360")
    assert r.returncode == 2 and r.stderr.startswith("usage: lipsync render ")
    assert "COMMAND ..." not in r.stderr and "did you mean --size?" in r.stderr
    r = run("animate", "t.json", "-o", "c.json", "--metod", "baseline")
    assert "did you mean --method?" in r.stderr
    r = run("nosuch")
    assert r.returncode == 2 and "unknown command 'nosuch'" in r.stderr
    assert "character-inspect" not in r.stderr and "analyze-power" not in r.stderr
    assert "did you mean character?" in run("caracter").stderr
    assert "did you mean serve?" in run("study", "serv").stderr
    out = run("character", "--help").stdout
    assert "lipsync character inspect" in out and "lipsync character sample" in out
    assert "lipsync analyze simulate" in run("analyze", "--help").stdout
    for cmd in (("stimuli", "build"), ("study", "serve"), ("study", "export"), ("stimuli", "check")):
        lines = run(*cmd, "--help").stdout.split("\n\n")
        assert lines[0].startswith(f"usage: lipsync {' '.join(cmd)} ") and lines[1].strip(), (cmd, lines[:2])
    assert "default: constraint" in run("animate", "--help").stdout
    assert "default: 8770" in run("edit", "--help").stdout
    assert "default: 30.0" in run("render", "--help").stdout


def test_animate_says_what_not_met_means(tmp_path):
    """Constraints the speed limit keeps the curve from: counted, explained, and where to look."""
    wav, tags = tmp_path / "p.wav", tmp_path / "p.tags.json"
    assert run("say", "Peter picked a peck of pickled peppers", "-o", wav, "--tags", tags).returncode == 0
    r = run("animate", tags, "--max-velocity", "5", "--velocity-mode", "paper", "-o", tmp_path / "c.json")
    assert r.returncode == 0, r.stderr
    # the paper's pass does not keep requirements: counted apart from what a limit may trade
    assert "requirements (seals, contacts, openings) " in r.stderr, r.stderr
    assert "traded by the --max-velocity limit" in r.stderr, r.stderr
    assert "meta.constraints.violations" in r.stderr and " violated" not in r.stderr
    clip = json.loads((tmp_path / "c.json").read_text())
    assert clip["meta"]["constraints"]["violations"]  # where the message sends the reader
    r = run("animate", tags, "--max-velocity", "inf", "-o", tmp_path / "d.json")
    assert "all met" in r.stderr, r.stderr
