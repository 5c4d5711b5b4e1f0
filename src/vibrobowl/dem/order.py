"""The grains' order in memory: a periodic spatial sort, with every output keyed by a stable
grain id.

The step gathers each grain's partners' positions, velocities and histories: a grain whose
partners lie next to it in memory reads cache lines it has just read, one whose partners lie
anywhere reads a line from DRAM a partner. A bed filled in Morton order (``packing``) loses
that order as it settles and circulates; the engine sorts its free grains along a Morton
curve of the grid's cells every ``sort_every`` steps, as LAMMPS and LIGGGHTS do
(``atom_modify sort``). Clump members keep their slots (a clump's members are stored back to
back, and there are few of them).

A sort permutes the free grains' slots: every per-particle field of the state, the per-grain
constants of the model (radius, mass, material, …), the wall-scan memory and mid-step
velocities of the workspace, and the neighbour lists (their partner ids relabelled, each
row sorted again with its contact histories). What a slot holds is ``State.grain_id``: the
grain's stable id, its index in the fill. Everything the engine hands out (positions,
velocities, escapes, the grain an error names) is in stable-id order, and a checkpoint
keeps ``grain_id`` with the state, so a resumed run goes on in the same slots, bit for bit.

The sort happens at the steps that are multiples of ``sort_every`` (a function of the
state's step count only, not of the rebuilds' history), so an interrupted and resumed run
sorts where the uninterrupted run does. The order changes the summation order of a grain's
contact forces, so results differ from an unsorted run's by rounding, not in physics.
"""

from __future__ import annotations

import numpy as np

from ..kernels import views
from . import pool
from .packing import morton_order
from .state import PARTICLE_FIELDS

# Steps between sorts, "auto": the order decays over simulated tenths of a second (10k grains
# in the vibrating bowl, unsorted: a grain's partners 131 slots away on average just after a
# sort, 191 after 0.25 s, 672 after 2.25 s, 3 333 for a random order), and a sort costs host
# copies of every per-grain field, tens of steps' time; 10 000 steps are 0.23 s at 10k grains'
# time step and 0.13 s at 50k's (1.75 mm).
AUTO_EVERY = 10_000
# "auto" sorts beds of at least this many free grains: a smaller bed's fields fit the
# caches in any order, and a small test's grains keep the slots it put them in.
AUTO_FROM = 4096

# the model's per-grain constants, and the workspace's per-grain memory between steps
MODEL_FIELDS = ("radius", "mass", "inv_mass", "inv_inertia", "material")
WORK_FIELDS = (
    "wall_cell",
    "wall_ref",
    "wall_gap",
    "wall_listed",
    "wall_faces",
    "wall_open",
    "v_half",
    "w_half",
)
# a pair's contact history, which moves with its neighbour-list entry
HISTORY_FIELDS = ("hist_xi", "hist_mr", "hist_st")


def sort_every(setting: int | str, n_grains: int) -> int:
    """Steps between sorts for config value ``setting`` (``simulation.sort_every``: steps, 0
    never, or "auto") and a bed of ``n_grains`` free grains."""
    if setting == "auto":
        return AUTO_EVERY if n_grains >= AUTO_FROM else 0
    return int(setting)


def _permute_fields(holder, names, perm: np.ndarray) -> None:
    """Slots 0 … len(perm)−1 of each field ``names`` of ``holder`` take the values of slots
    ``perm`` (the rest stay)."""
    g = len(perm)
    fields = [getattr(holder, name) for name in names]
    arrays = pool.read(fields)
    for a in arrays:
        a[:g] = a[:g][perm]
    pool.load(zip(fields, arrays))


def spatial_order(model, state) -> np.ndarray:
    """The free grains' slots in Morton order of the grid cells they are in (ties: slot
    order; deterministic, whatever the threads did)."""
    g = model.n_grains
    x = views.read(state.x, g)
    return morton_order(x, float(views.read(model.cell_size)))


def permute(model, state, work, perm: np.ndarray) -> None:
    """Give free-grain slot i what slot ``perm[i]`` held — in the state, the model and the
    workspace, the neighbour lists relabelled and their rows sorted again with their
    histories (rebuild the lists after: the rows still hold pairs for the old positions'
    reach)."""
    g, n = model.n_grains, model.n
    perm = np.asarray(perm, dtype=np.int64)
    if perm.shape != (g,) or not np.array_equal(np.sort(perm), np.arange(g)):
        raise ValueError(f"not a permutation of the {g} free grains' slots")
    _relabel_lists(state, np.concatenate([perm, np.arange(g, n)]))
    _permute_fields(state, PARTICLE_FIELDS, perm)
    _permute_model(model, perm)
    _permute_fields(work, WORK_FIELDS, perm)


