"""The character as glTF 2.0 and clips as its animations: morph weights, and an expressive
clip's head turn and gaze as rotations of the character's ``head``, ``eye_l`` and ``eye_r`` nodes.

A clip's Hermite curves become CUBICSPLINE keys exactly: glTF's cubic spline is the same cubic
Hermite with tangents in units per second. A signed parameter drives two weights (its positive
and negative parts), each a piece of the same cubic between zero crossings, so the keys are the
union of all parameters' key times and those crossings, with left and right derivatives as the
in- and out-tangents.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lipsync_core import rig, rotations
from lipsync_core.clip import Clip
from lipsync_core.curves import Curve, evaluate, sample_times
from lipsync_core.errors import InputError
from stimuli.character import (
    FACE_CHANNELS,
    TARGETS,
    Character,
    Part,
    build_character,
    by_material,
    vertex_normals,
)
from stimuli.gltf import GlbBuilder, Primitive, read_glb


def _normal_delta(part: Part, rest_normals: np.ndarray, name: str) -> np.ndarray:
    """How target ``name`` at full weight changes the part's normals (zero where it does not)."""
    dv = part.deltas[name]
    if not np.any(dv):
        return np.zeros_like(dv)
    dn = vertex_normals(part.vertices + dv, part.faces) - rest_normals
    dn[~np.any(dv != 0, axis=1) & (np.abs(dn).max(axis=1) < 1e-4)] = 0
    return dn


def character_builder(character: Character | None = None) -> GlbBuilder:
    """A GLB builder holding the character as a node tree: ``head`` (turning about the top of
    the neck: `PIVOTS`) holding ``face`` (mesh ``head``: one primitive per material, one draw
    call each, every primitive with the `TARGETS`, sparse) and the eyes ``eye_l`` and ``eye_r``
    (turning about their centres); ``neck`` beside it, still. Every mesh hangs under a node
    that moves it back from its pivot, so the vertices keep the character's own coordinates."""
    character = character or build_character()
    meshes: dict[str, list[Primitive]] = {}
    contacts: dict[str, dict] = {}
    for mesh in by_material(character, nodes=True):
        if mesh.node == "head":
            contacts.update(_contact_places(character, mesh, len(meshes.get("head", []))))
        rest = [mesh.normals[a:b] for a, b in zip(mesh.offsets[:-1], mesh.offsets[1:], strict=True)]
        pairs = list(zip(mesh.parts, rest, strict=True))
        targets = [mesh.deltas[name] for name in TARGETS] if mesh.node == "head" else []
        normal_deltas = ([np.concatenate([_normal_delta(p, n, name) for p, n in pairs]) for name in TARGETS]
                         if targets else [])
        meshes.setdefault(mesh.node, []).append(
            Primitive(mesh.vertices, mesh.normals, mesh.faces, mesh.material, targets, normal_deltas))
    b = GlbBuilder()
    pivots, materials = character.pivots, character.materials
    face = b.add_mesh("head", meshes["head"], materials, list(TARGETS))  # mesh 0: the morph targets
    head = b.node("head", translation=pivots["head"])
    b.node("face", face, -pivots["head"], parent=head)
    for eye in ("eye_l", "eye_r"):
        turn = b.node(eye, translation=pivots[eye] - pivots["head"], parent=head)
        b.node(f"{eye}_mesh", b.add_mesh(eye, meshes[eye], materials, []), -pivots[eye], parent=turn)
    neck = b.node("neck", translation=pivots["neck"])
    b.node("neck_mesh", b.add_mesh("neck", meshes["neck"], materials, []), -pivots["neck"], parent=neck)
    if contacts:
        b.doc["meshes"][face].setdefault("extras", {})["contacts"] = contacts
    if character.asset:  # where the geometry comes from, and under which licence
        b.doc["asset"]["extras"] = {"source": dict(character.asset)}
    b.doc["extras"] = {"rig": list(rig.PARAMETERS), "units": "metres", "generator": "lipsync character",
                       "head": character.name,
                       "eyes": [float(x) for x in (character.eyes[0] + character.eyes[1]) / 2],
                       "rotations": {"head": list(rotations.PARTS["head"]),
                                     "eye_l": list(rotations.PARTS["eyes"][:2]),
                                     "eye_r": list(rotations.PARTS["eyes"][:2])}}
    return b


