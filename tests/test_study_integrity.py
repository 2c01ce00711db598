"""The study's integrity against a real server process: one server per data folder, a protocol
and stimulus set fixed at the first start (and scored by, whatever the files become), served
stimuli that cannot tell their method, and the smaller doors of the HTTP front (hosts, methods,
headers, early answers, idempotent enrolment, batch ids, hashed tokens)."""

import json
import socket
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest
from study_server import TOKEN, Server, free_port

LIPSYNC = Path(sys.executable).with_name("lipsync")
PAPER = Path(__file__).resolve().parents[1] / "study_app" / "protocols" / "paper.toml"


def serve(stimuli, data, *extra, port=None):
    """`lipsync study serve` run to its end (for the starts that must be refused)."""
    return subprocess.run([LIPSYNC, "study", "serve", "--stimuli", stimuli, "--data", data,
                           "--port", str(port or free_port()), *extra], capture_output=True, text=True,
                          timeout=120)


def walk(server, token, until="done"):
    """Answer units (playing each trial first) up to the first of kind ``until``."""
    while (nxt := server.call("GET", "/api/session/next", token)[1])["kind"] != until:
        code, ack = server.answer(token, nxt, f"{token[:8]}-{nxt['unit']}")
        assert code == 200, ack
    return nxt


@pytest.fixture(scope="module")
def live(stimuli_set, tmp_path_factory):
    s = Server(stimuli_set, tmp_path_factory.mktemp("integrity") / "data").start()
    yield s
    s.kill()


# --- 1. one server per data folder; the protocol and set fixed at the first start ---------------

def test_a_second_server_on_the_same_folder_is_refused(live, stimuli_set):
    r = serve(stimuli_set, live.data)
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip()
    assert str(live.data) in line and f"pid {live.proc.pid}" in line and f":{live.port}" in line, line
    assert len(line.splitlines()) == 1 and "Traceback" not in line
    assert live.call("GET", "/api/participants", TOKEN)[0] == 200  # the first one serves on


def test_a_crashed_servers_lock_is_not_stale(stimuli_set, tmp_path):
    s = Server(stimuli_set, tmp_path / "data").start()
    s.kill()  # SIGKILL: no clean-up ran
    s.start()  # the kernel dropped the flock with the process
    try:
        assert s.call("GET", "/api/participants", TOKEN)[0] == 200
    finally:
        s.kill()


