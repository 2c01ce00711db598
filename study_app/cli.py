"""The study part's commands: serve the A/B study, export its data, and the tagging editor.
Found by ``lipsync`` through the ``lipsync.commands`` entry point."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

from lipsync_core.errors import InputError
from stimuli.cli import CONVENTION_HELP, CONVENTION_NAMES
from study_app.tls import self_signed

TITLE = "study (study_app): the study server, its export, the tagging editor"
ORDER = 30


def versions() -> dict[str, str | None]:
    """three.js as bundled into the client, and the Chromium the browser tests drive."""
    from study_app.bundle import DIST  # off start-up: 340 ms

    try:
        bundled = json.loads((DIST / "versions.json").read_text())
    except (OSError, ValueError):
        bundled = {}
    chromium = None
    exe = os.environ.get("CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
    if exe:
        try:
            out = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=20)
            chromium = out.stdout.strip().removeprefix("Chromium ").split(" ")[0] or None
        except (OSError, subprocess.TimeoutExpired):
            pass
        if chromium:
            chromium = f"{chromium} ({exe})"
    return {"three": bundled.get("three"), "chromium": chromium}


def check_port(host: str, port: int) -> None:
    """Refuse a port something else listens on, naming it, before anything is created."""
    import socket

    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as e:
        raise InputError(f"cannot resolve host {host!r} ({e.strerror})", "--host") from None
    family, _, _, _, addr = infos[0]
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn binds
        try:
            s.bind(addr)
        except OSError as e:
            raise InputError(f"port {port} on {host} is not free ({e.strerror}): another server is "
                             f"running there; stop it or choose another --port", "--port") from None


def cmd_study_serve(args) -> int:
    import socket

    import uvicorn

    from study_app.folder import FolderLock, check_folder  # off start-up: 427 ms
    from study_app.server import create_app

    if args.host not in ("127.0.0.1", "localhost", "::1") and not args.tls:
        raise InputError("serving beyond this machine needs --tls (WebXR needs a secure context); "
                         "for a Quest over USB use `adb reverse tcp:PORT tcp:PORT` and 127.0.0.1",
                         "--host")
    check_port(args.host, args.port)  # before anything is made or announced
    scheme = "https" if args.tls else "http"
    base = f"{scheme}://{args.host}:{args.port}"
    lock = FolderLock(check_folder(args.data), base)  # one server per data folder, for its life
    # The names a browser may reach this server by (any IP address too): a page under another
    # name (DNS rebinding) is refused.
    hosts = [args.host, "localhost", socket.gethostname(), *(args.tls_name or [])]
    app = create_app(args.data, args.stimuli, args.protocol, args.experimenter_token, allowed_hosts=hosts)
    tls = {}
    if args.tls:
        names = [args.host, "localhost", "127.0.0.1", *(args.tls_name or [])]
        cert, key = self_signed(args.data, names)
        tls = {"ssl_certfile": str(cert), "ssl_keyfile": str(key)}
        print(f"TLS: self-signed certificate {cert} (accept it once in the headset's browser)")
    print(f"study server on {base}/  dashboard: {base}/dashboard  "
          f"experimenter token: {app.state.experimenter_token}", flush=True)
    if args.demo_participant:
        p = app.state.study.enrol()
        url = f"{base}/study/#token={p['token']}"
        print(f"\ndemo participant {p['participant_id']}:\n  desktop: open {url}\n"
              f"    (mouse: point and click, drag to look, WASD to walk, F face close-up)\n"
              f"  headset: Quest over USB: `adb reverse tcp:{args.port} tcp:{args.port}`, open the same "
              f"URL in the Quest Browser, press Enter VR;\n"
              f"    over the network: serve with --tls --host 0.0.0.0 and open "
              f"https://<this machine>:{args.port}/study/#token={p['token']}\n"
              f"  Ctrl-C stops the server; answers are in {args.data}/study.sqlite", flush=True)
    try:
        uvicorn.run(app, host=args.host, port=args.port, log_level="warning", **tls)
    finally:
        lock.release()
    return 0


def cmd_study_export(args) -> int:
    from study_app.export import write_export  # off start-up: 298 ms
    from study_app.folder import open_study

    # Read-only, with the protocol the folder recorded: an archived or read-only mounted study
    # exports as it was run, whatever has become of its protocol's file since.
    study = open_study(args.data)
    try:
        write_export(study, args.output)
    finally:
        study.store.close()
    print(f"wrote the study export to {args.output}/")
    return 0


def cmd_edit(args) -> int:
    import uvicorn

    from study_app.editor import create_editor_app  # off start-up: 396 ms

    audio = Path(args.audio)
    tags = Path(args.tags) if args.tags else audio.with_name(audio.stem + ".tags.json")
    check_port("127.0.0.1", args.port)
    app = create_editor_app(audio, tags, args.text, args.visemes, args.character, retarget=args.retarget,
                            convention=args.convention)
    print(f"lipsync edit: http://127.0.0.1:{args.port}/edit/  (tags: {tags}; Ctrl-C stops)", flush=True)
    uvicorn.run(app, host="127.0.0.1", port=args.port, log_level="warning")
    return 0


def register(commands) -> None:
    p = commands.add("study", "run the A/B study (server) and export its data")
    ssub = p.add_subparsers(dest="study_command", required=True)
    q = ssub.add_parser("serve", help="the study server (participants, experimenter, dashboard)")
    q.add_argument("--protocol", help="protocol TOML (default: study_app/protocols/paper.toml)")
    q.add_argument("--stimuli", required=True, help="a stimulus set (`lipsync stimuli build`)")
    q.add_argument("--data", required=True, help="folder for the SQLite store")
    q.add_argument("--host", default="127.0.0.1")
    q.add_argument("--port", type=int, default=8765)
    q.add_argument("--tls", action="store_true", help="HTTPS with a self-signed certificate (made in --data)")
    q.add_argument("--tls-name", action="append", help="another host name or IP the certificate covers")
    q.add_argument("--experimenter-token", help="default: a new random token, printed")
    q.add_argument("--demo-participant", action="store_true",
                   help="enrol one participant at start and print the link to open")
    q.set_defaults(func=cmd_study_serve)
    q = ssub.add_parser("export", help="the study's data -> export CSVs (the analysis's input)")
    q.add_argument("--data", required=True)
    q.add_argument("-o", "--output", required=True)
    q.set_defaults(func=cmd_study_export)

    p = commands.add("edit", "the viseme tagging editor: waveform, tags, live curves, 3D preview", cmd_edit)
    p.add_argument("audio", help="the line's audio (wav)")
    p.add_argument("--tags", help="tags file to edit and save (default: AUDIO's name .tags.json)")
    p.add_argument("--text", help="the transcript, for Auto-tag")
    p.add_argument("--visemes", help="visemes TOML (default: the bundled set)")
    p.add_argument("--character", help="character for the preview: our head's glb (default: `lipsync "
                   "character`'s) or your avatar (.glb/.vrm, retargeted as `lipsync export --character`)")
    p.add_argument("--retarget", help="retarget table TOML for --character (default: its convention's)")
    p.add_argument("--convention", choices=CONVENTION_NAMES, help=CONVENTION_HELP)
    p.add_argument("--port", type=int, default=8770)
