"""The stimuli part's commands: the character, clip exports (glb, Live Link CSV), video, the
viseme sheet and the study's stimulus set. Found by ``lipsync`` through the ``lipsync.commands``
entry point."""

from __future__ import annotations

import contextlib
import signal
import sys
from pathlib import Path

from lipsync_core.cliargs import fail, progress
from lipsync_core.clip import read_clip
from lipsync_core.errors import InputError
from lipsync_core.fileio import write_atomic
from lipsync_core.tags import read_tags
from lipsync_core.visemes import load_visemes

TITLE = "stimuli: the character, glTF and Live Link export, video, the stimulus set"
ORDER = 20


CONVENTION_NAMES = ("lipsync", "arkit", "oculus", "vrm1", "vrm0")
CONVENTION_HELP = ("the avatar's face set to drive where it carries more than one (default: the one that "
                   "shows the most of speech on it, as `lipsync character inspect` measures)")


def avatar_retarget(args):
    """--retarget's table, --convention's name, or None (the avatar's best convention)."""
    if args.retarget and args.convention:
        raise InputError("give --retarget or --convention, not both (a table drives names of its own)",
                         "--convention")
    if args.convention and not args.character:
        raise InputError("--convention needs --character (the avatar whose face set it picks)",
                         "--convention")
    if args.retarget:
        from stimuli.avatars.retarget import load_table  # off start-up: 31 ms

        return load_table(args.retarget)
    return args.convention


def cmd_character(args) -> int:
    from stimuli.export import write_character  # off start-up: 19 ms
    from stimuli.heads import build_head, check_kind  # off start-up: 17 ms

    check_kind(args.kind, "--kind")
    write_character(args.output, build_head(args.kind))
    return 0


def cmd_character_inspect(args) -> int:
    import json

    # off start-up: 54 ms
    from stimuli.avatars.inspection import format_report, inspect_avatar, measure_speech

    report = measure_speech(inspect_avatar(args.avatar, validate=not args.no_validate), args.avatar)
    print(json.dumps(report, indent=1) if args.json else format_report(report))
    if not report["usable"]:
        return fail("character inspect", f"{args.avatar}: no face set lipsync can drive (no lipsync "
                    "rig, ARKit blendshapes, Oculus visemes or VRM expressions)", 2)
    return 0


def cmd_character_sample(args) -> int:
    from stimuli.avatars.samples import write_sample_avatar  # off start-up: 52 ms
    from stimuli.heads import build_head, check_kind  # off start-up: 17 ms

    head = build_head(check_kind(args.kind, "--kind"))
    write_sample_avatar(args.convention, args.output, skinned=args.skinned, torso=args.torso, head=head)
    return 0


def cmd_visemes_sheet(args) -> int:
    from stimuli.heads import build_head, check_kind  # off start-up: 17 ms
    from stimuli.video import png_bytes, visemes_sheet  # off start-up: 103 ms

    head = build_head(check_kind(args.kind, "--kind"))
    sheet = visemes_sheet(load_visemes(args.visemes), side=args.side, character=head)
    write_atomic(args.output, png_bytes(sheet))
    return 0


def cmd_export(args) -> int:
    from stimuli.exporters import export, find, listing, print_loss  # off start-up: 57 ms

    if args.list:
        print(listing())
        return 0
    if not args.clips or not args.output:
        raise InputError("give CLIP... -o OUT (the format by --format or the output's suffix), or --list",
                         "clips")
    fmt = find(args.format, args.output)
    clips = [read_clip(p) for p in args.clips]
    if fmt.name == "glb":
        return _export_glb(args, clips, export)
    if len(clips) != 1:
        raise InputError(f"a {fmt.name} file holds one clip; give one", "clips")
    visemes = load_visemes(None)
    tags = read_tags(args.tags, visemes) if args.tags else None
    export(fmt.name, clips[0], args.output, strict=args.strict, warn=print_loss, fps=args.fps, tags=tags,
           visemes=visemes, audio_name=args.audio, wav=args.audio, size="1280x720", node=args.node)
    return 0


