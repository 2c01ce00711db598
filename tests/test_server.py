"""The study server as a real process on loopback: a whole session over HTTP, auth, blinding,
stimuli by opaque id, the dashboard, export, and a kill -9 of the server mid-session."""

import http.client
import json
import subprocess
import time
import zipfile
from io import BytesIO

import pytest
from study_driver import answer_for
from study_server import LIPSYNC, TOKEN, Server


@pytest.fixture
def server(stimuli_set, tmp_path):
    s = Server(stimuli_set, tmp_path / "data").start()
    yield s
    if s.proc.poll() is None:
        s.kill()


class U:  # the driver's answer_for wants .kind and .payload
    def __init__(self, d):
        self.kind, self.payload, self.name = d["kind"], d["payload"], d["unit"]


def test_whole_session_over_http(server, tmp_path):
    code, p = server.call("POST", "/api/participants", TOKEN, {})
    assert code == 200 and p["participant_id"] == "P001"
    token = p["token"]
    seen_methods = set()
    layout = server.call("GET", "/api/character/info", token)[1]["frames"]
    while True:
        code, nxt = server.call("GET", "/api/session/next", token)
        assert code == 200
        if nxt["kind"] == "done":
            break
        text = json.dumps(nxt)
        assert "baseline" not in text and "constraint" not in text
        if nxt["kind"] == "trial":
            stim = nxt["payload"]["stimulus"]
            code, frames = server.call("GET", f"/api/stimulus/{stim}/frames", token, raw=True)
            assert code == 200 and len(frames) % (4 * len(layout["channels"])) == 0  # float32 rows
            seen_methods.add(frames)
            code, wav = server.call("GET", f"/api/stimulus/{stim}/audio", token, raw=True)
            assert code == 200 and wav[:4] == b"RIFF"
            assert server.call("POST", "/api/session/events", token,
                               {"batch_id": f"e-{nxt['unit']}", "unit": nxt["unit"],
                                "items": [{"kind": "play", "t": 1.0}]})[0] == 200
            assert server.call("POST", "/api/session/poses", token,
                               {"batch_id": "p-bad", "unit": nxt["unit"], "items": [{"t": "soon"}]})[0] == 422
            pose = {"t": 0.1, "head": [0, 1.6, 0, 0, 0, 0, 1]}
            batch = {"batch_id": f"p-{nxt['unit']}", "unit": nxt["unit"], "items": [pose] * 10}
            assert server.call("POST", "/api/session/poses", token, batch)[1]["stored"] == 10
            assert server.call("POST", "/api/session/poses", token, batch)[1]["duplicate"]  # a retry
        body = {"submission_id": f"x-{nxt['unit']}", "unit": nxt["unit"], "answer": answer_for(U(nxt))}
        code, ack = server.call("POST", "/api/session/submit", token, body)
        assert code == 200, ack
        assert server.call("POST", "/api/session/submit", token, body)[1]["duplicate"]  # retry
    assert len(seen_methods) == 7  # practice + six different animations
    code, glb = server.call("GET", "/api/character", token, raw=True)
    assert code == 200 and glb[:4] == b"glTF"
    code, prog = server.call("GET", "/api/participants", TOKEN)
    assert prog[0]["done"] == prog[0]["total"]
    code, z = server.call("GET", "/api/export", TOKEN, raw=True)
    names = zipfile.ZipFile(BytesIO(z)).namelist()
    assert {"participants.csv", "ratings.csv", "tlx.csv", "tlx_pairs.csv", "questionnaire.csv", "manifest.json",
            "events.csv", "poses.csv"} <= set(names)
    poses = zipfile.ZipFile(BytesIO(z)).read("poses.csv").decode().splitlines()
    assert len(poses) == 1 + 7 * 10  # practice + 6 trials, 10 samples each
    zipfile.ZipFile(BytesIO(z)).extractall(tmp_path / "export")
    from analysis.load import load_export
    assert len(load_export(tmp_path / "export").ratings) == 6 * 7


