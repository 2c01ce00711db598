"""The study server against hostile or broken clients, as a real process: bad numbers are 422s,
bodies and fields are bounded, the token is checked before the body is read, telemetry batches
are stored once across retries and crashes, enrolment never jams, and the schema says so."""

import http.client
import json
import random
import re
import socket
import sqlite3
import threading
import time

import pytest
from study_server import TOKEN, Server


@pytest.fixture(scope="module")
def server(stimuli_set, tmp_path_factory):
    s = Server(stimuli_set, tmp_path_factory.mktemp("limits") / "data").start()
    yield s
    if s.proc.poll() is None:
        s.kill()


def enrol(server, pid=None):
    code, p = server.call("POST", "/api/participants", TOKEN, {} if pid is None else {"participant_id": pid})
    assert code == 200, p
    return p


def advance_to(server, token, kind):
    """Answer units until the next one is of ``kind``; returns it."""
    while (nxt := server.call("GET", "/api/session/next", token)[1])["kind"] != kind:
        code, body = server.answer(token, nxt, f"{token[:8]}-{nxt['unit']}")
        assert code == 200, body
    return nxt


def raw_post(server, path, token, body: bytes):
    """POST raw bytes (json.dumps would refuse what a broken client sends)."""
    import urllib.error
    import urllib.request
    req = urllib.request.Request(f"http://127.0.0.1:{server.port}{path}", method="POST", data=body,
                                 headers={"Content-Type": "application/json", "Authorization": f"Bearer {token}"})
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read() or b"{}")


def headers_only(server, path, token, size, start=b""):
    """Declare a ``size``-byte body, send its ``start``, and read the answer: a server that
    refuses from the headers answers without the rest (a client sending it all would see the
    connection reset after the answer)."""
    with socket.create_connection(("127.0.0.1", server.port), timeout=10) as s:
        s.sendall(f"POST {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer {token}\r\n"
                  f"Content-Type: application/json\r\nContent-Length: {size}\r\n\r\n".encode() + start)
        reply = read_reply(s)
    status = int(reply.split(" ", 2)[1])
    return status, json.loads(reply.split("\r\n\r\n", 1)[1] or "{}")


def read_reply(s: socket.socket) -> str:
    """One HTTP response, whole: the headers and the body may arrive in separate segments."""
    data = b""
    while b"\r\n\r\n" not in data:
        chunk = s.recv(4096)
        if not chunk:
            return data.decode()
        data += chunk
    head, body = data.split(b"\r\n\r\n", 1)
    length = re.search(rb"(?im)^content-length:\s*(\d+)", head)
    while length and len(body) < int(length.group(1)):
        chunk = s.recv(4096)
        if not chunk:
            break
        body += chunk
    return (head + b"\r\n\r\n" + body).decode()


def submit(server, token, unit, answer, sid=None):
    return server.call("POST", "/api/session/submit", token,
                       {"submission_id": sid or f"s-{random.random()}"[:60], "unit": unit, "answer": answer})


def test_numbers_the_analysis_cannot_read_are_refused(server):
    token = enrol(server)["token"]
    advance_to(server, token, "questionnaire")
    base = {"age": 30, "gender": "female", "daily_computer_use": 3}
    for field, value in [("age", 30.5), ("daily_computer_use", 3.25), ("age", 10 ** 400), ("age", True),
                         ("age", "30"), ("gender", "robot")]:
        code, body = submit(server, token, "demographics", {"answers": {**base, field: value}})
        assert code == 422, (field, value, body)
        assert f"answer.answers.{field}" in body["detail"]
    # A 401-digit rating, NaN as a pose time: 422s that say what was wrong, not 500s.
    code, body = raw_post(server, "/api/session/submit", token,
                          b'{"submission_id": "big", "unit": "demographics", "answer": {"answers": {"age": '
                          + b"9" * 401 + b', "gender": "female", "daily_computer_use": 3}}}')
    assert code == 422, body
    code, body = raw_post(server, "/api/session/poses", token,
                          b'{"batch_id": "nan", "unit": "demographics", "items": [{"t": NaN}]}')
    assert code == 422 and "finite" in json.dumps(body), body
    code, body = server.call("POST", "/api/session/poses", token,
                             {"batch_id": "bool", "unit": "demographics", "items": [{"t": True}]})
    assert code == 422  # a boolean is not a number
    assert submit(server, token, "demographics", {"answers": base})[0] == 200
    vrux = advance_to(server, token, "questionnaire")
    assert vrux["unit"] == "vrux"
    answers = {it["id"]: 4 for it in vrux["payload"]["items"]}
    assert submit(server, token, "vrux", {"answers": {**answers, "presence_1": 3.5}})[0] == 422
    assert submit(server, token, "vrux", {"answers": answers})[0] == 200
    nxt = advance_to(server, token, "tlx_ratings")
    ratings = {d["id"]: 10 for d in nxt["payload"]["dimensions"]}
    assert submit(server, token, "tlx_ratings", {"ratings": {**ratings, "mental": 10.5}})[0] == 422
    assert submit(server, token, "tlx_ratings", {"ratings": ratings})[0] == 200


