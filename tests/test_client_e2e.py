"""The study's web client end to end: headless Chromium drives whole participant sessions
against a real server process, in VR (IWER's emulated Quest 3: controller rays and trigger) and
on the desktop (the mouse), with a reload in the middle of a trial; then the database must hold
exactly the answers that were clicked, with the events and poses of the session."""

import json
import os
import re
import sqlite3
import subprocess
from pathlib import Path

import pytest
from study_server import TOKEN, Server

from study_app.protocol import load_protocol
from study_app.sessions import Study
from study_app.store import Store

ROOT = Path(__file__).resolve().parents[1]
ARTIFACTS = ROOT / "test-artifacts" / "e2e"
SESSION = ROOT / "tests" / "e2e" / "session.mjs"


@pytest.fixture(scope="module")
def server(stimuli_set, tmp_path_factory):
    if not (ROOT / "study_app" / "web" / "dist" / "client.js").exists():
        pytest.fail("the client is not built: run `make` (npm run build)")
    s = Server(stimuli_set, tmp_path_factory.mktemp("e2e") / "data").start()
    yield s
    s.kill()


def run_session(server, mode: str, reload_at: str | None, until: str | None = None,
                artifacts: Path = ARTIFACTS) -> tuple[dict, str]:
    code, p = server.call("POST", "/api/participants", TOKEN, {})
    assert code == 200
    cmd = ["node", str(SESSION), f"http://127.0.0.1:{server.port}", p["token"], mode, str(artifacts)]
    if reload_at:
        cmd += ["--reload-at", reload_at]
    if until:
        cmd += ["--until", until]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=900, cwd=ROOT,
                       env={**os.environ, "CHROMIUM": os.environ.get("CHROMIUM", "/usr/bin/chromium")})
    assert r.returncode == 0, f"{mode} session failed:\n{r.stderr[-4000:]}"
    print(r.stderr[-1500:])
    return json.loads(r.stdout.strip().splitlines()[-1]), p["participant_id"]


def expected_answers(server, pid: str, picks: list[dict], mode: str) -> dict[str, dict]:
    """What the database must hold, rebuilt from the clicks and the units' payloads."""
    cfg = json.loads((Path(server.data) / "study.json").read_text())
    study = Study(load_protocol(cfg["protocol"]), Store(server.data), [tuple(c) for c in cfg["conditions"]])
    participant = dict(study.store.query("SELECT * FROM participants WHERE participant_id = ?", (pid,))[0])
    units = {u.name: u for u in study.units(participant)}
    out: dict[str, dict] = {}
    for pk in picks:
        if "item" not in pk:
            continue
        u = units[pk["unit"]]
        if u.kind == "trial":
            out.setdefault(u.name, {"ratings": {}})["ratings"][pk["item"]] = {"value": pk["index"], "touched": True}
        elif u.kind == "questionnaire":
            item = next(i for i in u.payload["items"] if i["id"] == pk["item"])
            kind = item.get("kind", "scale")
            if kind == "choice":
                value = item["options"][pk["index"]]
            elif kind == "number":
                value = item["min"] + 10 * (pk["presses"] - 1)
            else:
                value = (item["min"] if "min" in item else u.payload["scale"]["min"]) + pk["index"]
            out.setdefault(u.name, {"answers": {}})["answers"][pk["item"]] = value
            if item.get("text_desktop"):  # which words it was answered to: the session's mode
                out[u.name].setdefault("wording", {})[pk["item"]] = mode
        elif u.kind == "tlx_ratings":
            out.setdefault(u.name, {"ratings": {}})["ratings"][pk["item"]] = u.payload["scale"]["min"] + pk["index"]
        elif u.kind == "tlx_pairs":
            i = int(pk["item"].removeprefix("pair"))
            out.setdefault(u.name, {"chosen": [None] * len(u.payload["pairs"])})["chosen"][i] = u.payload["pairs"][i][pk["index"]]
    return out