def test_another_protocol_or_set_is_refused_and_answers_keep_their_protocol(stimuli_set, tmp_path):
    proto = tmp_path / "mine.toml"
    proto.write_text(PAPER.read_text())
    data = tmp_path / "data"
    s = Server(stimuli_set, data, protocol=proto).start()
    p = s.call("POST", "/api/participants", TOKEN, {})[1]
    walk(s, p["token"], until="questionnaire")  # consent
    walk(s, p["token"], until="trial")  # demographics
    nxt = s.call("GET", "/api/session/next", p["token"])[1]
    s.call("POST", "/api/session/events", p["token"], {"batch_id": "pl", "unit": nxt["unit"],
                                                        "items": [{"kind": "play", "t": 0.0}]})
    ratings = {a["id"]: {"value": 4, "touched": True} for a in nxt["payload"]["aspects"]}
    assert s.call("POST", "/api/session/submit", p["token"], {
        "submission_id": "prac", "unit": nxt["unit"],
        "answer": {"ratings": ratings, "replays": 0, "trial_seconds": 3.0, "mode": "desktop"}})[0] == 200
    s.kill()
    first = json.loads((data / "study.json").read_text())

    # The same file edited (a 0-100 slider instead of seven points): refused, both hashes named.
    proto.write_text(PAPER.read_text().replace('scale = "likert7"', 'scale = "slider"'))
    r = serve(stimuli_set, data, "--protocol", proto)
    assert r.returncode == 2 and "another protocol" in r.stderr, r.stderr
    assert first["protocol_sha256"][:12] in r.stderr
    from study_app.protocol import load_protocol
    assert load_protocol(proto).sha256[:12] in r.stderr
    # A changed set too (a rebuilt manifest is another set).
    other = tmp_path / "other-set"
    subprocess.run(["cp", "-r", str(stimuli_set), str(other)], check=True)
    manifest = json.loads((other / "manifest.json").read_text())
    manifest["seed"] = 99
    (other / "manifest.json").write_text(json.dumps(manifest))
    r = serve(other, data, "--protocol", proto)
    assert r.returncode == 2 and "stimulus set" in r.stderr, r.stderr
    assert json.loads((data / "study.json").read_text()) == first  # nothing rewritten

    # The export reads the protocol the folder recorded: the 4 of 7 points stays 66.7 %.
    out = tmp_path / "export"
    r = subprocess.run([LIPSYNC, "study", "export", "--data", data, "-o", out], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    import pandas as pd
    rows = pd.read_csv(out / "ratings.csv")
    assert set(rows["scale_points"]) == {7} and rows["percent"].round(1).eq(66.7).all()
    parts = pd.read_csv(out / "participants.csv")
    assert list(parts["protocol_sha256"]) == [first["protocol_sha256"]]
    from analysis.load import load_export
    loaded = load_export(data)  # the analysis reads the data folder the same way (read-only)
    assert [e["participant_id"] for e in loaded.exclusions] == [p["participant_id"]]  # incomplete


# --- 3. blinding: the served bytes of a built set do not separate the methods ------------------

def test_nothing_the_page_receives_separates_the_methods(live, stimuli_set):
    """Every trial of two participants: per phrase, the methods' frames have one size, one
    layout, the same headers; the audio is byte-identical; the unit payloads have the same
    fields and sizes. The only difference is the numbers that move the face."""
    import hashlib

    import numpy as np

    manifest = json.loads((stimuli_set / "manifest.json").read_text())
    seen = {}  # (participant, phrase) -> list of features, one per method
    raw_get = raw_getter(live)
    for _ in range(2):
        p = live.call("POST", "/api/participants", TOKEN, {})[1]
        info = live.call("GET", "/api/character/info", p["token"])[1]
        assert not {"baseline", "constraint"} & set(json.dumps(info).split('"'))
        walk(live, p["token"], until="trial")
        while (nxt := live.call("GET", "/api/session/next", p["token"])[1])["kind"] == "trial":
            stim = nxt["payload"]["stimulus"]
            feats = {"payload_keys": sorted(nxt["payload"]), "payload_size": len(json.dumps(nxt)),
                     "id_len": len(stim)}
            for kind in ("frames", "audio"):
                status, headers, body = raw_get(f"/api/stimulus/{stim}/{kind}", p["token"])
                assert status == 200
                feats[f"{kind}_headers"] = sorted((k, v) for k, v in headers if k != "date")
                feats[f"{kind}_size"] = len(body)
                if kind == "audio":
                    feats["audio_sha"] = hashlib.sha256(body).hexdigest()
                else:
                    frames = np.frombuffer(body, "<f4").reshape(-1, len(info["frames"]["channels"]))
                    feats["frames_shape"] = frames.shape
                    feats["_values"] = frames
            if nxt["unit"] != "practice":
                seen.setdefault((p["participant_id"], nxt["payload"]["phrase"]), []).append(feats)
            live.answer(p["token"], nxt, f"{p['token'][:8]}-{nxt['unit']}")
    phrases = {ph["id"] for ph in manifest["phrases"] if not ph.get("practice")}
    assert {ph for _, ph in seen} == phrases
    for key, versions in seen.items():
        assert len(versions) == len(manifest["methods"]), key
        first = {k: v for k, v in versions[0].items() if k != "_values"}
        for other in versions[1:]:
            assert {k: v for k, v in other.items() if k != "_values"} == first, key
        # ... while the animations themselves differ (the condition is in the motion only)
        assert not np.array_equal(versions[0]["_values"], versions[1]["_values"]), key
    # no header, field or file name anywhere says the method
    for versions in seen.values():
        for v in versions:
            text = json.dumps({k: x for k, x in v.items() if k != "_values"}, default=str)
            assert "baseline" not in text and "constraint" not in text


def raw_getter(server):
    """GET returning (status, [(header, value)] lower-cased, body) over a plain socket."""
    import http.client

    def get(path, token=None, method="GET", host=None, headers=None):
        c = http.client.HTTPConnection("127.0.0.1", server.port, timeout=20)
        try:
            c.putrequest(method, path, skip_host=True)
            c.putheader("Host", host or f"127.0.0.1:{server.port}")
            if token:
                c.putheader("Authorization", f"Bearer {token}")
            for k, v in (headers or {}).items():
                c.putheader(k, v)
            c.endheaders()
            r = c.getresponse()
            return r.status, [(k.lower(), v) for k, v in r.getheaders()], r.read()
        finally:
            c.close()
    return get


# --- 5. the smaller doors ---------------------------------------------------------------------------

def test_enrolment_is_idempotent_under_a_request_id(live):
    a = live.call("POST", "/api/participants", TOKEN, {"request_id": "dash-7f3a"})
    b = live.call("POST", "/api/participants", TOKEN, {"request_id": "dash-7f3a"})
    assert a[0] == b[0] == 200 and a[1]["participant_id"] == b[1]["participant_id"]
    assert a[1]["token"] == b[1]["token"] and b[1]["duplicate"] and not a[1]["duplicate"]
    assert live.call("GET", "/api/session/next", b[1]["token"])[0] == 200
    before = len(live.call("GET", "/api/participants", TOKEN)[1])
    live.call("POST", "/api/participants", TOKEN, {"request_id": "dash-7f3a"})
    assert len(live.call("GET", "/api/participants", TOKEN)[1]) == before  # no one new
    # a re-issued link is not handed out again by an old request
    live.call("POST", f"/api/participants/{a[1]['participant_id']}/token", TOKEN)
    assert live.call("POST", "/api/participants", TOKEN, {"request_id": "dash-7f3a"})[0] == 409
    # and the body stays optional
    req = raw_getter(live)("/api/participants", TOKEN, method="POST")
    assert req[0] == 200 and json.loads(req[2])["participant_id"].startswith("P")


def test_a_reused_batch_id_with_other_content_is_refused(live):
    token = live.call("POST", "/api/participants", TOKEN, {})[1]["token"]
    batch = {"batch_id": "b1", "unit": "consent", "items": [{"kind": "focus", "t": 1.0}]}
    assert live.call("POST", "/api/session/events", token, batch)[1]["stored"] == 1
    assert live.call("POST", "/api/session/events", token, batch)[1]["duplicate"]
    other = {**batch, "items": [{"kind": "focus", "t": 2.0}]}
    code, body = live.call("POST", "/api/session/events", token, other)
    assert code == 409 and "other content" in body["detail"]


def test_tokens_are_stored_hashed(live):
    p = live.call("POST", "/api/participants", TOKEN, {})[1]
    db = sqlite3.connect(f"file:{live.data / 'study.sqlite'}?mode=ro", uri=True)
    stored = db.execute("SELECT token FROM participants WHERE participant_id = ?", (p["participant_id"],)).fetchone()[0]
    assert stored != p["token"] and p["token"] not in stored and len(stored) == 64
    dump = "\n".join(db.iterdump())
    assert p["token"] not in dump


def test_practice_ids_differ_by_participant(live):
    ids = []
    for _ in range(2):
        token = live.call("POST", "/api/participants", TOKEN, {})[1]["token"]
        nxt = walk(live, token, until="trial")
        assert nxt["unit"] == "practice"
        ids.append(nxt["payload"]["stimulus"])
        assert live.call("GET", f"/api/stimulus/{ids[-1]}/frames", token, raw=True)[0] == 200
    assert ids[0] != ids[1] and not any("practice" in i for i in ids)
    assert live.call("GET", f"/api/stimulus/{ids[0]}/frames", token)[0] == 404  # not the other's


def test_methods_hosts_and_security_headers(live):
    get = raw_getter(live)
    token = live.call("POST", "/api/participants", TOKEN, {})[1]["token"]
    status, headers, _ = get("/api/session/next", token, method="TRACE")
    assert status == 405 and ("allow", "GET, OPTIONS") in headers
    status, headers, _ = get("/api/session/submit", token, method="OPTIONS")
    assert status == 204 and dict(headers)["allow"] == "OPTIONS, POST"
    status, headers, _ = get("/api/participants", method="OPTIONS")
    assert status == 204 and dict(headers)["allow"] == "GET, OPTIONS, POST"
    for path in ("/study/", "/dashboard", "/api/session/next", "/openapi.json", "/nowhere"):
        status, headers, _ = get(path, token)
        h = dict(headers)
        assert h["x-content-type-options"] == "nosniff" and h["referrer-policy"] == "no-referrer", path
        assert h["x-frame-options"] == "DENY" and "frame-ancestors 'none'" in h["content-security-policy"], path
    assert "script-src 'self'" in dict(get("/study/")[1])["content-security-policy"]
    # A page under another name (DNS rebinding) is refused; the address and localhost are not.
    assert get("/api/session/next", token, host=f"evil.example:{live.port}")[0] == 421
    assert get("/api/session/next", token, host=f"localhost:{live.port}")[0] == 200
    # The editor is served by the editor, not by the study.
    assert get("/study/editor.html")[0] == 404 and get("/study/editor.js")[0] == 404
    assert get("/study/client.js")[0] == 200


def test_an_early_answer_reaches_a_client_that_sends_its_whole_body_first(live):
    """A wrong token with a 200 kB body, all written before reading: the 401 arrives intact
    (no reset), and the connection then serves the next request."""
    body = json.dumps({"batch_id": "x", "unit": "consent", "items": [{"kind": "k", "t": 0.0}] * 8000}).encode()
    with socket.create_connection(("127.0.0.1", live.port), timeout=20) as s:
        s.sendall(f"POST /api/session/events HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer nope\r\n"
                  f"Content-Type: application/json\r\nContent-Length: {len(body)}\r\n\r\n".encode() + body)
        s.sendall(b"GET /api/rig HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        data = b""
        while data.count(b"HTTP/1.1 ") < 2 or not data.rstrip().endswith(b"}"):
            chunk = s.recv(65536)
            if not chunk:
                break
            data += chunk
    assert data.startswith(b"HTTP/1.1 401") and b"unknown session token" in data
    assert b"HTTP/1.1 200" in data  # the same connection, read on past the refused body


def test_the_openapi_document_names_every_answer(live):
    doc = live.call("GET", "/openapi.json")[1]
    for path, ops in doc["paths"].items():
        for method, op in ops.items():
            assert "400" in op["responses"], (method, path)  # a malformed Content-Length
            if method == "post" or path.startswith(("/api/session", "/api/participants")):
                assert "503" in op["responses"], (method, path)  # the disk refused the store
    event = doc["components"]["schemas"]["Event"]["properties"]["data"]
    assert "2048 bytes" in event["description"]
    assert "request_id" in doc["components"]["schemas"]["Enrolment"]["properties"]


# --- 2 and 4 in the browser: a lost play never traps a participant; a pause is said -----------

def test_a_lost_play_event_does_not_trap_the_participant(live):
    """Headless Chromium, the real client: the phrase played, its event lost with the page;
    the reopened link re-sends it and the trial goes through without playing again; two
    submissions answered 503 'paused' show the pause and go through by themselves; the
    dashboard raises its alarm while the store is paused."""
    import os

    root = Path(__file__).resolve().parents[1]
    p = live.call("POST", "/api/participants", TOKEN, {})[1]
    walk(live, p["token"], until="trial")
    r = subprocess.run(["node", str(root / "tests" / "e2e" / "lost_play.mjs"), f"http://127.0.0.1:{live.port}",
                        p["token"], TOKEN], capture_output=True, text=True, timeout=300, cwd=root,
                       env={**os.environ, "CHROMIUM": os.environ.get("CHROMIUM", "/usr/bin/chromium")})
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["errors"] == [], out["errors"]
    assert out["eventsTried"] >= 1  # the client did try, and every try was lost
    assert out["reopened"] == {"unit": out["unit"], "plays": 1}
    assert "paused" in out["pausedStatus"] and "answers are kept" in out["pausedStatus"], out
    assert out["pausedAnswers"] == 2 and out["next"] != out["unit"]
    assert "paused" in out["alarm"] and "disk full" in out["alarm"] and out["alarmCleared"]
    db = sqlite3.connect(f"file:{live.data / 'study.sqlite'}?mode=ro", uri=True)
    kinds = [k for (k,) in db.execute("SELECT kind FROM events WHERE participant_id = ? AND unit = ?",
                                      (p["participant_id"], out["unit"]))]
    assert kinds.count("play") == 1 and "replay" not in kinds, kinds  # the kept event, stored once
    assert db.execute("SELECT COUNT(*) FROM submissions WHERE participant_id = ? AND unit = ?",
                      (p["participant_id"], out["unit"])).fetchone()[0] == 1


def test_a_replay_counts_as_a_play(live):
    """A draft that remembers a play whose event was lost logs the next press as a replay:
    the play rule takes it."""
    token = live.call("POST", "/api/participants", TOKEN, {})[1]["token"]
    nxt = walk(live, token, until="trial")
    answer = {"ratings": {a["id"]: {"value": 2, "touched": True} for a in nxt["payload"]["aspects"]},
              "replays": 1, "trial_seconds": 5.0, "mode": "desktop"}
    body = {"submission_id": "r1", "unit": nxt["unit"], "answer": answer}
    assert live.call("POST", "/api/session/submit", token, body)[0] == 409  # not played at all
    live.call("POST", "/api/session/events", token, {"batch_id": "rp", "unit": nxt["unit"],
                                                      "items": [{"kind": "replay", "t": 2.0}]})
    assert live.call("POST", "/api/session/submit", token, body)[0] == 200
