"""A phrase's own speed limit (``max_velocity = "auto"``), the paper's reading on the command line
(``--instants``), and one truth in every report (requirements apart, the limit named)."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import pytest

from lipsync_core.command import main
from lipsync_core.methods import SolverOptions, animate
from lipsync_core.methods.auto_velocity import STEP, lowest_keeping_limit, requirements_kept
from lipsync_core.speech.tts import say
from lipsync_core.visemes import default_visemes

VS = default_visemes()
PAPER = SolverOptions(velocity_mode="paper", spans=False)


@pytest.fixture(scope="module")
def line():
    return say("Please bring my brother a bowl of soup.").tags


def test_the_lowest_limit_that_keeps_every_requirement(line):
    limit = lowest_keeping_limit(line, "constraint", VS, PAPER)
    assert limit is not None and STEP < limit < 20
    kept = animate(line, "constraint", VS, replace(PAPER, max_velocity=limit))
    assert requirements_kept(kept, line, VS, spans=False)
    lower = animate(line, "constraint", VS, replace(PAPER, max_velocity=limit - STEP))
    assert not requirements_kept(lower, line, VS, spans=False)


def test_no_limit_found_and_no_pass(line):
    assert lowest_keeping_limit(line, "constraint", VS, PAPER, most=1.0) is None
    assert lowest_keeping_limit(line, "baseline", VS, PAPER) == math.inf


def test_the_stimulus_set_records_each_phrases_limit(stimuli_set):
    """paper.toml asks for "auto": every phrase's constraint clip carries its own limit, and the
    manifest says which."""
    manifest = json.loads((stimuli_set / "manifest.json").read_text())
    limits = []
    for ph in manifest["phrases"]:
        auto = ph["methods"]["constraint"]["auto_velocity"]
        clip = json.loads((stimuli_set / ph["methods"]["constraint"]["clip"]).read_text())
        used = set(clip["meta"]["options"]["max_velocity"].values())
        assert used == {auto["max_velocity"]}, (ph["id"], used, auto)
        assert "auto_velocity" not in ph["methods"]["baseline"]
        limits.append(auto["max_velocity"])
    assert len(set(limits)) > 1  # per phrase, not one limit for all
    fine = next(p for p in manifest["phrases"] if p["id"] == "fine")["methods"]["constraint"]
    # "Oh yeah, everything's fine." lost an F/V contact at 5/s; at its own limit it keeps both
    assert fine["rates"]["labiodental_tucked"]["hits"] == fine["rates"]["labiodental_tucked"]["tags"] == 2


def test_animate_instants_is_the_papers_reading(tmp_path, example_path, capsys):
    out = tmp_path / "c.json"
    assert main(["animate", str(example_path), "--instants", "--velocity-mode", "paper",
                 "--max-velocity", "5", "-o", str(out)]) == 0
    meta = json.loads(out.read_text())["meta"]
    assert meta["options"]["spans"] is False and meta["options"]["velocity_mode"] == "paper"
    err = capsys.readouterr().err
    assert "requirements (seals, contacts, openings)" in err


def test_the_demo_line_shows_the_interval_rates(tmp_path, capsys):
    assert main(["demo", "-o", str(tmp_path)]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    # the constraint method seals its one P/B/M within its sound, and every requirement holds
    assert first.startswith("constraint") and "P/B/M sealed 1/1" in first and "requirements met 4/4" in first
    m = json.loads((tmp_path / "nice_job.constraint.metrics.json").read_text())
    assert m["contacts"]["bilabial_sealed"]["held_half"]["hits"] == 1
    assert m["at_onset"]["bilabial_closure"]["tags"] == 1  # the onset figure, labelled as such