def check_session(server, result: dict, pid: str, mode: str) -> None:
    assert result["errors"] == [], result["errors"]
    assert result["moving"] and all(result["moving"]), "the face did not move during playback"
    db = sqlite3.connect(Path(server.data) / "study.sqlite")
    db.row_factory = sqlite3.Row
    subs = {r["unit"]: json.loads(r["payload"]) for r in
            db.execute("SELECT unit, payload FROM submissions WHERE participant_id = ?", (pid,))}
    expected = expected_answers(server, pid, result["picks"], mode)
    # Every unit answered exactly once, with exactly the clicked values.
    assert db.execute("SELECT COUNT(*) FROM submissions WHERE participant_id = ?", (pid,)).fetchone()[0] == len(subs)
    assert subs["consent"] == {"consent": True}
    assert subs["comments"] == {"lipsync": "The lips looked fine.", "experiment": f"Ran in {mode} mode."}
    assert db.execute("SELECT finished_at FROM participants WHERE participant_id = ?", (pid,)).fetchone()[0]
    for unit, want in expected.items():
        got = subs[unit]
        if "ratings" in want and unit.startswith(("trial", "practice")):
            assert got["ratings"] == want["ratings"], unit
            assert got["replays"] == 1, unit  # played twice: once, then one replay
            assert got["trial_seconds"] > 0
        else:
            assert got == want, unit
    trials = [u for u in subs if u.startswith("trial:")]
    assert len(trials) == 6 and "practice" in subs

    kinds = [r[0] for r in db.execute("SELECT kind FROM events WHERE participant_id = ?", (pid,))]
    assert kinds.count("play") == 7 and kinds.count("replay") == 7, kinds
    resumed = [json.loads(r[0]) for r in db.execute(
        "SELECT payload FROM events WHERE participant_id = ? AND kind = 'unit_shown'", (pid,))]
    assert any(d["resumed"] for d in resumed), "the reload was not logged as a resumed unit"
    poses = db.execute("SELECT head, left_hand, right_hand FROM poses WHERE participant_id = ?", (pid,)).fetchall()
    assert len(poses) > 50
    assert all(len(json.loads(h)) == 7 for h, _, _ in poses)
    if mode == "vr":
        assert "enter_vr" in kinds and "teleport" in kinds
        x, _, z = result["teleported"]
        assert abs(x - 0.3) < 0.02 and abs(z + 0.5) < 0.02, result["teleported"]
        assert sum(json.loads(r) is not None for _, _, r in poses) > 20, "no controller poses in VR"
    # The final page shows the protocol's done message (in the mode the participant is in: a
    # VR participant left the headset for the comments form), not a blank panel, and again
    # after a reload (which enters VR again in the VR session).
    from study_app.protocol import load_protocol as _load
    done = _load().messages["done"]
    assert len(result["done"]) == 2
    for seen in result["done"]:
        body = done["body_vr" if seen["mode"] == "vr" else "body_desktop"]
        assert done["title"] in seen["texts"] and body in seen["texts"], seen
    assert result["done"][-1]["mode"] == mode
    for name in ("consent", "trial", "vrux", "tlx_ratings", "tlx_pairs", "done"):
        shot = ARTIFACTS / f"{mode}-{name}.png"
        assert shot.stat().st_size > 10_000, shot

    # The client's frame budget for a Quest-class headset (counts; the time is printed).
    s = result["stats"]
    print(f"{mode}: JS per frame median {s['median_ms']:.2f} ms, p95 {s['p95_ms']:.2f} ms over {s['frames']} frames; "
          f"triangles {s['max_triangles']}, draw calls {s['max_calls']}{' (both eyes)' if mode == 'vr' else ''}")
    assert s["max_triangles"] < 100_000
    assert s["max_calls"] < 50
    if mode == "vr":
        assert s["presenting"]


def test_vr_session_with_a_reload(server):
    result, pid = run_session(server, "vr", "trial:1")
    check_session(server, result, pid, "vr")
    resumed = [p for p in result["picks"] if "resumed" in p]
    assert resumed and resumed[0]["resumed"]


def test_desktop_session_with_a_reload(server):
    result, pid = run_session(server, "desktop", "trial:2")
    check_session(server, result, pid, "desktop")
    assert any(p.get("keyboard") for p in result["picks"]), "trial:0 is answered with the keys"


def test_slider_protocol(stimuli_set, tmp_path):
    """A protocol with the 0-100 slider: the panel shows sliders, and a click sets the value."""
    src = (ROOT / "study_app" / "protocols" / "paper.toml").read_text()
    proto = tmp_path / "slider.toml"
    proto.write_text(src.replace('scale = "likert7"', 'scale = "slider"'))  # questionnaires: the bundled ones
    server = Server(stimuli_set, tmp_path / "data", protocol=proto).start()
    try:
        result, pid = run_session(server, "desktop", None, until="trial:1", artifacts=ARTIFACTS / "slider")
        db = sqlite3.connect(Path(server.data) / "study.sqlite")
        subs = {u: json.loads(a) for u, a in db.execute("SELECT unit, payload FROM submissions WHERE participant_id = ?", (pid,))}
    finally:
        server.kill()
    assert result["errors"] == []
    for unit in ("practice", "trial:0"):
        want = {p["item"]: p["index"] for p in result["picks"] if p.get("unit") == unit and "item" in p}
        assert {k: v["value"] for k, v in subs[unit]["ratings"].items()} == want
        assert max(want.values()) > 6, "slider values beyond a 7-point scale"  # seeded, so stable
    assert (ARTIFACTS / "slider" / "desktop-practice.png").exists()


