"""Broad phase: a uniform grid filled by counting sort, and per-particle neighbour lists.

The list of particle i holds every j with |x_i − x_j| < r_i + r_j + skin, sorted by j. The
lists are stored back to back (compressed rows: row i is entries ``s.nbr_start[i]`` to
``+ s.nbr_count[i]``) so that a step touches only entries in use — the engine is bound by
memory traffic, and fixed-width rows cost up to 2× at 200k grains. Each entry also carries
the pair's contact history (``s.hist_xi``, ``s.hist_mr``, ``s.hist_st``; used in the row
of the pair's lower id). A rebuild moves each history to the pair's new entry by partner
id (a merge walk of the old and new sorted rows), so contacts survive it; the sorted order
makes force sums independent of thread timing.

Fields used: model ``m`` (radius, domain, grid, capacity), state ``s`` (x, lists,
history), workspace ``ws`` (cells, sorted ids, new lists, reference positions, flags).
"""

import taichi as ti

from .status import FLAG_LONG_ROW, FLAG_NEIGHBOUR_OVERFLOW, STATUS_ESCAPED


@ti.func
def clamped_cell(x, lo, size, dims):
    """Integer coordinates of the cell of a grid (origin ``lo``, cell ``size``, ``dims``
    cells) holding position ``x``, clamped into the grid."""
    # one division, not one a coordinate (no fast-math: each is a real f64 division, in
    # every grain's wall-grid lookup of every step). Within an ulp of a cell's face the
    # product may pick the neighbour cell where numpy's division (the face grid's build)
    # picks this one; that cell lists every face whose box padded by the reach reaches it,
    # so what such a grain can miss is a face an ulp inside its reach (an overlap of ~1e-16 m).
    rel = (x - lo) * (1.0 / size)
    c = ti.Vector([0, 0, 0])
    for d in ti.static(range(3)):
        c[d] = ti.min(ti.max(ti.cast(ti.floor(rel[d]), ti.i32), 0), dims[d] - 1)
    return c


@ti.func
def cell_coords(m: ti.template(), x):
    """Cell coordinates of position ``x`` (f64) in the particles' grid."""
    return clamped_cell(x, m.domain_lo[None], m.cell_size[None], m.grid_n[None])


@ti.func
def cell_index(m: ti.template(), c):
    dims = m.grid_n[None]
    return (c[2] * dims[1] + c[1]) * dims[0] + c[0]


@ti.func
def count_neighbours(m: ti.template(), s: ti.template(), ws: ti.template()):
    """Bin the particles, count every new row and place the rows back to back (flags an
    overflow of the capacity; then :func:`fill_neighbours` must not run; and a row longer
    than the slots, which :func:`fill_long_rows` must write before it). The rebuild's
    first kernel (:func:`.step.bind`)."""
    ti.loop_config(serialize=m.serial)
    for c in range(m.cells[None]):
        ws.cell_count[c] = 0
    ti.loop_config(serialize=m.serial)
    for i in range(m.grains[None]):  # (clump members are not binned)
        c = cell_index(m, cell_coords(m, s.x[i]))
        ws.particle_cell[i] = c
        ti.atomic_add(ws.cell_count[c], 1)
    ti.loop_config(serialize=True)  # prefix sum (ti.algorithms' scans fail on the CPU backend)
    for c in range(m.cells[None]):
        start = 0
        if c > 0:
            start = ws.cell_start[c - 1] + ws.cell_count[c - 1]
        ws.cell_start[c] = start
        ws.cell_cursor[c] = start
    ti.loop_config(serialize=m.serial)
    for i in range(m.grains[None]):
        slot = ti.atomic_add(ws.cell_cursor[ws.particle_cell[i]], 1)
        ws.sorted_ids[slot] = i
        ws.sorted_x[slot] = s.x[i]  # the scans read the cells' positions back to back
        ws.sorted_r[slot] = m.radius[i]
    ti.loop_config(serialize=m.serial)
    for i in range(m.count[None]):  # row lengths; rows of up to m.slots kept, sorted, in ws.cand
        ws.new_count[i] = _scan_neighbours(m, s, ws, i, i * m.slots, ws.cand, m.slots)
    ti.loop_config(serialize=True)  # row starts
    for i in range(m.count[None]):
        start = 0
        if i > 0:
            start = ws.new_start[i - 1] + ws.new_count[i - 1]
        else:
            ws.flags[None] &= ~FLAG_LONG_ROW
        ws.new_start[i] = start
        if ws.new_count[i] > m.slots:  # (its partners are searched again: fill_long_rows)
            ws.flags[None] |= FLAG_LONG_ROW
        # (the limit of the particles in use, not of the fields' rows: a run stops where it
        # would with rows for exactly its particles)
        if i == m.count[None] - 1 and start + ws.new_count[i] > m.count[None] * m.slots:
            ti.atomic_or(ws.flags[None], FLAG_NEIGHBOUR_OVERFLOW)
            ws.worst_count[None] = start + ws.new_count[i]


