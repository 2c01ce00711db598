"""The ``lipsync`` command: each subcommand is a thin edge over the library.

Bad input exits with code 2 and a one-line reason on stderr; nothing is half-written.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from importlib import resources
from pathlib import Path

from lipsync_core import __version__, rig
from lipsync_core.clip import read_clip, write_clip
from lipsync_core.errors import InputError
from lipsync_core.fileio import write_atomic, write_json
from lipsync_core.methods import METHODS, SolverOptions, animate
from lipsync_core.methods.options import VELOCITY_MODES
from lipsync_core.tags import read_tags
from lipsync_core.visemes import load_visemes

EXAMPLE_TAGS = "data/examples/nice_job.tags.json"


def parse_velocity(text: str) -> float | dict[str, float]:
    """``5``, ``inf``, ``jaw_down=3,mouth_open=6`` or ``5,jaw_down=3`` (a default, then
    per-parameter overrides), in fractions of full travel per second."""
    default = math.inf
    per: dict[str, float] = {}
    for part in text.split(","):
        part = part.strip()
        name, _, value = part.rpartition("=")
        try:
            v = float(value)
        except ValueError:
            raise InputError(f"{value!r} is not a number (expected e.g. 5, inf or jaw_down=3)",
                             "--max-velocity") from None
        if not v > 0:
            raise InputError(f"velocity must be > 0 (or inf), got {value}", "--max-velocity")
        if not name:
            default = v
        elif name not in rig.PARAMETERS:
            raise InputError(f"unknown parameter {name!r} (expected one of "
                             f"{', '.join(rig.PARAMETERS)})", "--max-velocity")
        else:
            per[name] = v
    if not per:
        return default
    return {p: per.get(p, default) for p in rig.PARAMETERS}


def _options(args) -> SolverOptions:
    try:
        return SolverOptions(pause_threshold=args.pause_threshold, ramp=args.ramp,
                             max_velocity=parse_velocity(args.max_velocity),
                             velocity_mode=args.velocity_mode)
    except ValueError as e:
        if isinstance(e, InputError):
            raise
        raise InputError(str(e), "options") from None


def cmd_animate(args) -> int:
    visemes = load_visemes(args.visemes)
    tags = read_tags(args.tags, visemes)
    clip = animate(tags, args.method, visemes, _options(args))
    clip.meta["tags_file"] = str(args.tags)
    write_clip(args.output, clip, fps=args.fps, weights=args.weights)
    cons = clip.meta.get("constraints")
    if cons and not args.quiet:
        state = "all met" if cons["all_met"] else f"{cons['violated']} violated"
        print(f"{args.output}: {args.method}, {clip.key_count} keys, "
              f"{cons['checked']} constraints {state}, "
              f"velocity pass moved {clip.meta['velocity']['keys_moved']} keys", file=sys.stderr)
    return 0


def _metrics_table(m: dict) -> str:
    c = m["constraints"]
    rate = lambda r: "n/a" if r["rate"] is None else f"{r['hits']}/{r['tags']} ({r['rate']:.0%})"  # noqa: E731
    lines = [
        f"method               {m['method']}",
        f"constraints met      {c['met']}/{c['checked']} (max violation {c['max_violation']:.4f})",
        f"bilabial closure     {rate(m['bilabial_closure'])}",
        f"labiodental contact  {rate(m['labiodental_contact'])}",
        f"keys                 {m['key_count']}",
        f"C1 continuous        {'yes' if m['c1'] else 'no'}",
        "",
        f"{'parameter':14} {'keys':>5} {'peak vel/s':>11} {'peak acc/s2':>12} {'rms jerk':>10}",
    ]
    for p, d in m["parameters"].items():
        lines.append(f"{p:14} {d['keys']:5d} {d['peak_velocity']:11.3f} "
                     f"{d['peak_acceleration']:12.2f} {d['rms_jerk']:10.1f}")
    return "\n".join(lines)


def cmd_metrics(args) -> int:
    from lipsync_core.metrics import clip_metrics

    visemes = load_visemes(args.visemes)
    tags = read_tags(args.tags, visemes)
    clip = read_clip(args.clip)
    m = clip_metrics(clip, tags, visemes)
    m["clip_file"] = str(args.clip)
    out = args.output or Path(args.clip).with_suffix(".metrics.json")
    write_json(out, m)
    print(_metrics_table(m))
    return 0


def cmd_plot(args) -> int:
    from lipsync_core.plot import figure_png, plot_curves

    visemes = load_visemes(args.visemes)
    tags = read_tags(args.tags, visemes) if args.tags else None
    clips = [read_clip(p) for p in args.clips]
    write_atomic(args.output, figure_png(plot_curves(clips, tags, visemes)))
    return 0


def cmd_visemes(args) -> int:
    visemes = load_visemes(args.file)
    print(f"{visemes.source}: {len(visemes.visemes)} visemes, {len(visemes.phoneme_map)} phonemes, "
          f"sha256 {visemes.sha256[:12]}")
    for v in visemes.visemes.values():
        cons = ", ".join(f"{p} {c.kind} " + (f"[{c.lo}, {c.hi}]" if c.kind == "range" else
                                           f"{c.hi if c.kind == 'max' else c.lo}")
                         for p, c in v.constraints.items())
        print(f"{v.name:4} {' '.join(v.phonemes):22} {cons or '(all free)'}")
    return 0


def cmd_demo(args) -> int:
    """Animate the bundled example phrase with every method; write clips, metrics and a plot."""
    from lipsync_core.metrics import clip_metrics
    from lipsync_core.plot import figure_png, plot_curves

    out = Path(args.output)
    src = resources.files("lipsync_core").joinpath(EXAMPLE_TAGS)
    tags_path = out / "nice_job.tags.json"
    write_atomic(tags_path, src.read_text(encoding="utf-8"))
    tags = read_tags(tags_path)
    opts = SolverOptions(max_velocity=args.max_velocity)
    clips = []
    for method in METHODS:
        clip = animate(tags, method, options=opts)
        write_clip(out / f"nice_job.{method}.json", clip)
        write_clip(out / f"nice_job.{method}.csv", clip, fps=60, weights=True)
        m = clip_metrics(clip, tags)
        write_json(out / f"nice_job.{method}.metrics.json", m)
        clips.append(clip)
        print(f"{method:10} keys {m['key_count']:4d}  constraints met "
              f"{m['constraints']['met']:3d}/{m['constraints']['checked']}  bilabial closure "
              f"{m['bilabial_closure']['hits']}/{m['bilabial_closure']['tags']}  peak velocity "
              f"{m['peak_velocity']:5.2f}/s  C1 {'yes' if m['c1'] else 'no'}")
    write_atomic(out / "nice_job.curves.png", figure_png(plot_curves(clips, tags)))
    print(f"wrote clips, CSVs, metrics and nice_job.curves.png to {out}/")
    return 0


def cmd_say(args) -> int:
    from lipsync_core.speech.audio import write_wav
    from lipsync_core.speech.espeak import EspeakError
    from lipsync_core.speech.tts import say
    from lipsync_core.tags import write_tags

    try:
        speech = say(args.text, voice=args.voice, rate=args.speed, pitch=args.pitch,
                     sample_rate=args.rate, visemes=load_visemes(args.visemes))
    except EspeakError as e:
        raise InputError(str(e), "espeak-ng") from None
    if speech.unknown:
        print(f"lipsync say: warning: espeak phonemes without an ARPAbet mapping (taken as AH): "
              f"{' '.join(sorted(set(speech.unknown)))}", file=sys.stderr)
    write_wav(args.output, speech.audio, speech.sample_rate)
    if args.tags:
        write_tags(args.tags, speech.tags)
    return 0


def cmd_align(args) -> int:
    from lipsync_core.speech.align import align_file, parse_dictionary
    from lipsync_core.tags import write_tags

    if args.text_file:
        try:
            text = Path(args.text_file).read_text(encoding="utf-8")
        except OSError as e:
            raise InputError(f"cannot read transcript ({e.strerror})", args.text_file) from None
    else:
        text = args.text
    dictionary = None
    if args.dict:
        try:
            dictionary = parse_dictionary(Path(args.dict).read_text(encoding="utf-8"), args.dict)
        except OSError as e:
            raise InputError(f"cannot read dictionary ({e.strerror})", args.dict) from None
    result = align_file(args.audio, text, dictionary, load_visemes(args.visemes))
    if result.oov:
        listed = ", ".join(f"{w} ({p})" for w, p in result.oov.items())
        print(f"lipsync align: warning: not in the dictionary, pronounced by espeak-ng rules: {listed}"
              " (add a --dict entry to override)", file=sys.stderr)
    write_tags(args.output, result.tags)
    return 0


def cmd_import(args) -> int:
    from lipsync_core.importers import import_file
    from lipsync_core.tags import write_tags

    tags = import_file(args.file, args.format, load_visemes(args.visemes), args.tier)
    write_tags(args.output, tags)
    return 0


def cmd_analyze(args) -> int:
    from analysis.load import load_export
    from analysis.report import write_outputs
    from analysis.run import analyze

    data = load_export(args.export)
    stats, tables = analyze(data, args.adjust)
    write_outputs(stats, tables, args.output, html_report=not args.no_html)
    r = stats["ratings"]
    print(f"{stats['participants']['analysed']} participants analysed, "
          f"{len(stats['participants']['excluded'])} excluded; overall rating "
          + ", ".join(f"{m} {r[m]['overall']['mean']:.2f}% (SD {r[m]['overall']['sd']:.2f})"
                      for m in stats["methods"]) + f"; wrote {args.output}/stats.json, report.html")
    for e in stats["participants"]["excluded"] + stats["flags"]:
        print(f"  excluded {e['participant_id']} ({e['scope']}): {e['reason']}", file=sys.stderr)
    return 0


def cmd_simulate(args) -> int:
    from analysis.simulate import simulate_export

    if args.n < 2:
        raise InputError("need at least 2 participants", "-n")
    simulate_export(args.output, args.n, args.seed, args.effect)
    print(f"wrote a simulated export of {args.n} participants to {args.output}/")
    return 0


def cmd_character(args) -> int:
    from stimuli.export import write_character

    write_character(args.output)
    return 0


def cmd_visemes_sheet(args) -> int:
    from stimuli.video import png_bytes, visemes_sheet

    write_atomic(args.output, png_bytes(visemes_sheet(load_visemes(args.visemes), side=args.side)))
    return 0


def cmd_export(args) -> int:
    from stimuli.arkit import livelink_csv
    from stimuli.export import export_clips

    clips = [read_clip(p) for p in args.clips]
    if args.output.lower().endswith(".csv"):
        if len(clips) != 1:
            raise InputError("a Live Link CSV holds one clip; give one", "-o")
        write_atomic(args.output, livelink_csv(clips[0], args.fps))
        return 0
    if not args.character:
        raise InputError("--character head.glb is needed for a glb (make one with `lipsync character`)",
                         "--character")
    export_clips(clips, args.character, args.output, audio=args.audio)
    return 0


def cmd_render(args) -> int:
    from stimuli.video import EncodeError, parse_size, render_video

    clip = read_clip(args.clip)
    other = read_clip(args.compare) if args.compare else None
    if not Path(args.audio).exists():
        raise InputError("audio file not found", args.audio)
    bar = _progress_bar(f"render {Path(args.output).name}")
    try:
        n = render_video(clip, args.audio, args.output, parse_size(args.size), args.fps, other,
                         progress=bar, msaa=args.msaa, crf=args.crf, view=args.view)
    except EncodeError as e:
        print(f"\nlipsync render: error: {e}", file=sys.stderr)
        return 1
    print(f"\r{args.output}: {n} frames at {args.fps:g} fps", file=sys.stderr)
    return 0


def _progress_bar(title: str):
    def update(done: int, total: int) -> None:
        if done == total or done % 10 == 0:
            filled = int(30 * done / total)
            print(f"\r{title} [{'#' * filled}{'.' * (30 - filled)}] {done}/{total}", end="",
                  file=sys.stderr, flush=True)
    return update


def cmd_stimuli_build(args) -> int:
    from stimuli.build import build_set

    bar = _progress_bar("stimuli")
    m = build_set(args.spec, args.output, force=args.force, render=not args.no_video, size=args.size,
                  progress=lambda done, total, label: bar(done, total))
    print(f"\n{args.output}: {len(m['phrases'])} phrases x {len(m['methods'])} methods; built "
          f"{m['_built']} files, {m['_skipped']} up to date", file=sys.stderr)
    return 0


def cmd_stimuli_check(args) -> int:
    from stimuli.build import check_set

    problems = check_set(args.folder)
    if problems:
        for p in problems:
            print(f"lipsync stimuli check: {p}", file=sys.stderr)
        return 2
    print(f"{args.folder}: every file matches the manifest")
    return 0


def cmd_study_serve(args) -> int:
    import uvicorn

    from study_app.server import create_app

    if args.host not in ("127.0.0.1", "localhost", "::1") and not args.tls:
        raise InputError("serving beyond this machine needs --tls (WebXR needs a secure context); "
                         "for a Quest over USB use `adb reverse tcp:PORT tcp:PORT` and 127.0.0.1",
                         "--host")
    app = create_app(args.data, args.stimuli, args.protocol, args.experimenter_token)
    tls = {}
    scheme = "http"
    if args.tls:
        from study_app.tls import self_signed

        names = [args.host, "localhost", "127.0.0.1", *(args.tls_name or [])]
        cert, key = self_signed(args.data, names)
        tls = {"ssl_certfile": str(cert), "ssl_keyfile": str(key)}
        scheme = "https"
        print(f"TLS: self-signed certificate {cert} (accept it once in the headset's browser)")
    base = f"{scheme}://{args.host}:{args.port}"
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
    uvicorn.run(app, host=args.host, port=args.port, log_level="warning", **tls)
    return 0


def cmd_edit(args) -> int:
    import uvicorn

    from study_app.editor import create_editor_app

    audio = Path(args.audio)
    tags = Path(args.tags) if args.tags else audio.with_name(audio.stem + ".tags.json")
    app = create_editor_app(audio, tags, args.text, args.visemes, args.character)
    print(f"lipsync edit: http://127.0.0.1:{args.port}/edit/  (tags: {tags}; Ctrl-C stops)", flush=True)
    uvicorn.run(app, host="127.0.0.1", port=args.port, log_level="warning")
    return 0


def cmd_study_export(args) -> int:
    from study_app.export import write_export
    from study_app.protocol import load_protocol
    from study_app.sessions import Study
    from study_app.store import Store

    cfg_path = Path(args.data) / "study.json"
    if not cfg_path.exists():
        raise InputError("not a study data folder (no study.json; was it served?)", args.data)
    cfg = json.loads(cfg_path.read_text())
    study = Study(load_protocol(cfg["protocol"]), Store(args.data),
                  [tuple(c) for c in cfg["conditions"]], cfg["stimuli_sha256"])
    write_export(study, args.output)
    print(f"wrote the study export to {args.output}/")
    return 0


def _add_solver_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--max-velocity", default="inf", metavar="V",
                   help="max articulator speed in travel/s: a number, inf, or name=V pairs "
                        "(e.g. 5,jaw_down=3); default inf (no velocity pass)")
    p.add_argument("--velocity-mode", choices=VELOCITY_MODES, default="paper",
                   help="paper: the exact pass of the paper's Fig. 5; strict: |curve'| <= V "
                        "everywhere on the final curve")
    p.add_argument("--pause-threshold", type=float, default=SolverOptions.pause_threshold,
                   metavar="S", help="gap (s) that returns a track to neutral (default %(default)s)")
    p.add_argument("--ramp", type=float, default=SolverOptions.ramp, metavar="S",
                   help="time (s) a motion starts before its first constraint (default %(default)s)")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="lipsync", description="Constraint-based lip-sync toolkit")
    ap.add_argument("--version", action="version", version=f"lipsync {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("animate", help="tags -> clip (JSON curves or sampled CSV)")
    p.add_argument("tags", help="lipsync.tags JSON or time,viseme CSV")
    p.add_argument("--method", choices=METHODS, default="constraint")
    _add_solver_options(p)
    p.add_argument("--visemes", help="viseme definitions (default: the bundled visemes.toml)")
    p.add_argument("--fps", type=float, default=60.0, help="frame rate of CSV output")
    p.add_argument("--weights", action="store_true", help="CSV: add blendshape weight columns")
    p.add_argument("-q", "--quiet", action="store_true")
    p.add_argument("-o", "--output", required=True, help="OUT.json (curves) or OUT.csv (sampled)")
    p.set_defaults(func=cmd_animate)

    p = sub.add_parser("metrics", help="objective metrics of a clip against its tags")
    p.add_argument("clip")
    p.add_argument("--tags", required=True)
    p.add_argument("--visemes")
    p.add_argument("-o", "--output", help="JSON path (default CLIP.metrics.json)")
    p.set_defaults(func=cmd_metrics)

    p = sub.add_parser("plot", help="plot clips' curves with the tags marked")
    p.add_argument("clips", nargs="+")
    p.add_argument("--tags")
    p.add_argument("--visemes")
    p.add_argument("-o", "--output", required=True, help="PNG path")
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser("visemes", help="validate and list viseme definitions")
    p.add_argument("file", nargs="?", help="visemes TOML (default: the bundled one)")
    p.set_defaults(func=cmd_visemes)

    p = sub.add_parser("say", help="text -> speech WAV (espeak-ng) and its exact tags")
    p.add_argument("text")
    p.add_argument("-o", "--output", required=True, help="WAV path (16-bit mono)")
    p.add_argument("--tags", help="tags JSON path")
    p.add_argument("--voice", default="en-us", help="espeak-ng voice (default %(default)s)")
    p.add_argument("--speed", type=int, default=160, help="words per minute (default %(default)s)")
    p.add_argument("--pitch", type=int, default=50, help="0-100 (default %(default)s)")
    p.add_argument("--rate", type=int, default=16000, help="sample rate, Hz (default %(default)s)")
    p.add_argument("--visemes")
    p.set_defaults(func=cmd_say)

    p = sub.add_parser("align", help="audio + transcript -> tags (pocketsphinx forced alignment)")
    p.add_argument("audio", help="WAV, FLAC or OGG, any rate and channel count")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--text")
    src.add_argument("--text-file")
    p.add_argument("--dict", help="extra pronunciations, CMU format: WORD PH PH ...")
    p.add_argument("--visemes")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=cmd_align)

    from lipsync_core.importers import FORMATS

    p = sub.add_parser("import", help="TextGrid / Rhubarb / Audacity / CSV timing -> tags")
    p.add_argument("file")
    p.add_argument("--format", choices=FORMATS, required=True)
    p.add_argument("--tier", help="TextGrid tier holding the phones (default: 'phones')")
    p.add_argument("--visemes")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=cmd_import)

    p = sub.add_parser("analyze", help="study export -> stats.json, tables, report.html "
                                       "(`lipsync analyze simulate ...` makes an export)")
    p.add_argument("export", help="study export folder (the CSV contract)")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--adjust", choices=["holm", "fdr_bh"], help="correct correlation p-values")
    p.add_argument("--no-html", action="store_true", help="skip report.html")
    p.set_defaults(func=cmd_analyze)

    p = sub.add_parser("analyze-simulate", help=argparse.SUPPRESS)
    p.add_argument("-n", type=int, default=30, help="participants")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--effect", type=float, default=0.8, help="constraint method's gain, scale points")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("character", help="write the character (glTF 2.0 binary with morph targets)")
    p.add_argument("-o", "--output", required=True, help="head.glb")
    p.set_defaults(func=cmd_character)

    p = sub.add_parser("visemes-sheet", help="contact sheet of every viseme's full pose")
    p.add_argument("--visemes")
    p.add_argument("--side", action="store_true", help="add a three-quarter close-up beside each front view")
    p.add_argument("-o", "--output", required=True, help="PNG path")
    p.set_defaults(func=cmd_visemes_sheet)

    p = sub.add_parser("export", help="clips -> character glb with one animation per clip, or a "
                                      "Live Link Face CSV (-o x.csv)")
    p.add_argument("clips", nargs="+")
    p.add_argument("--character", help="the character glb (`lipsync character`)")
    p.add_argument("--audio", help="audio file to reference in each animation's extras")
    p.add_argument("--fps", type=float, default=60.0, help="Live Link CSV frame rate")
    p.add_argument("-o", "--output", required=True, help="anim.glb or livelink.csv")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("render", help="clip + audio -> mp4 (H.264 + AAC)")
    p.add_argument("clip")
    p.add_argument("--audio", required=True)
    p.add_argument("--compare", help="a second clip, rendered beside the first")
    p.add_argument("--size", default="1280x720")
    p.add_argument("--fps", type=float, default=30.0)
    p.add_argument("--msaa", type=int, choices=(0, 4), default=0,
                   help="4: multisampled edges, about half the speed on a CPU rasterizer (default 0)")
    p.add_argument("--view", default="face",
                   help="camera: face (default), mouth or three-quarter (stimuli/views.toml)")
    p.add_argument("--crf", type=int, default=18, choices=range(0, 52), metavar="0-51",
                   help="H.264 constant quality, lower is better (default 18, visually lossless)")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("stimuli", help="build or check the study's stimulus set")
    ssub = p.add_subparsers(dest="stimuli_command", required=True)
    q = ssub.add_parser("build", help="build the set (incremental; --force rebuilds)")
    q.add_argument("spec", nargs="?", help="stimuli spec TOML (default: stimuli/paper.toml)")
    q.add_argument("-o", "--output", required=True)
    q.add_argument("--force", action="store_true")
    q.add_argument("--size", help="render size, e.g. 640x360 (default: the spec's)")
    q.add_argument("--no-video", action="store_true", help="skip the mp4 previews")
    q.set_defaults(func=cmd_stimuli_build)
    q = ssub.add_parser("check", help="verify a set against its manifest")
    q.add_argument("folder")
    q.set_defaults(func=cmd_stimuli_check)

    p = sub.add_parser("edit", help="the viseme tagging editor: waveform, tags, live curves, 3D preview")
    p.add_argument("audio", help="the line's audio (wav)")
    p.add_argument("--tags", help="tags file to edit and save (default: AUDIO's name .tags.json)")
    p.add_argument("--text", help="the transcript, for Auto-tag")
    p.add_argument("--visemes", help="visemes TOML (default: the bundled set)")
    p.add_argument("--character", help="character glb for the preview (default: `lipsync character`'s)")
    p.add_argument("--port", type=int, default=8770)
    p.set_defaults(func=cmd_edit)

    p = sub.add_parser("study", help="run the A/B study (server) and export its data")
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

    p = sub.add_parser("demo", help="animate the bundled example with every method")
    p.add_argument("-o", "--output", default="demo-out")
    p.add_argument("--max-velocity", type=float, default=5.0)
    p.set_defaults(func=cmd_demo)
    return ap


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:2] == ["analyze", "simulate"]:
        argv = ["analyze-simulate", *argv[2:]]
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except InputError as e:
        print(f"lipsync {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

