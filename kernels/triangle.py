"""Closest point on a triangle, with the Voronoi region it lies in (for wall contacts).

The region tells a sphere–mesh contact whether it touches a face, an edge or a vertex, so
that a grain on a tessellated surface can keep one contact where two triangles meet
(the active edge/vertex treatment of the bowl walls builds on it).
"""

import taichi as ti

from . import front_end  # noqa: F401  (Taichi's front end eased before any decoration)

REGION_FACE = 0
REGION_EDGE_AB, REGION_EDGE_BC, REGION_EDGE_CA = 1, 2, 3
REGION_VERTEX_A, REGION_VERTEX_B, REGION_VERTEX_C = 4, 5, 6


@ti.func
def closest_point(p, a, b, c):
    """(closest point of triangle abc to p, region code) — the Voronoi-region walk of
    Ericson, *Real-Time Collision Detection*, §5.1.5."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = ab.dot(ap), ac.dot(ap)
    q = a
    region = REGION_VERTEX_A
    if not (d1 <= 0.0 and d2 <= 0.0):
        bp = p - b
        d3, d4 = ab.dot(bp), ac.dot(bp)
        if d3 >= 0.0 and d4 <= d3:
            q, region = b, REGION_VERTEX_B
        else:
            cp = p - c
            d5, d6 = ab.dot(cp), ac.dot(cp)
            vc = d1 * d4 - d3 * d2
            vb = d5 * d2 - d1 * d6
            va = d3 * d6 - d5 * d4
            if d6 >= 0.0 and d5 <= d6:
                q, region = c, REGION_VERTEX_C
            elif vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
                q, region = a + ab * (d1 / (d1 - d3)), REGION_EDGE_AB
            elif vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
                q, region = a + ac * (d2 / (d2 - d6)), REGION_EDGE_CA
            elif va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
                q, region = b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6))), REGION_EDGE_BC
            else:
                denom = 1.0 / (va + vb + vc)
                q, region = a + ab * (vb * denom) + ac * (vc * denom), REGION_FACE
    return q, region