@ti.func
def fill_neighbours(m: ti.template(), s: ti.template(), ws: ti.template(), forget):
    """Write the new rows counted by :func:`count_neighbours`, carrying the histories; with
    ``forget`` (the state was set from outside) also drop every grain's wall-scan memory and
    read its wall slots in use from ``s.wall_id`` (here, not in kernels of their own: each
    kernel compiles once per engine). The rebuild's second kernel (:func:`.step.bind`),
    after :func:`fill_long_rows` where the count flagged a long row."""
    ti.loop_config(serialize=m.serial)
    for i in range(m.count[None]):  # the new rows, with the history carried from the old ones
        start, count = ws.new_start[i], ws.new_count[i]
        if count <= m.slots:  # found by the count pass already (a longer one: fill_long_rows)
            for e in range(count):
                ws.nbr_new[start + e] = ws.cand[i * m.slots + e]
            _carry_history(s, ws, i)
    ti.loop_config(serialize=m.serial)
    for i in range(m.count[None]):  # the old rows are read; now the new ones replace them
        start, count = ws.new_start[i], ws.new_count[i]
        for e in range(start, start + count):
            s.nbr[e] = ws.nbr_new[e]
            s.hist_xi[e] = ws.xi_new[e]
            s.hist_mr[e] = ws.mr_new[e]
            s.hist_st[e] = ws.st_new[e]
        s.nbr_start[i] = start
        s.nbr_count[i] = count
        ws.x_ref[i] = s.x[i]
        if forget != 0:
            ws.wall_cell[i] = -1
            bits = 0
            for q in range(m.wall_slots):
                if s.wall_id[i, q] >= 0:
                    bits |= 1 << q
            ws.wall_open[i] = bits
    ti.loop_config(serialize=m.serial)
    for i in range(m.count[None]):  # each pair with a lower partner j: its entry in j's row
        # (rows are sorted), where the step computes it and keeps the results, and i's entry,
        # each the other's mirror; whether it touches (its history, in j's row), how many do
        start, count = s.nbr_start[i], s.nbr_count[i]
        upper = count
        touching = 0
        for k in range(count):
            j = s.nbr[start + k]
            if j > i:
                upper = k
                break
            lo, hi = s.nbr_start[j], s.nbr_start[j] + s.nbr_count[j]
            while lo < hi:
                mid = (lo + hi) // 2
                if s.nbr[mid] < i:
                    lo = mid + 1
                else:
                    hi = mid
            ws.mirror[lo] = start + k
            ws.mirror[start + k] = lo
            on = 0
            if s.hist_st[lo] > 0.0:
                on = 1
            ws.low_on[start + k] = ti.cast(on, ti.i8)
            touching += on
        ws.first_upper[i] = upper
        ws.low_count[i] = touching


@ti.func
def fill_long_rows(m: ti.template(), s: ti.template(), ws: ti.template()):
    """Write the new rows that :func:`count_neighbours` found longer than the slots (it
    kept only their length), searching their partners again, and carry their histories;
    the rest of the rows are :func:`fill_neighbours`'s, which runs next.

    A kernel of its own (:func:`.step.bind`), launched only after a count that flagged such
    a row (``FLAG_LONG_ROW``): most beds of grains alone never have one, and so never
    compile or load this second copy of the stencil's search, which was about half of
    what the fill's kernel compiled and loaded at every start."""
    ti.loop_config(serialize=m.serial)
    for i in range(m.count[None]):
        start, count = ws.new_start[i], ws.new_count[i]
        if count > m.slots:
            _scan_neighbours(m, s, ws, i, start, ws.nbr_new, count)
            _carry_history(s, ws, i)


