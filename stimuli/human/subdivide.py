"""Catmull-Clark subdivision of a quad mesh as a sparse matrix: positions and every morph
target's deltas are refined by the same linear map, so a target keeps its meaning on the finer
mesh. An open edge (the cut at the shoulders) follows the boundary rules (its curve is a cubic
B-spline of the boundary), so a cut stays where it was."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse


@dataclass(frozen=True)
class Subdivision:
    """``matrix`` (new vertices x old vertices) maps old positions to new ones; ``quads`` the
    new faces. The first rows are the old vertices (same order), then one per edge
    (``edges``, the pairs of old vertices), then one per old face."""

    matrix: sparse.csr_matrix
    quads: np.ndarray
    edges: np.ndarray

    def apply(self, values: np.ndarray) -> np.ndarray:
        """Per-vertex values (n x k) on the new mesh."""
        return np.asarray(self.matrix @ values)


def catmull_clark(quads: np.ndarray, n_vertices: int) -> Subdivision:
    """One level of Catmull-Clark over quads (m x 4) on ``n_vertices`` vertices."""
    m = len(quads)
    corners = quads.reshape(-1)
    face_of = np.repeat(np.arange(m), 4)
    a, b = quads.reshape(-1), np.roll(quads, -1, axis=1).reshape(-1)
    key = np.sort(np.stack([a, b], 1), axis=1)
    edges, edge_of = np.unique(key, axis=0, return_inverse=True)
    edge_of = edge_of.reshape(-1)
    n_edges = len(edges)
    faces_per_edge = np.bincount(edge_of, minlength=n_edges)
    boundary_edge = faces_per_edge == 1

    # face points: the mean of the corners
    fp = sparse.csr_matrix((np.full(4 * m, 0.25), (face_of, corners)), shape=(m, n_vertices))
    # edge points: ends and the two face points (interior), the midpoint (boundary)
    ends = sparse.csr_matrix((np.ones(2 * n_edges), (np.repeat(np.arange(n_edges), 2), edges.reshape(-1))),
                             shape=(n_edges, n_vertices))
    edge_faces = sparse.csr_matrix((np.ones(4 * m), (edge_of, face_of)), shape=(n_edges, m))
    interior_w = np.where(boundary_edge, 0.5, 0.25)
    ep = (sparse.diags(interior_w) @ ends
          + sparse.diags(np.where(boundary_edge, 0.0, 0.25)) @ (edge_faces @ fp))

    # vertex points
    on_boundary = np.zeros(n_vertices, bool)
    on_boundary[edges[boundary_edge].reshape(-1)] = True
    valence = np.bincount(edges.reshape(-1), minlength=n_vertices).astype(float)
    vertex_faces = sparse.csr_matrix((np.ones(4 * m), (corners, face_of)), shape=(n_vertices, m))
    nf = np.maximum(np.asarray(vertex_faces.sum(axis=1)).ravel(), 1)
    f_avg = sparse.diags(1 / nf) @ (vertex_faces @ fp)
    vertex_edges = sparse.csr_matrix(
        (np.ones(2 * n_edges), (edges.reshape(-1), np.repeat(np.arange(n_edges), 2))),
        shape=(n_vertices, n_edges))
    k = np.maximum(valence, 1)
    r_avg = sparse.diags(1 / k) @ (vertex_edges @ (0.5 * ends))
    eye = sparse.identity(n_vertices, format="csr")
    interior = sparse.diags(1 / k) @ (f_avg + 2 * r_avg) + sparse.diags((k - 3) / k) @ eye
    # boundary vertex: (6 P + its two boundary neighbours) / 8
    bnd = edges[boundary_edge]
    rows = np.concatenate([bnd[:, 0], bnd[:, 1]])
    cols = np.concatenate([bnd[:, 1], bnd[:, 0]])
    boundary = sparse.csr_matrix((np.full(len(rows), 1 / 8), (rows, cols)), shape=(n_vertices, n_vertices)) \
        + sparse.diags(np.full(n_vertices, 6 / 8))
    used = valence > 0
    pick_b = sparse.diags((on_boundary & used).astype(float))
    pick_i = sparse.diags((~on_boundary & used).astype(float))
    vp = pick_i @ interior + pick_b @ boundary + sparse.diags((~used).astype(float))

    matrix = sparse.vstack([vp, ep, fp]).tocsr()
    e = edge_of.reshape(m, 4)  # edge k of face f runs from corner k to corner k + 1
    f_index = n_vertices + n_edges + np.arange(m)
    e_index = n_vertices + e
    new = []
    for c in range(4):
        new.append(np.stack([quads[:, c], e_index[:, c], f_index, e_index[:, (c - 1) % 4]], axis=1))
    return Subdivision(matrix, np.concatenate(new), edges)


def triangles(quads: np.ndarray) -> np.ndarray:
    """Quads split into triangles along the diagonal from corner 0 (the winding kept)."""
    return np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
