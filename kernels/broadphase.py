"""Broad phase: a uniform grid filled by counting sort, and per-particle neighbour lists.

The list of particle i holds every j with |x_i − x_j| < r_i + r_j + skin, sorted by j, in
fixed slots that also carry the contact history (``s.hist_xi``, ``s.hist_mr``, ``s.hist_st``;
used in the row of the pair's lower id). A rebuild
moves each pair's history to the pair's new slot by partner id, so contacts survive it;
the sorted order makes force sums independent of thread timing.

Fields used: model ``m`` (radius, domain, grid), state ``s`` (x, lists, history),
workspace ``w`` (cells, sorted particle ids, reference positions, flags).
"""


import taichi as ti

FLAG_NEIGHBOUR_OVERFLOW = 1
FLAG_WALL_OVERFLOW = 2
FLAG_NOT_FINITE = 4


@ti.func
def cell_coords(m: ti.template(), x):
    """Integer cell coordinates of position ``x`` (f64), clamped into the grid."""
    rel = (x - m.domain_lo[None]) / m.cell_size[None]
    c = ti.Vector([0, 0, 0])
    for d in ti.static(range(3)):
        c[d] = ti.min(ti.max(ti.cast(ti.floor(rel[d]), ti.i32), 0), m.grid_dims[d] - 1)
    return c


@ti.func
def cell_index(m: ti.template(), c):
    return (c[2] * m.grid_dims[1] + c[1]) * m.grid_dims[0] + c[0]


@ti.kernel
def rebuild(m: ti.template(), s: ti.template(), w: ti.template()):
    """Bin the particles, then rebuild every neighbour list and carry its history over."""
    for c in range(m.n_cells):
        w.cell_count[c] = 0
    ti.loop_config(serialize=m.serial)
    for i in range(m.n):
        c = cell_index(m, cell_coords(m, s.x[i]))
        w.particle_cell[i] = c
        ti.atomic_add(w.cell_count[c], 1)
    ti.loop_config(serialize=True)  # prefix sum (ti.algorithms' scans fail on the CPU backend)
    for c in range(m.n_cells):
        start = 0
        if c > 0:
            start = w.cell_start[c - 1] + w.cell_count[c - 1]
        w.cell_start[c] = start
        w.cell_cursor[c] = start
    ti.loop_config(serialize=m.serial)
    for i in range(m.n):
        slot = ti.atomic_add(w.cell_cursor[w.particle_cell[i]], 1)
        w.sorted_ids[slot] = i
    ti.loop_config(serialize=m.serial)
    for i in range(m.n):
        _build_row(m, s, w, i)
        w.x_ref[i] = s.x[i]
    ti.loop_config(serialize=m.serial)
    for i in range(m.n):  # where each pair sits in the partner's row (rows are sorted)
        upper = s.nbr_count[i]
        for k in range(s.nbr_count[i]):
            j = s.nbr[i, k]
            if j > i and upper == s.nbr_count[i]:
                upper = k
            lo, hi = 0, s.nbr_count[j]
            while lo < hi:
                mid = (lo + hi) // 2
                if s.nbr[j, mid] < i:
                    lo = mid + 1
                else:
                    hi = mid
            w.reverse[i, k] = lo
        w.first_upper[i] = upper


@ti.func
def _build_row(m: ti.template(), s: ti.template(), w: ti.template(), i):
    xi = s.x[i]
    ri = m.radius[i]
    home = cell_coords(m, xi)
    count = 0
    for k in range(27):  # the 3×3×3 stencil, looped dynamically (static unrolling compiles slowly)
        off = ti.Vector([k % 3 - 1, (k // 3) % 3 - 1, k // 9 - 1])
        c = home + off
        inside = True
        for d in ti.static(range(3)):
            if c[d] < 0 or c[d] >= m.grid_dims[d]:
                inside = False
        if inside:
            ci = cell_index(m, c)
            for idx in range(w.cell_start[ci], w.cell_start[ci] + w.cell_count[ci]):
                j = w.sorted_ids[idx]
                reach = ri + m.radius[j] + m.skin[None]
                if j != i and (xi - s.x[j]).norm_sqr() < reach * reach:
                    if count < m.slots:
                        p = count  # insertion keeps the row sorted by partner id
                        while p > 0 and w.nbr_new[i, p - 1] > j:
                            w.nbr_new[i, p] = w.nbr_new[i, p - 1]
                            p -= 1
                        w.nbr_new[i, p] = j
                    count += 1
    if count > m.slots:
        ti.atomic_or(w.flags[None], FLAG_NEIGHBOUR_OVERFLOW)
        ti.atomic_max(w.worst_count[None], count)
        count = m.slots
    # carry the history: both rows are sorted, so one merge walk pairs old and new slots
    old = 0
    old_count = s.nbr_count[i]
    for k in range(count):
        j = w.nbr_new[i, k]
        while old < old_count and s.nbr[i, old] < j:
            old += 1
        if old < old_count and s.nbr[i, old] == j:
            w.xi_new[i, k] = s.hist_xi[i, old]
            w.mr_new[i, k] = s.hist_mr[i, old]
            w.st_new[i, k] = s.hist_st[i, old]
        else:
            w.xi_new[i, k] = ti.Vector([0.0, 0.0, 0.0])
            w.mr_new[i, k] = ti.Vector([0.0, 0.0, 0.0])
            w.st_new[i, k] = 0.0
    for k in range(count):
        s.nbr[i, k] = w.nbr_new[i, k]
        s.hist_xi[i, k] = w.xi_new[i, k]
        s.hist_mr[i, k] = w.mr_new[i, k]
        s.hist_st[i, k] = w.st_new[i, k]
    s.nbr_count[i] = count