def test_fifty_participants_at_once(server):
    from concurrent.futures import ThreadPoolExecutor
    tokens = [server.call("POST", "/api/participants", TOKEN, {})[1]["token"] for _ in range(50)]

    def session(token):
        n = 0
        while (nxt := server.call("GET", "/api/session/next", token)[1])["kind"] != "done":
            code, _ = server.answer(token, nxt, f"{token[:10]}{nxt['unit']}")
            assert code == 200
            n += 1
        return n

    with ThreadPoolExecutor(50) as pool:
        counts = list(pool.map(session, tokens))
    prog = server.call("GET", "/api/participants", TOKEN)[1]
    assert all(p["done"] == p["total"] for p in prog) and len(prog) == 50 and set(counts) == {prog[0]["total"]}


def test_auth(server):
    assert server.call("GET", "/api/session/next")[0] == 401
    assert server.call("GET", "/api/session/next", "forged")[0] == 401
    assert server.call("POST", "/api/participants", "not-the-token", {})[0] == 403
    assert server.call("GET", "/api/export")[0] == 403
    a = server.call("POST", "/api/participants", TOKEN, {})[1]["token"]
    server.call("POST", "/api/participants", TOKEN, {})
    # A participant cannot act as the experimenter, nor reach stimuli outside the set.
    assert server.call("GET", "/api/participants", a)[0] == 403
    assert server.call("GET", "/api/stimulus/..%2F..%2Fetc%2Fpasswd/frames", a)[0] == 404
    assert server.call("GET", "/api/stimulus/sdeadbeef0000/frames", a)[0] == 404
    # Another participant's submission id cannot be reused to write as someone else.
    b = server.call("POST", "/api/participants", TOKEN, {})[1]["token"]
    assert server.call("POST", "/api/session/submit", a, {"submission_id": "same", "unit": "consent",
                                                          "answer": {"consent": True}})[0] == 200
    code, body = server.call("POST", "/api/session/submit", b, {"submission_id": "same", "unit": "consent",
                                                                "answer": {"consent": True}})
    assert code == 409 and "another answer" in body["detail"]
    code, html = server.call("GET", "/dashboard", raw=True)
    assert code == 200 and b"Study dashboard" in html


def test_kill_9_server_loses_nothing(server):
    token = server.call("POST", "/api/participants", TOKEN, {})[1]["token"]
    acked = []
    for _round in range(3):
        for _ in range(4):
            code, nxt = server.call("GET", "/api/session/next", token)
            if nxt["kind"] == "done":
                break
            code, ack = server.answer(token, nxt, f"k-{nxt['unit']}")
            assert code == 200
            acked.append(nxt["unit"])
        server.kill()
        server.start()
    code, nxt = server.call("GET", "/api/session/next", token)
    assert code == 200 and nxt["unit"] not in acked
    import sqlite3
    db = sqlite3.connect(server.data / "study.sqlite")
    stored = {r[0] for r in db.execute("SELECT unit FROM submissions")}
    assert set(acked) <= stored and len(acked) == 12


def test_kill_9_at_random_points_across_sessions(server):
    """Eight scripted participants answer concurrently while the server is killed at random
    moments and restarted: every acknowledged answer is stored, every session resumes."""
    import random
    import threading
    rng = random.Random(3)
    tokens = [server.call("POST", "/api/participants", TOKEN, {})[1]["token"] for _ in range(8)]
    acked, lock = [], threading.Lock()

    def participant(token, stop):
        while not stop.is_set():
            try:
                code, nxt = server.call("GET", "/api/session/next", token)
                if nxt.get("kind") == "done":
                    return
                unit = nxt["unit"]
                code, ack = server.answer(token, nxt, f"{token[:10]}{unit}")
                if code == 200:
                    with lock:
                        acked.append((token, unit))
            except (OSError, http.client.HTTPException):  # refused, or cut off mid-answer by the kill
                time.sleep(0.02)  # the server is down: retry, as the client does

    for _round in range(4):
        stop = threading.Event()
        threads = [threading.Thread(target=participant, args=(t, stop)) for t in tokens]
        for t in threads:
            t.start()
        time.sleep(rng.uniform(0.2, 0.8))
        server.kill()
        stop.set()
        for t in threads:
            t.join()
        server.start()
    import sqlite3
    db = sqlite3.connect(server.data / "study.sqlite")
    tok2pid = dict(db.execute("SELECT token, participant_id FROM participants"))
    stored = set(db.execute("SELECT participant_id, unit FROM submissions"))
    from study_app.store import token_hash  # the store keeps tokens hashed, never in plain text
    assert not set(tok2pid) & set(tokens)
    assert acked and {(tok2pid[token_hash(t)], u) for t, u in acked} <= stored
    for t in tokens:  # each resumes at its first unanswered step and can finish
        while (nxt := server.call("GET", "/api/session/next", t)[1])["kind"] != "done":
            assert (tok2pid[t], nxt["unit"]) not in stored
            code, _ = server.answer(t, nxt, f"{t[:10]}{nxt['unit']}")
            assert code == 200


