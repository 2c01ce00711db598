"""`lipsync batch --calibrate`: each speaker's ``min_confidence`` from recordings known to be right.

Every line of the manifest with a recording (English, no hand-corrected tags) is aligned at every
setting, on the same workers as a batch, and its `Alignment.passes_up_to` says where it would
start to be refused. Per speaker (the ``speaker`` column; lines without one form one group, which
``[batch]`` sets) `suggest_min_confidence` turns those values into a setting. Lines that other
checks refuse whatever the setting are listed and say nothing about it: a line known to be right
that they refuse needs a look (or ``doubtful = "keep"``). Writes ``OUT/calibration.csv`` (a row per
line) and ``OUT/calibration.toml`` (tables to copy into the manifest's defaults file).
"""

from __future__ import annotations

import csv
import io
import json
import os
import re
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

from lipsync_core.fileio import write_atomic
from lipsync_core.speech.calibration import (
    ENOUGH_LINES,
    MIN_LINES,
    Suggestion,
    hundredths,
    suggest_min_confidence,
)
from stimuli.batch.line import english
from stimuli.batch.manifest import Line, read_manifest
from stimuli.batch.run import DaskPool, LocalPool, line_job

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


@dataclass
class Speaker:
    """One speaker's lines: those that set the suggestion (with their `passes_up_to`), those
    refused whatever the setting (with why), the suggestion, or why there is none."""

    name: str | None
    known: list[tuple[Line, float]] = field(default_factory=list)
    refused: list[tuple[Line, str]] = field(default_factory=list)
    suggestion: Suggestion | None = None
    problem: str | None = None


def calibrate(manifest: str | Path, jobs: int | None = None, scheduler: str | None = None,
              progress: Callable[..., None] | None = None) -> tuple[list[Speaker], list[tuple[Line, str]]]:
    """Align every recorded line of ``manifest`` (taken as known to be right) at every setting and
    suggest each speaker's ``min_confidence``. Returns the speakers, in order of first line, and
    the lines not used (a bad row, no recording, hand-corrected tags, not English) with why."""
    lines, defaults, _ = read_manifest(manifest)
    skipped: list[tuple[Line, str]] = []
    todo = []
    for line in lines:
        if line.error:
            skipped.append((line, line.error))
        elif line.audio is None or line.tags is not None:
            skipped.append((line, "no recording to align" if line.audio is None else "hand-corrected tags"))
        elif not english(line.language):
            skipped.append((line, "recordings align in English only (pocketsphinx en-us)"))
        else:
            todo.append(line)
    by_id = {line.id: line for line in todo}
    speakers: dict[str | None, Speaker] = {}
    for line in todo:
        speakers.setdefault(line.speaker, Speaker(line.speaker))
    tick = progress or (lambda *a: None)
    tick(0, len(todo), "aligning")
    if todo:
        pool = DaskPool(scheduler) if scheduler else LocalPool(min(jobs or os.cpu_count() or 1, len(todo)))
        jobs_ = (replace(line_job(line, defaults), calibrate=True) for line in todo)
        for n, (job, res) in enumerate(pool.run(jobs_), 1):
            line = by_id[job.id]
            who = speakers[line.speaker]
            if res.status != "ok":
                who.refused.append((line, res.reason or "failed"))
            elif res.summary["refused_by"]:
                who.refused.append((line, "; ".join(res.summary["refused_by"])))
            else:
                who.known.append((line, res.summary["passes_up_to"]))
            tick(n, len(todo), "aligning")
    order = {line.id: i for i, line in enumerate(lines)}
    for who in speakers.values():
        who.known.sort(key=lambda kv: order[kv[0].id])
        who.refused.sort(key=lambda kv: order[kv[0].id])
        if len(who.known) < MIN_LINES:
            who.problem = (f"{len(who.known)} usable lines; a suggestion needs at least {MIN_LINES} "
                           f"(aim for {ENOUGH_LINES} or more)")
        else:
            who.suggestion = suggest_min_confidence([v for _, v in who.known],
                                                    default=float(defaults["min_confidence"]))
    skipped.sort(key=lambda kv: order[kv[0].id])
    return list(speakers.values()), skipped


def _toml_key(name: str) -> str:
    return name if _BARE_KEY.fullmatch(name) else json.dumps(name)


def calibration_toml(speakers: list[Speaker], manifest: str) -> str:
    """The suggestions as defaults-file tables (``[speakers.NAME]``; ``[batch]`` for the lines
    without a speaker), each with a comment saying what it rests on."""
    out = [f"# lipsync batch --calibrate {manifest}: min_confidence from recordings known to be right.",
           "# Copy these tables into the manifest's defaults file (MANIFEST.toml or batch.toml).", ""]
    for who in speakers:
        header = "[batch]" if who.name is None else f"[speakers.{_toml_key(who.name)}]"
        s = who.suggestion
        if s is None:
            out += [f"# {header}: no suggestion: {who.problem}", ""]
            continue
        note = (f"{s.lines} lines, lowest {hundredths(s.lowest):.2f}, "
                f"tolerance bound {hundredths(s.bound):.2f}"
                + (f"; the default refuses {s.refused_by_default} of them" if s.refused_by_default else "")
                + (f"; fewer than {ENOUGH_LINES} lines: a wide bound" if s.lines < ENOUGH_LINES else ""))
        out += [header, f"min_confidence = {s.min_confidence:.2f}  # {note}", ""]
    return "\n".join(out)


def calibration_csv(speakers: list[Speaker], skipped: list[tuple[Line, str]]) -> str:
    """A row per line: its speaker, `passes_up_to` (empty when not used) and why it was not used."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["id", "line", "speaker", "passes_up_to", "not_used"])
    rows = [(line, who.name, f"{v:.4f}", "") for who in speakers for line, v in who.known]
    rows += [(line, who.name, "", f"refused whatever the setting: {why}") for who in speakers
             for line, why in who.refused]
    rows += [(line, line.speaker, "", why) for line, why in skipped]
    for line, name, value, why in sorted(rows, key=lambda r: r[0].row):
        w.writerow([line.id, line.row, name or "", value, why])
    return buf.getvalue()


def write_calibration(out: str | Path, speakers: list[Speaker], skipped: list[tuple[Line, str]],
                      manifest: str) -> None:
    """``out``/calibration.toml and calibration.csv, each written whole or not at all."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_atomic(out / "calibration.csv", calibration_csv(speakers, skipped))
    write_atomic(out / "calibration.toml", calibration_toml(speakers, manifest))
