"""Read and validate a study export: every table of the contract, typed, checked, deduplicated.

Errors are `InputError`s naming the file, the row (the CSV line number) and the column.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from lipsync_core.errors import InputError
from study_app.contract import contract

_BOOL = {"true": True, "false": False, "1": True, "0": False, "yes": True, "no": False}


@dataclass
class StudyData:
    """The export's tables as DataFrames, its manifest, and who was excluded from what and why."""

    participants: pd.DataFrame
    ratings: pd.DataFrame
    questionnaire: pd.DataFrame
    tlx: pd.DataFrame
    tlx_pairs: pd.DataFrame
    comments: pd.DataFrame | None = None
    events: pd.DataFrame | None = None
    poses: pd.DataFrame | None = None
    manifest: dict = field(default_factory=dict)
    exclusions: list[dict] = field(default_factory=list)  # {participant_id, scope, reason}
    notes: list[str] = field(default_factory=list)

    @property
    def methods(self) -> list[str]:
        return sorted(self.ratings["method"].unique())


def _bad(file: str, df: pd.DataFrame, mask: np.ndarray, column: str, what: str) -> None:
    rows = np.flatnonzero(mask)
    if rows.size:
        i = rows[0]
        value = df[column].iloc[i]
        raise InputError(f"{what}, got {value!r}", file, f"row {i + 2} column {column}")


def _per_value(col: pd.Series, fn) -> pd.Series:
    """``fn`` of each cell, computed once per distinct value (a column of 400,000 cells holds a
    few hundred: string methods cell by cell cost seconds)."""
    codes, values = pd.factorize(col)
    mapped = np.array([fn(v) for v in values] + [None], dtype=object)  # code -1 (missing): None
    return pd.Series(mapped[codes], index=col.index)


def _typed(file: str, raw: pd.DataFrame, columns: list[list[str]], enums: dict) -> pd.DataFrame:
    out = {}
    for name, typ in columns:
        optional = typ.endswith("?")
        typ = typ.rstrip("?")
        col = raw[name]
        blank = col.isna() | _per_value(col, lambda v: not str(v).strip()).fillna(True).astype(bool)
        if not optional:
            _bad(file, raw, blank.to_numpy(), name, "a value is required")
        if typ in ("int", "float"):
            num = pd.to_numeric(col.where(~blank), errors="coerce")
            _bad(file, raw, (num.isna() & ~blank).to_numpy(), name, f"expected a number ({typ})")
            if typ == "int":
                _bad(file, raw, ((num % 1 != 0) & num.notna()).to_numpy(), name, "expected an integer")
            out[name] = num.astype("Int64") if typ == "int" else num.astype(float)
        elif typ == "bool":
            low = _per_value(col, lambda v: str(v).strip().lower())
            _bad(file, raw, (~low.isin(list(_BOOL)) & ~blank).to_numpy(), name,
                 "expected true or false")
            out[name] = low.map(_BOOL)
        elif typ.startswith("enum:"):
            allowed = enums[typ[5:]]
            _bad(file, raw, (~col.isin(allowed) & ~blank).to_numpy(), name,
                 f"expected one of {', '.join(allowed)}")
            out[name] = col.where(~blank, None).astype(object) if optional else col.astype(str)
        else:
            out[name] = col.where(~blank, None).astype(object)
    return pd.DataFrame(out)


def read_table(folder: Path, name: str) -> pd.DataFrame | None:
    """One contract table from ``folder``, typed and checked for duplicate keys."""
    spec = contract()["tables"][name]
    path = folder / spec["file"]
    if not path.exists():
        if spec.get("optional"):
            return None
        raise InputError("missing table of the study export", str(path))
    try:
        raw = pd.read_csv(path, dtype=str, keep_default_na=False, na_values=[""])
    except (pd.errors.ParserError, UnicodeDecodeError) as e:
        raise InputError(f"not a readable CSV ({e})", str(path)) from None
    except pd.errors.EmptyDataError:
        raise InputError("empty file (expected a header row)", str(path)) from None
    names = [c for c, _ in spec["columns"]]
    for c in spec.get("added", []):  # a column later versions added: empty in an older export
        if c not in raw.columns:
            raw[c] = pd.Series([None] * len(raw), dtype=object)
    missing = [c for c in names if c not in raw.columns]
    if missing:
        raise InputError(f"missing column(s) {', '.join(missing)}", str(path), "row 1")
    df = _typed(str(path), raw, spec["columns"], contract()["enums"])
    if spec["key"]:
        dup = df.duplicated(subset=spec["key"], keep="first").to_numpy()
        _bad(str(path), df, dup, spec["key"][0],
             f"duplicated row (same {', '.join(spec['key'])} as an earlier row)")
    return df