@ti.func
def _scan_neighbours(
    m: ti.template(), s: ti.template(), ws: ti.template(), i, start, row: ti.template(), limit
):
    """Count i's partners within reach, and write them, sorted by id, to
    ``row[start:start + limit]`` while they fit (a row that does not fit is not sorted).

    Free grains are found in the grid's cells around i (the 3×3×3 stencil for a grain; as
    many cells as a clump member's larger reach needs for a member); clump members through
    their clumps (any clump but i's own whose bounding sphere is within reach), so a grain's
    stencil stays that of the grains however large the parts' spheres are."""
    xi = s.x[i]
    ri = m.radius[i]
    skin = m.skin[None]
    home = cell_coords(m, xi)
    count = 0
    half = 1  # stencil half-width, cells
    if ti.static(m.clump_rows > 0):
        if m.owner[i] >= 0:
            half = ti.max(
                ti.cast(ti.ceil((ri + m.grain_reach[None]) / m.cell_size[None]), ti.i32), 1
            )
    side = 2 * half + 1
    layers = side  # (z layers of the stencil)
    if s.status[i] == STATUS_ESCAPED:  # lost grains touch nothing
        layers = 0
    # the stencil row by row: the cells of a row (same y, z) are consecutive in the grid,
    # so their grains are one range of the cell-sorted arrays
    x_lo = ti.max(home[0] - half, 0)
    dims = m.grid_n[None]
    x_hi = ti.min(home[0] + half, dims[0] - 1)
    # (looped dynamically: static unrolling compiles slowly; and two loops, not one over
    # side² rows split by k % side and k // side: in a model with clumps the side is known
    # at run time only, and those were two integer divisions a row)
    for dz in range(layers):
        for dy in range(side):
            cy, cz = home[1] + dy - half, home[2] + dz - half
            if 0 <= cy < dims[1] and 0 <= cz < dims[2]:
                row_cell = (cz * dims[1] + cy) * dims[0]
                first, last = row_cell + x_lo, row_cell + x_hi
                for idx in range(ws.cell_start[first], ws.cell_start[last] + ws.cell_count[last]):
                    count = _consider(
                        s,
                        i,
                        xi,
                        ri,
                        skin,
                        ws.sorted_ids[idx],
                        ws.sorted_x[idx],
                        ws.sorted_r[idx],
                        start,
                        count,
                        row,
                        limit,
                    )
    if ti.static(m.clump_rows > 0):
        if s.status[i] != STATUS_ESCAPED:
            for c in range(m.clumps[None]):
                reach = ri + m.clump_extent[c] + m.skin[None]
                if c != m.owner[i] and (xi - s.clump_x[c]).norm_sqr() < reach * reach:
                    for j in range(m.clump_first[c], m.clump_first[c] + m.clump_count[c]):
                        count = _consider(
                            s, i, xi, ri, skin, j, s.x[j], m.radius[j], start, count, row, limit
                        )
    return count


@ti.func
def _consider(
    s: ti.template(), i, xi, ri, skin, j, xj, rj, start, count, row: ti.template(), limit
):
    """Add j (at ``xj``, radius ``rj``) to the new row of i (at ``xi``, radius ``ri``) —
    kept sorted in ``row[start:start + limit]`` while it fits — if it is within
    r_i + r_j + ``skin`` and not lost; returns the row's new length. (Candidates' positions
    and radii come in cell order; i's are loaded once, not once a candidate.)

    The reach is summed from the larger radius, the smaller and the skin, in that order,
    whichever of the two is i: the same bits from either side, so that j is in i's row
    exactly when i is in j's (the step's Workspace.mirror relies on it; (r_i + skin) + r_j and
    (r_j + skin) + r_i differ in the last bit for about a fifth of unequal f32 radii)."""
    reach = (ti.max(ri, rj) + ti.min(ri, rj)) + skin
    near = j != i and (xi - xj).norm_sqr() < reach * reach
    if near:  # (Taichi's `and` does not short-circuit: status read only when near)
        if s.status[j] != STATUS_ESCAPED:
            if count < limit:
                p = start + count  # insertion keeps the row sorted by partner id
                while p > start and row[p - 1] > j:
                    row[p] = row[p - 1]
                    p -= 1
                row[p] = j
            count += 1
    return count


@ti.func
def _carry_history(s: ti.template(), ws: ti.template(), i):
    """Pair the new row of i with its old one (both sorted) and move each history over."""
    old, old_end = s.nbr_start[i], s.nbr_start[i] + s.nbr_count[i]
    start = ws.new_start[i]
    for e in range(start, start + ws.new_count[i]):
        j = ws.nbr_new[e]
        while old < old_end and s.nbr[old] < j:
            old += 1
        if old < old_end and s.nbr[old] == j:
            ws.xi_new[e] = s.hist_xi[old]
            ws.mr_new[e] = s.hist_mr[old]
            ws.st_new[e] = s.hist_st[old]
        else:
            ws.xi_new[e] = ti.Vector([0.0, 0.0, 0.0])
            ws.mr_new[e] = ti.Vector([0.0, 0.0, 0.0])
            ws.st_new[e] = 0.0
