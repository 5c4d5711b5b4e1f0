"""Bowls a user brings (issue 25), run: the two shipped non-toroidal bowls fill, settle and
vibrate with none lost and their wall maps cover the wetted profile; the scaled seed bowl as
an STL file, loaded with the default parametric keys, circulates as the same bowl built from
matching keys (within the seed-to-seed spread)."""

import math

import numpy as np
import pytest

from helpers import CONFIGS, QUICK
from vibrobowl import config
from vibrobowl.geometry.bowl import parametric_mesh
from vibrobowl.geometry.channel import project
from vibrobowl.simulate import run

BOWLS = CONFIGS / "bowls"
# Small and short: a few hundred grains, a tenth of a second each of settling and vibration.
SMALL = [
    "media.fill_level=null",
    "media.count=300",
    "parts=[{shape: middle_phalanx, count: 1}]",
    "simulation.settle_time=0.1",
    "simulation.duration=0.15",
    "simulation.measure_from=0.05",
    "simulation.threads=1",
]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["flat_floor", "dome"])
def test_a_shipped_bowl_fills_settles_and_vibrates_with_none_lost(name):
    """The bed rests on the mesh's own floor (every grain inside the channel's cross-section
    at the end), nothing is lost, and every bin along the profile that the bed touches (from
    the lowest to the highest arc length within a grain's diameter of a grain) took energy
    somewhere around the bowl."""
    scenario = config.load(BOWLS / f"{name}.yaml", SMALL)
    result = run(scenario, BOWLS)
    assert result.summary.lost_particles == 0
    assert result.summary.media_count == 300 and result.summary.part_count == 1
    walls = result.profile_map
    x, r = result.positions, result.radii
    rz = np.stack([np.hypot(x[:, 0], x[:, 1]), x[:, 2]], axis=1)  # (the bowl moves ~1 mm)
    s, d = project(walls["profile"], rz)
    wet = s[d < 2 * r + 2e-3]
    edges = walls["profile_edges"]
    rows = np.arange(np.searchsorted(edges, wet.min()) - 1, np.searchsorted(edges, wet.max()))
    energy = np.nansum(walls["density"], axis=0)
    assert len(rows) >= 4, rows
    assert np.all(energy[rows] > 0), (rows, energy)
    assert not np.isnan(walls["density"]).any()  # the map holds the whole profile


@pytest.mark.slow
def test_the_scaled_seed_bowl_as_a_mesh_circulates_as_the_parametric_one(tmp_path):
    """R_t = 0.20 m, a = 0.07 m, rims 0.05 m: parametric (seeds 1 and 2) and as an STL read
    with quick.yaml's keys unchanged (seed 1). The mesh run's circulation speed lies within
    the parametric seeds' spread of their mean (or 10 % of it, for a spread that happens to
    be smaller), none lost in either."""
    keys = ["bowl.mean_radius=0.2", "bowl.tube_radius=0.07", "bowl.rim_height=0.05"]
    path = tmp_path / "bowl_big.stl"
    parametric_mesh(config.load(QUICK, keys).bowl).export(path)
    common = [
        "media.count=500",
        "parts=[]",
        "machine.unbalance.separation_deg=270",
        "simulation.settle_time=0.15",
        "simulation.duration=0.4",
        "simulation.measure_from=0.15",
        "simulation.threads=1",
    ]
    speeds = {}
    for label, sets in (
        ("par1", [*keys, "simulation.seed=1"]),
        ("par2", [*keys, "simulation.seed=2"]),
        ("mesh1", [f"bowl.mesh={path}", "simulation.seed=1"]),
    ):
        summary = run(config.load(QUICK, [*common, *sets])).summary
        assert summary.lost_particles == 0, label
        assert summary.media_count == 500
        speeds[label] = summary.circulation_speed_mm_s
    mean = 0.5 * (speeds["par1"] + speeds["par2"])
    spread = max(abs(speeds["par1"] - speeds["par2"]), 0.1 * abs(mean))
    assert abs(mean) > 20.0, speeds  # (a circulation to compare: tens of mm/s)
    assert math.copysign(1, speeds["mesh1"]) == math.copysign(1, mean)
    assert abs(speeds["mesh1"] - mean) <= spread, speeds
