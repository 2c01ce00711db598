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
    for mesh in by_material(character, nodes=True):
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
    if character.asset:  # where the geometry comes from, and under which licence
        b.doc["asset"]["extras"] = {"source": dict(character.asset)}
    b.doc["extras"] = {"rig": list(rig.PARAMETERS), "units": "metres", "generator": "lipsync character",
                       "head": character.name,
                       "eyes": [float(x) for x in (character.eyes[0] + character.eyes[1]) / 2],
                       "rotations": {"head": list(rotations.PARTS["head"]),
                                     "eye_l": list(rotations.PARTS["eyes"][:2]),
                                     "eye_r": list(rotations.PARTS["eyes"][:2])}}
    return b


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


def _split_keys(curve: Curve, times: np.ndarray, positive: int, negative: int | None,
                out: np.ndarray) -> None:
    """Fill ``out``'s columns of the targets a signed curve drives: on the positive side the
    weight follows the curve; at a zero it follows whichever side turns positive; elsewhere 0."""
    v, left, right = _one_sided(curve, times)
    v = np.where(np.abs(v) < 1e-12, 0.0, v)
    for sign, j in ((1.0, positive), (-1.0, negative)):
        if j is None:
            continue
        sv, sl, sr = sign * v, sign * left, sign * right
        win = np.where(sv > 0, sl, np.where((sv == 0) & (sl < 0), sl, 0.0))
        wout = np.where(sv > 0, sr, np.where((sv == 0) & (sr > 0), sr, 0.0))
        out[:, 0, j], out[:, 1, j], out[:, 2, j] = win, np.maximum(sv, 0.0), wout


def weight_keys(clip: Clip) -> tuple[np.ndarray, np.ndarray]:
    """(times, values) of the clip's morph weights as glTF CUBICSPLINE keys: values is
    (keys x 3 x targets) with in-tangent, value and out-tangent, targets in `TARGETS` order."""
    index = {name: i for i, name in enumerate(TARGETS)}
    # the articulators, and an expressive clip's blink, brows and cheeks
    driven = [(clip.curves[p], rig.parameter(p).positive, rig.parameter(p).negative) for p in rig.PARAMETERS]
    driven += [(clip.curves[c], pos, neg) for c, (pos, neg) in FACE_CHANNELS.items() if c in clip.curves]
    keys = {float(t) for c, _, _ in driven for t in c.t}
    times = sorted(keys | {t for c, _, _ in driven for t in _zero_crossings(c)})
    kept: list[float] = []
    for t in times:  # float32 keys must strictly increase: merge times closer than 0.1 ms,
        if not kept or t - kept[-1] > 1e-4:  # a clip's own key winning over a zero crossing
            kept.append(t)            # beside it (its tangents are exact; a crossing's are not)
        elif t in keys and kept[-1] not in keys:
            kept[-1] = t
    times = np.array(kept if kept else [0.0])
    out = np.zeros((len(times), 3, len(TARGETS)))
    for curve, pos, neg in driven:
        _split_keys(curve, times, index[pos], None if neg is None else index[neg], out)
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