def _contact_places(character: Character, mesh, primitive: int) -> dict[str, dict]:
    """Where in primitive ``primitive`` (one material's parts merged) the lips' inner contours
    and the teeth are: vertex indices for a contour, the vertex range of a part."""
    out = {}
    starts = {p.name: int(o) for p, o in zip(mesh.parts, mesh.offsets, strict=False)}
    for key, (part, idx) in character.contours.items():
        if part in starts:
            out[key] = {"primitive": primitive, "vertices": [int(i) + starts[part] for i in idx]}
    for p, a, b in zip(mesh.parts, mesh.offsets[:-1], mesh.offsets[1:], strict=True):
        if p.role in ("upper_teeth", "lower_teeth"):
            out[p.role] = {"primitive": primitive, "first": int(a), "count": int(b - a)}
    return out


def write_character(path: str | Path, character: Character | None = None) -> None:
    character_builder(character).write(path)


def _zero_crossings(curve: Curve) -> list[float]:
    out = []
    for i in range(len(curve) - 1):
        t0, t1 = curve.t[i], curve.t[i + 1]
        v0, v1 = curve.v[i], curve.v[i + 1]
        h = t1 - t0
        m0, m1 = curve.tout[i] * h, curve.tin[i + 1] * h
        # Cubic in s: a s^3 + b s^2 + c s + d
        a = 2 * v0 + m0 - 2 * v1 + m1
        b = -3 * v0 - 2 * m0 + 3 * v1 - m1
        for r in np.roots([a, b, m0, v0]) if np.any([a, b, m0]) else []:
            if abs(r.imag) < 1e-9 and 1e-9 < r.real < 1 - 1e-9:
                out.append(float(t0 + r.real * h))
    return out