def test_unknown_fields_and_oversized_bodies(server):
    token = enrol(server)["token"]
    # 20 MB in consent: refused from the declared length, before it is read.
    code, body = headers_only(server, "/api/session/submit", token, 20_000_100,
                              b'{"submission_id": "c", "unit": "consent", "answer": {"consent": true, "x": "aaa')
    assert code == 413 and "KiB" in body["detail"]
    assert submit(server, token, "consent", {"consent": True, "note": "hi"})[0] == 422
    assert server.call("POST", "/api/session/submit", token,
                       {"submission_id": "c", "unit": "consent", "answer": {"consent": True}, "extra": 1})[0] == 422
    events = json.dumps({"batch_id": "big", "unit": "consent",
                         "items": [{"kind": "log", "t": 0.0, "data": {"x": "a" * 10_000}}] * 2000}).encode()
    assert headers_only(server, "/api/session/events", token, len(events), events[:1000])[0] == 413
    many = {"batch_id": "many", "unit": "consent", "items": [{"kind": "log"}] * 501}
    assert server.call("POST", "/api/session/events", token, many)[0] == 422
    one = {"batch_id": "fat", "unit": "consent", "items": [{"kind": "log", "data": {"x": "a" * 3000}}]}
    code, body = server.call("POST", "/api/session/events", token, one)
    assert code == 422 and "2048 bytes" in json.dumps(body)
    assert submit(server, token, "consent", {"consent": True})[0] == 200
    nxt = advance_to(server, token, "text")
    extra = {"lipsync": "", "experiment": "", **{f"f{i}": "x" for i in range(2000)}}
    code, body = submit(server, token, nxt["unit"], extra)
    assert code == 422 and "unknown field" in body["detail"]
    assert submit(server, token, nxt["unit"], {"lipsync": "a" * 10_001, "experiment": ""})[0] == 422
    assert submit(server, token, nxt["unit"], {"lipsync": "ok", "experiment": ""})[0] == 200
    nxt = server.call("GET", "/api/session/next", token)[1]
    assert nxt["kind"] == "debrief"
    assert submit(server, token, "debrief", {"anything": {"at": "all"}})[0] == 422
    assert submit(server, token, "debrief", {})[0] == 200


def test_a_trial_needs_a_play_event_first(server):
    token = enrol(server)["token"]
    practice = advance_to(server, token, "trial")
    from study_driver import answer_for

    class U:
        kind, payload, name = practice["kind"], practice["payload"], practice["unit"]

    code, body = submit(server, token, practice["unit"], answer_for(U))
    assert code == 409 and "has not been played" in body["detail"]
    assert server.call("POST", "/api/session/events", token, {
        "batch_id": "p1", "unit": practice["unit"], "items": [{"kind": "play", "t": 2.0}]})[0] == 200
    assert submit(server, token, practice["unit"], answer_for(U))[0] == 200


def test_a_wrong_token_is_refused_before_the_body_is_read(server):
    """The answer comes back while most of a 4.8 MB body is still unsent: nothing was parsed."""
    size = 4_800_000
    code, body = headers_only(server, "/api/session/poses", "wrong", size,
                              b'{"batch_id": "x", "unit": "consent", "items": [' + b" " * 1000)
    assert code == 401 and "unknown session token" in body["detail"]
    # The same body small enough, with a wrong token: still a 401 before its body is read.
    assert headers_only(server, "/api/session/poses", "wrong", 100_000, b"{")[0] == 401
    # A participant's own oversized batch: 413 from the declared length, also unread.
    token = enrol(server)["token"]
    assert headers_only(server, "/api/session/poses", token, size)[0] == 413
    # Chunked, with no length declared: cut off at the limit.
    with socket.create_connection(("127.0.0.1", server.port), timeout=10) as s:
        s.sendall(f"POST /api/session/poses HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer {token}\r\n"
                  f"Content-Type: application/json\r\nTransfer-Encoding: chunked\r\n\r\n".encode())
        chunk = b"x" * 65536
        reply = b""
        for _ in range(20):
            try:
                s.sendall(b"%x\r\n" % len(chunk) + chunk + b"\r\n")
            except OSError:
                break
            s.settimeout(0.05)
            try:
                reply = s.recv(4096)
                break
            except TimeoutError:
                continue
        s.settimeout(10)
        reply = reply or s.recv(4096)
    assert reply.startswith(b"HTTP/1.1 413"), reply


