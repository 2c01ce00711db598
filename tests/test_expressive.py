"""The expressive layer (#21): effort inside every constraint, emotions under the visemes, the
face around the lips from the voice, blinks and gaze; formats and the command line."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import tag_tracks_with_end
from lipsync_core import rig
from lipsync_core.articulation.emotion import emotion_names
from lipsync_core.clip import parse_clip, read_clip
from lipsync_core.curves import evaluate, sample_times
from lipsync_core.errors import InputError
from lipsync_core.expressive import animate_expressive, look_at_angles
from lipsync_core.expressive.prosody import analyse, nuclei
from lipsync_core.expressive.style import get_style, style_names, with_effort
from lipsync_core.methods import METHODS, SolverOptions, animate
from lipsync_core.tags import TagTrack, build_track, parse_tags_json

LIPSYNC = [sys.executable, "-m", "lipsync_core"]


def _with(tags: TagTrack, **fields) -> TagTrack:
    return TagTrack(tags.duration, tuple(dataclasses.replace(t, **fields) for t in tags.tags))


@pytest.fixture(scope="module")
def spoken():
    """A question and a statement by espeak-ng: audio (float, 16 kHz) and exact tags."""
    from lipsync_core.speech.tts import say

    sp = say("I never said she stole my money. Did you really think so?")
    return sp.audio / 32768.0, sp.sample_rate, sp.tags


@settings(max_examples=40, deadline=None)
@given(tag_tracks_with_end(), st.floats(-1, 1), st.floats(-1, 1),
       st.sampled_from(emotion_names()), st.floats(0, 1))
def test_every_articulatory_constraint_holds_with_the_layer_on(tags, jaw, lip, emotion, level):
    """Effort and emotion aim inside the visemes' bounds: with the velocity pass off every
    constraint of every viseme still holds over its span (the checks hold the visemes' own
    constraints, not the aimed-for ones), for any effort and any emotion."""
    expressive = _with(tags, articulation=(jaw, lip))
    first = dataclasses.replace(expressive.tags[0], emotion=emotion, intensity=level)
    expressive = TagTrack(tags.duration, (first, *expressive.tags[1:]))
    clip = animate(expressive, "constraint")
    assert clip.meta["constraints"]["all_met"], clip.meta["constraints"]["violations"][:3]


@settings(max_examples=25, deadline=None)
@given(tag_tracks_with_end(min_tags=2), st.integers(0, 2**31 - 1))
def test_the_same_seed_gives_the_same_clip(tags, seed):
    a = animate_expressive(tags, seed=seed)
    b = animate_expressive(tags, seed=seed)
    assert a.to_json() == b.to_json()
    assert set(a.expression_channels) == set(rig.EXPRESSION)
    for name in rig.EXPRESSION:  # every channel inside its range
        lo, hi = rig.value_range(name)
        assert lo - 1e-9 <= a.curves[name].v.min() and a.curves[name].v.max() <= hi + 1e-9


def test_another_seed_gives_another_face(spoken):
    audio, sr, tags = spoken
    a = animate_expressive(tags, audio=audio, sample_rate=sr, seed=1)
    b = animate_expressive(tags, audio=audio, sample_rate=sr, seed=2)
    assert a.to_json()["parameters"]["head_yaw"] != b.to_json()["parameters"]["head_yaw"]


@pytest.mark.parametrize("method", METHODS)
def test_a_neutral_style_leaves_the_mouth_exactly_as_the_method_makes_it(spoken, method):
    audio, sr, tags = spoken
    plain = animate(tags, method)
    neutral = animate_expressive(tags, method, audio=audio, sample_rate=sr, style="neutral")
    for p in rig.PARAMETERS:
        assert np.array_equal(plain.curves[p].t, neutral.curves[p].t)
        assert np.array_equal(plain.curves[p].v, neutral.curves[p].v)
        assert np.array_equal(plain.curves[p].tout, neutral.curves[p].tout)


def _jaw_peaks(clip, tags) -> float:
    nuc = [i for i, t in enumerate(tags.tags) if t.viseme in ("aa", "E", "ih", "oh", "ou")]
    return float(np.mean([clip.curves["jaw_down"](np.array([tags.tags[i].time + 0.02]))[0]
                          for i in nuc]))


def test_styles_order_the_jaw_from_mumbled_to_over_articulated(spoken):
    """The jaw's opening on vowels grows from mumbled through natural to over-articulated, and
    every constraint holds in each."""
    audio, sr, tags = spoken
    peaks = {}
    for style in ("mumbled", "natural", "over-articulated"):
        clip = animate_expressive(tags, audio=audio, sample_rate=sr, style=style)
        assert clip.meta["constraints"]["all_met"]
        peaks[style] = _jaw_peaks(clip, tags)
    assert peaks["mumbled"] <= peaks["natural"] < peaks["over-articulated"]


def test_effort_follows_the_voice_louder_syllables_open_wider(spoken):
    """With the voice driving effort (natural style), a nucleus's jaw effort rises with its
    loudness: rank correlation over the line's nuclei is positive."""
    audio, sr, tags = spoken
    nuc = nuclei(tags, analyse(audio, sr))
    driven = with_effort(tags, get_style("natural"), nuc)
    loud = [n.loudness for n in nuc]
    jaw = [driven.tags[n.tag].articulation[0] for n in nuc]
    rank = lambda x: np.argsort(np.argsort(x))  # noqa: E731
    assert np.corrcoef(rank(loud), rank(jaw))[0, 1] > 0.3


