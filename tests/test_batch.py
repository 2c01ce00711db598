"""lipsync batch: a manifest of lines -> per-line outputs and a report; failures stay with their
line; reruns do only what changed or failed; kill -9 then resume gives the uninterrupted files;
a real local Dask cluster (a scheduler and two worker processes) gives the same clips."""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lipsync_core.speech.audio import write_wav
from lipsync_core.speech.tts import say

BIN = Path(sys.executable).parent
LIPSYNC = BIN / "lipsync"
SENTENCES = [
    "Can you keep a secret?", "Oh yeah, everything's fine.", "Maybe the baby kept a map.",
    "Five very fine violins.", "Peter picked a peck of pickled peppers.", "Where are you going?",
    "Bring me the blue bottle.", "I never said she stole my money.", "We will move the van.",
    "Please pass the salt.",
]


def batch(*args, **kw):
    return subprocess.run([LIPSYNC, "batch", *map(str, args)], capture_output=True, text=True, **kw)


@pytest.fixture(scope="module")
def voices(tmp_path_factory):
    """Ten espeak-ng recordings, reused by every manifest here."""
    folder = tmp_path_factory.mktemp("voices")
    for i, text in enumerate(SENTENCES):
        sp = say(text)
        write_wav(folder / f"s{i}.wav", sp.audio, sp.sample_rate)
    (folder / "broken.wav").write_bytes(b"RIFF\x00\x00not a wave at all")
    return folder


def manifest(folder: Path, voices: Path, n: int, extra: list[str] = (), exports="clip") -> Path:
    rows = ["id,text,audio,exports"]
    for i in range(n):
        k = i % len(SENTENCES)
        rows.append(f'line{i:02d},"{SENTENCES[k]}",{voices / f"s{k}.wav"},{exports}')
    rows += list(extra)
    path = folder / "lines.csv"
    path.write_text("\n".join(rows) + "\n")
    return path


def line_files(out: Path) -> dict[str, bytes]:
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in sorted(out.rglob("*"))
            if p.is_file() and not p.name.startswith("report.")}


@pytest.fixture(scope="module")
def thirty(tmp_path_factory, voices):
    """27 good lines, one broken audio file, one wrong transcript, one bad row."""
    folder = tmp_path_factory.mktemp("thirty")
    m = manifest(folder, voices, 27, [
        f'broken,"Hello there.",{voices / "broken.wav"},clip',
        f'wrong,"The quick brown fox jumps over the lazy dog again and again.",{voices / "s0.wav"},clip',
        f'badrow,"Hello there.",{voices / "s1.wav"},clip;teleport',
    ], exports="clip;csv;livelink;glb")
    (folder / "lines.toml").write_text('[batch]\nvelocity = 5.0\nfps = 30\n')
    scratch = folder / "tmp"  # the run's temp folder, to see what it leaves there
    scratch.mkdir()
    t0 = time.perf_counter()
    r = batch(m, "-o", folder / "out", "--jobs", "2", env={**os.environ, "TMPDIR": str(scratch)})
    return folder, m, r, time.perf_counter() - t0


