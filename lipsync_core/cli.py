"""The core's commands: tags -> clip, metrics, plots, viseme data, speech (align, say), importers.

Each is a thin edge over the library. The ``lipsync`` dispatcher (``lipsync_core.command``) finds
this module through the ``lipsync.commands`` entry point, as it finds every other part's.
"""

from __future__ import annotations

import sys
from importlib import resources
from pathlib import Path

from lipsync_core.cliargs import add_solver_options, solver_options
from lipsync_core.clip import read_clip, write_clip
from lipsync_core.errors import InputError
from lipsync_core.expressive import animate_expressive, look_at_angles, style_names
from lipsync_core.fileio import write_atomic, write_json
from lipsync_core.importers import FORMATS, import_file
from lipsync_core.methods import METHODS, SolverOptions, animate
from lipsync_core.metrics import clip_metrics, limit_words
from lipsync_core.speech.dtw import MAX_RATIO, align_dtw
from lipsync_core.speech.espeak import EspeakError, voices
from lipsync_core.speech.espeak import version as espeak_version
from lipsync_core.speech.transcript_rules import LIMIT
from lipsync_core.tags import read_tags, write_tags
from lipsync_core.visemes import load_visemes

TITLE = "core (lipsync_core): tags, clips, speech, metrics"
ORDER = 10
#: The commands `register` adds (`lipsync_core.entry` runs these without looking for the
#: other parts: finding them costs a one-line `lipsync align` a tenth of a second).
COMMANDS = ("animate", "metrics", "plot", "visemes", "say", "align", "import", "demo")
EXAMPLE_TAGS = "data/examples/nice_job.tags.json"


def versions() -> dict[str, str | None]:
    """The speech engines the core runs."""
    from importlib import metadata

    from lipsync_core.speech.festival import version as festival_version  # off start-up: 12 ms

    try:
        sphinx = metadata.version("pocketsphinx")
    except metadata.PackageNotFoundError:
        sphinx = None
    try:
        espeak = espeak_version()
    except Exception:  # noqa: BLE001 - a missing library is reported, not raised
        espeak = None
    return {"pocketsphinx": sphinx, "espeak-ng": espeak, "festival": festival_version()}


def _expressive_clip(args, tags, visemes):
    """`lipsync animate --expressive`: the expressive layer over the method."""
    if args.style is not None and args.style not in style_names():
        raise InputError(f"unknown style {args.style!r} (expected one of {', '.join(style_names())})",
                         "--style")
    audio = sr = None
    if args.audio:
        from lipsync_core.speech.audio import read_audio, to_mono  # off start-up: 13 ms

        data, rate = read_audio(args.audio)
        audio, sr = to_mono(data, rate, 16000), 16000
        if len(audio) / sr < tags.times[-1] - 0.05:
            raise InputError(f"the audio ({len(audio) / sr:.2f} s) ends before the last tag "
                             f"({tags.times[-1]:.2f} s): not this line's recording?", args.audio)
    try:
        listener = look_at_angles(args.look_at)
    except ValueError as e:
        raise InputError(str(e), "--look-at") from None
    return animate_expressive(tags, args.method, visemes, solver_options(args), audio, sr,
                              args.style, args.seed, listener)


def _point(text: str) -> tuple[float, float, float]:
    import argparse

    try:
        x, y, z = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y,Z in metres, got {text!r}") from None
    return x, y, z


def cmd_animate(args) -> int:
    visemes = load_visemes(args.visemes)
    tags = read_tags(args.tags, visemes)
    for flag in ("audio", "style", "seed"):
        if getattr(args, flag) is not None and not args.expressive:
            raise InputError("applies with --expressive only", f"--{flag}")
    if args.expressive:
        if args.seed is None:
            args.seed = 0
        clip = _expressive_clip(args, tags, visemes)
    else:
        clip = animate(tags, args.method, visemes, solver_options(args))
    clip.meta["tags_file"] = str(args.tags)
    write_clip(args.output, clip, fps=args.fps, weights=args.weights)
    cons = clip.meta.get("constraints")
    if cons and not args.quiet:
        req, others = cons["requirements"], cons["others"]
        limited = clip.meta.get("velocity", {}).get("mode", "off") != "off"
        state = "all met" if cons["all_met"] else (
            f"requirements (seals, contacts, openings) {req['met']}/{req['checked']} met, other "
            f"constraints {others['met']}/{others['checked']} ("
            + ("traded by the --max-velocity limit" if limited else "not met")
            + "; the first ten, with viseme, parameter and time, are in the clip's "
            "meta.constraints.violations)")
        print(f"{args.output}: {args.method}, {clip.key_count} keys, "
              f"{cons['checked']} viseme constraints checked, {state}, "
              f"velocity pass moved {clip.meta['velocity']['keys_moved']} keys"
              + (f", limit exceeded on {len(clip.meta['velocity']['exceeded'])} spans to keep contacts"
                 if clip.meta["velocity"].get("exceeded") else ""), file=sys.stderr)
    return 0