def test_the_jaw_follows_loudness_alone_and_the_lips_pitch_too(spoken):
    """JALI's split: two syllables equally loud but far apart in pitch get the same jaw effort
    and different lip efforts; the louder of two at one pitch the wider jaw."""
    from dataclasses import replace

    audio, sr, tags = spoken
    nuc = nuclei(tags, analyse(audio, sr))
    assert len(nuc) >= 6
    level = float(np.median([n.loudness for n in nuc]))
    flat = [replace(n, loudness=level, pitch=(6.0 if k == 2 else 0.0)) for k, n in enumerate(nuc)]
    flat[4] = replace(flat[4], loudness=level + 6.0)
    driven = with_effort(tags, get_style("natural"), flat)
    art = [driven.tags[n.tag].articulation for n in flat]
    assert art[2][0] == art[1][0] and art[2][1] > art[1][1]
    assert art[4][0] > art[1][0]


def test_a_smile_keeps_its_seal_on_b():
    """Happy raises the mouth corners on every tag whose viseme leaves them free, including
    the rest tags; the /b/ of 'baby' stays sealed (aperture at most the seal threshold)."""
    tags = build_track([{"time": 0.0, "viseme": "sil", "emotion": "happy"},
                        {"time": 0.2, "viseme": "PP", "end": 0.28}, {"time": 0.3, "viseme": "E"},
                        {"time": 0.45, "viseme": "PP", "end": 0.52}, {"time": 0.55, "viseme": "ih"},
                        {"time": 0.8, "viseme": "sil"}], 1.2)
    for method in METHODS:
        clip = animate(tags, method)
        up = clip.curves["mouth_up"](np.array([0.3, 0.55, 0.82]))
        assert np.all(up > 0.3), (method, up)
        if method == "constraint":
            assert clip.meta["constraints"]["all_met"]
            for t in (0.22, 0.47):
                v = clip.evaluate(np.array([t]))
                assert rig.measure("lip_aperture", v)[0] <= rig.CONTACTS["seal_max_aperture"] + 1e-6


def test_emotions_set_the_face_and_end_where_a_tag_names_neutral():
    tags = build_track([{"time": 0.0, "viseme": "sil", "emotion": "sad", "intensity": 0.8},
                        {"time": 1.0, "viseme": "aa"}, {"time": 2.0, "viseme": "sil",
                                                          "emotion": "neutral"}], 3.5)
    clip = animate_expressive(tags, style="neutral", seed=4)
    inner = clip.curves["brow_inner_up"]
    assert inner(np.array([0.8]))[0] == pytest.approx(0.55 * 0.8, abs=0.05)
    assert inner(np.array([3.3]))[0] < 0.1


