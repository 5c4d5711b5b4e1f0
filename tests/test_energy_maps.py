"""Energy maps on the bowl mesh and uniformity indices, against constructed energy fields."""

import math

import numpy as np
import pytest

from vibrobowl.config import from_mapping
from vibrobowl.geometry.bowl import parametric_mesh
from vibrobowl.metrics.energy_maps import torus_bins, torus_map, uniformity, weighted_percentile


@pytest.fixture(scope="module")
def bowl():
    scenario = from_mapping({})
    return scenario.bowl, parametric_mesh(scenario.bowl)


def test_even_energy_gives_an_even_map_at_any_resolution(bowl):
    b, mesh = bowl
    energy = 3.0 * mesh.area_faces  # 3 J/m² everywhere
    density, area = torus_map(
        mesh.triangles_center, mesh.area_faces, energy, b.mean_radius, b.center_height, 72, 24
    )
    filled = ~np.isnan(density)
    np.testing.assert_allclose(density[filled], 3.0, rtol=1e-12)
    assert area.sum() == pytest.approx(mesh.area)
    stats = uniformity(energy, mesh.area_faces)
    assert stats["cov"] == pytest.approx(0.0, abs=1e-12)
    assert stats["p5"] == pytest.approx(3.0) and stats["p95"] == pytest.approx(3.0)


def test_energy_on_the_bottom_only(bowl):
    """Energy density 1 J/m² below β = −π/2 + 0.3 (the bottom), 0 elsewhere: the map shows it
    in exactly the bottom bins, and the CoV is that of a two-valued field."""
    b, mesh = bowl
    c = mesh.triangles_center
    beta = np.arctan2(c[:, 2] - b.center_height, np.hypot(c[:, 0], c[:, 1]) - b.mean_radius)
    hot = np.abs(beta + math.pi / 2) < 0.3
    energy = np.where(hot, mesh.area_faces, 0.0)
    density, _ = torus_map(c, mesh.area_faces, energy, b.mean_radius, b.center_height, 36, 36)
    _, ip = torus_bins(c[hot], b.mean_radius, b.center_height, 36, 36)
    assert np.nanmax(density[:, np.setdiff1d(np.arange(36), ip)], initial=0.0) == 0.0
    share = mesh.area_faces[hot].sum() / mesh.area
    stats = uniformity(energy, mesh.area_faces)
    assert stats["mean"] == pytest.approx(share)
    assert stats["cov"] == pytest.approx(math.sqrt((1 - share) / share), rel=1e-9)


def test_weighted_percentile():
    v = np.array([1.0, 2.0, 3.0, 4.0])
    assert weighted_percentile(v, np.ones(4), 50.0) == pytest.approx(2.5)
    # almost all the weight on 4: every percentile above a few per cent is 4
    assert weighted_percentile(v, np.array([0.01, 0.01, 0.01, 100.0]), 50.0) == pytest.approx(
        4.0, rel=1e-3
    )
