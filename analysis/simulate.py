"""Simulated study exports: a generative model of participants, in the export's exact format.

Each participant has a personal standard (shifting every rating), a response to each method
(the constraint method better by ``effect`` scale points on average), a presence trait that makes
the constraint method look better to those who feel present, and TLX workload traits; each
phrase shifts every rating of it (the phrases are a sample of speech). Used by the tests (the
whole chain against independent computations), for planning a study's power (`analysis.power`
draws its ratings from the same `responses`), and as the model the mixed model recovers.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations
from pathlib import Path

import numpy as np
import pandas as pd

from study_app.contract import (
    aspects,
    contract,
    reversed_aspects,
    tlx_dimensions,
    vrux_components,
    write_tables,
)

PHRASES = ("secret", "fine", "believe")
METHODS = ("baseline", "constraint")
VRUX_ITEMS = 3  # items per component in the simulated questionnaire


@dataclass(frozen=True)
class Model:
    """The ratings' generative model, in scale points of a 7-point scale (0-6)."""

    effect: float = 0.8          # the constraint method's mean gain
    participant_sd: float = 0.8  # SD of the personal standards (random intercepts)
    noise_sd: float = 0.7        # SD of one rating around its participant, phrase and method
    phrase_sd: float = 0.3       # SD of the phrases' shifts
    presence_gain: float = 0.3   # the constraint method's extra gain per SD of presence

    @property
    def icc(self) -> float:
        """Share of a single rating's variance that is the participant's standard."""
        return self.participant_sd ** 2 / (self.participant_sd ** 2 + self.noise_sd ** 2)

    def with_icc(self, icc: float) -> Model:
        """The same model with the participant SD that gives ``icc`` (0 < icc < 1)."""
        from dataclasses import replace

        return replace(self, participant_sd=self.noise_sd * float(np.sqrt(icc / (1 - icc))))


def reversed_mask() -> np.ndarray:
    """Per aspect (the contract's order): True where a high rating means bad lip motion."""
    rev = set(reversed_aspects())
    return np.array([a in rev for a in aspects()])


def responses(rng: np.random.Generator, standard: np.ndarray, presence: np.ndarray, n_phrases: int,
              methods, model: Model, top: int = 6) -> np.ndarray:
    """Integer responses (0 .. ``top``) shaped (participants, phrases, methods, aspects), as
    answered (reversed aspects high when the lip motion looked bad)."""
    names = aspects()
    rev = reversed_mask()
    sync = np.array([0.8 if a == "sync" else 0.0 for a in names])
    constraint = np.array([1.0 if m == "constraint" else 0.0 for m in methods])
    phrase = rng.normal(0, model.phrase_sd, n_phrases)
    n = len(standard)
    latent = (3.2 + standard[:, None, None, None] + phrase[None, :, None, None]
              + (model.effect + model.presence_gain * presence[:, None, None, None])
              * constraint[None, None, :, None]
              + sync + rng.normal(0, model.noise_sd, (n, n_phrases, len(methods), len(names))))
    value = np.where(rev, top - latent, latent)
    return np.clip(np.round(value * top / 6), 0, top).astype(int)


def simulate(n: int = 30, seed: int = 0, effect: float = 0.8, methods=METHODS,
             phrases=PHRASES, scale_points: int = 7, model: Model | None = None) -> dict[str, pd.DataFrame]:
    """Tables of a complete study with ``n`` participants (all completed)."""
    from dataclasses import replace

    model = replace(model or Model(), effect=effect)
    rng = np.random.default_rng(seed)
    top = scale_points - 1
    pids = [f"P{i + 1:03d}" for i in range(n)]
    standard = rng.normal(0, model.participant_sd, n)
    presence = rng.normal(0, 1, n)
    emotion = 0.5 * presence + rng.normal(0, 0.85, n)
    names = ("practice", *phrases)
    resp = responses(rng, standard, presence, len(names), methods, model, top)

    participants, ratings = _trial_rows(rng, pids, resp, names, methods, phrases, scale_points)
    questionnaire = _vrux_rows(rng, pids, {"presence": presence, "emotion": emotion})
    tlx, pairs = _tlx_rows(rng, pids)
    comments = [{"participant_id": pids[0], "field": "lipsync", "text": "The second voice looked smoother."}]
    return {
        "participants": pd.DataFrame(participants), "ratings": pd.DataFrame(ratings),
        "questionnaire": pd.DataFrame(questionnaire), "tlx": pd.DataFrame(tlx),
        "tlx_pairs": pd.DataFrame(pairs), "comments": pd.DataFrame(comments),
    }


