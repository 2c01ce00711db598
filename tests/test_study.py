"""study_app: protocol, ordering, sessions, crash-safe storage, export to the analysis."""

import json
import random
import subprocess
import sys
import time
from pathlib import Path

import pytest
from study_driver import CONDITIONS, answer_for, played, run

from lipsync_core.errors import InputError
from study_app.protocol import load_protocol
from study_app.sessions import Study, StudyError
from study_app.store import Store

HERE = Path(__file__).resolve().parent


@pytest.fixture
def study(tmp_path):
    s = Study(load_protocol(), Store(tmp_path), CONDITIONS, "abc")
    yield s
    s.store.close()


def test_protocol_loads():
    p = load_protocol()
    assert p.scheme == "random_no_repeat" and p.scale_points == 7 and p.practice == "practice"
    assert p.statements["robotic"] == "The lip motion seemed robotic."
    assert len(p.questionnaires["vrux"]["items"]) == 30 and len(p.sha256) == 64


@pytest.mark.parametrize("edit,needle", [
    (lambda s: s.replace('scheme = "random_no_repeat"', 'scheme = "shuffle"'), "unknown scheme"),
    (lambda s: s.replace('scale = "likert7"', 'scale = "stars"'), "unknown scale"),
    (lambda s: s.replace('"debrief", "done"]', '"debrief"]'), "end with done"),
    (lambda s: s.replace('vrux = "vrux.toml"\n', ''), "needs questionnaires.vrux"),
    (lambda s: s.replace('[ordering]', '[ordring]'),
     r"p.toml: line \d+ ordring: unknown key .ordring. in the top level \(did you mean ordering"),
    (lambda s: s.replace('scale = "likert7"', 'scael = "likert7"'), r"rating.scael.*did you mean scale"),
    (lambda s: s.replace('require_play = true', 'require_plays = true'), "did you mean require_play"),
    (lambda s: s.replace('require_play = true', 'require_play = "yes"'), "trials.require_play"),
    (lambda s: s.replace('"practice", "trials"', '"practice", "trails"'),
     r"steps\[3\]: unknown step 'trails' \(did you mean trials\?\)"),
    (lambda s: s.replace('"practice", "trials"', '"practice", "practice", "trials"'), r"steps\[3\].*twice"),
    (lambda s: s + '\n[messages.done]\ntitel = "x"\n', "did you mean title"),
])
def test_bad_protocols(tmp_path, edit, needle):
    src = Path(load_protocol().source).read_text()
    p = tmp_path / "p.toml"
    p.write_text(edit(src))
    with pytest.raises(InputError, match=needle):
        load_protocol(p)


def test_whole_session_and_export(study, tmp_path):
    from analysis.load import load_export
    from analysis.run import analyze
    from study_app.export import write_export
    for _ in range(3):
        token = study.enrol()["token"]
        units = study.units(study.participant(token))
        assert [u.name for u in units][:4] == ["consent", "demographics", "practice", "trial:0"]
        assert len([u for u in units if u.name.startswith("trial:")]) == 6
        for u in units:
            text = json.dumps(u.payload)
            assert "baseline" not in text and "constraint" not in text  # blinding
            assert study.next_unit(token).name == u.name
            played(study, token, u)
            ack = study.submit(token, f"{token}-{u.name}", u.name, answer_for(u, random.randint(0, 6)))
            assert ack["ok"]
        assert study.next_unit(token) is None
    write_export(study, tmp_path / "export")
    data = load_export(tmp_path / "export")
    assert len(data.ratings) == 3 * 6 * 7 and not data.exclusions
    stats, _ = analyze(data)
    assert set(stats["ratings"]) == {"baseline", "constraint"} and stats["tlx"]["overall"]["n"] == 3