def test_what_a_desktop_participant_sees(server):
    """At 1280x800: the face framed large beside a readable panel, a plain page for a bad link,
    person-facing titles, a neutral face outside playback, a Play button that shows it plays,
    digits that follow a mouse answer, a close-up without panel fragments, no post between
    trials, one pager on the TLX pairs."""
    def at(kind):
        p = server.call("POST", "/api/participants", TOKEN, {})[1]
        while (nxt := server.call("GET", "/api/session/next", p["token"])[1])["kind"] != kind:
            assert server.answer(p["token"], nxt, f"{p['token'][:8]}-{nxt['unit']}")[0] == 200
        return p["token"]

    tokens = [at(k) for k in ("consent", "trial", "questionnaire")]
    vrux = tokens[2]
    nxt = server.call("GET", "/api/session/next", vrux)[1]
    assert nxt["unit"] == "demographics"  # the first questionnaire; go on to the VR UX one
    while (nxt := server.call("GET", "/api/session/next", vrux)[1])["unit"] != "vrux":
        assert server.answer(vrux, nxt, f"{vrux[:8]}-{nxt['unit']}")[0] == 200
    tokens.append(at("tlx_pairs"))
    spare = server.call("POST", "/api/participants", TOKEN, {})[1]  # the newest: its link is re-issued
    r = subprocess.run(["node", str(ROOT / "tests" / "e2e" / "desktop.mjs"), f"http://127.0.0.1:{server.port}",
                        TOKEN, "not-a-token", *tokens], capture_output=True, text=True, timeout=300, cwd=ROOT,
                       env={**os.environ, "CHROMIUM": os.environ.get("CHROMIUM", "/usr/bin/chromium")})
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["errors"] == []
    assert "not valid" in out["badLink"]["notice"] and out["badLink"]["canvases"] == 0
    dash = out["dashboard"]
    assert dash["exportMessage"].startswith("Export failed: the experimenter token was refused"), dash
    assert dash["downloads"] == 0
    # local times, not raw UTC; the mode each participant rated in
    assert dash["head"][:5] == ["participant", "progress", "mode", "started", "finished"], dash["head"]
    started = [r[3] for r in dash["rows"] if r[3]]
    assert started and not any(re.search(r"\d{4}-\d\d-\d\dT|Z$", t) for t in started), started
    assert "desktop" in [r[2] for r in dash["rows"]], dash["rows"]
    new_token = dash["newLink"].split("#token=")[1]
    assert new_token != spare["token"] and server.call("GET", "/api/session/next", new_token)[0] == 200
    assert server.call("GET", "/api/session/next", spare["token"])[0] == 401
    units = out["units"]
    for name, m in units.items():
        assert m["status"] and not re.fullmatch(r"[a-z_]+(:\d+)?", m["status"]), (name, m["status"])
    consent, trial, vr_ux, pairs = units["consent"], units["practice"], units["vrux"], units["tlx_pairs"]
    x0, y0, x1, y1 = consent["face"]
    print(f"face {y1 - y0:.0f} px tall, statement text {32 * trial['panelPx']:.1f} px")
    assert y1 - y0 >= 250, (consent["face"], consent["panel"])
    px0, py0, px1, py1 = consent["panel"]
    assert x0 >= 0 and x1 <= 1280 and y0 >= 30 and y1 <= 800  # the whole face in the window
    assert px0 >= 0 and px1 <= 1280 and py0 >= 30 and py1 <= 800  # and the whole panel
    assert 32 * trial["panelPx"] >= 16  # the statements' text height on screen
    nx0, ny0, nx1, ny1 = out["narrow"]["panel"]
    assert nx0 >= 0 and nx1 <= 1000 and ny0 >= 30 and ny1 <= 800, out["narrow"]  # a 5:4 window
    fx0, _, fx1, _ = out["narrow"]["face"]
    assert fx0 >= 0 and fx1 <= 1000
    assert trial["neutralBefore"] and trial["neutralAfter"] and trial["movedDuring"]
    # at rest the face is drawn without its morph targets; while it speaks, with them
    assert trial["stillBefore"] and trial["stillAfter"] and not trial["stillDuring"]
    assert (trial["lookBefore"], trial["lookDuring"], trial["lookAfter"]) == ("idle", "playing", "idle")
    assert trial["rowsAfterKeys"] == [None, None, 1, 4, None, None, None]
    assert trial["hover"]["id"].endswith("=1") and trial["hover"]["shown"] and trial["hover"]["hiddenAfter"]
    assert trial["hover"]["uploads"] == 0, trial["hover"]  # a hover is a patch, not a new panel
    assert trial["standVisible"] and not vr_ux["standVisible"]
    fx0, fy0, fx1, fy1 = trial["closeUp"]["face"]
    assert fy1 - fy0 > 450
    cx0, cy0, cx1, cy1 = trial["closeUp"]["panel"]
    assert cx0 >= 1280 or cx1 <= 0 or cy0 >= 800 or cy1 <= 0, trial["closeUp"]["panel"]
    assert "Pair 1 of 15" in pairs["texts"] and not any(t.startswith("Page ") for t in pairs["texts"])
    assert not any("Pair 1 of 15" in t and t != "Pair 1 of 15" for t in pairs["texts"])