def _trial_rows(rng, pids: list[str], resp: np.ndarray, names: tuple, methods, phrases,
                scale_points: int) -> tuple[list[dict], list[dict]]:
    """participants.csv's rows and every trial's ratings, in each participant's random order."""
    top = scale_points - 1
    participants, ratings = [], []
    for k, pid in enumerate(pids):
        order_seed = int(rng.integers(0, 2**31))
        trials = [(ph, m) for ph in phrases for m in methods]
        order = [trials[i] for i in np.random.default_rng(order_seed).permutation(len(trials))]
        participants.append({
            "participant_id": pid, "age": int(rng.integers(19, 46)),
            "gender": str(rng.choice(["female", "male", "non-binary"], p=[0.47, 0.5, 0.03])),
            "daily_computer_use": int(rng.integers(3, 8)), "order_scheme": "random",
            "order_seed": order_seed,
            "order": ";".join(["practice"] + [f"{ph}/{m}" for ph, m in order]),
            "started_at": f"2026-12-01T{9 + k % 8:02d}:00:00Z",
            "finished_at": f"2026-12-01T{9 + k % 8:02d}:40:00Z", "completed": True, "mode": "vr"})
        for t, (ph, m) in enumerate([("practice", methods[0])] + order):
            row = resp[k, names.index(ph), list(methods).index(m)]
            for ai, a in enumerate(aspects()):
                r = int(row[ai])
                ratings.append({
                    "participant_id": pid, "trial_index": t, "phrase_id": ph, "method": m,
                    "aspect": a, "response": r, "scale_points": scale_points,
                    "percent": r / top * 100, "touched": True,
                    "replays": int(rng.poisson(1.2)), "trial_seconds": round(float(rng.uniform(15, 70)), 2),
                    "practice": ph == "practice", "mode": "vr"})
    return participants, ratings


def _vrux_rows(rng, pids: list[str], trait: dict[str, np.ndarray]) -> list[dict]:
    """The VR UX items: each component's level per participant (presence and emotion as drawn
    for the ratings, the others fresh), reverse-keyed last items."""
    n = len(pids)
    questionnaire = []
    for k, pid in enumerate(pids):
        for comp in vrux_components():
            level = trait.get(comp, rng.normal(0, 1, n))[k]
            for j in range(VRUX_ITEMS):
                reverse = j == VRUX_ITEMS - 1
                x = int(np.clip(np.round(4.6 + 1.1 * level + rng.normal(0, 0.8)), 1, 7))
                questionnaire.append({
                    "participant_id": pid, "instrument": "vrux", "component": comp,
                    "item_id": f"{comp}_{j + 1}", "response": 8 - x if reverse else x,
                    "scale_min": 1, "scale_max": 7, "reverse_keyed": reverse})
    return questionnaire


def _tlx_rows(rng, pids: list[str]) -> tuple[list[dict], list[dict]]:
    """NASA-TLX ratings and the 15 pairwise choices, from each dimension's importance."""
    dims = tlx_dimensions()
    importance = {"mental": 4.0, "physical": 0.7, "temporal": 1.9, "performance": 2.9,
                  "effort": 4.0, "frustration": 1.4}
    level = {"mental": 7.4, "physical": 1.1, "temporal": 1.4, "performance": 3.5, "effort": 6.2,
             "frustration": 1.4}
    tlx, pairs = [], []
    for pid in pids:
        imp = {d: importance[d] + rng.normal(0, 1.0) for d in dims}
        combos = list(combinations(dims, 2))
        rng.shuffle(combos)
        counts = dict.fromkeys(dims, 0)
        for i, (a, b) in enumerate(combos):
            if rng.random() < 0.5:
                a, b = b, a
            chosen = a if imp[a] + rng.normal(0, 0.5) > imp[b] else b
            counts[chosen] += 1
            pairs.append({"participant_id": pid, "pair_index": i, "left": a, "right": b,
                          "chosen": chosen})
        for d in dims:
            r = int(np.clip(np.round(level[d] + rng.normal(0, 2.5)), 0, 20))
            tlx.append({"participant_id": pid, "dimension": d, "rating": r, "weight": counts[d]})
    return tlx, pairs


def simulate_export(folder: str | Path, n: int = 30, seed: int = 0, effect: float = 0.8) -> None:
    """`simulate` and `study_app.contract.write_tables` in one step, with a manifest saying so."""
    tables = simulate(n, seed, effect)
    manifest = {"format": "lipsync.study-export", "version": contract()["version"],
                "generator": "lipsync analyze simulate",
                "seed": seed, "participants": n, "effect": effect, "methods": list(METHODS),
                "phrases": list(PHRASES), "protocol_sha256": None, "stimuli_sha256": None}
    write_tables(tables, folder, manifest)
