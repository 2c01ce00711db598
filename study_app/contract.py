"""The study export contract (``contract.toml``): tables, columns, types and the shared ids
(aspects, TLX dimensions, VR UX components). The study runner writes it; analysis/ reads it."""

from __future__ import annotations

import io
import json
import tomllib
from functools import lru_cache
from importlib import resources
from pathlib import Path

from lipsync_core.fileio import write_atomic


@lru_cache(maxsize=1)
def contract() -> dict:
    """The parsed contract."""
    return tomllib.loads(resources.files("study_app").joinpath("contract.toml").read_text())


def aspects() -> list[str]:
    return list(contract()["enums"]["aspect"])


def reversed_aspects() -> list[str]:
    return [a for a, d in contract()["aspects"].items() if d["reversed"]]


def tlx_dimensions() -> list[str]:
    return list(contract()["enums"]["tlx_dimension"])


def vrux_components() -> list[str]:
    return list(contract()["enums"]["vrux_component"])


def write_tables(tables: dict, folder: str | Path, manifest: dict) -> None:
    """Write DataFrames as the export's CSV files (contract column order, booleans as
    true/false; each file atomically) and its manifest.json."""
    folder = Path(folder)
    for name, df in tables.items():
        spec = contract()["tables"][name]
        out = df[[c for c, _ in spec["columns"] if c in df.columns]].copy()
        for c in out.columns:
            if out[c].dtype == bool:
                out[c] = out[c].map({True: "true", False: "false"})
        buf = io.StringIO()
        out.to_csv(buf, index=False, lineterminator="\n")
        write_atomic(folder / spec["file"], buf.getvalue())
    write_atomic(folder / "manifest.json", json.dumps(manifest, indent=1) + "\n")
