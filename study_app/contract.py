"""The study export contract (``contract.toml``): tables, columns, types and the shared ids
(aspects, TLX dimensions, VR UX components). The study runner writes it; analysis/ reads it."""

from __future__ import annotations

import tomllib
from functools import lru_cache
from importlib import resources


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