def overlaps(a, b, slack=1.0) -> bool:
    """Two boxes [x0, y0, x1, y1] share more than ``slack`` px both ways."""
    return min(a[2], b[2]) - max(a[0], b[0]) > slack and min(a[3], b[3]) - max(a[1], b[1]) > slack


def test_no_two_boxes_of_a_panel_overlap(server):
    """Every unit, on the desktop and in the emulated headset: no two texts of the panel overlap,
    no text runs into a widget, everything stays on the panel, and the Play disc covers none of
    the panel from where the participant looks. The desktop's VR UX items use their desktop
    words."""
    units = ["consent", "demographics", "practice", "trial:0", "vrux", "tlx_ratings", "tlx_pairs",
             "comments", "debrief", "done"]
    named = []
    for name in units:
        p = server.call("POST", "/api/participants", TOKEN, {})[1]
        while (nxt := server.call("GET", "/api/session/next", p["token"])[1])["kind"] != "done" \
                and nxt["unit"] != name:
            assert server.answer(p["token"], nxt, f"{p['token'][:8]}-{nxt['unit']}")[0] == 200
        named.append(f"{name.replace(':', '')}={p['token']}")
    shots = ARTIFACTS / "layout"
    shots.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(["node", str(ROOT / "tests" / "e2e" / "layout.mjs"), f"http://127.0.0.1:{server.port}",
                        str(shots), *named], capture_output=True, text=True, timeout=600, cwd=ROOT,
                       env={**os.environ, "CHROMIUM": os.environ.get("CHROMIUM", "/usr/bin/chromium")})
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["errors"] == []
    assert len(out["units"]) == 2 * len(units)
    for key, u in out["units"].items():
        assert u["mode"] == key.split(":")[0], (key, u["mode"])
        texts = [t for t in u["layout"]["texts"] if t["text"].strip()]
        for i, a in enumerate(texts):
            x0, y0, x1, y1 = a["box"]
            assert x0 >= -1 and x1 <= 1281 and y0 >= -1 and y1 <= 1281, (key, a)
            for b in texts[i + 1:]:
                assert not overlaps(a["box"], b["box"]), (key, a, b)
            for w in u["layout"]["widgets"]:  # a text inside a card is its label; across an edge, a clash
                inside = all(w["box"][k] - 1 <= a["box"][k] for k in (0, 1)) and \
                    all(a["box"][k] <= w["box"][k] + 1 for k in (2, 3))
                assert inside or not overlaps(a["box"], w["box"]), (key, a, w)
        if u["kind"] == "trial":
            assert u["playOverPanel"] == 0, (key, u["playOverPanel"])
    from study_app.protocol import load_protocol as _load
    items = {it["id"]: it for it in _load().questionnaires["vrux"]["items"]}
    desk = [t["text"] for t in out["units"]["desktop:vrux"]["layout"]["texts"]]
    vr = [t["text"] for t in out["units"]["vr:vrux"]["layout"]["texts"]]
    assert items["presence_1"]["text_desktop"] in desk and items["presence_1"]["text"] not in desk
    assert items["presence_1"]["text"] in vr
