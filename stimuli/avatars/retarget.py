"""Retargeting from our rig to an avatar's face set: one model, two cases.

- **Articulatory sets** (our own rig, ARKit's 52, or any set a ``lipsync.retarget`` table
  describes): linear. Each of our blendshape weights adds ``factor x weight`` to the avatar
  targets its table row lists; sums are clipped to [0, 1] (`stimuli/arkit.toml` is the ARKit
  table; users write their own, checked by `load_table`).
- **Viseme-only sets** (the 15 Oculus visemes, VRM's five vowels): at every frame, the
  non-negative viseme weights whose combined pose best matches ours (least squares over our
  blendshape weights, each viseme's pose its full pose from `visemes.toml`), the contacts
  weighted up so that a seal or a lip-teeth contact is matched before the rest, and the lip
  aperture as one more heavily weighted row (so a set without a closing shape keeps the lips
  together where ours seal); the residual is reported. Weights are clipped to [0, 1].
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lipsync_core import rig
from lipsync_core.errors import InputError
from lipsync_core.visemes import default_visemes
from stimuli.avatars.conventions import conventions
from stimuli.character import TARGETS

#: Weight of each of our blendshapes in the viseme fit (the rest count 1): the contacts first.
FIT_WEIGHTS = {"mouth_close": 1.0, "mouth_press": 1.0, "lower_lip_in": 3.0, "jaw_down": 2.0, "tongue_up": 1.5}


#: Weight of the seal as one row of the fit: mouth_close and mouth_press together (how the two
#: share a seal depends on the jaw, which a viseme's pose fixes and ours does not).
SEAL_WEIGHT = 4.0
SEAL = ("mouth_close", "mouth_press")


#: Weight of the lip aperture (rig.toml's measure) as one more row of the fit: a set with no
#: closing shape (VRM's vowels) then keeps the lips together where ours are sealed, rather
#: than opening them to match the jaw.
APERTURE_WEIGHT = 6.0


@dataclass
class Retarget:
    """How our blendshape weights become an avatar's: ``kind`` "linear" (``table``: ours ->
    {target: factor}) or "visemes" (``visemes``: target -> our viseme)."""

    kind: str
    targets: list[str]
    table: dict[str, dict[str, float]] | None = None
    visemes: dict[str, str] | None = None
    source: str = ""


def load_table(path: str | Path) -> Retarget:
    """A ``lipsync.retarget`` TOML table (format, version 1, ``targets`` or ``arkit``: the
    avatar's names, ``[map]``: our blendshape -> {target = factor}, optional ``unmapped``), or
    a viseme table (``[visemes]``: target -> our viseme). Errors name the file and the key."""
    where = str(path)
    try:
        doc = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as e:
        raise InputError(f"cannot read the retarget table ({e.strerror})", where) from None
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"not valid TOML ({e})", where) from None
    if doc.get("format") != "lipsync.retarget":
        raise InputError('format must be "lipsync.retarget"', f"{where}: format")
    if doc.get("version") != 1:
        raise InputError(f"version {doc.get('version')!r} is not supported (expected 1)", f"{where}: version")
    if "visemes" in doc:
        known = set(default_visemes().visemes)
        table = doc["visemes"]
        if not isinstance(table, dict) or not table:
            raise InputError("[visemes] must map avatar targets to our visemes", f"{where}: visemes")
        for target, v in table.items():
            if v not in known:
                raise InputError(f"unknown viseme {v!r} (expected one of {', '.join(sorted(known))})",
                                 f"{where}: visemes.{target}")
        return Retarget("visemes", list(table), visemes=dict(table), source=where)
    targets = doc.get("targets", doc.get("arkit"))
    if not isinstance(targets, list) or not all(isinstance(t, str) for t in targets) or not targets:
        raise InputError("a list of the avatar's target names is needed", f"{where}: targets")
    mapping = doc.get("map")
    if not isinstance(mapping, dict) or not mapping:
        raise InputError("[map] must map our blendshapes to the avatar's targets", f"{where}: map")
    names = set(targets)
    for ours, row in mapping.items():
        if ours not in TARGETS:
            raise InputError(f"{ours!r} is not one of our blendshapes ({', '.join(TARGETS)})",
                             f"{where}: map.{ours}")
        if not isinstance(row, dict):
            raise InputError("expected a table {target = factor}", f"{where}: map.{ours}")
        for target, factor in row.items():
            if target not in names:
                raise InputError(f"{target!r} is not in targets", f"{where}: map.{ours}.{target}")
            if not isinstance(factor, int | float) or isinstance(factor, bool) or not math.isfinite(factor):
                raise InputError("expected a finite number", f"{where}: map.{ours}.{target}")
    return Retarget("linear", list(targets), table={k: {t: float(f) for t, f in v.items()}
                                                     for k, v in mapping.items()}, source=where)


def arkit_retarget() -> Retarget:
    from importlib import resources

    with resources.as_file(resources.files("stimuli").joinpath("arkit.toml")) as p:
        return load_table(p)


def own_retarget() -> Retarget:
    """Our own rig: each blendshape drives the target of its name."""
    return Retarget("linear", list(TARGETS), table={t: {t: 1.0} for t in TARGETS}, source="lipsync rig")


def viseme_retarget(visemes: dict[str, str], source: str) -> Retarget:
    return Retarget("visemes", list(visemes), visemes=dict(visemes), source=source)


def viseme_pose(name: str) -> dict[str, float]:
    """Our blendshape weights (0..1) of viseme ``name``'s full pose."""
    cons = default_visemes()[name].constraints
    values = {}
    for p in rig.PARAMETERS:
        lo, hi = rig.value_range(p)
        c = cons.get(p)
        values[p] = np.array([min(max(c.pose_value(0.0), lo), hi) if c else 0.0])
    return {b: float(w[0]) for b, w in rig.blendshape_weights(values).items()}


def _viseme_matrix(visemes: list[str]) -> np.ndarray:
    """(visemes x our targets): each viseme's full pose as our blendshape weights."""

    out = np.zeros((len(visemes), len(TARGETS)))
    for i, v in enumerate(visemes):
        pose = viseme_pose(v)
        out[i] = [pose.get(t, 0.0) for t in TARGETS]
    return out


def _aperture_row() -> np.ndarray:
    """rig.toml's lip aperture as a row over our blendshape weights (signed parameters split
    into their two blendshapes)."""
    row = np.zeros(len(TARGETS))
    table = rig.blendshape_table()
    for param, k in rig.MEASURES["lip_aperture"].items():
        row[TARGETS.index(table[param]["positive"])] += k
        for side in ("negative", "press"):
            if table[param].get(side):
                row[TARGETS.index(table[param][side])] -= k
    return row


def _nnls_rows(A: np.ndarray, B: np.ndarray, iters: int = 400) -> np.ndarray:
    """min ||A x - b||, x >= 0, for every column b of B at once (projected gradient with
    Nesterov momentum on the shared Gram matrix; exact enough after a few hundred steps at
    this size, checked against scipy's active-set nnls in the tests)."""
    G = A.T @ A
    C = A.T @ B
    step = 1.0 / max(np.linalg.eigvalsh(G).max(), 1e-12)
    x = np.zeros((A.shape[1], B.shape[1]))
    y, t = x, 1.0
    for _ in range(iters):
        x_new = np.maximum(y - step * (G @ y - C), 0.0)
        t_new = (1 + math.sqrt(1 + 4 * t * t)) / 2
        y = x_new + ((t - 1) / t_new) * (x_new - x)
        x, t = x_new, t_new
    return x


def retarget_weights(ours: dict[str, np.ndarray], target: Retarget
                     ) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The avatar's target weights (0..1, one array per target name, frames as ``ours``) from
    our blendshape weights (name -> array; missing names are 0), and the residual per frame:
    the distance, in our blendshape weights, between our pose and what the avatar's weights
    rebuild (0 for a linear table, which rebuilds nothing it cannot show: see `inspect`)."""
    n = len(next(iter(ours.values())))
    w = np.stack([np.asarray(ours.get(t, np.zeros(n)), dtype=float) for t in TARGETS])  # (T, n)
    if target.kind == "linear":
        out = {name: np.zeros(n) for name in target.targets}
        for j, t in enumerate(TARGETS):
            for name, factor in (target.table or {}).get(t, {}).items():
                out[name] += factor * w[j]
        return {k: np.clip(v, 0.0, 1.0) for k, v in out.items()}, np.zeros(n)
    names = list(target.visemes or {})
    V = _viseme_matrix([target.visemes[k] for k in names])  # (k, T)
    scale = np.array([FIT_WEIGHTS.get(t, 1.0) for t in TARGETS])[:, None]
    ap = _aperture_row()
    seal = np.array([1.0 if t in SEAL else 0.0 for t in TARGETS])
    A = np.vstack([scale * V.T, APERTURE_WEIGHT * (ap @ V.T)[None, :], SEAL_WEIGHT * (seal @ V.T)[None, :]])
    B = np.vstack([scale * w, APERTURE_WEIGHT * (ap @ w)[None, :], SEAL_WEIGHT * (seal @ w)[None, :]])
    x = np.clip(_nnls_rows(A, B), 0.0, 1.0)  # (k, n)
    residual = np.linalg.norm(V.T @ x - w, axis=0)
    return {name: x[i] for i, name in enumerate(names)}, residual


def pose_residual(target: Retarget, pose: dict[str, float], present: set[str] | None = None,
                  over: list[str] | None = None) -> float:
    """How far what ``target`` gives an avatar of ``pose`` (our blendshape weights, 0..1) falls
    from it: the distance, in our blendshape weights, between ``pose`` and what the avatar's
    weights stand for, with only its ``present`` targets (lower-case names; None: all of
    them). 0: the avatar can show the pose as ours does. A linear table stands for what the
    least-squares inverse of its rows rebuilds (what it has no row for rebuilds as 0); a viseme
    set for its fitted visemes' poses. ``over``: the blendshapes the distance is taken over
    (default: all), e.g. only the lower lip's for the lip-teeth contact."""
    w = np.array([pose.get(t, 0.0) for t in TARGETS])
    names = [n for n in target.targets if present is None or n.lower() in present]
    if not names:
        return float(np.linalg.norm(w if over is None else [pose.get(b, 0.0) for b in over]))
    if target.kind == "linear":
        m = np.zeros((len(names), len(TARGETS)))
        for j, t in enumerate(TARGETS):
            for name, factor in (target.table or {}).get(t, {}).items():
                if name in names:
                    m[names.index(name), j] += factor
        rebuilt = _nnls_rows(m, np.clip(m @ w, 0.0, 1.0)[:, None])[:, 0]
    else:
        sub = Retarget("visemes", names, visemes={n: target.visemes[n] for n in names})
        x, _ = retarget_weights({t: np.array([v]) for t, v in zip(TARGETS, w, strict=True)}, sub)
        rebuilt = _viseme_matrix([sub.visemes[n] for n in names]).T @ np.array([x[n][0] for n in names])
    keep = slice(None) if over is None else [TARGETS.index(b) for b in over]
    return float(np.linalg.norm((rebuilt - w)[keep]))


def clip_blendshape_weights(clip, times: np.ndarray) -> dict[str, np.ndarray]:
    """Our blendshape weights of ``clip`` at ``times`` (s)."""
    return rig.blendshape_weights(clip.evaluate(np.asarray(times, dtype=float)))


def convention_retarget(kind: str) -> Retarget:
    """The retarget of convention ``kind`` (lipsync, arkit, oculus, vrm1, vrm0)."""
    c = conventions()["conventions"]
    if kind == "lipsync":
        return own_retarget()
    if kind == "arkit":
        return arkit_retarget()
    if kind == "oculus":
        return viseme_retarget(c["oculus"]["targets"], "oculus")
    return viseme_retarget(dict(c[kind]["expressions"]), kind)


def capability_pose(name: str) -> dict[str, float]:
    """Our blendshape weights of a capability (its first viseme's full pose; where it has none,
    its blendshapes at full weight)."""

    need = conventions()["capabilities"][name]
    return viseme_pose(need["visemes"][0]) if need["visemes"] else {b: 1.0 for b in need["blendshapes"]}