def _export_glb(args, clips: list, export) -> int:
    """Clips into a character file, one animation each (our head, or the user's avatar)."""
    if not args.character:
        raise InputError("--character head.glb is needed for a glb (make one with `lipsync character`, "
                         "or give your avatar)", "--character")
    retarget = avatar_retarget(args)
    names = [Path(p).name.split(".")[0] for p in args.clips]
    summary = export("glb", clips[0], args.output, clips=list(zip(names, clips, strict=True)),
                     character=args.character, retarget=retarget, fps=args.fps,
                     audio_name=args.audio)["summary"]
    for c in (summary or {}).get("clips", []):
        print(f"{c['name']}: {c['frames']} frames into nodes {summary['nodes']} ({summary['convention']}, "
              f"{summary['retarget']}); residual median {c['residual_median']:.3f}, "
              f"max {c['residual_max']:.3f}", file=sys.stderr)
    return 0


def cmd_render(args) -> int:
    from stimuli.heads import build_head, check_kind  # off start-up: 17 ms
    from stimuli.video import EncodeError, parse_size, render_video  # off start-up: 92 ms

    clip = read_clip(args.clip)
    other = read_clip(args.compare) if args.compare else None
    if not Path(args.audio).exists():
        raise InputError("audio file not found", args.audio)
    size = parse_size(args.size)
    retarget = avatar_retarget(args)
    notes: list[str] = []
    head = None if args.character else build_head(check_kind(args.kind, "--kind"))
    try:
        with progress(f"render {Path(args.output).name}") as bar:
            n = render_video(clip, args.audio, args.output, size, args.fps, other,
                             progress=bar, msaa=args.msaa, crf=args.crf, view=args.view, character=head,
                             avatar=args.character, retarget=retarget, notes=notes)
    except EncodeError as e:
        return fail("render", str(e))
    print(f"{args.output}: {n} frames at {args.fps:g} fps", file=sys.stderr)
    for note in notes:
        print(f"lipsync render: note: {note}", file=sys.stderr)
    return 0


def cmd_stimuli_build(args) -> int:
    from stimuli.build import build_set  # off start-up: 82 ms

    with progress("stimuli") as bar:
        m = build_set(args.spec, args.output, force=args.force, render=not args.no_video, size=args.size,
                      progress=bar)
    for w in m["_warnings"]:
        print(f"lipsync stimuli build: warning: {w}", file=sys.stderr)
    print(f"{args.output}: {len(m['phrases'])} phrases x {len(m['methods'])} methods; built "
          f"{m['_built']} files, {m['_skipped']} up to date", file=sys.stderr)
    return 0


def cmd_stimuli_check(args) -> int:
    from stimuli.build import check_set  # off start-up: 70 ms

    problems = check_set(args.folder)
    if problems:
        for p in problems:
            print(f"lipsync stimuli check: {p}", file=sys.stderr)
        return 2
    print(f"{args.folder}: every file matches the manifest")
    return 0


def cmd_batch(args) -> int:
    from stimuli.batch.run import run_batch  # off start-up: 136 ms

    if args.jobs is not None and args.jobs < 1:
        raise InputError(f"expected at least 1 job, got {args.jobs}", "--jobs")
    if args.calibrate:
        return _calibrate(args)
    try:
        with progress("batch", quiet=True if args.quiet else None) as bar, stopped_by_signals():
            outcomes = run_batch(args.manifest, args.output, args.jobs, args.scheduler, args.force, bar)
    except KeyboardInterrupt as e:
        print(f"lipsync batch: interrupted; finished lines are kept in {args.output}/, run the same "
              "command again to resume", file=sys.stderr)
        return 128 + getattr(e, "signum", 2)
    ok = sum(o.status == "ok" for o in outcomes)
    fresh = sum(o.status == "up to date" for o in outcomes)
    failed = [o for o in outcomes if o.status == "failed"]
    flagged = sum(bool(o.flags) for o in outcomes if o.status != "failed")
    print(f"{len(outcomes)} lines: {ok} made, {fresh} up to date, {len(failed)} failed, {flagged} with "
          f"QA flags; wrote {args.output}/report.csv and report.html", file=sys.stderr)
    for o in failed:
        print(f"  failed {o.line.id} (manifest line {o.line.row}): {o.reason}", file=sys.stderr)
    return 1 if failed else 0