def _one_sided(curve: Curve, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Value, left and right derivative (per second) of ``curve`` at ``times``."""
    v = evaluate(curve, times)
    right = evaluate(curve, times, 1)
    left = evaluate(curve, times - 1e-9, 1)
    idx = np.searchsorted(curve.t, times)
    on_key = (idx < len(curve)) & np.isclose(
        curve.t[np.minimum(idx, len(curve) - 1)], times, atol=1e-12, rtol=0
    )
    k = np.minimum(idx, len(curve) - 1)
    left = np.where(on_key, np.where(times > curve.t[0], curve.tin[k], 0.0), left)
    right = np.where(on_key, np.where(times < curve.t[-1], curve.tout[k], 0.0), right)
    return v, left, right


#: Key times closer than this (s) are merged (float32 keys must strictly increase), so a value
#: this close to a switch, at the speed it moves, counts as at the switch.
MERGE_S = 1e-4


def _near(gap: np.ndarray, speed: np.ndarray) -> np.ndarray:
    """Where a switch (a zero of ``gap``) is within a merged key's reach of the key."""
    return np.abs(gap) <= 1.5 * MERGE_S * speed + 1e-12


def _relu(x: tuple) -> tuple:
    """max(x, 0) of a (value, left, right derivative) triple, one-sided derivatives exact at 0
    (and at a key that a zero crossing was merged into)."""
    v, left, right = x
    v = np.where(_near(v, np.maximum(np.abs(left), np.abs(right))), 0.0, v)
    return (np.maximum(v, 0.0), np.where(v > 0, left, np.where(v == 0, np.minimum(left, 0.0), 0.0)),
            np.where(v > 0, right, np.where(v == 0, np.maximum(right, 0.0), 0.0)))


def _min(a: tuple, b: tuple) -> tuple:
    """min(a, b) of two triples: at a tie, the left derivative is the larger, the right the smaller."""
    tie = _near(a[0] - b[0], np.maximum(np.abs(a[1]) + np.abs(b[1]), np.abs(a[2]) + np.abs(b[2])))
    first = a[0] < b[0]
    pick = [np.where(first, x, y) for x, y in zip(a, b, strict=True)]
    return (pick[0], np.where(tie, np.maximum(a[1], b[1]), pick[1]),
            np.where(tie, np.minimum(a[2], b[2]), pick[2]))


def _neg(x: tuple) -> tuple:
    return tuple(-c for c in x)


def _sub(a: tuple, b: tuple) -> tuple:
    return tuple(x - y for x, y in zip(a, b, strict=True))


def _sum_curve(a: Curve, b: Curve, sign: float = 1.0) -> Curve:
    """a + sign b as one Hermite curve on the union of their keys (exact: cubic between them)."""
    t = np.union1d(a.t, b.t)
    va, la, ra = _one_sided(a, t)
    vb, lb, rb = _one_sided(b, t)
    return Curve(t, va + sign * vb, la + sign * lb, ra + sign * rb)


def _lifters(p: str) -> list[str]:
    return [q for q in rig.PARAMETERS if rig.parameter(q).lifts == p]


def _target_triples(clip: Clip, times: np.ndarray) -> dict[str, tuple]:
    """Each driven target's (weight, left, right derivative) at ``times``, as
    `lipsync_core.rig.blendshape_weights` splits the clip's parameters (and `FACE_CHANNELS`
    an expressive clip's face channels)."""
    out: dict[str, tuple] = {}
    signals = {p: _one_sided(clip.curves[p], times) for p in rig.PARAMETERS}
    for p in rig.PARAMETERS:
        par = rig.parameter(p)
        out[par.positive] = _relu(signals[p])
        if par.negative:
            out[par.negative] = _relu(_neg(signals[p]))
        if par.press:
            closing, reach = out[par.negative], _relu(signals[par.limit])
            out[par.negative] = _min(closing, reach)
            out[par.press] = _sub(closing, out[par.negative])
            room = _sub(reach, out[par.negative])
            for q in _lifters(p):
                lift = rig.parameter(q).lift
                out[lift] = _min(_relu(signals[q]), room)
                room = _sub(room, out[lift])
    for c, (pos, neg) in FACE_CHANNELS.items():
        if c in clip.curves:
            x = _one_sided(clip.curves[c], times)
            out[pos] = _relu(x)
            if neg is not None:
                out[neg] = _relu(_neg(x))
    return out


def _saturations(clip: Clip, times: np.ndarray, limited: list[str]) -> list[float]:
    """Where a lift reaches the room its seal leaves, between ``times`` (inside each interval
    every piece is one cubic, so their difference is one too, and its roots are exact)."""
    out: list[float] = []
    if len(times) < 2:
        return out
    for p in limited:
        par = rig.parameter(p)
        if not _lifters(p):
            continue
        sig = {q: _one_sided(clip.curves[q], times) for q in (p, par.limit, *_lifters(p))}
        reach = _relu(sig[par.limit])
        room = _sub(reach, _min(_relu(_neg(sig[p])), reach))
        gs = []
        for q in _lifters(p):
            gs.append(_sub(_relu(sig[q]), room))
            room = _sub(room, _min(_relu(sig[q]), room))
        for g in gs:
            out += _roots_between(times, g)
    return out


def _roots_between(times: np.ndarray, g: tuple) -> list[float]:
    """The zeros of a function that is one cubic between consecutive ``times``, from its
    (value, left, right derivative) there."""
    out: list[float] = []
    for i in range(len(times) - 1):
        piece = Curve(times[i:i + 2], np.array([g[0][i], g[0][i + 1]]),
                      np.array([0.0, g[1][i + 1]]), np.array([g[2][i], 0.0]))
        out += _zero_crossings(piece)
    return out


def weight_keys(clip: Clip) -> tuple[np.ndarray, np.ndarray]:
    """(times, values) of the clip's morph weights as glTF CUBICSPLINE keys: values is
    (keys x 3 x targets) with in-tangent, value and out-tangent, targets in `TARGETS` order.
    Keys sit at every key of the clip and wherever a weight's piece of cubic changes: a signed
    curve's zero crossings, where a seal reaches its limit (``mouth_open + jaw_down = 0``), and
    where a lift reaches the room the seal leaves it."""
    index = {name: i for i, name in enumerate(TARGETS)}
    curves = [clip.curves[p] for p in rig.PARAMETERS]
    curves += [clip.curves[c] for c in FACE_CHANNELS if c in clip.curves]
    limited = [p for p in rig.PARAMETERS if rig.parameter(p).press]
    switches = [_sum_curve(clip.curves[p], clip.curves[rig.parameter(p).limit]) for p in limited]
    keys = {float(t) for c in curves for t in c.t}
    times = sorted(keys | {t for c in curves + switches for t in _zero_crossings(c)})
    times = sorted(set(times) | set(_saturations(clip, np.array(times), limited)))
    kept: list[float] = []
    for t in times:  # float32 keys must strictly increase: merge times closer than 0.1 ms,
        if not kept or t - kept[-1] > MERGE_S:  # a clip's own key winning over a zero crossing
            kept.append(t)            # beside it (its tangents are exact; a crossing's are not)
        elif t in keys and kept[-1] not in keys:
            kept[-1] = t
    times = np.array(kept if kept else [0.0])
    out = np.zeros((len(times), 3, len(TARGETS)))
    for name, (v, left, right) in _target_triples(clip, times).items():
        j = index[name]
        out[:, 0, j], out[:, 1, j], out[:, 2, j] = left, v, right
    return times, out


#: Rotation keys per second: glTF interpolates rotations linearly (slerp) between keys, and at
#: this rate a head or eye turn is within 0.01 degrees of the clip's curves.
ROTATION_FPS = 60.0


def rotation_keys(clip: Clip) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Node name -> (times, (keys x 4) quaternions) of the head's turn and each eye's gaze, for
    a clip that carries them (`lipsync_core.rotations`); LINEAR keys at `ROTATION_FPS`."""
    times = sample_times(clip.duration, ROTATION_FPS)
    if clip.duration - times[-1] > 1e-4:
        times = np.append(times, clip.duration)
    out = {}
    for part in rotations.rotating_parts(clip):
        q = rotations.quaternions(*rotations.clip_angles(clip, times, part))
        for node in (("head",) if part == "head" else ("eye_l", "eye_r")):
            out[node] = (times, q)
    return out


def export_clips(
    clips: list[Clip], character_path: str | Path, out_path: str | Path, audio: str | None = None
) -> None:
    """The character file plus one animation per clip (named by its method), written atomically."""
    doc, binary = read_glb(character_path)
    try:
        mesh = doc["meshes"][0]
        names = mesh["extras"]["targetNames"]
    except (KeyError, IndexError):
        raise InputError(
            "no mesh with extras.targetNames (not a character made by `lipsync character`?)",
            str(character_path),
        ) from None
    if list(names) != list(TARGETS):
        raise InputError(f"its morph targets {names} are not this rig's {list(TARGETS)}", str(character_path))
    b = GlbBuilder.from_glb(doc, binary)
    node = next(i for i, n in enumerate(b.doc["nodes"]) if n.get("mesh") == 0)
    by_name = {n.get("name"): i for i, n in enumerate(b.doc["nodes"])}
    used: dict[str, int] = {}
    for clip in clips:
        times, values = weight_keys(clip)
        channels = [(node, "weights", times, values, "CUBICSPLINE")]
        for name, (rt, q) in rotation_keys(clip).items():
            if name not in by_name:
                raise InputError(f"the clip turns the {name!r} node, which this character file "
                                 "lacks (made before rig version 2? run `lipsync character` again)",
                                 str(character_path))
            channels.append((by_name[name], "rotation", rt, q, "LINEAR"))
        name = clip.method if clip.method not in used else f"{clip.method}_{used[clip.method] + 1}"
        used[clip.method] = used.get(clip.method, 0) + 1
        extras = {"method": clip.method, "duration": clip.duration}
        if audio:
            extras["audio"] = audio
        b.animation(name, channels, extras)
    b.write(out_path)