def test_thirty_lines_with_three_bad_ones(thirty):
    folder, _, r, _ = thirty
    out = folder / "out"
    assert r.returncode == 1, r.stderr
    last = r.stderr.strip().splitlines()[-3:]
    assert [x.split()[1] for x in last] == ["broken", "wrong", "badrow"]
    assert "line 31 column exports" in last[2] and "teleport" in last[2]
    assert "cannot read audio" in last[0] and "broken.wav" in last[0] and "/tmp/lipsync-batch" not in last[0]
    assert "could not be matched" in last[1] or "differ from the transcript" in last[1]
    import csv

    rows = list(csv.DictReader((out / "report.csv").open()))
    assert len(rows) == 30 and sum(r["status"] == "ok" for r in rows) == 27
    good = [r for r in rows if r["status"] == "ok"]
    for row in good:
        lid = row["id"]
        names = {p.name for p in (out / lid).iterdir()}
        assert names == {f"{lid}.{x}" for x in ("tags.json", "clip.json", "csv", "livelink.csv", "glb",
                                                 "metrics.json", "curves.png")} | {"result.json"}
        assert row["plot"] == f"{lid}/{lid}.curves.png" and row["constraints"]
        rec = json.loads((out / lid / "result.json").read_text())
        assert rec["status"] == "ok" and len(rec["key"]) == 64
    sealed = [r["bilabial_sealed"] for r in good if r["bilabial_sealed"]]
    assert sealed and all("/" in s for s in sealed)
    # the defaults file beside the manifest applies: 30 fps CSVs
    first = (out / "line00" / "line00.csv").read_text().splitlines()
    assert float(first[2].split(",")[0]) == pytest.approx(1 / 30, abs=1e-6)
    html = (out / "report.html").read_text()
    assert "3 failed" in html and "line00/line00.curves.png" in html
    # the workers wrote the built-in character for the GLBs and removed it when they exited
    assert sorted(p.name for p in (folder / "tmp").iterdir()) == []


def test_a_rerun_redoes_only_what_failed_or_changed(thirty, voices):
    folder, m, _, first_seconds = thirty
    out = folder / "out"
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and "report" not in p.name}
    t0 = time.perf_counter()
    r = batch(m, "-o", out, "--jobs", "2")
    assert r.returncode == 1
    assert "0 made, 27 up to date, 3 failed" in r.stderr
    after = {p: p.stat().st_mtime_ns for p in before}
    changed = [p for p in before if after[p] != before[p]]
    assert all(p.parent.name in ("broken", "wrong") for p in changed), changed
    assert time.perf_counter() - t0 < first_seconds  # ratio, not a timing: nothing good was redone
    # change one line's text: only it is redone
    text = m.read_text().replace('line03,"Five very fine violins."', 'line03,"Five very fine violins!"')
    m.write_text(text)
    r = batch(m, "-o", out, "--jobs", "2")
    assert "1 made, 26 up to date, 3 failed" in r.stderr