class Stopped(KeyboardInterrupt):
    """SIGTERM or SIGHUP, handled as Ctrl-C is: the run stops, its workers with it."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


@contextlib.contextmanager
def stopped_by_signals():
    """Within: SIGTERM and SIGHUP raise `Stopped` (a `kill PID` or a closed terminal ends the
    batch as Ctrl-C does, workers and all); the old handlers come back after."""
    def stop(signum, _frame):
        raise Stopped(signum)

    old = {s: signal.signal(s, stop) for s in (signal.SIGTERM, signal.SIGHUP)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _calibrate(args) -> int:
    """`lipsync batch --calibrate`: the speakers' suggested min_confidence, printed and written."""
    from lipsync_core.speech.calibration import hundredths  # off start-up: 130 ms
    from stimuli.batch.calibrate import calibrate, write_calibration

    try:
        with progress("calibrate", quiet=True if args.quiet else None) as bar:
            speakers, skipped = calibrate(args.manifest, args.jobs, args.scheduler, bar)
    except KeyboardInterrupt:
        print("lipsync batch --calibrate: interrupted; nothing written", file=sys.stderr)
        return 130
    if not speakers:
        print(f"lipsync batch --calibrate: {args.manifest} has no recordings to align (lines with an "
              "audio column and no hand-corrected tags); nothing written", file=sys.stderr)
        return 1
    write_calibration(args.output, speakers, skipped, Path(args.manifest).name)
    print(f"{'speaker':20} {'lines':>5} {'refused':>7} {'lowest':>6} {'bound':>6} {'suggested':>9}")
    for who in speakers:
        s = who.suggestion
        name = who.name or "(no speaker)"
        if s is None:
            print(f"{name[:20]:20} {len(who.known):5d} {len(who.refused):7d}  no suggestion: {who.problem}")
            continue
        print(f"{name[:20]:20} {s.lines:5d} {len(who.refused):7d} {hundredths(s.lowest):6.2f} "
              f"{hundredths(s.bound):6.2f} "
              f"{s.min_confidence:9.2f}" + (f"  (the default refuses {s.refused_by_default} of these "
                                             "known-good lines: wrong transcripts pass more easily)"
                                             if s.refused_by_default else ""))
    for who in speakers:
        for line, why in who.refused:
            print(f"lipsync batch --calibrate: {line.id} (manifest line {line.row}) is refused whatever "
                  f"the setting: {why}", file=sys.stderr)
    if skipped:
        print(f"lipsync batch --calibrate: {len(skipped)} lines not used (see calibration.csv)",
              file=sys.stderr)
    print(f"wrote {args.output}/calibration.toml (copy its tables into the defaults file) and "
          "calibration.csv", file=sys.stderr)
    return 0 if all(who.suggestion for who in speakers) else 1


def register(commands) -> None:
    """Add this part's commands, each with its options (one function per command)."""
    for add in (_register_character,
                _register_character_inspect,
                _register_character_sample,
                _register_visemes_sheet,
                _register_export,
                _register_render,
                _register_batch,
                _register_stimuli):
        add(commands)


def _add_kind(p) -> None:
    p.add_argument("--kind", default="human", metavar="KIND",
                   help="our head: human (MakeHuman's CC0 head with our rig; the default) or cartoon")


def _register_character(commands) -> None:
    p = commands.add("character", "write the character (glTF 2.0 binary with morph targets)", cmd_character)
    _add_kind(p)
    p.add_argument("-o", "--output", required=True, help="head.glb")


def _register_character_inspect(commands) -> None:
    p = commands.add_verb(("character", "inspect"), "an avatar (glTF/GLB/VRM): meshes, morph targets, "
                          "face conventions and what each can show; exit 2 if none", cmd_character_inspect)
    p.add_argument("avatar", help="AVATAR.glb, .vrm or .gltf")
    p.add_argument("--json", action="store_true", help="the report as JSON")
    p.add_argument("--no-validate", action="store_true", help="skip the Khronos glTF-Validator")


def _register_character_sample(commands) -> None:
    p = commands.add_verb(("character", "sample"), "our head as an avatar in one convention (arkit, "
                          "oculus, vrm1, vrm0, or arkit+oculus as Ready Player Me carries both), to try "
                          "a pipeline on", cmd_character_sample)
    p.add_argument("convention", choices=("arkit", "oculus", "vrm1", "vrm0", "arkit+oculus"))
    p.add_argument("--skinned", action="store_true", help="skinned (one joint, centimetres, Z up, a "
                                                          "bind pose far from identity) and textured")
    p.add_argument("--torso", action="store_true", help="with a torso under the head (a bust)")
    _add_kind(p)
    p.add_argument("-o", "--output", required=True, help="AVATAR.glb or .vrm")


