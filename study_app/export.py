"""The study export (study_app/contract.toml) from the SQLite store: the analysis's input."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from study_app.contract import contract, write_tables
from study_app.sessions import Study, participant_mode


def export_tables(study: Study) -> dict[str, pd.DataFrame]:
    """Every table of the contract, built from the stored submissions; each participant's
    answers laid out and scored by the protocol they were given (recorded in the store)."""
    rows: dict[str, list[dict]] = {k: [] for k in ("participants", "ratings", "questionnaire", "tlx",
                                                   "tlx_pairs", "comments")}
    for p in study.store.query("SELECT * FROM participants ORDER BY enrolment_index"):
        p = dict(p)
        pid = p["participant_id"]
        proto = study.protocol_of(p)
        done = study.store.done_units(pid)
        units = study.units(p)
        order = json.loads(p["trial_order"])
        rows["participants"].append(_participant_row(p, proto, done, units, order))
        for u in units:
            a = done.get(u.name)
            if a is not None:
                _answer_rows(rows, study, pid, proto, order, u, a)
        chosen = [r["chosen"] for r in rows["tlx_pairs"] if r["participant_id"] == pid]
        counts = pd.Series(chosen).value_counts()
        for row in rows["tlx"]:
            if row["participant_id"] == pid:
                row["weight"] = int(counts.get(row["dimension"], 0))
    spec = contract()["tables"]
    frames = {
        "events": [dict(r) for r in study.store.query("SELECT * FROM events ORDER BY rowid")],
        "poses": [dict(r) for r in study.store.query("SELECT * FROM poses ORDER BY rowid")],
        **rows,
    }
    return {k: pd.DataFrame(frames[k], columns=[c for c, _ in spec[k]["columns"]])
            for k in ("events", "poses", "participants", "ratings", "questionnaire", "tlx", "tlx_pairs",
                      "comments")}


def _participant_row(p: dict, proto, done: dict, units, order: list) -> dict:
    """participants.csv's row: demographics, the trial order, completion, mode, protocol."""
    demo = done.get("demographics", {}).get("answers", {})
    modes = {a.get("mode") for u, a in done.items() if u.startswith("trial:")}
    return {
        "participant_id": p["participant_id"],
        "age": demo.get("age"),
        "gender": demo.get("gender"),
        "daily_computer_use": demo.get("daily_computer_use"),
        "order_scheme": p["order_scheme"],
        "order_seed": p["order_seed"],
        "order": ";".join(f"{ph}/{m}" for ph, m in order),
        "started_at": p["started_at"],
        "finished_at": p["finished_at"],
        "completed": all(u.name in done for u in units),
        "mode": participant_mode(modes),
        "protocol_sha256": proto.sha256,
    }


def _answer_rows(rows: dict[str, list[dict]], study: Study, pid: str, proto, order: list, u, a: dict) -> None:
    """The rows one answered unit adds: a trial's ratings, the VR UX items, the TLX ratings and
    pairs (weights filled in once all pairs are read), the comments."""
    if u.kind == "trial":
        index = u.payload["trial_index"]
        practice = index < 0
        phrase, method = (proto.practice, "practice") if practice else order[index]
        top = proto.scale_points - 1
        for aspect, r in a["ratings"].items():
            rows["ratings"].append({
                "participant_id": pid, "trial_index": index, "phrase_id": phrase,
                "method": method if not practice else (study.conditions[0][1]),
                "aspect": aspect, "response": r["value"], "scale_points": proto.scale_points,
                "percent": r["value"] / top * 100, "touched": r["touched"],
                "replays": a.get("replays", 0), "trial_seconds": a.get("trial_seconds", 0.0),
                "practice": practice, "mode": a.get("mode"),
            })
    elif u.name == "vrux":
        vrux = proto.questionnaires.get("vrux", {})
        items = {it["id"]: it for it in vrux.get("items", [])}
        scale = vrux.get("scale", {"min": 1, "max": 7})
        for item, v in a["answers"].items():
            it = items[item]
            rows["questionnaire"].append({
                "participant_id": pid, "instrument": "vrux", "component": it["component"],
                "item_id": item, "response": v, "scale_min": scale["min"], "scale_max": scale["max"],
                "reverse_keyed": it["reverse"], "wording": a.get("wording", {}).get(item),
            })
    elif u.name == "tlx_ratings":
        rows["tlx"] += [{"participant_id": pid, "dimension": d, "rating": v, "weight": None}
                        for d, v in a["ratings"].items()]
    elif u.name == "tlx_pairs":
        for i, ((left, right), chosen) in enumerate(zip(u.payload["pairs"], a["chosen"], strict=True)):
            rows["tlx_pairs"].append({"participant_id": pid, "pair_index": i, "left": left,
                                      "right": right, "chosen": chosen})
    elif u.name == "comments":
        rows["comments"] += [{"participant_id": pid, "field": k, "text": v} for k, v in a.items()]


def write_export(study: Study, folder: str | Path) -> None:
    """Write the export's CSV files and manifest.json into ``folder`` (each atomically)."""
    tables = export_tables(study)
    methods = sorted({m for _, m in study.conditions})
    manifest = {
        "format": "lipsync.study-export",
        "version": contract()["version"],
        "methods": methods,
        "phrases": sorted({ph for ph, _ in study.conditions}),
        "protocol_sha256": study.protocol.sha256,
        # every protocol an answer in the export was given under (one, unless migrated)
        "protocols": sorted({p["protocol_sha256"] for p in tables["participants"].to_dict("records")}),
        "stimuli_sha256": study.stimuli_sha256,
    }
    write_tables(tables, folder, manifest)