def test_blinks_at_the_conversational_rate_never_over_a_contact():
    """Two minutes of speech: blinks at about 26 a minute (Bentivoglio et al. 1997; phrase ends
    add some), 0.27 s each, none shut over a P/B/M or F/V."""
    rng = np.random.default_rng(0)
    entries, t = [], 0.0
    for i in range(1200):
        v = ["PP", "aa", "FF", "E", "SS", "oh", "nn", "ih"][int(rng.integers(0, 8))]
        if i % 25 == 24:
            v = "sil"
        entries.append({"time": round(t, 4), "viseme": v})
        t += 0.4 if v == "sil" else float(rng.uniform(0.07, 0.13))
    tags = build_track(entries, t + 0.5)
    clip = animate_expressive(tags, seed=11)
    from lipsync_core.expressive.measures import expression_metrics
    from lipsync_core.intervals import sound_interval

    m = expression_metrics(clip)
    assert 20 <= m["blinks"]["per_minute"] <= 40, m["blinks"]
    assert m["blinks"]["mean_duration"] == pytest.approx(0.25, abs=0.06)
    ts = sample_times(clip.duration, 200)
    shut = evaluate(clip.curves["blink"], ts) > 0.9
    for i, tag in enumerate(tags.tags):
        if tag.viseme in ("PP", "FF"):
            a, b = sound_interval(tags, i)
            assert not shut[(ts >= a) & (ts < b)].any(), (tag.viseme, a)


def test_nods_and_brows_on_accents_from_the_voice(spoken):
    """With the audio, accented nuclei get nods (the head pitches down into them) and the
    measure relating nods to accents is positive."""
    audio, sr, tags = spoken
    clip = animate_expressive(tags, audio=audio, sample_rate=sr, seed=3)
    from lipsync_core.expressive.measures import expression_metrics

    nuc = nuclei(tags, analyse(audio, sr))
    assert clip.meta["expressive"]["accents"] >= 2 and clip.meta["expressive"]["nods"] >= 2
    m = expression_metrics(clip, nuc)
    assert m["nod_accent_r"] > 0.2
    assert 1.0 < m["head_range"]["head_pitch"] < 15.0


def test_the_eyes_keep_the_listener_while_the_head_moves():
    """Gaze = head + eye-in-head: away from aversions and microsaccades the sum stays on the
    listener's direction to within a degree, wherever the head drifts."""
    tags = build_track([{"time": 0.0, "viseme": "aa"}, {"time": 5.9, "viseme": "E"}], 6.0)
    listener = look_at_angles((0.3, -0.1, 1.0))
    clip = animate_expressive(tags, seed=5, listener=listener)
    ts = np.linspace(0.5, 5.5, 200)
    yaw = clip.curves["eye_yaw"](ts) + clip.curves["head_yaw"](ts)
    pitch = clip.curves["eye_pitch"](ts) + clip.curves["head_pitch"](ts)
    on = (np.abs(yaw - listener[0]) < 1.0) & (np.abs(pitch - listener[1]) < 1.0)
    assert on.mean() > 0.6
    assert listener[0] == pytest.approx(16.7, abs=0.1) and listener[1] > 0  # left, and down


def test_prosody_of_a_tone_of_known_pitch_and_level():
    sr = 16000
    t = np.arange(int(1.5 * sr)) / sr
    x = 0.1 * np.sin(2 * np.pi * 150.0 * t)  # RMS 0.0707: -23.0 dB
    p = analyse(x, sr)
    voiced = np.isfinite(p.pitch)
    assert voiced.mean() > 0.9
    assert np.median(p.pitch[voiced]) == pytest.approx(150.0, abs=1.0)
    assert np.median(p.loudness) == pytest.approx(-23.0, abs=0.3)


def test_prosody_on_festival_speech():
    """Not espeak: Festival's slt voice (HTS, from a human speaker) gives voiced nuclei with a
    pitch near the voice's own median and one accent per phrase at least."""
    from lipsync_core.speech.align import tags_from_phones
    from lipsync_core.speech.festival import synthesize

    audio, sr, segs = synthesize("Where did you put the blue umbrella?", "slt")
    from lipsync_core.speech.audio import to_mono

    x = to_mono(audio, sr, 16000)
    tags = tags_from_phones(segs, len(x) / 16000)
    nuc = nuclei(tags, analyse(x, 16000))
    assert len(nuc) >= 8
    assert np.mean([np.isfinite(n.pitch) for n in nuc]) > 0.8
    assert any(n.accent for n in nuc)