def test_kill_9_then_resume_gives_the_uninterrupted_files(tmp_path, voices):
    m = manifest(tmp_path, voices, 10)
    clean = tmp_path / "clean"
    assert batch(m, "-o", clean, "--jobs", "2").returncode == 0
    out = tmp_path / "out"
    proc = subprocess.Popen([LIPSYNC, "batch", m, "-o", out, "--jobs", "2"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and len(list(out.glob("*/result.json"))) < 3:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # the client and its workers, mid-batch
    proc.wait()
    done = len(list(out.glob("*/result.json")))
    assert 3 <= done < 10
    r = batch(m, "-o", out, "--jobs", "2")
    assert r.returncode == 0 and f"{10 - done} made, {done} up to date" in r.stderr
    assert line_files(out) == line_files(clean)
    assert not [p for p in out.rglob("*.tmp")]


def test_bad_manifests_exit_2_naming_file_line_and_column(tmp_path, voices):
    cases = {
        "dup.csv": ("id,text,audio\na,Hi,x.wav\na,Hello,y.wav\n", "line 3 column id: duplicate id 'a'"),
        "cols.csv": ("id,text,audoi\na,Hi,x.wav\n", "line 1 column 3: unknown column 'audoi'"),
        "notext.csv": ("id,audio\na,x.wav\n", "no 'text' column"),
        "ids.csv": ("id,text\nnot ok!,Hi\n", "line 2 column id"),
        "wide.csv": ("id,text\na,Hi,extra\n", "line 2: 3 cells, the header has 2"),
        "lines.jsonl": ('{"id": "a", "text": "Hi"}\n{"id": "b", "text": \n', "line 2: invalid JSON"),
    }
    for name, (text, needle) in cases.items():
        (tmp_path / name).write_text(text)
        r = batch(tmp_path / name, "-o", tmp_path / "out")
        assert r.returncode == 2 and needle in r.stderr and name in r.stderr, (name, r.stderr)
    (tmp_path / "bad.toml").write_text("[batch]\nvelocty = 3\n")
    (tmp_path / "bad.csv").write_text("id,text\na,Hi\n")
    r = batch(tmp_path / "bad.csv", "-o", tmp_path / "out")
    assert r.returncode == 2 and "did you mean velocity" in r.stderr
    (tmp_path / "bad.toml").write_text('[batch]\nplots = "some"\n')
    r = batch(tmp_path / "bad.csv", "-o", tmp_path / "out")
    assert r.returncode == 2 and "bad.toml: batch.plots: expected one of all, flagged, none" in r.stderr
    assert not (tmp_path / "out").exists()


def test_a_folder_of_pairs_and_json_lines_and_synthesized_lines(tmp_path, voices):
    pairs = tmp_path / "pairs"
    pairs.mkdir()
    for i in (0, 2):
        (pairs / f"take{i}.wav").write_bytes((voices / f"s{i}.wav").read_bytes())
        (pairs / f"take{i}.txt").write_text(SENTENCES[i] + "\n")
    (pairs / "batch.toml").write_text('[batch]\nplots = "none"\nmethod = "dominance"\n')
    r = batch(pairs, "-o", tmp_path / "o1", "--jobs", "1", "-q")
    assert r.returncode == 0, r.stderr
    take = tmp_path / "o1" / "take2"
    assert (take / "take2.clip.json").exists() and not (take / "take2.curves.png").exists()
    assert json.loads((take / "take2.clip.json").read_text())["method"] == "dominance"
    jl = tmp_path / "lines.jsonl"
    jl.write_text(json.dumps({"id": "said", "text": "Maybe the baby kept a map.", "method": "baseline",
                              "exports": ["clip", "livelink"]}) + "\n")
    r = batch(jl, "-o", tmp_path / "o2", "--jobs", "1")
    assert r.returncode == 0, r.stderr
    said = tmp_path / "o2" / "said"
    assert {"said.wav", "said.livelink.csv", "said.clip.json"} <= {p.name for p in said.iterdir()}
    assert json.loads((said / "said.clip.json").read_text())["method"] == "baseline"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_same_batch_on_a_local_dask_cluster(tmp_path, voices):
    pytest.importorskip("distributed")
    m = manifest(tmp_path, voices, 4, exports="clip;livelink")
    local = tmp_path / "local"
    assert batch(m, "-o", local, "--jobs", "2").returncode == 0
    port = _free_port()
    dask = str(BIN / "dask")
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.time() + 60
        while time.time() < deadline:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                time.sleep(0.2)
        for _ in range(2):
            procs.append(subprocess.Popen([dask, "worker", f"tcp://127.0.0.1:{port}", "--nthreads", "1",
                                           "--no-dashboard", "--host", "127.0.0.1"],
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp_path))
        from distributed import Client

        with Client(f"tcp://127.0.0.1:{port}", timeout=30) as c:
            c.wait_for_workers(2, timeout=60)
        cluster = tmp_path / "cluster"
        r = batch(m, "-o", cluster, "--scheduler", f"tcp://127.0.0.1:{port}")
        assert r.returncode == 0, r.stderr
        assert line_files(cluster) == line_files(local)
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait(timeout=30)
    r = batch(m, "-o", tmp_path / "x", "--scheduler", f"tcp://127.0.0.1:{_free_port()}")
    assert r.returncode == 2 and "--scheduler" in r.stderr


def test_mp4_and_a_users_character(tmp_path, voices):
    """The two exports that need more than the clip: an mp4 with the line's audio, and a glb
    on a character the manifest names: our head (exact keys), or a user's ARKit avatar (its
    file with the retargeted weights; the mp4 shows the avatar)."""
    char = tmp_path / "hero.glb"
    assert subprocess.run([LIPSYNC, "character", "-o", char], capture_output=True).returncode == 0
    assert subprocess.run([LIPSYNC, "character", "sample", "arkit", "-o", tmp_path / "face.glb"],
                          capture_output=True).returncode == 0
    m = tmp_path / "lines.csv"
    m.write_text(f'id,text,audio,character,exports\nkeep,"{SENTENCES[0]}",{voices / "s0.wav"},hero.glb,mp4;glb\n'
                 f'own,"{SENTENCES[0]}",{voices / "s0.wav"},face.glb,mp4;glb\n')
    (tmp_path / "lines.toml").write_text('[batch]\nsize = "160x90"\n')
    r = batch(m, "-o", tmp_path / "out", "--jobs", "1")
    assert r.returncode == 0, r.stderr
    out = tmp_path / "out" / "keep"
    import imageio_ffmpeg

    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(out / "keep.mp4"))
    assert frames >= 30  # the 1.3 s line at 30 fps
    from stimuli.gltf import read_glb

    doc, _ = read_glb(out / "keep.glb")
    assert doc["animations"][0]["name"] == "constraint"
    assert doc["animations"][0]["extras"]["audio"] == "s0.wav"  # the recording it plays with
    own, _ = read_glb(tmp_path / "out" / "own" / "own.glb")
    anim = own["animations"][0]
    assert anim["name"] == "constraint" and anim["samplers"][0]["interpolation"] == "LINEAR"
    assert len(own["meshes"][0]["extras"]["targetNames"]) == 52  # the avatar's own face set
    assert imageio_ffmpeg.count_frames_and_secs(str(tmp_path / "out" / "own" / "own.mp4"))[0] == frames
    m.write_text(m.read_text().replace("hero.glb", "villain.glb"))
    r = batch(m, "-o", tmp_path / "out")
    assert r.returncode == 1 and "line 2 column character: file not found: villain.glb" in r.stderr


def test_a_synthesized_line_is_the_same_whichever_lines_its_worker_said_before(tmp_path):
    """espeak-ng carries state from one utterance to the next; a batch's synthesized lines come out
    the same to the sample whatever order they run in (one job, so one worker says them all; it
    speaks each in a new `lipsync say` process)."""
    lines = ['a,"Can you keep a secret?",clip', 'b,"Maybe the baby kept a map.",clip',
             'c,"Five very fine violins.",clip']
    for name, order in (("first", lines), ("second", lines[::-1])):
        (tmp_path / f"{name}.csv").write_text("id,text,exports\n" + "\n".join(order) + "\n")
        r = batch(tmp_path / f"{name}.csv", "-o", tmp_path / name, "--jobs", "1")
        assert r.returncode == 0, r.stderr
    for lid in "abc":
        for ext in ("wav", "tags.json", "clip.json"):
            assert ((tmp_path / "first" / lid / f"{lid}.{ext}").read_bytes()
                    == (tmp_path / "second" / lid / f"{lid}.{ext}").read_bytes()), (lid, ext)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGKILL], ids=["term", "hup", "kill"])
def test_workers_die_with_the_batch(tmp_path, voices, sig):
    """`kill PID` (SIGTERM), a closed terminal (SIGHUP) or `kill -9` on the batch alone, not its
    process group: every process it started (spawn workers, the resource tracker) ends too."""
    import psutil

    m = manifest(tmp_path, voices, 10)
    out = tmp_path / "out"
    proc = subprocess.Popen([LIPSYNC, "batch", m, "-o", out, "--jobs", "2"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    parent = psutil.Process(proc.pid)
    deadline = time.time() + 120
    while time.time() < deadline and len([c for c in parent.children() if "spawn_main" in " ".join(c.cmdline())]) < 2:
        time.sleep(0.05)
    kids = parent.children(recursive=True)
    assert len([c for c in kids if "spawn_main" in " ".join(c.cmdline())]) == 2, [c.cmdline() for c in kids]
    proc.send_signal(sig)
    code = proc.wait(timeout=60)
    _, alive = psutil.wait_procs(kids, timeout=20)
    assert not alive, [p.cmdline() for p in alive]
    if sig != signal.SIGKILL:  # it stopped as Ctrl-C stops it, saying how to resume
        assert code == 128 + sig and "run the same command again to resume" in proc.stderr.read()
