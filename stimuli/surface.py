"""Distances to triangle surfaces and whether points are inside them: plain numpy, for the
contact measures (`stimuli.contacts`). Lengths are in the points' own units."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

_CHUNK = 64
#: How many triangles (the nearest by centre) `Surface` tries per point: far more than a point
#: can be nearest to on a mesh of small, even triangles.
CANDIDATES = 24


def _nearest_per_point(p: np.ndarray, tri: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """As `nearest_on_triangles`, but each point with its own triangles: p (k x 3),
    tri (k x c x 3 x 3); returns (distance, nearest point, index into each point's c)."""
    a, b, c = tri[:, :, 0], tri[:, :, 1], tri[:, :, 2]
    q = p[:, None, :]
    ab, ac, ap = b - a, c - a, q - a
    d00, d01, d11 = (ab * ab).sum(-1), (ab * ac).sum(-1), (ac * ac).sum(-1)
    d20, d21 = (ab * ap).sum(-1), (ac * ap).sum(-1)
    den = np.where(np.abs(d00 * d11 - d01 * d01) < 1e-30, 1e-30, d00 * d11 - d01 * d01)
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    best = a + v[..., None] * ab + w[..., None] * ac
    outside = (v < 0) | (w < 0) | (v + w > 1)
    edge_best = np.full(best.shape, np.inf)
    edge_d = np.full(v.shape, np.inf)
    for e0, e1 in ((a, b), (b, c), (c, a)):
        e = e1 - e0
        t = np.clip(((q - e0) * e).sum(-1) / np.maximum((e * e).sum(-1), 1e-30), 0, 1)
        on = e0 + t[..., None] * e
        d = np.linalg.norm(q - on, axis=-1)
        closer = d < edge_d
        edge_d = np.where(closer, d, edge_d)
        edge_best = np.where(closer[..., None], on, edge_best)
    best = np.where(outside[..., None], edge_best, best)
    d = np.linalg.norm(q - best, axis=-1)
    j = d.argmin(axis=1)
    rows = np.arange(len(j))
    return d[rows, j], best[rows, j], j


class Surface:
    """A closed, outward-wound triangle surface (m x 3 x 3), indexed for nearest-point queries:
    each point is tried against the `CANDIDATES` triangles whose centres are nearest it."""

    def __init__(self, tri: np.ndarray):
        self.tri = tri
        self.k = min(CANDIDATES, len(tri))
        self.tree = cKDTree(tri.mean(axis=1)) if len(tri) else None

    def nearest(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(distance, nearest point, triangle index) for each point (k x 3)."""
        _, idx = self.tree.query(p, k=self.k)
        idx = idx.reshape(len(p), -1)
        d, near, j = _nearest_per_point(p, self.tri[idx])
        return d, near, idx[np.arange(len(p)), j]

    def distance(self, p: np.ndarray) -> np.ndarray:
        return self.nearest(p)[0] if len(p) and self.tree is not None else np.full(len(p), np.inf)

    def depth(self, p: np.ndarray) -> np.ndarray:
        """How deep each point is inside (0 outside): its distance, where it lies behind the
        nearest triangle's face."""
        if not len(p) or self.tree is None:
            return np.zeros(len(p))
        dist, near, which = self.nearest(p)
        t = self.tri[which]
        normal = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        return np.where(np.einsum("ij,ij->i", p - near, normal) < 0, dist, 0.0)


def nearest_on_triangles(p: np.ndarray, tri: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each point (k x 3), the nearest point on any of the triangles (m x 3 x 3), trying
    them all: (distance (k,), the nearest point (k x 3), its triangle's index (k,)). The
    reference `Surface` is held to."""
    out = [_nearest_per_point(p[i:i + _CHUNK], np.broadcast_to(tri, (len(p[i:i + _CHUNK]), *tri.shape)))
           for i in range(0, len(p), _CHUNK)]
    return tuple(np.concatenate([o[k] for o in out]) for k in range(3))
