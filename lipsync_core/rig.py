"""The nine articulator parameters of the paper's rig, their ranges, and their blendshape weights;
and (rig version 2) the expression channels around them.

Articulator values are fractions of full travel: [-1, 1] for the signed parameters, [0, 1] for
``mouth_frown``. Expression channels (brows, cheek, blink, gaze, head) are fractions or degrees,
as each says. The definitions live in ``data/rig.toml``.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources

import numpy as np


@dataclass(frozen=True)
class Parameter:
    """One rig control: its name, travel range and the blendshape(s) it drives."""

    name: str
    lo: float
    hi: float
    positive: str
    negative: str | None
    doc: str
    #: the negative weight is at most this parameter's positive value; the rest drives ``press``
    limit: str | None = None
    press: str | None = None
    #: its positive side drives the ``lift`` shape within what ``lifts``'s limit leaves
    lifts: str | None = None
    lift: str | None = None


@dataclass(frozen=True)
class Channel:
    """One expression channel (rig version 2): range, unit ("fraction" or "degrees"), the ARKit
    blendshapes its positive and negative values drive, the Live Link Face rotation columns it
    fills (a rotation)."""

    name: str
    lo: float
    hi: float
    unit: str
    positive: tuple[str, ...]
    negative: tuple[str, ...]
    livelink: tuple[str, ...]
    doc: str


def _load() -> tuple[dict[str, Parameter], dict[str, Channel], dict[str, dict[str, float]],
                     dict[str, float], dict, dict[str, float]]:
    raw = tomllib.loads(resources.files("lipsync_core").joinpath("data/rig.toml").read_text())
    params = {
        name: Parameter(name, float(p["range"][0]), float(p["range"][1]), p["positive"],
                        p.get("negative"), p.get("doc", ""), p.get("limit"), p.get("press"),
                        p.get("lifts"), p.get("lift"))
        for name, p in raw["parameters"].items()
    }
    channels = {
        name: Channel(name, float(c["range"][0]), float(c["range"][1]), c["unit"],
                      tuple(c.get("positive", ())), tuple(c.get("negative", ())),
                      tuple(c.get("livelink", ())), c.get("doc", ""))
        for name, c in raw.get("expression", {}).items()
    }
    return params, channels, raw["measures"], raw["contacts"], raw.get("effort", {}), raw["limits"]


_PARAMS, _CHANNELS, MEASURES, CONTACTS, _EFFORT, _LIMITS = _load()
#: The fastest any articulator of the rig moves (travel/s, ``[limits]`` of rig.toml).
PHYSICAL_MAX_VELOCITY = float(_LIMITS["max_velocity"])

#: Articulation effort: how far into a bound's room effort 1 reaches (fraction of its width),
#: and which axis (0 jaw, 1 lip) each parameter follows (parameters on neither stay as they are).
EFFORT_REACH: float = float(_EFFORT.get("reach", 0.5))
EFFORT_AXIS: dict[str, int] = {**dict.fromkeys(_EFFORT.get("jaw", ()), 0),
                               **dict.fromkeys(_EFFORT.get("lip", ()), 1)}

#: Expression channels (rig version 2) in canonical order; a clip may carry any of them.
EXPRESSION: tuple[str, ...] = tuple(_CHANNELS)

#: Parameter names in their canonical order (the order of CSV columns and plots).
PARAMETERS: tuple[str, ...] = tuple(_PARAMS)
#: Blendshape names in canonical order: each parameter's positive then negative target, then
#: the press targets (``mouth_press``: what a seal presses beyond the jaw's opening) and the
#: lifts (``lower_lip_lift``: a tucked lower lip held up at the teeth against the jaw).
BLENDSHAPES: tuple[str, ...] = tuple(
    name for p in _PARAMS.values() for name in (p.positive, p.negative) if name
) + tuple(p.press for p in _PARAMS.values() if p.press) + tuple(p.lift for p in _PARAMS.values() if p.lift)


def parameter(name: str) -> Parameter:
    """The `Parameter` called ``name``; KeyError for an unknown name."""
    return _PARAMS[name]


def value_range(name: str) -> tuple[float, float]:
    """(lo, hi) of articulator parameter or expression channel ``name`` (fractions of full
    travel; degrees for a rotation channel)."""
    p = _PARAMS.get(name) or _CHANNELS[name]
    return p.lo, p.hi


def channel(name: str) -> Channel:
    """The expression `Channel` called ``name``; KeyError for an unknown name."""
    return _CHANNELS[name]


def blendshape_table() -> dict[str, dict[str, str | None]]:
    """Parameter -> its ``positive`` and ``negative`` blendshape names, and for a limited one
    its ``limit`` and ``press`` (JSON-ready; see `blendshape_weights`)."""
    return {n: {"positive": p.positive, "negative": p.negative,
                **({"limit": p.limit, "press": p.press} if p.press else {}),
                **({"lifts": p.lifts, "lift": p.lift} if p.lifts else {})} for n, p in _PARAMS.items()}


def split_weights(name: str, values: np.ndarray | float) -> dict[str, np.ndarray]:
    """Split signed values of parameter ``name`` into non-negative blendshape weights.

    ``mouth_open = -0.3`` gives ``{"mouth_open": 0, "mouth_close": 0.3}``; the two weights of a
    pair are never both non-zero, so they cancel by construction. Values are clipped to the
    parameter's range first.
    """
    p = _PARAMS[name]
    v = np.clip(np.asarray(values, dtype=float), p.lo, p.hi)
    out = {p.positive: np.maximum(v, 0.0)}
    if p.negative:
        out[p.negative] = np.maximum(-v, 0.0)
    return out


def blendshape_weights(values: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Blendshape weights (canonical order) for a mapping parameter name -> signed values.

    A parameter with a ``limit`` (``mouth_open``) drives its negative shape at most as far as
    the limit's positive side goes (``mouth_close`` <= ``jaw_down``: the seal takes back the
    jaw's opening), and what goes beyond drives its ``press`` shape: ``mouth_open = -0.25`` with
    ``jaw_down = 0.1`` gives ``mouth_close`` 0.1 and ``mouth_press`` 0.15. A parameter that
    ``lifts`` it (``lower_lip_in``) drives its ``lift`` shape (``lower_lip_lift``) with its
    positive side, within the room the seal leaves under the limit: tucked, the lower lip
    rides on the teeth, not the jaw."""
    out: dict[str, np.ndarray] = {}
    for name in PARAMETERS:
        out.update(split_weights(name, values[name]))
    for p in _PARAMS.values():
        if p.press:
            reach = _reach(p, values)
            closing = out[p.negative]
            out[p.negative] = np.minimum(closing, reach)
            out[p.press] = closing - out[p.negative]
            room = reach - out[p.negative]
            for q in _PARAMS.values():
                if q.lifts == p.name:
                    out[q.lift] = np.minimum(out[q.positive], room)
                    room = room - out[q.lift]
    return out


def _reach(p: Parameter, values: Mapping[str, np.ndarray]) -> np.ndarray:
    """How far a limited parameter's negative shape may go: its limit's positive value."""
    lim = _PARAMS[p.limit]
    return np.maximum(np.clip(np.asarray(values[p.limit], dtype=float), lim.lo, lim.hi), 0.0)


def combine_weights(weights: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Inverse of `blendshape_weights`: signed parameter values (positive minus negative, and
    minus a press; a lift follows from its parameter and is left out)."""
    out = {}
    for p in _PARAMS.values():
        v = np.asarray(weights[p.positive], dtype=float)
        out[p.name] = v - np.asarray(weights[p.negative], dtype=float) if p.negative else v
        if p.press:
            out[p.name] = out[p.name] - np.asarray(weights[p.press], dtype=float)
    return out


def measure(name: str, values: Mapping[str, np.ndarray]) -> np.ndarray:
    """A derived measure of ``data/rig.toml`` (e.g. ``lip_aperture``): a weighted sum of parameters."""
    return sum(w * np.asarray(values[p], dtype=float) for p, w in MEASURES[name].items())