def test_idempotent_and_ordered(study):
    token = study.enrol()["token"]
    consent = {"consent": True}
    assert study.submit(token, "s1", "consent", consent) == {"ok": True, "duplicate": False, "next": "demographics"}
    assert study.submit(token, "s1", "consent", consent)["duplicate"]  # a retry
    with pytest.raises(StudyError) as e:
        study.submit(token, "s2", "consent", consent)
    assert e.value.status == 409 and "already answered" in str(e.value)
    with pytest.raises(StudyError) as e:
        study.submit(token, "s1", "consent", {"consent": False})
    assert e.value.status == 409
    u = study.next_unit(token)
    with pytest.raises(StudyError, match="not the next step"):
        study.submit(token, "s3", "trial:0", {})
    with pytest.raises(StudyError) as e:
        study.submit("nope", "s4", "consent", consent)
    assert e.value.status == 401
    study.submit(token, "s5", u.name, answer_for(u))
    practice = study.next_unit(token)
    played(study, token, practice)
    bad = answer_for(practice)
    bad["ratings"]["natural"]["touched"] = False
    with pytest.raises(StudyError, match="only if the participant set it") as e:
        study.submit(token, "s6", practice.name, bad)
    assert e.value.status == 422
    bad = answer_for(practice)
    del bad["ratings"]["sync"]
    with pytest.raises(StudyError, match="answer.ratings: missing sync"):
        study.submit(token, "s7", practice.name, bad)


def test_orders_are_reproducible_from_the_store(study):
    from study_app.design import trial_order
    for _ in range(4):
        study.enrol()
    for p in study.store.query("SELECT * FROM participants"):
        order = [tuple(x) for x in json.loads(p["trial_order"])]
        assert order == trial_order(CONDITIONS, p["order_scheme"], p["order_seed"], p["enrolment_index"])
        assert all(a[0] != b[0] for a, b in zip(order, order[1:], strict=False))


def test_no_acknowledged_answer_lost_on_kill_9(tmp_path):
    """A participant process killed at random points, many times: everything it was told was
    stored is there, and it resumes at the first unanswered step."""
    data = tmp_path / "data"
    token, acked, kills = None, [], 0
    rng = random.Random(5)
    for _ in range(30):
        cmd = [sys.executable, str(HERE / "study_driver.py"), str(data), token or "-", "0.04"]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, cwd=HERE)
        # Wait for the first acknowledgement of this run, then kill after a random while.
        first = proc.stdout.readline()
        lines = [first]
        time.sleep(rng.uniform(0.0, 0.12))
        proc.kill()
        kills += 1
        out, _ = proc.communicate()
        out = "".join(lines) + out
        for line in out.splitlines():
            if line.startswith("TOKEN"):
                token = line.split()[1]
            elif line.startswith("ACK"):
                acked.append(line.split()[1])
        if "DONE" in out:
            break
    assert token and acked and kills >= 3
    study = Study(load_protocol(), Store(data), CONDITIONS)
    done = study.store.done_units(study.participant(token)["participant_id"])
    assert set(acked) <= set(done)
    names = [u.name for u in study.units(study.participant(token))]
    nxt = study.next_unit(token)
    if nxt is not None:
        assert all(n in done for n in names[: names.index(nxt.name)])
    run(str(data), token)  # finish the session
    assert study.next_unit(token) is None


def test_store_is_wal_and_full_sync(tmp_path):
    s = Store(tmp_path)
    assert s.db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert s.db.execute("PRAGMA synchronous").fetchone()[0] == 2  # FULL


