"""The XDMF beside a run's results file, read by a real reader (VTK's, :mod:`helpers.xdmf`):
the grains as one cell each where the snapshots have them, the bowl and the parts posed
where they were, one time step a snapshot, every per-face map as cell data. The results
files here are made by the project's writer from constructed data (a small real run's
XDMF is read in tests/test_run.py)."""

import math

import h5py
import numpy as np
import pytest
import trimesh

from helpers import QUICK
from helpers.xdmf import check_references, part_points, read_xdmf
from vibrobowl import config
from vibrobowl.dynamics.rotation import rotation_matrix
from vibrobowl.results import write_run, write_run_xdmf
from vibrobowl.summary import RunResult, RunSummary

VTK_VERTEX, VTK_POLY_VERTEX, VTK_TRIANGLE = 1, 2, 5
GRAINS = 7
SPEED = 2 * math.pi * 25  # rad/s, the shaft's
AMPLITUDE = np.array([1e-3, 1.5e-3, 2e-3, 4e-3, 3e-3, 5e-3])  # m, rad: x y z φ θ ψ
PHASE = np.array([0.0, 1.0, 2.0, 0.5, 1.5, 2.5])
SAMPLE = 0.0105  # s between the samples of the trajectories (a run's quarter revolution)
SNAPSHOT = 0.05  # s, output.snapshot_interval


def _pose(t):
    """The bowl's harmonic pose (k, 6) and its rates at times t."""
    phase = SPEED * np.asarray(t)[:, None] + PHASE
    return AMPLITUDE * np.cos(phase), -SPEED * AMPLITUDE * np.sin(phase)


def _result(snapshots=True, parts=2, machine=True) -> RunResult:
    """A run's result with small meshes and made-up motions, taken as a run takes them:
    the trajectories at every sample, the snapshots at the first sample at or after each
    multiple of SNAPSHOT, the machine 16 times a revolution on its own times."""
    rng = np.random.default_rng(7)
    bowl = trimesh.creation.icosphere(subdivisions=1, radius=0.2)  # 80 faces
    samples = SAMPLE * np.arange(11)  # 0 … 0.105 s
    shots = [np.flatnonzero(samples >= m * SNAPSHOT - 1e-9)[0] for m in range(3)]
    shot_time = samples[shots] if snapshots else np.zeros(0)
    n_faces = len(bowl.faces)
    keys = RunSummary.keys()
    summary = RunSummary(**{k: 0.0 for k in keys})
    machine_time = 0.0003 + 2 * math.pi / SPEED / 16 * np.arange(42)
    pose, rate = _pose(machine_time)
    return RunResult(
        summary=summary,
        time=samples,
        toroidal=np.zeros(len(samples)),
        poloidal=np.zeros(len(samples)),
        vertices=np.asarray(bowl.vertices),
        faces=np.asarray(bowl.faces),
        wall_energy=rng.random((n_faces, 3)),
        wall_energy_density=rng.random(n_faces),
        torus_energy=np.zeros((4, 3)),
        positions=rng.random((GRAINS, 3)),
        velocities=rng.random((GRAINS, 3)).astype(np.float32),
        radii=np.full(GRAINS, 0.003, dtype=np.float32),
        snapshot_time=shot_time,
        snapshot_position=rng.random((len(shot_time), GRAINS, 3)).astype(np.float32),
        snapshot_velocity=rng.random((len(shot_time), GRAINS, 3)).astype(np.float32),
        parts=[_part(k, rng, samples) for k in range(parts)],
        machine={
            "mode": "steady",
            "time": machine_time,
            "pose": pose,
            "velocity": rate,
            "shaft_angle": SPEED * machine_time,
            "shaft_speed": np.full(len(machine_time), SPEED),
            "wall_force": np.zeros((len(machine_time), 6)),
            "drive_power": np.zeros(len(machine_time)),
            "unloaded_pose": pose,
        }
        if machine
        else {},
        extra={"part_laps_per_minute": 0.0},
    )