def test_out_of_order_over_http(server):
    token = server.call("POST", "/api/participants", TOKEN, {})[1]["token"]
    code, body = server.call("POST", "/api/session/submit", token,
                             {"submission_id": "a", "unit": "trial:2", "answer": {}})
    assert code == 409 and "not the next step" in body["detail"]
    code, body = server.call("POST", "/api/session/submit", token, {"submission_id": "a", "unit": "nope", "answer": {}})
    assert code == 404


def test_refuses_a_bad_stimulus_set(stimuli_set, tmp_path):
    import shutil
    bad = tmp_path / "bad"
    shutil.copytree(stimuli_set, bad)
    (bad / "secret" / "constraint.clip.json").write_text("{}")
    r = subprocess.run([LIPSYNC, "study", "serve", "--stimuli", bad, "--data", tmp_path / "d"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "fails its manifest" in r.stderr
    r = subprocess.run([LIPSYNC, "study", "serve", "--stimuli", bad, "--data", tmp_path / "d", "--host", "0.0.0.0"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--tls" in r.stderr


def test_study_export_cli(server, tmp_path):
    token = server.call("POST", "/api/participants", TOKEN, {})[1]["token"]
    nxt = server.call("GET", "/api/session/next", token)[1]
    server.call("POST", "/api/session/submit", token, {"submission_id": "c", "unit": nxt["unit"], "answer": {"consent": True}})
    r = subprocess.run([LIPSYNC, "study", "export", "--data", server.data, "-o", tmp_path / "e"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "P001" in (tmp_path / "e" / "participants.csv").read_text()



def test_analyze_reads_the_data_folder_directly(server, tmp_path):
    for _ in range(2):
        token = server.call("POST", "/api/participants", TOKEN, {})[1]["token"]
        while (nxt := server.call("GET", "/api/session/next", token)[1])["kind"] != "done":
            server.answer(token, nxt, f"{token[:6]}{nxt['unit']}")
    token = server.call("POST", "/api/participants", TOKEN, {})[1]["token"]  # enrolled, never finished
    r = subprocess.run([LIPSYNC, "analyze", server.data, "-o", tmp_path / "out", "--no-html"], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    stats = json.loads((tmp_path / "out" / "stats.json").read_text())
    assert stats["participants"]["analysed"] == 2
    assert [e["participant_id"] for e in stats["participants"]["excluded"]] == ["P003"]



def test_a_stimulus_id_resolves_only_for_its_participant(server):
    tokens = [server.call("POST", "/api/participants", TOKEN, {})[1]["token"] for _ in range(2)]
    ids = []
    for t in tokens:
        while (n := server.call("GET", "/api/session/next", t)[1])["unit"] != "trial:0":
            server.answer(t, n, f"{t[:6]}-{n['unit']}")
        ids.append(n["payload"]["stimulus"])
        assert server.call("GET", f"/api/stimulus/{ids[-1]}/frames", t, raw=True)[0] == 200
    assert server.call("GET", f"/api/stimulus/{ids[0]}/frames", tokens[1])[0] == 404
    assert server.call("GET", f"/api/stimulus/{ids[1]}/audio", tokens[0])[0] == 404


def test_a_busy_port_is_refused_before_anything_is_made_or_announced(stimuli_set, tmp_path):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        r = subprocess.run([LIPSYNC, "study", "serve", "--stimuli", stimuli_set, "--data", tmp_path / "data",
                            "--port", str(port)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert f"port {port} on 127.0.0.1 is not free" in r.stderr and "--port" in r.stderr
    assert "study server on" not in r.stdout and not (tmp_path / "data").exists()
