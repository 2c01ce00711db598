"""The human character: the head, neck and shoulders of MakeHuman's hm08 base mesh, refined by
Catmull-Clark, with our teeth, eyes and hair, and our rig on it as morph targets with the same
names, meanings and signs as on the cartoon head (`stimuli.character.TARGETS`).

What comes from where is data, in ``human.toml``: the crop, the jaw (a turn about the head of
MakeHuman's jaw bone with that bone's skin weights), the expression units behind the lip, brow
and lid targets, and the sizes of our own shaping (the lips' parting, seal and tuck; the tongue).
Units are metres in the character's frame: +y up, the face along +z, the eyes' midpoint where
the cartoon head has it.
"""

from __future__ import annotations

import tomllib
from functools import lru_cache
from pathlib import Path

import numpy as np

from stimuli import character as cartoon
from stimuli.character import TARGETS, Character, Part
from stimuli.gltf import Material
from stimuli.human import parts, source
from stimuli.human.mouth import Mouth, edge_loop, find_mouth
from stimuli.human.subdivide import catmull_clark, triangles

SPEC_PATH = Path(__file__).with_name("human.toml")


def spec() -> dict:
    data = tomllib.loads(SPEC_PATH.read_text())
    if data.get("format") != "lipsync.human" or data.get("version") != 1:
        raise ValueError(f"{SPEC_PATH}: expected format lipsync.human version 1")
    return data


MATERIALS = {name: Material(name, (*m["color"], 1.0), m["roughness"])
             for name, m in spec()["materials"].items()}