def _expression_lines(e: dict | None) -> list[str]:
    if not e:
        return []
    fmt = lambda x, f: "n/a" if x is None else format(x, f)  # noqa: E731
    b = e.get("blinks", {})
    lines = [f"blinks               {b.get('count', 0)} ({fmt(b.get('per_minute'), '.1f')}/min, "
             f"mean {fmt(b.get('mean_duration'), '.3f')} s)",
             "head range           " + ", ".join(f"{k.split('_')[1]} {v:.1f} deg"
                                                   for k, v in e.get("head_range", {}).items())]
    if "nod_accent_r" in e:
        lines.append(f"voice                nod vs accent r = {fmt(e['nod_accent_r'], '.2f')}, "
                     f"jaw vs loudness r = {fmt(e['jaw_loudness_r'], '.2f')}")
    return lines


def _share(r: dict) -> str:
    """A contact's rate and how long it was held: 'hits/tags (rate), shut a median s of each
    sound, h held over half'."""
    if r["rate"] is None:
        return "n/a"
    return (f"{r['hits']}/{r['tags']} ({r['rate']:.0%}), held a median {r['median_share']:.0%} of "
            f"each sound, {r['held_half']['hits']}/{r['tags']} over half")


def _metrics_table(m: dict) -> str:
    c, iv, onset = m["constraints"], m["contacts"], m["at_onset"]
    rate = lambda r: "n/a" if r["rate"] is None else f"{r['hits']}/{r['tags']} ({r['rate']:.0%})"  # noqa: E731
    req, oth = c["requirements"], c["others"]
    lines = [
        f"method               {m['method']}",
        f"requirements met     {req['met']}/{req['checked']} (seals, lip-teeth contacts, openings, over "
        f"their spans; {limit_words(c)})",
        f"other constraints    {oth['met']}/{oth['checked']} over their spans (max violation "
        f"{c['max_violation']:.4f}; a velocity limit may trade these)",
        f"P/B/M sealed         {_share(iv['bilabial_sealed'])}",
        f"F/V tucked           {_share(iv['labiodental_tucked'])}",
        f"vowels               sealed at midpoint {rate(iv['vowel_sealed_midpoint'])}, open over the "
        f"nucleus {rate(iv['vowel_open_nucleus'])}",
        f"at the tags' onsets  constraints {onset['constraints']['met']}/{onset['constraints']['checked']}, "
        f"bilabial closure {rate(onset['bilabial_closure'])}, labiodental contact "
        f"{rate(onset['labiodental_contact'])} (the paper's instants)",
    ]
    lines += [
        *_expression_lines(m.get("expression")),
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
    visemes = load_visemes(args.visemes)
    tags = read_tags(args.tags, visemes)
    clip = read_clip(args.clip)
    m = clip_metrics(clip, tags, visemes)
    m["clip_file"] = str(args.clip)
    if clip.expression_channels:
        from lipsync_core.expressive.measures import expression_metrics  # off start-up: 39 ms

        nuc = None
        if args.audio:
            from lipsync_core.expressive.prosody import analyse, nuclei  # off start-up: 19 ms
            from lipsync_core.speech.audio import read_audio, to_mono

            data, rate = read_audio(args.audio)
            nuc = nuclei(tags, analyse(to_mono(data, rate, 16000), 16000), visemes)
        m["expression"] = expression_metrics(clip, nuc, tags)
    elif args.audio:
        raise InputError("the clip has no expression channels (animate it with --expressive)",
                         "--audio")
    out = args.output or Path(args.clip).with_suffix(".metrics.json")
    write_json(out, m)
    print(_metrics_table(m))
    return 0


def cmd_plot(args) -> int:
    from lipsync_core.plot import figure_png, plot_curves  # off start-up: 547 ms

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
    from lipsync_core.plot import figure_png, plot_curves  # off start-up: 600 ms

    out = Path(args.output)
    src = resources.files("lipsync_core").joinpath(EXAMPLE_TAGS)
    tags_path = out / "nice_job.tags.json"
    write_atomic(tags_path, src.read_text(encoding="utf-8"))
    tags = read_tags(tags_path)
    opts = SolverOptions(max_velocity=args.max_velocity)
    clips, first = [], None
    for method in METHODS:
        clip = animate(tags, method, options=opts)
        write_clip(out / f"nice_job.{method}.json", clip)
        write_clip(out / f"nice_job.{method}.csv", clip, fps=60, weights=True)
        m = clip_metrics(clip, tags)
        write_json(out / f"nice_job.{method}.metrics.json", m)
        clips.append(clip)
        c, bil = m["constraints"], m["contacts"]["bilabial_sealed"]
        first = first or c
        print(f"{method:10} keys {m['key_count']:4d}  requirements met {c['requirements']['met']}/"
              f"{c['requirements']['checked']}  other constraints {c['others']['met']:2d}/"
              f"{c['others']['checked']}  P/B/M sealed {bil['hits']}/{bil['tags']} (held "
              f"{bil['median_share']:.0%})  peak velocity {m['peak_velocity']:5.2f}/s  "
              f"C1 {'yes' if m['c1'] else 'no'}")
    write_atomic(out / "nice_job.curves.png", figure_png(plot_curves(clips, tags)))
    print(f"(P/B/M sealed: within each sound, held: the median share of it; the constraint method "
          f"trades other constraints, never requirements, in its {limit_words(first)})")
    print(f"wrote clips, CSVs, metrics and nice_job.curves.png to {out}/")
    return 0


def cmd_say(args) -> int:
    from lipsync_core.speech.audio import write_wav  # off start-up: 30 ms
    from lipsync_core.speech.tts import say

    if args.engine == "festival":
        for flag, value in (("--speed", args.speed), ("--pitch", args.pitch)):
            if value is not None:
                raise InputError("applies to --engine espeak only (a Festival voice keeps its own "
                                 "pace and pitch)", flag)
    if not 8000 <= args.rate <= 192000:
        raise InputError(f"expected a sample rate from 8000 to 192000 Hz, got {args.rate}", "--rate")
    try:
        speech = say(args.text, voice=args.voice, rate=160 if args.speed is None else args.speed,
                     pitch=50 if args.pitch is None else args.pitch, sample_rate=args.rate,
                     visemes=load_visemes(args.visemes), engine=args.engine)
    except EspeakError as e:
        listed = f" (espeak-ng's voices: {', '.join(voices())})" if "unknown" in str(e) else ""
        raise InputError(f"{e}{listed}", "--voice" if listed else "espeak-ng") from None
    if speech.unknown:
        print(f"lipsync say: warning: espeak phonemes without a viseme mapping (taken as a neutral "
              f"vowel): {' '.join(sorted(set(speech.unknown)))}", file=sys.stderr)
    write_wav(args.output, speech.audio, speech.sample_rate)
    if args.tags:
        write_tags(args.tags, speech.tags)
    return 0


def cmd_align(args) -> int:
    if not 0.0 <= args.min_confidence <= 1.0:
        raise InputError(f"must be from 0 to 1, got {args.min_confidence:g}", "--min-confidence")
    if args.text is None and args.text_file is None:
        from lipsync_core.speech.recognize import recognize_file  # off start-up: 46 ms

        result = recognize_file(args.audio, load_visemes(args.visemes))
        write_tags(args.output, result.tags)
        return 0
    if args.text_file:
        try:
            text = Path(args.text_file).read_text(encoding="utf-8")
        except OSError as e:
            raise InputError(f"cannot read transcript ({e.strerror})", args.text_file) from None
    else:
        text = args.text
    if args.lang and not args.lang.lower().startswith("en"):
        return _align_other_language(args, text)
    if args.max_ratio is not None:
        raise InputError("applies to --lang other than English (DTW); English is aligned by "
                         "pocketsphinx (--min-confidence)", "--max-ratio")
    dictionary = None
    if args.dict:
        from lipsync_core.speech.align import parse_dictionary  # off start-up: 72 ms

        try:
            dictionary = parse_dictionary(Path(args.dict).read_text(encoding="utf-8"), args.dict)
        except OSError as e:
            raise InputError(f"cannot read dictionary ({e.strerror})", args.dict) from None
    from lipsync_core.speech.audio import read_audio, speech_input  # off start-up: 25 ms
    from lipsync_core.speech.phoneloop import start_phone_loop

    samples, sr = read_audio(args.audio)
    x = speech_input(samples, sr)
    # The free phone decode is the command's longest step: begun before the aligner is even
    # imported, it runs beside the imports and the set-up as well as the search.
    loop = start_phone_loop(x)
    try:
        from lipsync_core.speech.align import align  # off start-up: 72 ms

        # the recording itself, not x: the checks ask where its band ended before the fill
        result = align(samples, sr, text, dictionary, load_visemes(args.visemes), source=args.audio,
                       min_confidence=args.min_confidence, force=args.force, loop=loop)
    finally:
        loop.cancel()
    if result.oov:
        listed = ", ".join(f"{w} ({p})" for w, p in result.oov.items())
        print(f"lipsync align: warning: not in the dictionary, pronounced by espeak-ng rules: {listed}"
              " (add a --dict entry to override)", file=sys.stderr)
    for problem in result.flagged:
        print(f"lipsync align: warning (kept by --force): {problem}", file=sys.stderr)
    write_tags(args.output, result.tags)
    return 0


def _align_other_language(args, text: str) -> int:
    """`align --lang` for a language other than English: DTW against espeak-ng's rendering."""
    from lipsync_core.speech.audio import read_audio, to_mono  # off start-up: 16 ms

    if args.dict:
        raise InputError("pronunciations apply to English (pocketsphinx) only", "--dict")
    samples, sr = read_audio(args.audio)
    samples = to_mono(samples, sr)
    max_ratio = MAX_RATIO if args.max_ratio is None else args.max_ratio
    try:
        result = align_dtw(samples, 16000, text, args.lang, load_visemes(args.visemes), max_ratio, args.force)
    except EspeakError as e:
        raise InputError(f"{e} (espeak-ng's voices: {', '.join(voices())})", "--lang") from None
    if result.ratio > max_ratio:
        print(f"lipsync align: warning (kept by --force): the recording fits the transcript's rendering "
              f"hardly better than backwards (ratio {result.ratio:.2f})", file=sys.stderr)
    write_tags(args.output, result.tags)
    return 0


def cmd_import(args) -> int:
    tags = import_file(args.file, args.format, load_visemes(args.visemes), args.tier)
    write_tags(args.output, tags)
    return 0


def register(commands) -> None:
    """Add this part's commands, each with its options (one function per command)."""
    for add in (_register_animate,
                _register_metrics,
                _register_plot,
                _register_visemes,
                _register_say,
                _register_align,
                _register_import,
                _register_demo):
        add(commands)


def _register_animate(commands) -> None:
    p = commands.add("animate", "tags -> clip (JSON curves or sampled CSV)", cmd_animate)
    p.add_argument("tags", help="lipsync.tags JSON or time,viseme CSV")
    p.add_argument("--method", choices=METHODS, default="constraint")
    add_solver_options(p)
    p.add_argument("--visemes", help="viseme definitions (default: the bundled visemes.toml)")
    p.add_argument("--fps", type=float, default=60.0, help="frame rate of CSV output")
    p.add_argument("--weights", action="store_true", help="CSV: add blendshape weight columns")
    p.add_argument("--expressive", action="store_true",
                   help="add the face around the lips: effort from the style and the voice, "
                        "brows, head, blinks, gaze, the tags' emotions (rig version 2 channels)")
    p.add_argument("--audio", help="with --expressive: the line's recording (loudness and pitch "
                                   "drive effort, nods and brow raises)")
    p.add_argument("--style", help="with --expressive: mumbled, relaxed, neutral, natural "
                                   "(default), emphatic, over-articulated")
    p.add_argument("--seed", type=int, help="with --expressive: the seed of its random parts "
                                            "(default 0)")
    p.add_argument("--look-at", type=_point, default=(0.0, 0.0, 1.0), metavar="X,Y,Z",
                   help="with --expressive: where the listener is, m from between the "
                        "character's eyes (x to its left, y up, z forward; default 0,0,1)")
    p.add_argument("-q", "--quiet", action="store_true")
    p.add_argument("-o", "--output", required=True, help="OUT.json (curves) or OUT.csv (sampled)")


def _register_metrics(commands) -> None:
    p = commands.add("metrics", "objective metrics of a clip against its tags", cmd_metrics)
    p.add_argument("clip")
    p.add_argument("--tags", required=True)
    p.add_argument("--visemes")
    p.add_argument("--audio", help="an expressive clip's recording: nods against accents, jaw "
                                   "against loudness")
    p.add_argument("-o", "--output", help="JSON path (default CLIP.metrics.json)")


def _register_plot(commands) -> None:
    p = commands.add("plot", "plot clips' curves with the tags marked", cmd_plot)
    p.add_argument("clips", nargs="+")
    p.add_argument("--tags")
    p.add_argument("--visemes")
    p.add_argument("-o", "--output", required=True, help="PNG path")


def _register_visemes(commands) -> None:
    p = commands.add("visemes", "validate and list viseme definitions", cmd_visemes)
    p.add_argument("file", nargs="?", help="visemes TOML (default: the bundled one)")


def _register_say(commands) -> None:
    p = commands.add("say", "text -> speech WAV (espeak-ng or Festival) and its exact tags", cmd_say)
    p.add_argument("text")
    p.add_argument("-o", "--output", required=True, help="WAV path (16-bit mono)")
    p.add_argument("--tags", help="tags JSON path")
    p.add_argument("--engine", choices=["espeak", "festival"], default="espeak",
                   help="espeak-ng (formant, robotic) or Festival (slt: HTS, trained on a human "
                        "speaker; default %(default)s)")
    p.add_argument("--voice", help="espeak-ng voice, any language it speaks (default en-us; fr, de, "
                                   "es, ...: visemes from its IPA), or Festival voice: slt, kal or an "
                                   "installed one's name (default slt)")
    p.add_argument("--speed", type=int, help="espeak only: words per minute (default 160)")
    p.add_argument("--pitch", type=int, help="espeak only: 0-100 (default 50)")
    p.add_argument("--rate", type=int, default=16000, help="sample rate, Hz (default %(default)s)")
    p.add_argument("--visemes")


def _register_align(commands) -> None:
    p = commands.add("align", "audio [+ transcript] -> tags (pocketsphinx forced alignment, or "
                     "phone recognition without a transcript)", cmd_align)
    p.add_argument("audio", help="WAV, FLAC or OGG, any rate and channel count")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--text", help="the transcript (without it: phone recognition)")
    src.add_argument("--text-file")
    p.add_argument("--dict", help="extra pronunciations, CMU format: WORD PH PH ...")
    p.add_argument("--min-confidence", type=float, default=LIMIT["min_confidence"],
                   help="refuse a transcript whose words' mean confidence is under this, 0-1 "
                        "(default %(default)s), and a line of one or two words whose fit scored "
                        "against every senone is under its square")
    p.add_argument("--force", action="store_true",
                   help="keep an alignment the checks doubt, with a warning per finding")
    p.add_argument("--lang", help="the recording's language, an espeak-ng voice (default English, "
                                  "pocketsphinx): fr, de, es, ... align by DTW against espeak-ng's "
                                  "rendering of the transcript")
    p.add_argument("--max-ratio", type=float,
                   help="--lang other than English: refuse a match fitting the rendering in order "
                        "no better than this share of backwards (default 0.95)")
    p.add_argument("--visemes")
    p.add_argument("-o", "--output", required=True)


def _register_import(commands) -> None:
    p = commands.add("import", "TextGrid / Rhubarb / Audacity / CSV timing -> tags", cmd_import)
    p.add_argument("file")
    p.add_argument("--format", choices=FORMATS, required=True)
    p.add_argument("--tier", help="TextGrid tier holding the phones (default: 'phones')")
    p.add_argument("--visemes")
    p.add_argument("-o", "--output", required=True)


def _register_demo(commands) -> None:
    p = commands.add("demo", "animate the bundled example with every method", cmd_demo)
    p.add_argument("-o", "--output", default="demo-out")
    p.add_argument("--max-velocity", type=float, default=5.0)
