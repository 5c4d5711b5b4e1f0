"""The simulation section drives the DEM: time step, threads, options."""

import numpy as np
import pytest

from helpers.dem import box_planes, lattice
from vibrobowl.config import from_mapping
from vibrobowl.dem import setup
from vibrobowl.dem.engine import Engine
from vibrobowl.dem.materials import rayleigh_time, scenario_tables
from vibrobowl.dem.model import Model
from vibrobowl.dem.state import State


def test_auto_time_step_is_a_fraction_of_the_rayleigh_time():
    s = from_mapping({}, ["simulation.rayleigh_fraction=0.25"])
    mat = s.materials["ceramic"]
    dt = setup.time_step(s.simulation, [0.003, 0.002], ["ceramic", "ceramic"], s.materials)
    g = mat.youngs_modulus / (2 * (1 + mat.poisson_ratio))
    t_r = np.pi * 0.002 * np.sqrt(mat.density / g) / (0.1631 * mat.poisson_ratio + 0.8766)
    assert dt == pytest.approx(0.25 * t_r, rel=1e-12)
    assert rayleigh_time(0.002, mat) == pytest.approx(t_r, rel=1e-12)
    fixed = from_mapping({}, ["simulation.time_step=1e-5"])
    assert setup.time_step(fixed.simulation, [0.003], ["ceramic"], fixed.materials) == 1e-5


def _run(threads, n=800, side=0.06):
    s = from_mapping({}, [f"simulation.threads={threads}", "simulation.precision=f32"])
    fp = setup.start(s.simulation)
    x = lattice(n, side)
    model = Model.build(
        np.full(n, 0.003),
        2500,
        "ceramic",
        scenario_tables(s),
        planes=box_planes(side),
        domain=((0, 0, 0), (side, side, side)),
        fp=fp,
        **setup.model_options(s.simulation, [0.003]),
    )
    # (one thread runs the loops serialised, two in parallel: 800 rows, over SERIAL_BELOW)
    assert model.serial == (threads == 1)
    state = State(model)
    state.set(x)
    eng = Engine(model, state, setup.time_step(s.simulation, [0.003], ["ceramic"], s.materials))
    eng.run(1500)
    return state.to_numpy()


@pytest.mark.slow
def test_results_do_not_depend_on_the_thread_count():
    """Each grain gathers its own contacts in slot order: 1 thread (the loops serialised)
    and 2 (in parallel) agree bit for bit."""
    one, two = _run(1), _run(2)
    for name in ("x", "v", "w", "hist_xi", "nbr"):
        np.testing.assert_array_equal(one[name], two[name])