def _part(k, rng, samples) -> dict:
    mesh = trimesh.creation.box(extents=(0.02, 0.01, 0.005 * (k + 1)))  # 12 faces
    if k == 1:
        mesh = trimesh.creation.icosphere(subdivisions=0, radius=0.01)  # 20 faces
    q = rng.normal(size=(len(samples), 4))
    faces = len(mesh.faces)
    return {
        "name": f"part{k}",
        "group": k,
        "mesh": mesh,
        "energy": rng.random((faces, 3)),
        "energy_density": rng.random(faces),
        "energy_cov": 0.5,
        "time": samples,
        "trajectory": np.column_stack(
            [0.2 * rng.random((len(samples), 3)), q / np.linalg.norm(q, axis=1)[:, None]]
        ),
        "mass": 0.01,
        "inertia": np.ones(3),
        "deviation": 1e-4,
        "volume_ratio": 1.0,
        "member_centers": np.zeros((2, 3)),
        "member_radii": np.full(2, 0.002),
    }


@pytest.fixture(scope="module")
def scenario():
    return config.load(QUICK)


def _written(tmp_path, scenario, **kwargs):
    out = tmp_path / "r.h5"
    write_run(out, scenario, _result(**kwargs))
    xdmf = write_run_xdmf(out)
    check_references(xdmf, out)
    return out, xdmf


ENERGY = ["energy_normal", "energy_rolling", "energy_tangential"]


def test_every_snapshot_is_a_time_step_with_everything_where_it_was(tmp_path, scenario):
    h5, xdmf = _written(tmp_path, scenario)
    times, states = read_xdmf(xdmf)
    with h5py.File(h5) as f:
        shot_time = f["snapshots/time"][()]
        assert len(shot_time) == 3 and times == tuple(shot_time)
        bowl_body = f["bowl/vertices"][()]
        for i, t in enumerate(times):
            grids = states[t]
            assert sorted(grids) == ["bowl", "media", "part_0", "part_1"]
            media = grids["media"]
            # the grains: one vertex cell each (VTK's XDMF 2 reader makes poly-vertices of
            # one point), at the snapshot's positions, with its velocities
            assert len(media["points"]) == GRAINS and len(media["cell_sizes"]) == GRAINS
            assert set(media["cell_types"]) <= {VTK_VERTEX, VTK_POLY_VERTEX}
            np.testing.assert_array_equal(media["cell_sizes"], 1)
            np.testing.assert_array_equal(media["connectivity"], np.arange(GRAINS))
            np.testing.assert_array_equal(media["points"], f["snapshots/position"][i])
            np.testing.assert_array_equal(
                media["point_data"]["velocity"], f["snapshots/velocity"][i]
            )
            np.testing.assert_array_equal(media["point_data"]["radius"], f["media/radius"][()])
            # the bowl at the harmonic pose of that time: the spline through the machine's
            # samples (none of them at a snapshot's time) is within 1e-7 m (a straight line
            # between them would be 2e-5 m off); it extrapolates to t = 0, 0.3 ms before the
            # first, as closely, and to the last snapshot, 2.2 ms after the last (a run's
            # end: the machine's last sample is up to one of its intervals before), within
            # 1e-5 m (the pose of the last sample would be 8e-4 m off)
            bowl = grids["bowl"]
            assert len(bowl["cell_sizes"]) == 80 and set(bowl["cell_types"]) == {VTK_TRIANGLE}
            q = _pose(np.array([t]))[0][0]
            exact = q[:3] + bowl_body @ rotation_matrix(q[3:]).T
            atol = 1e-5 if t > f["machine/time"][-1] else 1e-7
            np.testing.assert_allclose(bowl["points"], exact, rtol=0, atol=atol)
            assert sorted(bowl["cell_data"]) == ["wall_" + e for e in ["energy_density", *ENERGY]]
            # each part at its trajectory's sample of that time
            for k, faces in ((0, 12), (1, 20)):
                part = grids[f"part_{k}"]
                assert len(part["cell_sizes"]) == faces
                assert set(part["cell_types"]) == {VTK_TRIANGLE}
                np.testing.assert_allclose(part["points"], part_points(f, k, t), atol=1e-7)
                assert sorted(part["cell_data"]) == ["energy_density", *ENERGY]
        # the maps, the same at every step
        for t in times:
            cells = states[t]["bowl"]["cell_data"]
            np.testing.assert_array_equal(
                cells["wall_energy_density"], f["maps/wall_energy_density"][()]
            )
            for c, name in enumerate(("normal", "tangential", "rolling")):
                np.testing.assert_array_equal(
                    cells[f"wall_energy_{name}"], f["maps/wall_energy"][:, c]
                )
                np.testing.assert_array_equal(
                    states[t]["part_1"]["cell_data"][f"energy_{name}"], f["parts/1/energy"][:, c]
                )


