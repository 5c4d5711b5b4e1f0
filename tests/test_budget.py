"""Absurd sizes (issue 24, item 2): a run that cannot fit in memory or asks for absurdly many
steps is refused, with the figures, before anything is allocated; a long run says roughly how
long before it starts."""

import os
import subprocess
import time

import numpy as np
import pytest

from helpers import QUICK, VIBROBOWL
from vibrobowl import budget, config
from vibrobowl.errors import ModelError


def _cli(*args, timeout=120):
    """The installed console script, as a user runs it."""
    return subprocess.run(
        [VIBROBOWL, *args], capture_output=True, text=True, timeout=timeout, cwd=QUICK.parent
    )


def test_the_parametric_faces_are_counted_before_the_mesh_is_built():
    from vibrobowl.geometry.bowl import parametric_mesh

    for sets in (
        [],
        ["bowl.rim_height=0"],
        ["bowl.central_column=true"],
        ["bowl.resolution.toroidal=200", "bowl.resolution.poloidal=7"],
        ["bowl.center_height=0.1", "bowl.central_column=true", "bowl.column_height=0.15"],
    ):
        scenario = config.load(QUICK, sets)
        built = len(parametric_mesh(scenario.bowl).faces)
        counted = budget.estimate(scenario).faces
        assert built <= counted <= 1.02 * built, sets


def _field_bytes(*holders) -> int:
    """The Taichi fields' bytes (as benchmarks/bench_dem_bed.py counts them)."""
    import taichi as ti

    total = 0
    for h in holders:
        for f in vars(h).values():
            if isinstance(f, (ti.Field, ti.MatrixField)):
                per = np.dtype(ti.lang.util.to_numpy_type(f.dtype)).itemsize
                if isinstance(f, ti.MatrixField):
                    per *= int(np.prod(getattr(f, "n", 1))) * int(np.prod(getattr(f, "m", 1)))
                total += per * int(np.prod(f.shape))
    return total


def test_the_estimate_is_the_model_as_built():
    """The time step and steps exactly, the fields' bytes within 15 %, of a model built."""
    from vibrobowl.dem.engine import Engine
    from vibrobowl.dem.setup import media_in_bowl

    scenario = config.load(
        QUICK, ["media.count=3000", "parts=[]", "simulation.threads=1", "media.radius=0.002"]
    )
    model, state, dt, mesh = media_in_bowl(scenario)
    eng = Engine(model, state, dt)
    est = budget.estimate(scenario, mesh=mesh, templates=())
    assert est.time_step == dt
    sim = scenario.simulation
    assert est.steps == int(np.ceil((sim.settle_time + sim.duration) / dt))
    assert est.faces == len(mesh.faces) and est.grains == model.n
    assert est.cells == model.n_cells
    fields = est.bytes - budget.RUNTIME_BYTES - est.snapshots * est.grains * 24
    fields -= est.map_bins * budget.MAP_BYTES_PER_BIN + est.ode_bytes
    assert abs(fields / _field_bytes(model, state, eng.work) - 1) < 0.15


def test_the_parts_maps_are_counted_in_their_spare_rows():
    """A face of the parts' maps is its N_MAP f64 sums; a run's model has room for at least
    16 parts of its largest (tests/validation/test_dem_rows.py checks the rows as built)."""
    from vibrobowl.dem.setup import part_templates
    from vibrobowl.kernels import maps

    assert budget.PART_FACE_BYTES == 8 * maps.N_MAP
    scenario = config.load(QUICK)
    templates = part_templates(scenario)
    largest = max(len(t.faces.triangles) for t in templates)
    est = budget.estimate(scenario, mesh=None, templates=templates)
    assert est.part_faces == 16 * largest
    bare = budget.estimate(config.load(QUICK, ["parts=[]"]))
    assert bare.part_faces == 0
    assert f"the parts' maps of {16 * largest:,} faces" in est.figures()


def test_check_refuses_what_does_not_fit_with_the_figures():
    est = budget.estimate(config.load(QUICK))
    assert budget.check(est, memory=64 * 2**30) is est
    with pytest.raises(ModelError) as err:
        budget.check(est, memory=est.bytes - 1)
    assert "needs about" in str(err.value)
    # (the bytes a particle: the table's, which test_the_estimate_is_the_model_as_built checks)
    assert f"2,192 particles in fields for 3,072 × {est.particle_bytes:,} B" in str(err.value)
    many = budget.estimate(config.load(QUICK, ["simulation.duration=1e5"]))
    assert many.steps > budget.MAX_STEPS
    with pytest.raises(ModelError, match="steps of"):
        budget.check(many)
    physical = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    assert 0 < budget.machine_memory() <= physical


@pytest.mark.parametrize(
    "sets,message",
    [
        (["simulation.duration=1e12"], "the run would take 4.35e+16 steps"),
        (["media.count=100000000"], "GB of memory, more than this machine"),
        (["media.count=null", "media.fill_level=0.5", "media.radius=1e-5"], "TB of memory"),
        (["media.radius=1e-5"], "1,227,008,835,201 grid cells"),
        (  # toroidal × (poloidal + profile) bins
            ["output.energy_map={toroidal_bins: 1000000, poloidal_bins: 1000000}"],
            "energy maps of 1,000,032,000,000 bins",
        ),
        (["output.energy_map.profile_bins=1000000000"], "energy maps of 72,000,001,728 bins"),
        (  # the run-up from rest solved over 10^6 s before the DEM: 550 GB
            ["motion.mode=startup", "simulation.duration=1e6", "simulation.time_step=1"],
            "the run-up's solution over 1e+06 s",
        ),
    ],
)
def test_an_absurd_run_is_refused_before_anything_is_allocated(tmp_path, sets, message):
    """At once (no Taichi, no motion solved), exit 2, one line, nothing written."""
    if ("GB" in message or "run-up" in message) and budget.machine_memory() > 300 * 2**30:
        pytest.skip("this machine has the memory")
    out = tmp_path / "r.h5"
    started = time.monotonic()
    p = _cli("run", str(QUICK), *[a for s in sets for a in ("--set", s)], "--out", str(out))
    assert p.returncode == 2, p.stderr
    assert time.monotonic() - started < 30
    assert message in p.stderr
    assert p.stderr.count("\n") == 1 and "Traceback" not in p.stderr
    assert "[Taichi]" not in p.stderr + p.stdout
    assert not any(tmp_path.iterdir())


def test_a_long_run_says_how_long_before_it_starts(tmp_path):
    proc = subprocess.Popen(
        [
            VIBROBOWL,
            "run",
            str(QUICK),
            "--set",
            "simulation.duration=200",
            "--set",
            "simulation.threads=1",
            "--out",
            str(tmp_path / "r.h5"),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        first = proc.stderr.readline()
    finally:
        proc.kill()
        proc.wait()
    assert first.startswith("vibrobowl run: at least 8,719,102 steps of 2,192 particles")
    assert "roughly 79.6 min" in first
    # (quick.yaml's three parts, not built yet: at 64 spheres each at most, as the schema's
    # default fill.max_spheres; the figures differ from the check once they are built)
    assert "(the parts counted at 192 spheres at most, their maps not yet)" in first
