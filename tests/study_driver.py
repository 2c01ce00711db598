"""A scripted participant for the crash tests: answers every unit, printing ACK after each
acknowledged submission (run as a subprocess and killed at random)."""

import sys

from study_app.protocol import load_protocol
from study_app.sessions import Study
from study_app.store import Store

CONDITIONS = [(p, m) for p in ("secret", "fine", "believe") for m in ("baseline", "constraint")]


def answer_for(unit, rng_value=3):
    k = unit.kind
    if k == "consent":
        return {"consent": True}
    if k == "trial":
        return {"ratings": {a["id"]: {"value": rng_value, "touched": True} for a in unit.payload["aspects"]},
                "replays": 1, "trial_seconds": 12.5, "mode": "desktop"}
    if k == "questionnaire":
        out = {}
        for it in unit.payload["items"]:
            if it.get("kind") == "choice":
                out[it["id"]] = it["options"][0]
            elif it["id"] == "age":
                out[it["id"]] = 30
            else:
                out[it["id"]] = it.get("max", (unit.payload.get("scale") or {}).get("max", 7)) - 1
        return {"answers": out}
    if k == "tlx_ratings":
        return {"ratings": {d["id"]: 7 for d in unit.payload["dimensions"]}}
    if k == "tlx_pairs":
        return {"chosen": [p[0] for p in unit.payload["pairs"]]}
    if k == "text":
        return {"lipsync": "fine", "experiment": "ok"}
    return {}


def played(study, token: str, unit) -> None:
    """What the client reports when the participant presses Play (the protocol requires it)."""
    if unit.kind == "trial":
        study.store_batch(token, f"play-{unit.name}", "events", [(unit.name, "play", 0.0, "{}")])


def run(data: str, token: str | None, delay: float = 0.0) -> None:
    import time

    study = Study(load_protocol(), Store(data), CONDITIONS)
    if token is None:
        token = study.enrol()["token"]
        print("TOKEN", token, flush=True)
    while (u := study.next_unit(token)) is not None:
        played(study, token, u)
        study.submit(token, f"{token[:8]}-{u.name}", u.name, answer_for(u))
        print("ACK", u.name, flush=True)
        time.sleep(delay)
    print("DONE", flush=True)


if __name__ == "__main__":
    run(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 and sys.argv[2] != "-" else None,
        float(sys.argv[3]) if len(sys.argv) > 3 else 0.0)
