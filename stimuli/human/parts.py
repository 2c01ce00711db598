"""The human's parts made here, not in MakeHuman's mesh: teeth along the arch of its teeth
helpers, eyeballs (sclera, iris, pupil, cornea) at its eye joints, and a hair shell over its
scalp. Geometry only, in the character's frame (metres)."""

from __future__ import annotations

import numpy as np

from stimuli.human.subdivide import catmull_clark, triangles

_CUBE_V = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)], float)
_CUBE_Q = np.array([[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]])


def rounded_box(levels: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """A unit cube smoothed by Catmull-Clark into a rounded block (vertices, triangles)."""
    v, q = _CUBE_V, _CUBE_Q
    for _ in range(levels):
        s = catmull_clark(q, len(v))
        v, q = s.apply(v), s.quads
    v = v / np.abs(v).max(axis=0)
    # pushed towards the box (a superellipsoid), so a tooth has faces, not a pebble's roundness
    v = np.sign(v) * np.abs(v) ** 0.55
    return v / np.abs(v).max(axis=0) * 0.5, triangles(q)


def arch(front: np.ndarray) -> np.ndarray:
    """Fit z = a + b x^2 + c x^4 to the arch's front points (k x 3: x, y, z); returns (a, b, c)."""
    x2 = front[:, 0] ** 2
    m = np.stack([np.ones_like(x2), x2, x2**2], axis=1)
    return np.linalg.lstsq(m, front[:, 2], rcond=None)[0]


def teeth_row(coeffs: np.ndarray, edge_y: float, sizes_mm: list[list[float]], up: bool,
              levels: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """One arch of teeth, each a rounded block ([width, crown height, depth] mm, from the midline
    outwards, mirrored) standing on the arch, its biting edge at ``edge_y`` (m); ``up``: the crown
    grows upwards from the edge (the upper teeth)."""
    unit_v, unit_f = rounded_box(levels)
    a, b, c = coeffs
    verts, faces = [], []
    for side in (1.0, -1.0):
        s = 0.0  # arc length along the arch from the midline (m)
        for width, height, depth in sizes_mm:
            w, h, d = width / 1000, height / 1000, depth / 1000
            mid = s + w / 2
            # walk the arch to arc length `mid`
            xs = np.linspace(0, 0.05, 2001)
            zs = a + b * xs**2 + c * xs**4
            arc = np.concatenate([[0], np.cumsum(np.hypot(np.diff(xs), np.diff(zs)))])
            x0 = float(np.interp(mid, arc, xs))
            z0 = a + b * x0**2 + c * x0**4
            slope = 2 * b * x0 + 4 * c * x0**3
            tangent = np.array([1.0, 0.0, slope]) / np.hypot(1.0, slope)
            normal = np.array([-tangent[2], 0.0, tangent[0]])  # outwards (towards +z at the front)
            # a tooth: thin at its edge, full at its root; the labial face on the arch
            t = unit_v.copy()
            taper = 0.55 + 0.45 * (t[:, 1] + 0.5)  # 0 at the edge, 1 at the root
            local = np.stack([t[:, 0] * w * 0.96, (t[:, 1] + 0.5) * h, (t[:, 2] - 0.5) * d * taper], axis=1)
            if not up:
                local[:, 1] *= -1
            ex = tangent * side if side > 0 else np.array([tangent[0], 0, -tangent[2]])
            ez = normal if side > 0 else np.array([-normal[0], 0, normal[2]])
            p = np.array([x0 * side, edge_y, z0])
            world = p + local[:, :1] * ex + local[:, 1:2] * np.array([0, 1.0, 0]) + local[:, 2:3] * ez
            # the left side's frame is a turn of the right's, not a mirror: only the lower row's
            # flipped height turns the winding inside out
            f = unit_f if up else unit_f[:, ::-1]
            faces.append(f + sum(len(x) for x in verts))
            verts.append(world)
            s += w
    return np.concatenate(verts), np.concatenate(faces)


def sphere(center: np.ndarray, radius: float, rows: int = 24, cols: int = 32,
           axis_z: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A UV sphere about +z (poles on the z axis): vertices, triangles, and each vertex's angle
    from +z (rad), for cutting caps."""
    theta = np.linspace(0, np.pi, rows + 1)
    phi = np.linspace(0, 2 * np.pi, cols, endpoint=False)
    tt, pp = np.meshgrid(theta, phi, indexing="ij")
    v = np.stack([np.sin(tt) * np.cos(pp), np.sin(tt) * np.sin(pp), np.cos(tt)], axis=-1).reshape(-1, 3)
    faces = []
    for r in range(rows):
        for k in range(cols):
            a, b = r * cols + k, r * cols + (k + 1) % cols
            c, d = a + cols, b + cols
            faces += [[a, c, b], [b, c, d]]
    f = np.array(faces)
    f = f[np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1) > 1e-12]
    return center + radius * v, f, tt.reshape(-1)


def cap(vertices: np.ndarray, faces: np.ndarray, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The triangles with a ``keep`` triangle mask, compacted (a per-vertex mask: those whose
    vertices are all kept)."""
    f = faces[keep[faces].all(axis=1)] if len(keep) != len(faces) else faces[keep]
    used = np.unique(f)
    remap = np.full(len(vertices), -1)
    remap[used] = np.arange(len(used))
    return vertices[used], remap[f]
