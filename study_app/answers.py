"""What a submitted answer may be, per kind of unit: the one validation of answers.

The rules come from the protocol's questionnaires (items, their kinds, ranges and options) and
from the export contract (``contract.toml``: a demographic item that lands in an ``int`` column
of ``participants.csv`` takes integers only). The server checks every submission here, so what
it stores is what the analysis reads: the property test in ``tests/test_answers.py`` holds the
two sides to that.

Numbers are JSON numbers, never booleans; counts and scale points are integers; every object
has exactly the keys listed (an unknown key is refused, not ignored); text is bounded.
"""

from __future__ import annotations

import math

from study_app.contract import contract, tlx_dimensions

TEXT_MAX = 10_000  # characters in one free-text field
REPLAYS_MAX = 10_000
TRIAL_SECONDS_MAX = 86_400.0  # one day: anything longer is a clock error
MODES = ("vr", "desktop")


class AnswerError(ValueError):
    """An answer that breaks its unit's rules; ``where`` is the path inside the answer."""

    def __init__(self, where: str, message: str):
        super().__init__(f"{where}: {message}")
        self.where = where


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v) -> bool:
    # isfinite on a 400-digit int overflows; an int is finite anyway, its range is checked after
    return _is_int(v) or (isinstance(v, float) and math.isfinite(v))


def _show(v) -> str:
    s = repr(v)
    return s if len(s) <= 40 else s[:37] + "..."


def integer(v, lo: int, hi: int, where: str) -> int:
    """``v`` if it is an integer in lo..hi (a huge integer is out of range, not an overflow)."""
    if not _is_int(v) or not lo <= v <= hi:
        raise AnswerError(where, f"expected an integer {lo}-{hi}, got {_show(v)}")
    return v


def number(v, lo: float, hi: float, where: str) -> float:
    if not _is_number(v) or not lo <= v <= hi:
        raise AnswerError(where, f"expected a number {lo:g}-{hi:g}, got {_show(v)}")
    return v


def keys(obj, required: set[str] | list[str], where: str, optional: set[str] = frozenset()) -> dict:
    """``obj`` if it is an object with every required key and nothing but those and optional."""
    if not isinstance(obj, dict):
        raise AnswerError(where, f"expected an object, got {_show(obj)}")
    required = set(required)
    missing = required - set(obj)
    extra = set(obj) - required - set(optional)
    if missing:
        raise AnswerError(where, f"missing {', '.join(sorted(missing))}")
    if extra:
        raise AnswerError(where, f"unknown field(s) {', '.join(sorted(extra)[:5])}")
    return obj


def item_rule(item: dict, scale: dict | None) -> dict:
    """An item's rule: ``{"choice": options}`` or ``{"integer": (lo, hi)}``.

    Scale items are integer points; number items (age) integers too, because the contract's
    column for them is ``int``: a number item bound for a ``float`` column could say so here."""
    kind = item.get("kind", "scale")
    if kind == "choice":
        return {"choice": list(item["options"])}
    lo = item.get("min", (scale or {}).get("min"))
    hi = item.get("max", (scale or {}).get("max"))
    return {"integer": (int(lo), int(hi))}


def participant_column_types() -> dict[str, str]:
    """participants.csv's column -> its contract type (without the optional mark)."""
    return {c: t.rstrip("?") for c, t in contract()["tables"]["participants"]["columns"]}


def check_item(item: dict, scale: dict | None, v, where: str):
    rule = item_rule(item, scale)
    if "choice" in rule:
        if not isinstance(v, str) or v not in rule["choice"]:
            raise AnswerError(where, f"expected one of {rule['choice']}, got {_show(v)}")
        return v
    column = participant_column_types().get(item["id"])
    if column not in (None, "int", "float"):
        raise AnswerError(where, f"the contract's {item['id']} column is {column}, not a number")
    return integer(v, *rule["integer"], where)


def check_answer(kind: str, payload: dict, answer, *, aspects: list[str], scale_points: int,
                 tlx_pairs: list[list[str]] | None = None) -> None:
    """Raise `AnswerError` unless ``answer`` is a valid answer to a unit of ``kind`` shown with
    ``payload`` (what the server sent the client)."""
    if kind == "consent":
        keys(answer, {"consent"}, "answer")
        if answer["consent"] is not True:
            raise AnswerError("answer.consent", "consent must be given (true)")
    elif kind == "trial":
        keys(answer, {"ratings", "mode"}, "answer", {"replays", "trial_seconds"})
        ratings = keys(answer["ratings"], aspects, "answer.ratings")
        for a in aspects:
            r = keys(ratings[a], {"value", "touched"}, f"answer.ratings.{a}")
            integer(r["value"], 0, scale_points - 1, f"answer.ratings.{a}.value")
            if r["touched"] is not True:
                raise AnswerError(f"answer.ratings.{a}.touched",
                                  "an answer counts only if the participant set it (true)")
        integer(answer.get("replays", 0), 0, REPLAYS_MAX, "answer.replays")
        number(answer.get("trial_seconds", 0), 0, TRIAL_SECONDS_MAX, "answer.trial_seconds")
        if answer["mode"] not in MODES:
            raise AnswerError("answer.mode",
                              f"expected one of {', '.join(MODES)}, got {_show(answer['mode'])}")
    elif kind == "questionnaire":
        items = {it["id"]: it for it in payload["items"]}
        keys(answer, {"answers"}, "answer", optional={"wording"})
        ans = keys(answer["answers"], set(items), "answer.answers")
        for k, v in ans.items():
            check_item(items[k], payload.get("scale"), v, f"answer.answers.{k}")
        # which words an item with a desktop variant was answered to: the headset's or the desktop's
        two = {k for k, it in items.items() if it.get("text_desktop")}
        for k, v in keys(answer.get("wording", {}), set(), "answer.wording", optional=two).items():
            if v not in MODES:
                raise AnswerError(f"answer.wording.{k}",
                                  f"expected one of {', '.join(MODES)}, got {_show(v)}")
    elif kind == "tlx_ratings":
        keys(answer, {"ratings"}, "answer")
        r = keys(answer["ratings"], tlx_dimensions(), "answer.ratings")
        lo, hi = payload["scale"]["min"], payload["scale"]["max"]
        for d in tlx_dimensions():
            integer(r[d], lo, hi, f"answer.ratings.{d}")
    elif kind == "tlx_pairs":
        keys(answer, {"chosen"}, "answer")
        c, pairs = answer["chosen"], tlx_pairs or []
        if not isinstance(c, list) or len(c) != len(pairs):
            raise AnswerError("answer.chosen", f"expected {len(pairs)} choices, one per pair")
        for i, (x, pr) in enumerate(zip(c, pairs, strict=True)):
            if not isinstance(x, str) or x not in pr:
                raise AnswerError(f"answer.chosen[{i}]", f"expected {pr[0]} or {pr[1]}, got {_show(x)}")
    elif kind == "text":
        keys(answer, set(payload["fields"]), "answer")
        for k, v in answer.items():
            if not isinstance(v, str) or len(v) > TEXT_MAX:
                raise AnswerError(f"answer.{k}", f"expected text of at most {TEXT_MAX:,} characters")
    elif kind == "debrief":
        keys(answer, set(), "answer")
    else:  # pragma: no cover - units() makes only the kinds above
        raise AnswerError("unit", f"unknown kind {kind!r}")
