"""Which triangle edges and vertices a grain can touch as edges and vertices ("active").

A grain rolling over a tessellated flat or concave surface must feel one contact, not one
per triangle it overlaps. Its closest point on a neighbouring triangle lies on their shared
edge (or vertex); that contact is spurious unless the surface has a real ridge there. So,
as LIGGGHTS does for its meshes, each edge is marked *active* only where the surface is
convex as seen from the media (normals point to the media side) by more than
``FLAT_TOLERANCE``, or where it bounds the mesh (a rim's top edge); a vertex is active if
any of its edges is.
Contacts in the face region are always kept; in an edge or vertex region only when active.
"""

from __future__ import annotations

import numpy as np
import trimesh

# Convex folds below this angle (rad) count as smooth curvature, not ridges: the 96-section
# bowl's inner wall is convex around the axis by 2π/96 = 0.065 rad between sections. Over a
# smooth fold of θ a grain of radius r may find no face contact in a wedge above the edge
# and sink by at most r·θ²/8 (1.6e-6 m for r = 3 mm at 0.065 rad). (Concave folds, like the
# channel's 2π/48 = 0.13 rad across its cross-section, are never active.)
FLAT_TOLERANCE = 0.1


def active_features(mesh: trimesh.Trimesh, tolerance: float = FLAT_TOLERANCE):
    """(edge_active (F, 3) bool, vertex_active (V,) bool) for ``mesh``.

    ``edge_active[f, k]`` is for the edge from vertex k to vertex (k+1) % 3 of face f, the
    order ``kernels/triangle.py`` names AB, BC, CA. Face normals must point to the media.
    """
    faces = mesh.faces
    n_faces = len(faces)
    edges = np.stack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], axis=1)  # (F, 3, 2)
    keys = np.sort(edges.reshape(-1, 2), axis=1)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    # boundary edges are active; an edge of more than two faces (non-manifold) is left
    # inactive: the convexity test below takes exactly two
    active = counts[inverse] == 1
    normals = mesh.face_normals
    centers = mesh.triangles_center
    # for each interior edge, the other face sharing it
    order = np.argsort(inverse, kind="stable")
    sorted_keys = inverse[order]
    owner = order // 3
    starts = np.flatnonzero(np.r_[True, sorted_keys[1:] != sorted_keys[:-1]])
    ends = np.r_[starts[1:], len(order)]
    pair = starts[ends - starts == 2]  # interior edges: two faces share them
    i, j = order[pair], order[pair + 1]
    fi, fj = owner[pair], owner[pair + 1]
    # convex seen from the media: the neighbour's centre lies behind this face's plane
    behind = np.einsum("ij,ij->i", centers[fj] - centers[fi], normals[fi])
    cosine = np.einsum("ij,ij->i", normals[fi], normals[fj])
    fold = np.arccos(np.clip(cosine, -1.0, 1.0))
    convex = (behind < 0) & (fold > tolerance)
    active[i] = convex
    active[j] = convex
    edge_active = active.reshape(n_faces, 3)
    vertex_active = np.zeros(len(mesh.vertices), dtype=bool)
    for k in range(3):
        vertex_active[edges[:, k, 0][edge_active[:, k]]] = True
        vertex_active[edges[:, k, 1][edge_active[:, k]]] = True
    return edge_active, vertex_active