def test_every_per_face_dataset_of_the_maps_becomes_cell_data(tmp_path, scenario):
    """Maps added under /maps/wall and /parts/<k>/maps (any names: the per-mechanism maps)
    are cell data of the bowl and the part; datasets of another length are not."""
    h5, _ = _written(tmp_path, scenario)
    rng = np.random.default_rng(3)
    added = {}
    with h5py.File(h5, "r+") as f:
        for path, n in (
            ("maps/wall/shear_work", 80),
            ("maps/wall/impact_count", 80),
            ("parts/0/maps/archard_work", 12),
            ("parts/1/maps/dissipated", 20),
            ("parts/1/maps/a_new_mechanism", 20),
        ):
            added[path] = f[path] = rng.random(n)
        f["maps/wall/not_per_face"] = rng.random(81)
        f["parts/0/maps/per_face_and_component"] = rng.random((12, 2))
    xdmf = write_run_xdmf(h5)
    check_references(xdmf, h5)
    _, states = read_xdmf(xdmf)
    for grids in states.values():
        bowl, part0, part1 = (grids[g]["cell_data"] for g in ("bowl", "part_0", "part_1"))
        assert set(bowl) == {"shear_work", "impact_count", "wall_energy_density"} | {
            "wall_" + e for e in ENERGY
        }
        assert set(part0) == {"archard_work", "energy_density", *ENERGY}
        assert set(part1) == {"dissipated", "a_new_mechanism", "energy_density", *ENERGY}
        np.testing.assert_array_equal(bowl["shear_work"], added["maps/wall/shear_work"])
        np.testing.assert_array_equal(part0["archard_work"], added["parts/0/maps/archard_work"])
        np.testing.assert_array_equal(part1["dissipated"], added["parts/1/maps/dissipated"])


def test_without_parts_or_machine_the_bowl_stays_in_its_body_frame(tmp_path, scenario):
    h5, xdmf = _written(tmp_path, scenario, parts=0, machine=False)
    times, states = read_xdmf(xdmf)
    assert len(times) == 3
    with h5py.File(h5) as f:
        for i, t in enumerate(times):
            assert sorted(states[t]) == ["bowl", "media"]
            np.testing.assert_array_equal(states[t]["media"]["points"], f["snapshots/position"][i])
            np.testing.assert_allclose(
                states[t]["bowl"]["points"], f["bowl/vertices"][()], rtol=0, atol=1e-7
            )


def test_without_snapshots_the_file_shows_the_final_state(tmp_path, scenario):
    """No time steps: the grains at /media/position, the meshes in their body frames."""
    h5, xdmf = _written(tmp_path, scenario, snapshots=False)
    times, states = read_xdmf(xdmf)
    assert times == ()
    (grids,) = states.values()
    with h5py.File(h5) as f:
        assert sorted(grids) == ["bowl", "media", "part_0", "part_1"]
        np.testing.assert_allclose(grids["media"]["points"], f["media/position"][()])
        assert len(grids["media"]["cell_sizes"]) == GRAINS
        np.testing.assert_array_equal(grids["bowl"]["points"], f["bowl/vertices"][()])
        np.testing.assert_array_equal(grids["part_1"]["points"], f["parts/1/vertices"][()])
        assert len(grids["part_1"]["cell_sizes"]) == 20