def test_stimulus_ids_cannot_be_recomputed(study, tmp_path):
    """Hashing the public inputs (protocol, phrase, method: what ids used to be) recovers no
    method; the same condition has another id for another participant and in another study;
    a participant's ids stay the same when the study is opened again."""
    import hashlib

    a, b = study.enrol(), study.enrol()
    trials = lambda p: {u.payload["stimulus"] for u in study.units(study.participant(p["token"]))  # noqa: E731
                        if u.kind == "trial" and u.name != "practice"}
    ids_a, ids_b = trials(a), trials(b)
    assert len(ids_a) == len(CONDITIONS) and not ids_a & ids_b
    public = {"s" + hashlib.sha256(f"{study.protocol.sha256}:{ph}:{m}".encode()).hexdigest()[:k]
              for ph, m in CONDITIONS for k in (12, 16, 20)}
    assert not public & (ids_a | ids_b)
    for ph, m in CONDITIONS:
        assert study.stimulus_of(a["participant_id"], study.stimulus_id(a["participant_id"], ph, m)) == (ph, m)
        assert study.stimulus_of(b["participant_id"], study.stimulus_id(a["participant_id"], ph, m)) is None
    again = Study(load_protocol(), Store(tmp_path), CONDITIONS, "abc")
    assert trials(a) == {u.payload["stimulus"] for u in again.units(again.participant(a["token"]))
                         if u.kind == "trial" and u.name != "practice"}
    assert study.stimulus_of(a["participant_id"], "s\u00e9\U0001f600") is None  # any text, no error
    other = Study(load_protocol(), Store(tmp_path / "other"), CONDITIONS, "abc")
    assert other.stimulus_id("P001", *CONDITIONS[0]) != study.stimulus_id("P001", *CONDITIONS[0])


def test_a_misspelt_questionnaire_key_names_the_file_and_line(tmp_path):
    src = Path(load_protocol().source)
    qdir = src.parent.parent / "questionnaires"
    (tmp_path / "demographics.toml").write_text(
        (qdir / "demographics.toml").read_text().replace('kind = "choice"', 'knid = "choice"'))
    p = tmp_path / "p.toml"
    p.write_text(src.read_text())
    with pytest.raises(InputError, match=r"demographics.toml: line \d+ items\[1\].knid: .*did you mean kind"):
        load_protocol(p)


def test_messages_come_from_the_protocol_with_words_for_each_mode(tmp_path, study):
    done = study.message("done")
    assert "headset" in done["body_vr"] and "headset" not in done["body_desktop"]
    assert study.message("debrief")["body"].startswith("You rated the lip motion of 2 different")
    src = Path(load_protocol().source).read_text()
    p = tmp_path / "p.toml"
    p.write_text(src + '\n[messages.done]\nbody = "Thanks! Tell the experimenter you are done."\n')
    own = Study(load_protocol(p), Store(tmp_path / "s"), CONDITIONS).message("done")
    assert own == {"title": "All done", "body": "Thanks! Tell the experimenter you are done."}


def test_require_play_is_a_protocol_rule(tmp_path, study):
    token = study.enrol()["token"]
    while (u := study.next_unit(token)).kind != "trial":
        study.submit(token, u.name, u.name, answer_for(u))
    with pytest.raises(StudyError, match="has not been played") as e:
        study.submit(token, "t", u.name, answer_for(u))
    assert e.value.status == 409
    p = tmp_path / "p.toml"
    p.write_text(Path(load_protocol().source).read_text().replace("require_play = true", "require_play = false"))
    free = Study(load_protocol(p), Store(tmp_path / "free"), CONDITIONS)
    token = free.enrol()["token"]
    while (u := free.next_unit(token)).kind != "trial":
        free.submit(token, u.name, u.name, answer_for(u))
    assert free.submit(token, "t", u.name, answer_for(u))["ok"]


def test_the_export_records_where_each_trial_was_rated(study, tmp_path):
    from study_app.export import export_tables
    token = study.enrol()["token"]
    i = 0
    while (u := study.next_unit(token)) is not None:
        played(study, token, u)
        a = answer_for(u)
        if u.kind == "trial":
            a["mode"] = "vr" if i < 3 else "desktop"  # took the headset off half way
            i += 1
        study.submit(token, u.name, u.name, a)
    t = export_tables(study)
    assert t["participants"]["mode"].tolist() == ["mixed"]
    by_trial = t["ratings"].drop_duplicates("trial_index").set_index("trial_index")["mode"]
    assert by_trial[-1] == "vr" and by_trial[0] == "vr" and by_trial[5] == "desktop"