def test_tags_carry_expression_and_bad_values_name_the_field():
    doc = {"format": "lipsync.tags", "version": 1, "duration": 1.0, "tags": [
        {"time": 0.0, "viseme": "sil", "emotion": "happy", "intensity": 0.5},
        {"time": 0.3, "viseme": "aa", "articulation": {"jaw": 0.4, "lip": -0.2}}]}
    tags = parse_tags_json(doc)
    assert tags.tags[1].articulation == (0.4, -0.2) and tags.tags[0].emotion == "happy"
    assert parse_tags_json(json.loads(json.dumps(tags.to_json()))) == tags
    for bad, field in ((
            {"time": 0.3, "viseme": "aa", "articulation": {"jaw": 2}}, "tags[1].articulation.jaw"),
            ({"time": 0.3, "viseme": "aa", "emotion": "bored"}, "tags[1].emotion"),
            ({"time": 0.3, "viseme": "aa", "intensity": -1}, "tags[1].intensity"),
            ({"time": 0.3, "viseme": "aa", "articulation": [1, 2]}, "tags[1].articulation")):
        with pytest.raises(InputError) as e:
            parse_tags_json({**doc, "tags": [doc["tags"][0], bad]})
        assert field in str(e.value)


def test_clips_carry_expression_channels_and_old_clips_read(example_path, tmp_path):
    from lipsync_core.clip import write_clip
    from lipsync_core.tags import read_tags

    tags = read_tags(example_path)
    clip = animate_expressive(tags, seed=2)
    write_clip(tmp_path / "c.json", clip)
    back = read_clip(tmp_path / "c.json")
    assert back.expression_channels == rig.EXPRESSION
    assert np.array_equal(back.curves["head_pitch"].v, clip.curves["head_pitch"].v)
    old = animate(tags).to_json()
    assert parse_clip(old).expression_channels == ()
    bad = clip.to_json()
    bad["parameters"]["head_yaw"][0][1] = 90.0
    with pytest.raises(InputError, match="parameters.head_yaw"):
        parse_clip(bad)
    bad["parameters"]["ear_wiggle"] = bad["parameters"].pop("head_yaw")
    with pytest.raises(InputError, match="ear_wiggle"):
        parse_clip(bad)


