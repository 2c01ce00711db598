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
    parts, ratings, quest, tlx, pairs, comments = [], [], [], [], [], []
    for p in study.store.query("SELECT * FROM participants ORDER BY enrolment_index"):
        p = dict(p)
        pid = p["participant_id"]
        proto = study.protocol_of(p)
        top = proto.scale_points - 1
        vrux_items = {it["id"]: it for it in proto.questionnaires.get("vrux", {}).get("items", [])}
        vscale = proto.questionnaires.get("vrux", {}).get("scale", {"min": 1, "max": 7})
        done = study.store.done_units(pid)
        units = study.units(p)
        demo = done.get("demographics", {}).get("answers", {})
        order = json.loads(p["trial_order"])
        modes = {a.get("mode") for u, a in done.items() if u.startswith("trial:")}
        parts.append(
            {
                "participant_id": pid,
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
        )
        for u in units:
            a = done.get(u.name)
            if a is None:
                continue
            if u.kind == "trial":
                index = u.payload["trial_index"]
                practice = index < 0
                phrase, method = (proto.practice, "practice") if practice else order[index]
                for aspect, r in a["ratings"].items():
                    ratings.append(
                        {
                            "participant_id": pid,
                            "trial_index": index,
                            "phrase_id": phrase,
                            "method": method if not practice else (study.conditions[0][1]),
                            "aspect": aspect,
                            "response": r["value"],
                            "scale_points": proto.scale_points,
                            "percent": r["value"] / top * 100,
                            "touched": r["touched"],
                            "replays": a.get("replays", 0),
                            "trial_seconds": a.get("trial_seconds", 0.0),
                            "practice": practice,
                            "mode": a.get("mode"),
                        }
                    )
            elif u.name == "vrux":
                for item, v in a["answers"].items():
                    it = vrux_items[item]
                    quest.append(
                        {
                            "participant_id": pid,
                            "instrument": "vrux",
                            "component": it["component"],
                            "item_id": item,
                            "response": v,
                            "scale_min": vscale["min"],
                            "scale_max": vscale["max"],
                            "reverse_keyed": it["reverse"],
                            "wording": a.get("wording", {}).get(item),
                        }
                    )
            elif u.name == "tlx_ratings":
                tlx += [
                    {"participant_id": pid, "dimension": d, "rating": v, "weight": None}
                    for d, v in a["ratings"].items()
                ]
            elif u.name == "tlx_pairs":
                for i, ((left, right), chosen) in enumerate(
                    zip(u.payload["pairs"], a["chosen"], strict=True)
                ):
                    pairs.append(
                        {
                            "participant_id": pid,
                            "pair_index": i,
                            "left": left,
                            "right": right,
                            "chosen": chosen,
                        }
                    )
            elif u.name == "comments":
                comments += [{"participant_id": pid, "field": k, "text": v} for k, v in a.items()]
        counts = pd.Series([r["chosen"] for r in pairs if r["participant_id"] == pid]).value_counts()
        for row in tlx:
            if row["participant_id"] == pid:
                row["weight"] = int(counts.get(row["dimension"], 0))
    spec = contract()["tables"]
    events = [dict(r) for r in study.store.query("SELECT * FROM events ORDER BY rowid")]
    poses = [dict(r) for r in study.store.query("SELECT * FROM poses ORDER BY rowid")]
    frames = {
        "events": events,
        "poses": poses,
        "participants": parts,
        "ratings": ratings,
        "questionnaire": quest,
        "tlx": tlx,
        "tlx_pairs": pairs,
        "comments": comments,
    }
    return {k: pd.DataFrame(v, columns=[c for c, _ in spec[k]["columns"]]) for k, v in frames.items()}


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
