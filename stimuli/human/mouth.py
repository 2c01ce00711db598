"""The mouth's topology on a quad mesh: the lips' inner contour (the slit's edge loop), how far
every vertex is from it in edge hops, which side of it (face or mouth bag) and which lip it
belongs to. Pure functions on vertex and quad arrays."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np


def neighbours(quads: np.ndarray, n: int) -> list[list[int]]:
    """Each vertex's edge neighbours."""
    a, b = quads.reshape(-1), np.roll(quads, -1, axis=1).reshape(-1)
    pairs = np.unique(np.concatenate([np.stack([a, b], 1), np.stack([b, a], 1)]), axis=0)
    starts = np.searchsorted(pairs[:, 0], np.arange(n + 1))
    second = pairs[:, 1].tolist()
    return [second[starts[i]:starts[i + 1]] for i in range(n)]


def edge_loop(quads: np.ndarray, n: int, a: int, b: int) -> list[int]:
    """The quad edge loop through edge (a, b): at each valence-4 vertex it goes on along the edge
    that shares no face with the one it came by; it ends where it closes or meets a pole."""
    nb = neighbours(quads, n)
    faces_of: list[list[int]] = [[] for _ in range(n)]
    for k, q in enumerate(quads):
        for x in q:
            faces_of[x].append(k)
    path = [a, b]
    while len(path) < n:
        prev, cur = path[-2], path[-1]
        if len(nb[cur]) != 4:
            break
        shared = {int(x) for k in faces_of[cur] if prev in quads[k] for x in quads[k]}
        nxt = [m for m in nb[cur] if m not in shared]
        if len(nxt) != 1 or nxt[0] == path[0]:
            break
        path.append(nxt[0])
    return path


def hops(nb: list[list[int]], sources: list[int],
         blocked: set[int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Breadth-first edge hops from ``sources`` (inf where unreachable) and, per vertex, the
    source it was reached from; ``blocked`` vertices are neither entered nor passed."""
    dist = np.full(len(nb), np.inf)
    origin = np.full(len(nb), -1)
    queue = deque()
    for s in sources:
        dist[s], origin[s] = 0, s
        queue.append(s)
    while queue:
        v = queue.popleft()
        for m in nb[v]:
            if dist[m] == np.inf and not (blocked and m in blocked):
                dist[m], origin[m] = dist[v] + 1, origin[v]
                queue.append(m)
    return dist, origin


@dataclass(frozen=True)
class Mouth:
    """``upper`` and ``lower``: the contour's two halves (vertex indices, corner to corner);
    ``outside``: vertices on the face's side of the contour (the rest, off it, are the mouth
    bag); ``distance``: hops from the contour; ``lower_share``: 0 on the upper lip's side, 1 on
    the lower's; ``origin``: the contour vertex each vertex is nearest to."""

    upper: np.ndarray
    lower: np.ndarray
    outside: np.ndarray
    distance: np.ndarray
    lower_share: np.ndarray
    origin: np.ndarray

    @property
    def contour(self) -> np.ndarray:
        return np.concatenate([self.upper, self.lower])


def find_mouth(vertices: np.ndarray, quads: np.ndarray, loop: list[int]) -> Mouth:
    """The mouth of a mesh whose lips' inner contour is the closed vertex ``loop``."""
    n = len(vertices)
    nb = neighbours(quads, n)
    loop_arr = np.array(loop)
    x = vertices[loop_arr, 0]
    # the corners: the loop's two extremes in x split it into the two lips
    i, j = sorted((int(np.argmax(x)), int(np.argmin(x))))
    half_a = loop_arr[i:j + 1]
    half_b = np.concatenate([loop_arr[j:], loop_arr[:i + 1]])
    if vertices[half_a, 1].mean() > vertices[half_b, 1].mean():
        upper, lower = half_a, half_b
    else:
        upper, lower = half_b, half_a
    on_loop = set(loop)
    face_seed = int(np.argmax(vertices[:, 2] - 10 * np.abs(vertices[:, 0])))  # the nose's tip
    reach, _ = hops(nb, [face_seed], on_loop)
    outside = np.isfinite(reach)
    outside[loop_arr] = True
    distance, origin = hops(nb, list(loop))
    du, _ = hops(nb, [int(v) for v in upper if v not in (loop_arr[i], loop_arr[j])])
    dl, _ = hops(nb, [int(v) for v in lower if v not in (loop_arr[i], loop_arr[j])])
    du, dl = np.minimum(du, 1e6), np.minimum(dl, 1e6)
    share = du / np.maximum(du + dl, 1e-9)
    share[lower] = 1.0
    share[upper] = 0.0
    return Mouth(upper, lower, outside, distance, share, origin)