def _register_visemes_sheet(commands) -> None:
    p = commands.add("visemes-sheet", "contact sheet of every viseme's full pose", cmd_visemes_sheet)
    p.add_argument("--visemes")
    p.add_argument("--side", action="store_true", help="add a three-quarter close-up beside each front view")
    _add_kind(p)
    p.add_argument("-o", "--output", required=True, help="PNG path")


def _register_export(commands) -> None:
    p = commands.add("export", "clips -> any format of the exporters' table (--list): a character "
                               "glb with one animation per clip, Live Link Face CSV, mouth cues, ...",
                     cmd_export)
    p.add_argument("clips", nargs="*")
    p.add_argument("--format", help="a format of the table (default: by the output's suffix)")
    p.add_argument("--list", action="store_true", help="print the table of formats and exit")
    p.add_argument("--tags", help="the clip's tags: formats built on the sounds (mouth cues) need them")
    p.add_argument("--strict", action="store_true",
                   help="refuse a format that cannot show what the clip has (default: say it once)")
    p.add_argument("--character", help="the character glb (`lipsync character`) or your avatar "
                                       "(.glb/.vrm with ARKit, Oculus-viseme or VRM face shapes)")
    p.add_argument("--retarget", help="a lipsync.retarget TOML table: our blendshapes -> your "
                                      "avatar's morph targets (default: its convention's)")
    p.add_argument("--convention", choices=CONVENTION_NAMES, help=CONVENTION_HELP)
    p.add_argument("--audio", help="audio file to reference in each animation's extras")
    p.add_argument("--fps", type=float, default=60.0, help="frame rate of a Live Link CSV or of the "
                                                          "keys in an avatar")
    p.add_argument("--node", help="an engine animation's target node: the MeshInstance's path from the "
                                  "AnimationPlayer's root (godot3-tres; default head/face, our glb "
                                  "as Godot imports it)")
    p.add_argument("-o", "--output", help="anim.glb, livelink.csv, cues.rhubarb.tsv, ...")


def _register_render(commands) -> None:
    p = commands.add("render", "clip + audio -> mp4 (H.264 + AAC)", cmd_render)
    p.add_argument("clip")
    p.add_argument("--audio", required=True)
    p.add_argument("--compare", help="a second clip, rendered beside the first")
    p.add_argument("--size", default="1280x720")
    p.add_argument("--fps", type=float, default=30.0)
    p.add_argument("--msaa", type=int, choices=(0, 4), default=0,
                   help="4: multisampled edges, about half the speed on a CPU rasterizer (default 0)")
    p.add_argument("--view", default="face",
                   help="camera: face (default), mouth or three-quarter (stimuli/views.toml); on an avatar "
                        "the frame is sized from what its mouth targets move (face: the whole head, as ours)")
    p.add_argument("--character", help="your avatar (.glb/.vrm): rendered at its rest pose, the face "
                                       "framed from what its morph targets move (default: our head)")
    p.add_argument("--retarget", help="a lipsync.retarget table for --character (default: its convention's)")
    p.add_argument("--convention", choices=CONVENTION_NAMES, help=CONVENTION_HELP)
    _add_kind(p)
    p.add_argument("--crf", type=int, default=18, choices=range(0, 52), metavar="0-51",
                   help="H.264 constant quality, lower is better (default 18, visually lossless)")
    p.add_argument("-o", "--output", required=True)


def _register_batch(commands) -> None:
    p = commands.add("batch", "a manifest of dialogue lines -> tags, clips, exports and a QA report "
                              "for each (resumable; every core, or a Dask cluster)", cmd_batch)
    p.add_argument("manifest", help="CSV or JSON lines (id,text,audio,tags,language,method,velocity,"
                                    "character,exports,speaker,min_confidence,doubtful), or a folder of "
                                    "NAME.wav + NAME.txt")
    p.add_argument("-o", "--output", required=True, help="output folder (OUT/<id>/, report.csv, report.html)")
    p.add_argument("--jobs", type=int, help="local worker processes (default: the cores)")
    p.add_argument("--scheduler", help="a Dask scheduler, tcp://HOST:PORT: run the lines on its workers")
    p.add_argument("--force", action="store_true", help="redo every line, up to date or not")
    p.add_argument("--calibrate", action="store_true",
                   help="only align the manifest's recordings, taken as known to be right, and suggest "
                        "each speaker's min_confidence (OUT/calibration.toml)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")


def _register_stimuli(commands) -> None:
    p = commands.add("stimuli", "build or check the study's stimulus set")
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