def _check_ranges(d: StudyData, folder: Path, methods: set[str] | None) -> None:
    f = str(folder / "ratings.csv")
    r = d.ratings
    if methods:
        _bad(f, r, (~r["method"].isin(methods)).to_numpy(), "method",
             f"unknown method (the stimuli have {', '.join(sorted(methods))})")
    pts = r["scale_points"].astype(float)
    _bad(f, r, (pts < 2).to_numpy(), "scale_points", "expected at least 2 scale points")
    resp = r["response"]
    _bad(f, r, ((resp < 0) | (resp > pts - 1)).to_numpy(), "response",
         "response outside 0 .. scale_points - 1")
    expect = resp / (pts - 1) * 100
    _bad(f, r, (np.abs(r["percent"] - expect) > 0.01).to_numpy(), "percent",
         "percent must be response / (scale_points - 1) x 100")
    f = str(folder / "questionnaire.csv")
    q = d.questionnaire
    _bad(f, q, (q["scale_max"] <= q["scale_min"]).to_numpy(), "scale_max", "scale_max must exceed scale_min")
    _bad(f, q, ((q["response"] < q["scale_min"]) | (q["response"] > q["scale_max"])).to_numpy(),
         "response", "response outside scale_min .. scale_max")
    vrux = q["instrument"] == "vrux"
    comps = set(contract()["enums"]["vrux_component"])
    _bad(f, q, (vrux & ~q["component"].isin(comps)).to_numpy(), "component",
         f"unknown VR UX component (expected one of {', '.join(sorted(comps))})")
    f = str(folder / "tlx.csv")
    t = d.tlx
    _bad(f, t, ((t["rating"] < 0) | (t["rating"] > 20)).to_numpy(), "rating", "TLX rating outside 0-20")
    w = t["weight"].astype(float)
    _bad(f, t, ((w < 0) | (w > 5)).to_numpy(), "weight", "TLX weight outside 0-5")
    f = str(folder / "participants.csv")
    p = d.participants
    dcu = p["daily_computer_use"].astype(float)
    _bad(f, p, ((dcu < 1) | (dcu > 7)).to_numpy(), "daily_computer_use", "expected 1-7")
    known = set(p["participant_id"])
    for name in ("ratings", "questionnaire", "tlx", "tlx_pairs"):
        df = getattr(d, name)
        _bad(str(folder / contract()["tables"][name]["file"]), df,
             (~df["participant_id"].isin(known)).to_numpy(), "participant_id",
             "participant not in participants.csv")


def load_export(folder: str | Path) -> StudyData:
    """Read a study export folder (see study_app/contract.toml), the dashboard's zip of one, or
    a study's data folder (its SQLite store and study.json), exported on the fly the same way."""
    folder = Path(folder)
    if folder.is_file():
        return _load_zip(folder)
    if not folder.is_dir():
        raise InputError("no such folder or zip file", str(folder))
    if not (folder / "participants.csv").exists() and (folder / "study.sqlite").exists():
        return _load_data_folder(folder)
    manifest = {}
    if (folder / "manifest.json").exists():
        try:
            manifest = json.loads((folder / "manifest.json").read_text())
        except json.JSONDecodeError as e:
            raise InputError(f"invalid JSON: {e.msg}", str(folder / "manifest.json"),
                             f"line {e.lineno}") from None
    tables = {name: read_table(folder, name) for name in contract()["tables"]}
    d = StudyData(manifest=manifest, **tables)
    methods = set(manifest.get("methods", [])) or {"constraint", "baseline", "dominance"}
    _check_ranges(d, folder, methods)
    _exclude(d)
    return d