def _smoothstep(e0, e1, x):
    t = np.clip((np.asarray(x, dtype=float) - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3 - 2 * t)


class _Frame:
    """Source decimetres -> character metres."""

    def __init__(self, mesh: source.BaseMesh, frame: dict):
        self.scale = frame["scale"]
        eyes = (mesh.centre("joint-l-eye") + mesh.centre("joint-r-eye")) / 2
        self.offset = np.array(frame["eyes_at"]) - eyes * self.scale

    def __call__(self, v_dm: np.ndarray) -> np.ndarray:
        return v_dm * self.scale + self.offset


class _Refined:
    """The cropped skin before and after subdivision: ``apply`` carries any per-vertex data of
    the whole source mesh onto the refined skin."""

    def __init__(self, quads_src: np.ndarray, levels: int):
        self.used = np.unique(quads_src)
        remap = np.full(int(quads_src.max()) + 1, -1)
        remap[self.used] = np.arange(len(self.used))
        self.remap = remap
        q = remap[quads_src]
        self.steps = []
        n = len(self.used)
        for _ in range(levels):
            s = catmull_clark(q, n)
            self.steps.append(s)
            q, n = s.quads, s.matrix.shape[0]
        self.quads = q
        self.n = n

    def apply(self, values_src: np.ndarray) -> np.ndarray:
        out = values_src[self.used]
        for s in self.steps:
            out = s.apply(out)
        return out

    def loop(self, loop_src: list[int]) -> list[int]:
        """A closed edge loop of the source, as the refined mesh's loop (edge points between)."""
        loop = [int(self.remap[v]) for v in loop_src]
        for s, n in zip(self.steps, [len(self.used)] + [st.matrix.shape[0] for st in self.steps[:-1]],
                        strict=True):
            index = {(int(a), int(b)): k for k, (a, b) in enumerate(s.edges)}
            out = []
            for a, b in zip(loop, loop[1:] + loop[:1], strict=True):
                out += [a, n + index[(min(a, b), max(a, b))]]
            loop = out
        return loop


def _rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _turn(v: np.ndarray, pivot: np.ndarray, angle: float) -> np.ndarray:
    return (v - pivot) @ _rot_x(angle).T + pivot - v


def _unit_deltas(units: dict, n_src: int, frame: _Frame) -> dict[str, np.ndarray]:
    """Each target's MakeHuman units summed with their weights, source vertices, metres."""
    out = {}
    for name, entries in units.items():
        if name == "set":
            continue
        total = np.zeros((n_src, 3))
        for unit, weight in entries:
            if weight:
                total += weight * source.target(f"expression/units/{units['set']}/{unit}", n_src)
        out[name] = total * frame.scale
    return out


def _partner(v: np.ndarray, mine: np.ndarray, other: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``values`` (per vertex) of the ``other`` half of the lips' contour, at the x of each vertex
    of ``mine``: the point across the mouth from it."""
    order = other[np.argsort(v[other, 0])]
    if values.ndim == 1:
        return np.interp(v[mine, 0], v[order, 0], values[order])
    return np.stack([np.interp(v[mine, 0], v[order, 0], values[order, k]) for k in range(values.shape[1])], 1)


def _spread(corr: np.ndarray, mouth: Mouth, rings: float, where: np.ndarray | None = None) -> np.ndarray:
    """A correction set on the contour's vertices carried to every vertex near it (each takes
    its nearest contour vertex's), fading out over ``rings`` hops; only ``where`` if given."""
    near = np.isfinite(mouth.distance) & (mouth.distance <= 3 * rings)
    if where is not None:
        near &= where
    out = np.zeros_like(corr)
    out[near] = corr[mouth.origin[near]] * np.exp(-((mouth.distance[near] / rings) ** 2))[:, None]
    return out


def _close_slit(v: np.ndarray, mouth: Mouth, rings: float) -> np.ndarray:
    """The neutral expression's correction: the two halves of the lips' inner contour meet at
    their middle (at the same x), fading out over ``rings`` hops on each lip."""
    corr = np.zeros_like(v)
    for mine, other in ((mouth.upper, mouth.lower), (mouth.lower, mouth.upper)):
        corr[mine, 1:] = (_partner(v, mine, other, v[:, 1:]) - v[mine, 1:]) / 2
    return _spread(corr, mouth, rings)


def _pruned(delta: np.ndarray, below_mm: float) -> np.ndarray:
    """``delta`` with the moves shorter than ``below_mm`` set to zero: the fading tails of the
    expression units and skin weights, which no one sees but every frame would pose and upload."""
    out = delta.copy()
    out[np.linalg.norm(delta, axis=1) < below_mm / 1000] = 0.0
    return out


def _same_height(v: np.ndarray, delta: np.ndarray, mouth: Mouth, rings: float) -> np.ndarray:
    """The correction that makes ``delta`` move both lips' contours up or down alike (by their
    mean at each x), fading out over ``rings`` hops, so the target cannot part sealed lips."""
    corr = np.zeros_like(v)
    for mine, other in ((mouth.upper, mouth.lower), (mouth.lower, mouth.upper)):
        corr[mine, 1] = (_partner(v, mine, other, delta[:, 1]) - delta[mine, 1]) / 2
    return _spread(corr, mouth, rings)


def _upper_follows(v: np.ndarray, delta: np.ndarray, mouth: Mouth, rings: float) -> np.ndarray:
    """The correction that makes the upper lip's contour rise as the lower's does under
    ``delta``, fading out over ``rings`` hops on the upper lip."""
    corr = np.zeros_like(v)
    corr[mouth.upper, 1] = _partner(v, mouth.upper, mouth.lower, delta[:, 1]) - delta[mouth.upper, 1]
    return _spread(corr, mouth, rings, mouth.lower_share < 0.5)


def _lip_fields(v: np.ndarray, mouth: Mouth, spread: float) -> dict[str, np.ndarray]:
    """Weights over the skin: each lip's zone (1 at the contour, fading over ``spread`` hops),
    the jaw-free middle of the mouth's width (1 at the midline, 0 at the corners)."""
    corner = float(np.abs(v[mouth.contour, 0]).max())
    zone = np.exp(-((np.minimum(mouth.distance, 1e3) / spread) ** 2))
    lower = zone * mouth.lower_share
    upper = zone * (1 - mouth.lower_share)
    mid = np.clip(1 - (v[:, 0] / (corner * 1.05)) ** 2, 0, 1)
    return {"lower": lower, "upper": upper, "mid": mid, "corner": corner, "zone": zone}


class HumanBuild:
    """The steps of `build_human`, each a method, their results kept for the tests' measures."""

    def __init__(self):
        self.spec = spec()
        self.mesh = source.base_mesh()
        self.frame = _Frame(self.mesh, self.spec["frame"])
        self.n_src = len(self.mesh.vertices)
        self.units = _unit_deltas(self.spec["units"], self.n_src, self.frame)
        self.pivot = self.frame(self.mesh.centre(self.spec["jaw"]["pivot"]))
        self.eyes = tuple(self.frame(self.mesh.centre(g)) for g in ("joint-l-eye", "joint-r-eye"))
        self.head_pivot = self.frame(self.mesh.centre("joint-head"))  # the head bone's own pivot
        self._teeth_arches()
        coeffs, edge_y = self.arches["upper"]
        self.upper_teeth_mesh = parts.teeth_row(coeffs, edge_y, self.spec["teeth"]["upper"], True)

    # --- skin -----------------------------------------------------------------------------

    def skin(self) -> tuple[Part, Part, Mouth]:
        crop, mouth_spec = self.spec["crop"], self.spec["mouth"]
        m = self.mesh
        body = m.quads[m.quad_groups == "body"]
        y, x = m.vertices[:, 1], m.vertices[:, 0]
        keep = body[((y[body] > crop["min_y_dm"]) & (np.abs(x[body]) < crop["max_abs_x_dm"])).all(axis=1)]
        refined = _Refined(keep, crop["subdivisions"])
        self.refined = refined
        h = 2 ** crop["subdivisions"]  # hops per source ring
        v = self.frame(refined.apply(m.vertices))
        src_loop = edge_loop(keep, self.n_src, *mouth_spec["contact_edge"])
        mouth = find_mouth(v, refined.quads, refined.loop(src_loop))
        v = v + _close_slit(v, mouth, mouth_spec["close_rings"] * h)
        self.mouth = mouth
        fields = _lip_fields(v, mouth, self.spec["lips"]["spread_rings"] * h)
        self.fields = fields
        deltas = self._skin_deltas(v, mouth, fields, refined)
        self.skin_deltas = deltas
        labels = self._labels(v, mouth, fields["corner"], h)
        tri = triangles(refined.quads)
        # a triangle touching the cavity is cavity (labels: 0 skin, 1 lips, 2 cavity)
        tri_label = labels[tri].max(axis=1)
        neck_cut = self.frame(np.array([0, self.spec["crop"]["neck_cut_dm"], 0]))[1]
        overlap = self.spec["crop"]["neck_overlap_dm"] * self.frame.scale
        tri_y = v[tri, 1].mean(axis=1)
        self.skin_vertices = v
        head_parts = []
        for label, material in ((0, "skin"), (1, "lips"), (2, "cavity")):
            f = tri[(tri_label == label) & (tri_y >= neck_cut)]
            head_parts.append(self._part(f"human_{material}", v, f, material, "face", deltas))
        neck_f = tri[(tri_label == 0) & (tri_y < neck_cut + overlap)]
        neck_v = v.copy()
        inset = self.spec["crop"]["neck_inset_mm"] / 1000
        hidden = v[:, 1] >= neck_cut - 0.002
        # drawn in along the surface's normal, under the head's skin, so the two never fight
        normals = cartoon.vertex_normals(v, tri)
        neck_v[hidden] -= inset * normals[hidden]
        neck = self._part("neck", neck_v, neck_f, "skin", "fixed", None)
        return head_parts, neck, mouth

    def _labels(self, v: np.ndarray, mouth: Mouth, corner: float, h: int) -> np.ndarray:
        m = self.spec["mouth"]
        d = mouth.distance
        lips = mouth.outside & (d <= m["lip_rings"] * h) & (np.abs(v[:, 0]) <= corner * 1.02)
        inner = ~mouth.outside
        label = np.zeros(len(v), np.int64)
        label[lips | (inner & (d <= m["inner_lip_rings"] * h))] = 1
        label[inner & (d > m["inner_lip_rings"] * h)] = 2
        return label

    def _jaw_weights(self, v: np.ndarray, refined: _Refined) -> np.ndarray:
        dense = source.bone_weights(self.spec["jaw"]["bone"], self.n_src)
        jw = np.clip(refined.apply(dense), 0, 1)
        neck_cut = self.frame(np.array([0, self.spec["crop"]["neck_cut_dm"], 0]))[1]
        # nothing moves at the neck's seam, so a jaw drop opens no gap there
        return jw * _smoothstep(neck_cut + 0.004, neck_cut + 0.03, v[:, 1])

    def _skin_deltas(self, v, mouth: Mouth, f: dict, refined: _Refined) -> dict[str, np.ndarray]:
        jaw, lips = self.spec["jaw"], self.spec["lips"]
        d = {name: np.zeros_like(v) for name in TARGETS}
        jw = self._jaw_weights(v, refined)
        self.jaw_weights = jw
        for name, unit in self.units.items():
            d[name] = refined.apply(unit)
        d["mouth_narrow"][:, 2] *= 1 - (1 - self.spec["shaping"]["narrow_lower_forward"]) * np.clip(
            f["lower"] / max(float(f["lower"].max()), 1e-12) * 2, 0, 1)
        open_ = _turn(v, self.pivot, jaw["open_rad"])
        d["jaw_down"] = open_ * jw[:, None]
        d["jaw_up"] = _turn(v, self.pivot, -jaw["clench_rad"]) * jw[:, None]
        d["jaw_forward"][:, 2] = jaw["forward_mm"] / 1000 * jw
        d["jaw_back"][:, 2] = -jaw["back_mm"] / 1000 * jw
        mm = 1 / 1000
        upper, lower, mid = f["upper"], f["lower"], f["mid"] ** 0.5
        d["mouth_open"][:, 1] = (lips["open_upper_mm"] * upper - lips["open_lower_mm"] * lower) * mm * mid
        # the seal: the lower lip back up by what the jaw took it down (exactly 1 on the contour)
        seal = lower / np.maximum(f["zone"], 1e-12) * f["zone"] ** 0.5
        seal[mouth.lower] = 1.0
        d["mouth_close"] = -open_ * (jw * seal)[:, None]
        d["lower_lip_lift"] = d["mouth_close"].copy()
        d["lower_lip_lift"][:, 1] += lips["lift_upper_mm"] * mm * upper * mid
        d["mouth_close"][:, 1] += (lips["press_lower_mm"] * lower - lips["press_upper_mm"] * upper) * mm * mid
        for name, key, w in (("upper_lip_in", "upper_in_mm", upper), ("upper_lip_out", "upper_out_mm", upper),
                             ("lower_lip_out", "lower_out_mm", lower)):
            dy, dz = lips[key]
            d[name][:, 1] = dy * mm * w * mid
            d[name][:, 2] = dz * mm * w * mid
        d["lower_lip_in"] = self._tuck(v, mouth, f, 2 ** self.spec["crop"]["subdivisions"])
        cheeks = {k: np.zeros_like(v) for k in ("cheek_squint", "cheek_puff")}
        cartoon.cheek_deltas(cheeks, v)
        d.update(cheeks)
        for name in self.spec["mouth"]["keep_sealed"]:
            d[name] = d[name] + _same_height(v, d[name], mouth, self.spec["mouth"]["close_rings"] * 2)
        return d

    def _rim(self, mouth: Mouth, h: int) -> np.ndarray:
        """The lower lip's inner rim: the ring behind its contour, on the mouth's side."""
        return np.flatnonzero(~mouth.outside & (mouth.distance >= 1) & (mouth.distance <= h)
                              & (mouth.lower_share > 0.5))

    def _face_line(self, x: float) -> tuple[float, float, float]:
        """The upper teeth's labial face at ``x`` (m) as a line in (y, z): (edge height, z at the
        edge, dz/dy), fitted to the teeth's frontmost vertices above their biting edge."""
        tv = self.upper_teeth_mesh[0]
        col = tv[np.abs(tv[:, 0] - x) < 0.0015]
        y_e = float(col[:, 1].min())
        ys, zs = [], []
        for y0 in np.arange(y_e + 0.0005, y_e + 0.006, 0.0005):
            band = col[np.abs(col[:, 1] - y0) < 0.00035]
            if len(band):
                ys.append(y0)
                zs.append(band[:, 2].max())
        k, z0 = np.polyfit(np.array(ys) - y_e, zs, 1)
        return y_e, float(z0), float(k)

    def _tuck(self, v, mouth: Mouth, f: dict, h: int) -> np.ndarray:
        """lower_lip_in at full weight: the lower lip's inner rim slid up the upper incisors'
        labial face, `tuck_height_mm` above their edge and `tuck_depth_mm` into it. The rim
        travels a straight line that meets the face early (the F/V contact's weight) and then runs
        along it, so every tuck from a contact's threshold to full keeps the rim at the teeth."""
        lips = self.spec["lips"]
        rim = self._rim(mouth, h)
        step = np.zeros_like(v)
        for i in mouth.lower:
            mine = rim[mouth.origin[rim] == i]
            start = v[mine].mean(axis=0) if len(mine) else v[i]
            y_e, z0, k = self._face_line(float(v[i, 0]))
            rise = lips["tuck_height_mm"] / 1000
            goal = np.array([v[i, 0], y_e + rise, z0 + k * rise - lips["tuck_depth_mm"] / 1000])
            step[i] = (goal - start) * f["mid"][i] ** 0.5
        near = np.isfinite(mouth.distance)
        out = np.zeros_like(v)
        out[near] = step[mouth.origin[near]] * (f["lower"][near] ** 0.7)[:, None]
        out[mouth.lower] = step[mouth.lower]
        out[rim] = step[mouth.origin[rim]]
        # the upper lip rides on the tucked lower lip: their contours rise together, so a tuck
        # neither parts sealed lips nor pushes one lip through the other
        return out + _upper_follows(v, out, mouth, self.spec["mouth"]["close_rings"] * h)

    # --- teeth, tongue, eyes, lashes, brows, hair -----------------------------------------

    def _teeth_arches(self) -> None:
        m = self.mesh
        self.arches = {}
        for name in ("upper", "lower"):
            vv = self.frame(m.vertices[m.groups[f"helper-{name}-teeth"]])
            front = []
            for xb in np.linspace(0, vv[:, 0].max(), 8):
                sel = vv[np.abs(vv[:, 0] - xb) < 0.004]
                if len(sel):
                    front.append(sel[np.argmax(sel[:, 2])])
            front = np.array(front)
            edge_y = vv[:, 1].min() if name == "upper" else vv[:, 1].max()
            self.arches[name] = (parts.arch(front), float(edge_y))

    def teeth(self) -> list[Part]:
        out = []
        for name, up in (("upper", True), ("lower", False)):
            coeffs, edge_y = self.arches[name]
            v, f = (self.upper_teeth_mesh if up else
                    parts.teeth_row(coeffs, edge_y, self.spec["teeth"][name], up))
            role = f"{name}_teeth"
            p = Part(role, v, f, "teeth", role)
            p.deltas = self._rigid_jaw(v) if name == "lower" else {t: np.zeros_like(v) for t in TARGETS}
            out.append(p)
        return out

    def _rigid_jaw(self, v: np.ndarray) -> dict[str, np.ndarray]:
        jaw = self.spec["jaw"]
        d = {t: np.zeros_like(v) for t in TARGETS}
        d["jaw_down"] = _turn(v, self.pivot, jaw["open_rad"])
        d["jaw_up"] = _turn(v, self.pivot, -jaw["clench_rad"])
        d["jaw_forward"][:, 2] = jaw["forward_mm"] / 1000
        d["jaw_back"][:, 2] = -jaw["back_mm"] / 1000
        return d

    def tongue(self) -> Part:
        m = self.mesh
        q = m.quads[m.quad_groups == "helper-tongue"]
        r = _Refined(q, self.spec["tongue"]["subdivisions"])
        v = self.frame(r.apply(m.vertices))
        p = Part("tongue", v, triangles(r.quads), "tongue", "tongue")
        d = self._rigid_jaw(v)
        tip_z = v[:, 2].max()
        tip = _smoothstep(tip_z - 0.028, tip_z, v[:, 2]) ** 1.5
        # the tip up to the alveolar ridge behind the upper incisors, the blade following
        (a, _, _), edge_y = self.arches["upper"]
        rise = (edge_y + 0.006) - v[:, 1][np.argmax(v[:, 2])]
        d["tongue_up"][:, 1] = rise * tip
        d["tongue_up"][:, 2] = 0.003 * tip
        d["tongue_up"][:, 0] = -0.25 * v[:, 0] * tip
        d["tongue_down"][:, 1] = -0.004 * (0.4 + 0.6 * tip)
        p.deltas = d
        return p

    def eyes_parts(self) -> list[Part]:
        e = self.spec["eyes"]
        out = []
        skin = self.skin_vertices
        for side, c in ((1.0, self.eyes[0]), (-1.0, self.eyes[1])):
            r = np.linalg.norm(skin - c, axis=1)
            ahead = skin[:, 2] > c[2] + 0.004
            # the lids' rims rest on the eyeball: its radius from the nearest skin in front
            rim = r[ahead & (r < 0.02)]
            radius = float(np.percentile(rim, 2)) - 0.0003 if len(rim) else 0.012
            v, f, theta = parts.sphere(c, radius, *e["grid"])
            iris_a = np.arcsin(e["iris_radius_mm"] / 1000 / radius)
            pupil_a = np.arcsin(e["pupil_radius_mm"] / 1000 / radius)
            # the cornea's bulge over the iris (a clear dome drawn as the iris's own shape)
            bulge = e["cornea_bulge_mm"] / 1000 * np.clip(1 - (theta / iris_a) ** 2, 0, 1)
            v = v + (v - c) / radius * bulge[:, None]
            tag = "l" if side > 0 else "r"
            # each triangle to one part by its centre's angle, so the parts meet without a seam
            tri_theta = theta[f].mean(axis=1)
            layers = (("sclera", "sclera", iris_a, np.pi + 1), ("iris", "iris", pupil_a, iris_a),
                      ("pupil", "pupil", -1, pupil_a))
            for name, material, lo, hi in layers:
                pv, pf = parts.cap(v, f, (tri_theta >= lo) & (tri_theta < hi))
                p = Part(f"{name}_{tag}", pv, pf, material, "eye", side)
                p.deltas = {t: np.zeros_like(pv) for t in TARGETS}
                out.append(p)
        self.eye_radius = radius
        return out

    def lashes(self) -> list[Part]:
        m = self.mesh
        out = []
        for tag in ("l", "r"):
            # the upper lashes (MakeHuman's second set); the lower ones read as a painted line
            q = m.quads[m.quad_groups == f"helper-{tag}-eyelashes-2"]
            used = np.unique(q)
            remap = np.full(self.n_src, -1)
            remap[used] = np.arange(len(used))
            t = triangles(remap[q])
            v = self.frame(m.vertices[used])
            # drawn with the brows' material: one draw call fewer per eye in VR
            p = Part(f"lashes_{tag}", v, np.concatenate([t, t[:, ::-1]]), "brows", "lid")
            p.deltas = {k: np.zeros_like(v) for k in TARGETS}
            for k, unit in self.units.items():
                p.deltas[k] = unit[used]
            out.append(p)
        return out

    def brows(self, skin: Part) -> list[Part]:
        """Brows as a thin layer over the skin where they grow, moving with it."""
        v = skin.vertices
        out = []
        for side, c in ((1.0, self.eyes[0]), (-1.0, self.eyes[1])):
            rel = v - c
            along = rel[:, 0] * side  # towards the temple
            t = np.clip((along + 0.016) / 0.040, 0, 1)
            centre_y = 0.0125 + 0.006 * np.sin(np.pi * np.clip(t * 1.1, 0, 1)) - 0.004 * t
            half = 0.0031 * (1 - 0.6 * t)
            inside = ((along > -0.017) & (along < 0.025) & (np.abs(rel[:, 1] - centre_y) < half)
                      & (rel[:, 2] > 0))
            f = skin.faces[inside[skin.faces].all(axis=1)]
            if not len(f):
                continue
            normals = cartoon.vertex_normals(v, skin.faces)
            lifted = v + 0.0006 * normals
            part = self._part(f"brow_{'l' if side > 0 else 'r'}", lifted, f, "brows", "face", skin.deltas)
            out.append(part)
        return out

    def hair(self, skin: Part) -> Part:
        h = self.spec["hair"]
        v = skin.vertices
        src = (v - self.frame.offset) / self.frame.scale  # back in the source's dm
        front = _smoothstep(h["ear_front_z_dm"], h["ear_front_z_dm"] + 0.5, src[:, 2])
        line = h["nape_y_dm"] + (h["temple_y_dm"] - h["nape_y_dm"]) * front
        line = line + (h["front_y_dm"] - h["temple_y_dm"]) * front * _smoothstep(0.7, 0.2, np.abs(src[:, 0]))
        above = src[:, 1] - line
        # the ears stay bare: an ellipse (y, z) around each, off the side of the head
        (ey, ez), (ry, rz) = h["ear_centre_dm"], h["ear_radii_dm"]
        ear = (np.abs(src[:, 0]) > h["ear_x_dm"]) & (
            ((src[:, 1] - ey) / ry) ** 2 + ((src[:, 2] - ez) / rz) ** 2 < 1)
        above = np.where(ear, -1.0, above)
        # the shell runs on past the hairline, sinking under the skin, so the line the two
        # surfaces cut is smooth, not the mesh's steps
        inside = above > -0.12
        f = skin.faces[inside[skin.faces].all(axis=1)]
        normals = cartoon.vertex_normals(v, skin.faces)
        grow = _smoothstep(0.0, 0.35, above)
        thick = (h["edge_mm"] + (h["thickness_mm"] - h["edge_mm"]) * grow) / 1000
        thick = np.where(above < 0, h["edge_mm"] / 1000 * (1 + above / 0.06), thick)
        part = self._part("hair", v + normals * thick[:, None], f, "hair", "fixed", None)
        return part

    # --- assembly -------------------------------------------------------------------------

    def _part(self, name, v, f, material, role, deltas, side: float = 0.0) -> Part:
        used = np.unique(f)
        self._kept = getattr(self, "_kept", {})
        self._kept[name] = used
        remap = np.full(len(v), -1)
        remap[used] = np.arange(len(used))
        p = Part(name, v[used], remap[f], material, role, side)
        p.deltas = ({k: _pruned(deltas[k][used], self.spec["crop"]["prune_mm"]) for k in TARGETS}
                    if deltas is not None else {k: np.zeros((len(used), 3)) for k in TARGETS})
        return p

    def build(self) -> Character:
        head_parts, neck, _ = self.skin()
        # the brows and hair are layers over the whole head's skin
        whole = self._part("whole", self.skin_vertices, triangles(self.refined.quads), "skin", "face",
                           self.skin_deltas)
        parts_ = [*head_parts, neck, *self.teeth(), self.tongue(), *self.eyes_parts(), *self.lashes(),
                  *self.brows(whole), self.hair(whole)]
        pivots = {"head": self.head_pivot, "neck": self.head_pivot,
                  "eye_l": self.eyes[0], "eye_r": self.eyes[1]}
        index = {int(v): k for k, v in enumerate(self._kept["human_lips"])}
        rim = self._rim(self.mouth, 2 ** self.spec["crop"]["subdivisions"])
        contours = {name: ("human_lips", np.array([index[int(v)] for v in ring if int(v) in index]))
                    for name, ring in (("upper_lip", self.mouth.upper), ("lower_lip", self.mouth.lower),
                                       ("lower_lip_rim", rim))}
        return Character(parts_, name="human", pivots=pivots, eyes=self.eyes, materials=MATERIALS,
                         asset=dict(source.SOURCE), contours=contours)


@lru_cache(maxsize=1)
def build_human() -> Character:
    """The human character (built once per process: about a second)."""
    return HumanBuild().build()
