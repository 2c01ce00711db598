"""Whether a head's contacts are true in its geometry, measured on its exported glb with the
morph weights applied: where the clip says sealed, do the lips meet; at an F/V contact, does the
lower lip reach the upper incisors; do the lips ever pass through the teeth or each other.

The glb names its lips' inner contours and its teeth in the head mesh's ``extras.contacts``
(`stimuli.export.character_builder` writes them). Lengths are millimetres.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lipsync_core import rig
from lipsync_core.errors import InputError
from stimuli.avatars.reading import accessor_data, binary_of, read_avatar
from stimuli.surface import Surface

#: The issue's thresholds (mm, share of the mouth's width).
SEAL_GAP_MM = 0.5
SEAL_WIDTH_SHARE = 0.8
TUCK_MM = 1.0
PASS_MM = 1.0


@dataclass
class Piece:
    """Rest positions (n x 3, m), each target's deltas (name -> n x 3), and triangles if a surface."""

    rest: np.ndarray
    deltas: dict[str, np.ndarray]
    faces: np.ndarray | None = None
    still_surface: Surface | None = field(default=None, repr=False)  # indexed once, if nothing moves it

    def posed(self, weights: dict[str, float]) -> np.ndarray:
        v = self.rest.copy()
        for name, w in weights.items():
            if w and name in self.deltas:
                v += w * self.deltas[name]
        return v


@dataclass
class MouthGeometry:
    upper_lip: Piece
    lower_lip: Piece
    upper_teeth: Piece
    lower_teeth: Piece
    lower_lip_rim: Piece | None = None  # the ring behind the lower lip's contour (its inner edge)


def read_mouth(path: str | Path) -> MouthGeometry:
    """The lips' contours and the teeth of a head glb, with their morph targets."""
    gltf = read_avatar(path)
    blob = binary_of(gltf)
    mesh = gltf.meshes[0]
    places = (mesh.extras or {}).get("contacts")
    names = (mesh.extras or {}).get("targetNames", [])
    need = ("upper_lip", "lower_lip", "upper_teeth", "lower_teeth")
    if not places or any(k not in places for k in need):
        raise InputError("no extras.contacts naming the lips' contours and the teeth (a head made by "
                         "`lipsync character` before they were recorded? make it again)", str(path),
                         "meshes[0]")
    out = {}
    for key in (*need, "lower_lip_rim"):
        if key not in places:
            continue
        place = places[key]
        prim = mesh.primitives[place["primitive"]]
        if "vertices" in place:
            rows = np.array(place["vertices"], dtype=np.int64)
        else:
            rows = np.arange(place["first"], place["first"] + place["count"])
        rest = accessor_data(gltf, blob, prim.attributes.POSITION).astype(float)[rows]
        deltas = {name: accessor_data(gltf, blob, t["POSITION"]).astype(float)[rows]
                  for name, t in zip(names, prim.targets or [], strict=False)}
        faces = None
        if "first" in place:
            tri = accessor_data(gltf, blob, prim.indices).astype(np.int64).reshape(-1, 3)
            inside = (tri >= rows[0]) & (tri < rows[-1] + 1)
            faces = tri[inside.all(axis=1)] - rows[0]
        out[key] = Piece(rest, deltas, faces)
    return MouthGeometry(**out)


def lip_gap(upper: np.ndarray, lower: np.ndarray, samples: int = 65) -> tuple[np.ndarray, np.ndarray]:
    """(x, gap) across the mouth's width between its corners: the upper contour's height minus
    the lower's at each x (m; negative where the lower lip is above the upper)."""
    lo_x = max(upper[:, 0].min(), lower[:, 0].min())
    hi_x = min(upper[:, 0].max(), lower[:, 0].max())
    xs = np.linspace(lo_x, hi_x, samples + 2)[1:-1]
    ou, ol = np.argsort(upper[:, 0]), np.argsort(lower[:, 0])
    gap = np.interp(xs, upper[ou, 0], upper[ou, 1]) - np.interp(xs, lower[ol, 0], lower[ol, 1])
    return xs, gap


def _front_teeth(piece: Piece, weights: dict[str, float], half_width: float) -> Surface:
    """The teeth posed, as a `Surface` of the triangles within reach of the lips (m); teeth no
    target moves (the upper ones) are indexed once."""
    still = not any(np.any(d) for d in piece.deltas.values())
    if still and piece.still_surface is not None:
        return piece.still_surface
    tri = (piece.rest if still else piece.posed(weights))[piece.faces]
    surface = Surface(tri[np.abs(tri[:, :, 0]).min(axis=1) <= half_width + 0.006])
    if still:
        piece.still_surface = surface
    return surface