def test_telemetry_batches_are_stored_once_across_kill_9(stimuli_set, tmp_path):
    """A client posts event and pose batches and retries each until acknowledged, with the
    same batch id, while the server is killed at random and restarted: every batch is stored
    exactly once."""
    server = Server(stimuli_set, tmp_path / "data").start()
    tokens = [enrol(server)["token"] for _ in range(4)]
    rng = random.Random(5)
    batches = {t: [(f"b{i}", "events" if i % 2 else "poses") for i in range(40)] for t in tokens}

    def body(batch_id, kind):
        if kind == "events":
            return {"batch_id": batch_id, "unit": "consent", "items": [{"kind": "tick", "t": 1.0}] * 3}
        return {"batch_id": batch_id, "unit": "consent", "items": [{"t": 0.5, "head": [0, 1.6, 0, 0, 0, 0, 1]}] * 5}

    def client(token, stop):
        pending = list(batches[token])
        while pending and not stop.is_set():
            bid, kind = pending[0]
            try:
                code, _ = server.call("POST", f"/api/session/{kind}", token, body(bid, kind))
            except (OSError, http.client.HTTPException):  # refused, or cut off mid-answer by the kill
                time.sleep(0.02)
                continue
            if code == 200:
                pending.pop(0)
            # a 5xx or a dropped answer: the same id again, as the client does

    try:
        for _round in range(3):
            stop = threading.Event()
            threads = [threading.Thread(target=client, args=(t, stop)) for t in tokens]
            for th in threads:
                th.start()
            time.sleep(rng.uniform(0.2, 0.6))
            server.kill()
            stop.set()
            for th in threads:
                th.join()
            # Resend everything, acknowledged or not (the worst a client can do after a crash).
            server.start()
            for t in tokens:
                for bid, kind in batches[t][: rng.randint(0, 40)]:
                    server.call("POST", f"/api/session/{kind}", t, body(bid, kind))
        for t in tokens:  # and finish whatever is left
            for bid, kind in batches[t]:
                assert server.call("POST", f"/api/session/{kind}", t, body(bid, kind))[0] == 200
    finally:
        server.kill()
    db = sqlite3.connect(tmp_path / "data" / "study.sqlite")
    for pid, in db.execute("SELECT participant_id FROM participants"):
        assert db.execute("SELECT COUNT(*) FROM events WHERE participant_id = ?", (pid,)).fetchone()[0] == 20 * 3
        assert db.execute("SELECT COUNT(*) FROM poses WHERE participant_id = ?", (pid,)).fetchone()[0] == 20 * 5
        assert db.execute("SELECT COUNT(*) FROM batches WHERE participant_id = ?", (pid,)).fetchone()[0] == 40


def test_enrolment_skips_taken_ids_and_links_can_be_reissued(stimuli_set, tmp_path):
    server = Server(stimuli_set, tmp_path / "data").start()
    try:
        ids = [enrol(server)["participant_id"] for _ in range(3)]
        assert enrol(server, "P005")["participant_id"] == "P005"  # by hand, ahead of the count
        ids += [enrol(server)["participant_id"] for _ in range(2)]
        assert ids == ["P001", "P002", "P003", "P006", "P007"]  # the taken number is skipped
        code, body = server.call("POST", "/api/participants", TOKEN, {"participant_id": "P003"})
        assert code == 409 and "exists" in body["detail"]
        p = enrol(server)
        advance_to(server, p["token"], "questionnaire")
        code, fresh = server.call("POST", f"/api/participants/{p['participant_id']}/token", TOKEN)
        assert code == 200 and fresh["token"] != p["token"]
        assert server.call("GET", "/api/session/next", p["token"])[0] == 401  # the old link is dead
        nxt = server.call("GET", "/api/session/next", fresh["token"])[1]
        assert nxt["unit"] == "demographics"  # resumes where its answers stop
        assert server.call("POST", "/api/participants/P999/token", TOKEN)[0] == 404
        assert server.call("POST", f"/api/participants/{p['participant_id']}/token", fresh["token"])[0] == 403
    finally:
        server.kill()


def test_the_schema_documents_errors_and_binary_answers(server):
    code, schema = server.call("GET", "/openapi.json")
    paths = schema["paths"]
    want = {("/api/session/submit", "post"): {"401", "404", "409", "413", "422"},
            ("/api/session/events", "post"): {"401", "409", "413", "422"},
            ("/api/session/next", "get"): {"401"},
            ("/api/participants", "post"): {"403", "409"},
            ("/api/participants/{participant_id}/token", "post"): {"403", "404"},
            ("/api/export", "get"): {"403"},
            ("/api/stimulus/{key}/{kind}", "get"): {"401", "404"}}
    for (path, method), codes in want.items():
        assert codes <= set(paths[path][method]["responses"]), (path, method)
    assert "application/zip" in paths["/api/export"]["get"]["responses"]["200"]["content"]
    assert "model/gltf-binary" in paths["/api/character"]["get"]["responses"]["200"]["content"]
    assert "audio/wav" in paths["/api/stimulus/{key}/{kind}"]["get"]["responses"]["200"]["content"]
    pose = schema["components"]["schemas"]["Pose"]
    assert pose["additionalProperties"] is False and pose["properties"]["t"]["type"] == "number"