def _permute_model(model, perm: np.ndarray) -> None:
    """The model's free-grain slot i takes the constants of its slot ``perm[i]``."""
    g = len(perm)
    _permute_fields(model, MODEL_FIELDS, perm)
    model.mass_np[:g] = model.mass_np[:g][perm]
    model.grain_id[:g] = model.grain_id[:g][perm]


def _relabel_lists(state, full: np.ndarray) -> None:
    """Neighbour rows in new slot order (row i: old row ``full[i]``), partner ids relabelled
    to new slots, each row sorted by its new ids with its entries' histories.

    A pair's history lives in the entry of its lower id's row, and its springs (tangential
    displacement, rolling torque) are those of that lower grain against the other: where a
    sort makes the other grain the lower, the history moves to that grain's entry and its
    springs change sign (the same spring seen from its other end)."""
    n = len(full)
    inv = np.empty(n, dtype=np.int64)
    inv[full] = np.arange(n)
    start, count, nbr = pool.read([state.nbr_start, state.nbr_count, state.nbr])
    rows = len(start)  # (the model's rows: the particles in use are the first n)
    start, count = start[:n].astype(np.int64), count[:n].astype(np.int64)
    total = int(count.sum())
    # the old entries in use: their positions, rows and partners
    pos = np.repeat(start, count) + np.arange(total) - np.repeat(np.cumsum(count) - count, count)
    row, partner = np.repeat(np.arange(n), count), nbr[pos].astype(np.int64)
    # each entry's history as its own row's grain sees it: the owner's (the lower id's
    # entry), with the springs' sign flipped in the higher id's entry
    key = row * n + partner
    by_key = np.argsort(key)
    at = np.minimum(np.searchsorted(key, partner * n + row, sorter=by_key), max(total - 1, 0))
    mirror = by_key[at] if total else at
    lower = row < partner
    new_row, new_partner = inv[row], inv[partner]
    # (lists are symmetric: j in i's row exactly when i is in j's; an entry without its
    # mirror would get no history rather than another pair's). Only the entry in the new
    # lower id's row keeps it: the other would be a copy that no step updates, carried by
    # every rebuild after, and read by anything that counts the lists' contacts.
    known = lower | (key[mirror] == partner * n + row) if total else lower
    known &= new_row < new_partner
    owner = np.where(lower, np.arange(total), mirror)
    sign = np.where(lower, 1.0, -1.0)[:, None]
    old = dict(zip(HISTORY_FIELDS, pool.read(getattr(state, k) for k in HISTORY_FIELDS)))
    seen = {"hist_st": np.where(known, old["hist_st"][pos[owner]], 0.0)}
    for name in ("hist_xi", "hist_mr"):
        seen[name] = old[name][pos[owner]] * (sign * known[:, None])
    # the new rows: grain by grain in its new slot, entries sorted by the partners' new ids
    order_new = np.lexsort((new_partner, new_row))
    count_new = count[full]
    start_new = np.concatenate([[0], np.cumsum(count_new)[:-1]])
    nbr[:total] = new_partner[order_new]
    pad = (0, rows - n)
    fill = [
        (state.nbr, nbr),
        (state.nbr_start, np.pad(start_new, pad)),
        (state.nbr_count, np.pad(count_new, pad)),
    ]
    for name, a in old.items():  # (the arrays read above, their used entries replaced)
        a[:total] = seen[name][order_new].astype(a.dtype)
        fill.append((getattr(state, name), a))
    pool.load(fill)


def align(model, state) -> None:
    """Put the model's per-grain slots in the order of ``state`` (a state restored from a
    checkpoint, or a new state over a model that a sorted state had put in its order)."""
    ids = views.read(state.grain_id, model.n_grains)
    if np.array_equal(ids, model.grain_id[: model.n_grains]):
        return
    g = model.n_grains
    slot_of = np.empty(g, dtype=np.int64)
    slot_of[model.grain_id[:g]] = np.arange(g)
    _permute_model(model, slot_of[ids])  # (each state slot's grain's slot in the model)


def stable(ids: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``values`` of slots 0 … len(ids)−1 (first axis) in stable-id order; ``ids`` the slots'
    grain ids."""
    out = np.empty_like(values)
    out[ids] = values
    return out