def measure_pose(geom: MouthGeometry, weights: dict[str, float], tuck: bool = True) -> dict[str, float]:
    """One pose's contacts: ``seal_share`` (share of the mouth's width where the lips are within
    `SEAL_GAP_MM`), ``gap_mm`` (the gap's median over the middle half of the width),
    ``cross_mm`` (how far the lower lip's contour is above the upper's, worst place),
    ``tuck_mm`` (the lower lip's inner edge, its contour and the rim behind it, middle half of
    the width, to the upper teeth: nearest; NaN without ``tuck``), ``teeth_mm`` (how deep any
    of those points is inside a tooth)."""
    up, low = geom.upper_lip.posed(weights), geom.lower_lip.posed(weights)
    xs, gap = lip_gap(up, low)
    half = np.abs(xs) <= np.abs(xs).max() / 2
    gap_mm = gap * 1000
    width = max(np.abs(low[:, 0]).max(), 1e-9)
    ut = _front_teeth(geom.upper_teeth, weights, width)
    lt = _front_teeth(geom.lower_teeth, weights, width)
    inner = low if geom.lower_lip_rim is None else np.concatenate([low, geom.lower_lip_rim.posed(weights)])
    middle = inner[np.abs(inner[:, 0]) <= width / 2]
    reach = float(ut.distance(middle).min()) * 1000 if tuck and len(middle) else float("nan")
    pts = np.concatenate([up, inner])
    depth = max(float(ut.depth(pts).max(initial=0.0)), float(lt.depth(pts).max(initial=0.0)))
    return {"seal_share": float(np.mean(gap_mm <= SEAL_GAP_MM)),
            "gap_mm": float(np.median(gap_mm[half])),
            "cross_mm": float(max(0.0, -gap_mm.min())),
            "tuck_mm": reach, "teeth_mm": depth * 1000}


def clip_weights(clip, fps: float = 60.0) -> tuple[np.ndarray, list[dict[str, float]], dict[str, np.ndarray]]:
    """A clip sampled at ``fps``: times (s), each frame's target weights, the rig values."""
    times = np.arange(0.0, clip.duration + 1e-9, 1.0 / fps)
    values = clip.evaluate(times)
    w = rig.blendshape_weights(values)
    frames = [{k: float(v[i]) for k, v in w.items() if v[i]} for i in range(len(times))]
    return times, frames, values


def classify(values: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Which frames the rig calls sealed, and which an F/V contact (rig.toml's [contacts])."""
    aperture = rig.measure("lip_aperture", values)
    c = rig.CONTACTS
    return {"sealed": aperture <= c["seal_max_aperture"],
            "fv": (values["lower_lip_in"] >= c["labiodental_min_lower_lip_in"])
            & (aperture <= c["labiodental_max_aperture"]),
            "aperture": aperture}


def contact_summary(geom: MouthGeometry, frames: list[dict[str, float]],
                    kinds: dict[str, np.ndarray]) -> dict[str, float]:
    """Over a list of poses: how many are sealed and how many of them meet (`SEAL_GAP_MM` over
    `SEAL_WIDTH_SHARE` of the width), how many F/V contacts and how many reach the teeth
    (`TUCK_MM`), and the worst pass-through of the lips through each other and the teeth."""
    rows = [measure_pose(geom, w, tuck=bool(f_)) for w, f_ in zip(frames, kinds["fv"], strict=True)]
    seal = np.array([r["seal_share"] for r in rows])
    tuck = np.array([r["tuck_mm"] for r in rows])
    s, f = kinds["sealed"], kinds["fv"]
    return {"poses": len(rows),
            "sealed": int(s.sum()), "sealed_met": int((seal[s] >= SEAL_WIDTH_SHARE).sum()),
            "worst_seal_share": float(seal[s].min()) if s.any() else float("nan"),
            "fv": int(f.sum()), "fv_met": int((tuck[f] <= TUCK_MM).sum()),
            "worst_tuck_mm": float(np.nanmax(tuck[f])) if f.any() else float("nan"),
            "cross_mm": float(max(r["cross_mm"] for r in rows)),
            "teeth_mm": float(max(r["teeth_mm"] for r in rows))}


def aperture_sweep(geom: MouthGeometry, steps: int = 21) -> tuple[np.ndarray, np.ndarray]:
    """The lips' gap (mm, middle of the width) as the jaw opens from closed to full and then
    the lips part on top of it: lip aperture 0..2 in ``2 * steps`` poses."""
    out_a, out_g = [], []
    for jaw in np.linspace(0, 1, steps):
        out_a.append(jaw)
        out_g.append(measure_pose(geom, {"jaw_down": jaw})["gap_mm"])
    for lips in np.linspace(0, 1, steps)[1:]:
        out_a.append(1 + lips)
        out_g.append(measure_pose(geom, {"jaw_down": 1.0, "mouth_open": lips})["gap_mm"])
    return np.array(out_a), np.array(out_g)