def test_live_link_csv_carries_blinks_and_brows(example_path):
    from lipsync_core.tags import read_tags
    from stimuli.arkit import livelink_csv

    tags = read_tags(example_path)
    tags = _with(tags, emotion=None)
    first = dataclasses.replace(tags.tags[0], emotion="surprised")
    clip = animate_expressive(TagTrack(tags.duration, (first, *tags.tags[1:])), style="neutral")
    rows = [r.split(",") for r in livelink_csv(clip).splitlines()]
    head = rows[0]
    col = {name: head.index(name) for name in ("BrowInnerUp", "BrowOuterUpLeft", "EyeBlinkLeft")}
    late = rows[len(rows) // 2]
    assert float(late[col["BrowInnerUp"]]) > 0.6 and float(late[col["BrowOuterUpLeft"]]) > 0.6


def _run(*args, cwd=None):
    return subprocess.run([*LIPSYNC, *args], capture_output=True, text=True, cwd=cwd)


def test_the_command_line(tmp_path, example_path):
    from lipsync_core.speech.audio import write_wav
    from lipsync_core.speech.tts import say

    sp = say("Nice job, everybody.")
    wav = tmp_path / "line.wav"
    write_wav(wav, sp.audio / 32768.0, sp.sample_rate)
    tags = tmp_path / "line.tags.json"
    tags.write_text(json.dumps(sp.tags.to_json()))
    out = tmp_path / "clip.json"
    r = _run("animate", str(tags), "--expressive", "--audio", str(wav), "--style", "emphatic",
             "--seed", "7", "--look-at", "0.2,0,1", "-o", str(out))
    assert r.returncode == 0, r.stderr
    clip = read_clip(out)
    assert clip.meta["expressive"]["audio"] and clip.meta["expressive"]["style"] == "emphatic"
    r = _run("metrics", str(out), "--tags", str(tags), "--audio", str(wav))
    assert r.returncode == 0 and "blinks" in r.stdout and "nod vs accent" in r.stdout
    for args, what in ((["--expressive", "--style", "loud"], "--style"),
                       (["--seed", "3"], "--seed"),
                       (["--audio", str(wav)], "--audio"),
                       (["--expressive", "--look-at", "0,0,-1"], "--look-at")):
        r = _run("animate", str(example_path), *args, "-o", str(tmp_path / "x.json"))
        assert r.returncode == 2 and what in r.stderr, (args, r.stderr)
        assert not (tmp_path / "x.json").exists()
    short = tmp_path / "short.wav"
    write_wav(short, np.zeros(1600), 16000)
    r = _run("animate", str(tags), "--expressive", "--audio", str(short), "-o", str(out))
    assert r.returncode == 2 and "ends before the last tag" in r.stderr


def test_styles_and_emotions_are_data():
    assert {"mumbled", "neutral", "natural", "over-articulated"} <= set(style_names())
    assert {"neutral", "happy", "sad", "angry", "surprised"} <= set(emotion_names())
    with pytest.raises(ValueError, match="expected one of"):
        get_style("whisper")


def test_the_contact_velocity_mode_with_effort_keeps_the_contacts(spoken):
    audio, sr, tags = spoken
    clip = animate_expressive(tags, options=SolverOptions(max_velocity=5.0), audio=audio,
                              sample_rate=sr, style="over-articulated")
    from lipsync_core.metrics import interval_rates

    rates = interval_rates(clip, tags)
    assert rates["bilabial_sealed"]["rate"] == 1.0 and rates["labiodental_tucked"]["rate"] == 1.0


def test_data_files_exist():
    root = Path(__file__).resolve().parent.parent / "lipsync_core" / "data"
    for name in ("emotions.toml", "styles.toml", "expression.toml"):
        assert (root / name).is_file()


def _surprised_blinking(example_path):
    from lipsync_core.tags import read_tags

    tags = read_tags(example_path)
    long = TagTrack(4.0, tags.tags)  # room for blinks after the line
    first = dataclasses.replace(long.tags[0], emotion="surprised")
    return animate_expressive(TagTrack(long.duration, (first, *long.tags[1:])), style="neutral",
                              seed=3)


def test_our_heads_glb_and_video_blink_and_raise_the_brows(example_path):
    """The kit's own head has blink and brow targets: an expressive clip's channels drive them
    in the glTF export's weights and in the renderer's frame weights."""
    from stimuli.character import TARGETS
    from stimuli.export import weight_keys
    from stimuli.video import frame_weights

    clip = _surprised_blinking(example_path)
    assert clip.meta["expressive"]["blinks"] >= 1
    times, values = weight_keys(clip)
    j = TARGETS.index("blink")
    assert values[:, 1, j].max() > 0.9
    peak = float(times[int(np.argmax(values[:, 1, j]))])
    assert frame_weights(clip, peak)["blink"] == pytest.approx(values[:, 1, j].max(), abs=1e-6)
    plain = animate(TagTrack(4.0, clip_tags(example_path)))
    assert weight_keys(plain)[1][:, 1, j].max() == 0.0
    # surprise lifts the brows: the head's brow targets follow the channels
    for name in ("brow_inner_up", "brow_outer_up"):
        k = TARGETS.index(name)
        assert values[:, 1, k].max() > 0.6, name
        assert frame_weights(clip, 2.0)[name] > 0.6
        assert weight_keys(plain)[1][:, 1, k].max() == 0.0


def clip_tags(example_path):
    from lipsync_core.tags import read_tags

    return read_tags(example_path).tags


@pytest.mark.parametrize("convention, shapes", [("arkit", ("browInnerUp", "eyeBlinkLeft")),
                                                ("vrm1", ())])
def test_a_users_avatar_gets_the_face_around_the_lips(tmp_path, example_path, convention, shapes):
    """On a user's ARKit avatar the expressive clip drives the brow and blink shapes by name
    (export, study weights and render all read these); on a VRM its blink expression."""
    from stimuli.avatars.face import AvatarFace
    from stimuli.avatars.samples import write_sample_avatar

    path = tmp_path / f"{convention}.glb"
    write_sample_avatar(convention, path)
    face = AvatarFace.open(path)
    clip = _surprised_blinking(example_path)
    times = np.arange(0, clip.duration, 1 / 60)
    per_mesh, _ = face.morphs(clip, times)
    plain, _ = face.morphs(animate(TagTrack(4.0, clip_tags(example_path))), times)
    for k, w in per_mesh.items():
        names = face.meshes[k].targets
        for s in shapes:
            assert w[:, names.index(s)].max() > 0.5, s
    changed = sum(int(np.any(np.abs(w - plain[k]) > 0.3)) for k, w in per_mesh.items())
    assert changed >= 1  # the blink (and on ARKit the brows) moved something the plain clip does not