def _load_zip(path: Path) -> StudyData:
    """The dashboard's Export (study-export.zip): its CSVs at the top level, or in one folder."""
    import tempfile
    import zipfile

    if not zipfile.is_zipfile(path):
        raise InputError("not a zip file nor a folder (expected a study export)", str(path))
    with zipfile.ZipFile(path) as z, tempfile.TemporaryDirectory() as tmp:
        names = [n for n in z.namelist() if not n.endswith("/")]
        if not any(Path(n).name == "participants.csv" for n in names):
            raise InputError("the zip holds no participants.csv (is it a study export?)", str(path))
        for n in names:
            target = Path(tmp) / Path(n).name  # flat: no path in the zip reaches outside tmp
            if Path(n).suffix in (".csv", ".json"):
                target.write_bytes(z.read(n))
        try:
            return load_export(tmp)
        except InputError as e:  # name the zip and the member, not the temporary folder
            raise InputError(e.message, f"{path}!{Path(e.source or '').name}", e.where) from None


def filter_mode(d: StudyData, mode: str) -> StudyData:
    """Keep the participants who rated in ``mode`` (vr or desktop) only; the others are listed
    as excluded, with their mode as the reason."""
    p = d.participants
    keep = p["mode"] == mode
    for pid, m in zip(p.loc[~keep, "participant_id"], p.loc[~keep, "mode"], strict=True):
        d.exclusions.append({"participant_id": pid, "scope": "all",
                             "reason": f"rated in {m or 'an unrecorded'} mode (--mode {mode})"})
    _drop_participants(d, set(p.loc[~keep, "participant_id"]))
    d.notes.append(f"only participants who rated in {mode} mode (--mode {mode})")
    return d


def _load_data_folder(folder: Path) -> StudyData:
    import tempfile

    from study_app.export import write_export  # off start-up: 21 ms
    from study_app.folder import open_study

    study = open_study(folder)  # read-only, scored by the protocol each participant was given
    try:
        with tempfile.TemporaryDirectory() as tmp:
            write_export(study, tmp)
            return load_export(tmp)
    finally:
        study.store.close()


def _exclude(d: StudyData) -> None:
    """Practice trials and untouched answers out; incomplete participants listed and removed."""
    r = d.ratings
    n_practice = int(r["practice"].sum())
    untouched = ~r["touched"] & ~r["practice"]
    if n_practice:
        d.notes.append(f"{n_practice} practice-trial ratings excluded from analysis")
    if untouched.any():
        d.notes.append(f"{int(untouched.sum())} ratings never set by the participant are not answers")
    d.ratings = r[~r["practice"] & r["touched"]].copy()
    methods = sorted(d.ratings["method"].unique())
    aspects = contract()["enums"]["aspect"]
    wanted = [(m, a) for m in methods for a in aspects]
    cells = d.ratings[["participant_id", "method", "aspect"]].drop_duplicates()
    count = cells.groupby("participant_id").size()
    complete = set(count[count == len(wanted)].index)  # methods and aspects are validated values
    for pid, done in zip(d.participants["participant_id"], d.participants["completed"], strict=True):
        if not done:
            d.exclusions.append({"participant_id": pid, "scope": "all", "reason": "session not completed"})
            continue
        if pid in complete:
            continue
        mine = cells[cells["participant_id"] == pid]
        have = set(zip(mine["method"], mine["aspect"], strict=True))
        missing = [f"{m}/{a}" for m, a in wanted if (m, a) not in have]
        if missing:
            d.exclusions.append({"participant_id": pid, "scope": "all",
                                 "reason": f"no answer for {', '.join(missing[:4])}"
                                           + (" ..." if len(missing) > 4 else "")})
    _drop_participants(d, {e["participant_id"] for e in d.exclusions if e["scope"] == "all"})


def _drop_participants(d: StudyData, out: set[str]) -> None:
    """Remove the participants in ``out`` from every per-participant table."""
    for name in ("participants", "ratings", "questionnaire", "tlx", "tlx_pairs"):
        df = getattr(d, name)
        setattr(d, name, df[~df["participant_id"].isin(out)].reset_index(drop=True))
