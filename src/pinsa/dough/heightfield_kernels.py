"""Compiled (numba) loops of the dough's press: the reference's floats, bit for bit, faster.

``pinsa.dough.heightfield`` keeps the press written in NumPy and SciPy (``Dough.press(...,
reference=True)``): that is the model's definition. These kernels do the same arithmetic, one
IEEE operation for one, in the same order, so they give the reference's field bit for bit and
the same ``PressEffect``; ``tests/dough/test_heightfield_kernels.py`` holds them to it and
``benchmarks/bench_press.py`` checks 1,040 presses per world. Where the reference leaves an
order to a library, the kernel copies the library's order:

- NumPy's ``sum`` of a float64 array: pairwise, 8 accumulators in blocks of at most 128
  (``pairwise_sum``); ``cumsum`` and ``searchsorted`` go one by one and bisect as NumPy does;
- a stable ``argsort``: ties in the order the cells came in (``stable_argsort``);
- SciPy's ``distance_transform_edt(..., return_indices=True)``: Maurer's feature transform as
  ``scipy/ndimage/src/ni_morphology.c`` runs it (down the columns, then along the rows), whose
  tie-breaks decide which contact cell is a cell's nearest (``feature_transform``; the same
  transform as ``pinsa.dough.grid_kernels.nearest_occupied``, kept apart because no kernel
  calls one of another module: numba's cache would not notice that module changing).

Nothing here is compiled with ``fastmath``: reassociation or fused multiply-adds would change
the last bits; ``error_model="numpy"`` divides as NumPy does (no zero-division checks in the
loops). Every kernel is ``cache=True``, compiled once per machine into ``__pycache__`` (or
``NUMBA_CACHE_DIR``; ~10 s) and loaded from there (~0.4 s with numba's import), and none is
recursive: numba's cache could not load one that was. All are ``nogil``.

The dough model's classes know nothing of numba: they call these with arrays and floats.
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: ``press_in_place``'s status: the hand missed the dough, pressed it, or would have pushed
#: dough onto the grid's outermost cells (the field is left as it was).
MISSED, PRESSED, OFF_GRID = 0, 1, 2

_PW_BLOCKSIZE = 128  # NumPy's PW_BLOCKSIZE (numpy/_core/src/umath/loops_utils.h.src)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _block_sum(a, start, n):
    """NumPy's sum of at most ``PW_BLOCKSIZE`` values: 8 accumulators, then the rest."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[start + i]
        return res
    r0, r1, r2, r3 = a[start], a[start + 1], a[start + 2], a[start + 3]
    r4, r5, r6, r7 = a[start + 4], a[start + 5], a[start + 6], a[start + 7]
    i = 8
    stop = n - n % 8
    while i < stop:
        p = start + i
        r0 += a[p]
        r1 += a[p + 1]
        r2 += a[p + 2]
        r3 += a[p + 3]
        r4 += a[p + 4]
        r5 += a[p + 5]
        r6 += a[p + 6]
        r7 += a[p + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[start + i]
        i += 1
    return res


@numba.njit(cache=True, nogil=True, error_model="numpy")
def pairwise_sum(a, start, n):
    """``a[start:start + n].sum()`` as NumPy sums a contiguous float64 array.

    NumPy halves a long array (the first half a multiple of 8) until the halves fit a block,
    and adds the halves' sums. The halving is walked here with a stack of its own: numba's
    cache cannot hold a recursive function (a cached one crashed on loading).
    """
    if n <= _PW_BLOCKSIZE:
        return _block_sum(a, start, n)
    depth = 64  # each half is at most 3/4 of its range once the range is over 128
    f_start = np.empty(depth, np.int64)
    f_n = np.empty(depth, np.int64)
    f_left = np.empty(depth)
    f_state = np.empty(depth, np.int64)  # 0: split it, 1: its first half is summed
    top = 0
    f_start[0], f_n[0], f_state[0] = start, n, 0
    value = 0.0
    have = False  # whether ``value`` holds the sum of the frame just finished
    while True:
        if have:
            if top == 0:
                return value
            top -= 1
            if f_state[top] == 0:
                f_left[top] = value
                f_state[top] = 1
                half = f_n[top] // 2
                half -= half % 8
                have = False
                top += 1
                f_start[top] = f_start[top - 1] + half
                f_n[top] = f_n[top - 1] - half
                f_state[top] = 0
            else:
                value = f_left[top] + value
            continue
        s0, k = f_start[top], f_n[top]
        if k <= _PW_BLOCKSIZE:
            value = _block_sum(a, s0, k)
            have = True
            continue
        half = k // 2
        half -= half % 8
        top += 1
        f_start[top], f_n[top], f_state[top] = s0, half, 0


@numba.njit(cache=True, nogil=True, error_model="numpy")
def relax_in_place(h, max_step_m, rate, iterations, mobile, use_mobile, tol_m):
    """``heightfield.relax``'s sweeps on ``h``, in place; ``mobile`` is read when ``use_mobile``.

    Every edge's flow is computed from the heights before the sweep's phase, then applied as
    the reference applies it: along x ``h[:, 1:] -= g`` over the whole row, then
    ``h[:, :-1] += g``; then along y the same. (Recomputing only the edges near the last
    flows, 3-6 % of them in a press, was tried: exact, but slower at these sizes.)

    Returns:
        The sweeps done, as the reference counts them.
    """
    ny, nx = h.shape
    if iterations <= 0 or ny < 2 or nx < 2:
        return 0
    kx = np.empty((ny, nx - 1))
    ky = np.empty((ny - 1, nx))
    for i in range(ny):
        for j in range(nx - 1):
            ok = not use_mobile or (mobile[i, j + 1] and mobile[i, j])
            kx[i, j] = rate if ok else 0.0
    for i in range(ny - 1):
        for j in range(nx):
            ok = not use_mobile or (mobile[i + 1, j] and mobile[i, j])
            ky[i, j] = rate if ok else 0.0
    gx = np.empty((ny, nx - 1))
    gy = np.empty((ny - 1, nx))
    lo, hi = -max_step_m, max_step_m
    settled = tol_m * rate
    for it in range(iterations):
        for i in range(ny):
            for j in range(nx - 1):
                g = h[i, j + 1] - h[i, j]
                t = g if g >= lo else lo  # np.maximum
                t = t if t <= hi else hi  # np.minimum
                gx[i, j] = (g - t) * kx[i, j]
            for j in range(nx - 1):
                h[i, j + 1] -= gx[i, j]
            for j in range(nx - 1):
                h[i, j] += gx[i, j]
        for i in range(ny - 1):
            for j in range(nx):
                g = h[i + 1, j] - h[i, j]
                t = g if g >= lo else lo
                t = t if t <= hi else hi
                gy[i, j] = (g - t) * ky[i, j]
        for i in range(ny - 1):
            for j in range(nx):
                h[i + 1, j] -= gy[i, j]
        for i in range(ny - 1):
            for j in range(nx):
                h[i, j] += gy[i, j]
        if it % 4 == 3:
            # the reference: max(-gx.min(), gx.max(), -gy.min(), gy.max()) <= tol_m * rate
            big = 0.0
            for i in range(ny):
                for j in range(nx - 1):
                    v = gx[i, j] if gx[i, j] >= 0.0 else -gx[i, j]
                    big = v if v > big else big
            for i in range(ny - 1):
                for j in range(nx):
                    v = gy[i, j] if gy[i, j] >= 0.0 else -gy[i, j]
                    big = v if v > big else big
            if big <= settled:
                return it + 1
    return iterations


@numba.njit(cache=True, nogil=True, error_model="numpy")
def feature_transform(feature):
    """Each cell's nearest feature cell, as SciPy's ``distance_transform_edt`` picks it.

    ``distance_transform_edt(~feature, return_indices=True)``'s indices, ties included.
    SciPy's transform (Maurer et al., PAMI 25, 2003) runs down each column, then along each
    row. Down a column it finds the nearest feature of that column, the upper one on a tie:
    here two sweeps. Along a row its features are the columns holding any feature, the same
    for every row; the lower envelope of their parabolas is built and walked with SciPy's
    tests, in integers (exact, as SciPy's doubles of small integers are).

    Returns:
        (rows, cols): (R, C) int64 row and column of each cell's nearest feature; -1 where
        there is no feature at all.
    """
    nr, nc = feature.shape
    # down each column: the nearest feature row (-1: the column has none)
    fr = np.empty((nr, nc), np.int64)
    last = np.full(nc, -1, np.int64)
    for i in range(nr):
        for j in range(nc):
            if feature[i, j]:
                last[j] = i
            fr[i, j] = last[j]
    last[:] = -1
    for i in range(nr - 1, -1, -1):
        for j in range(nc):
            if feature[i, j]:
                last[j] = i
            above, below = fr[i, j], last[j]
            if above < 0 or (below >= 0 and below - i < i - above):
                fr[i, j] = below
    cols_f = np.empty(nc, np.int64)
    nf = 0
    for j in range(nc):
        if last[j] >= 0:
            cols_f[nf] = j
            nf += 1
    rows = np.full((nr, nc), -1, np.int64)
    cols = np.full((nr, nc), -1, np.int64)
    if nf == 0:
        return rows, cols
    g = np.empty(nc, np.int64)
    w2 = np.empty(nc, np.int64)
    for i in range(nr):
        for q in range(nf):
            t = fr[i, cols_f[q]] - i
            w2[cols_f[q]] = t * t
        ln = -1
        for q in range(nf):
            col = cols_f[q]
            wr = w2[col]
            while ln >= 1:
                idx1 = g[ln]
                idx2 = g[ln - 1]
                a = idx1 - idx2
                b = col - idx1
                c = a + b
                if c * w2[idx1] - b * w2[idx2] - a * wr - a * b * c <= 0:
                    break
                ln -= 1
            ln += 1
            g[ln] = col
        maxl = ln
        ln = 0
        for j in range(nc):
            t = g[ln] - j
            delta1 = t * t + w2[g[ln]]
            while ln < maxl:
                t = g[ln + 1] - j
                delta2 = t * t + w2[g[ln + 1]]
                if delta1 <= delta2:
                    break
                delta1 = delta2
                ln += 1
            cols[i, j] = g[ln]
            rows[i, j] = fr[i, g[ln]]
    return rows, cols


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _searchsorted_left(a, n, key):
    """``np.searchsorted(a[:n], key, side="left")``: NumPy's bisection, step for step."""
    lo = 0
    hi = n
    while lo < hi:
        mid = lo + ((hi - lo) >> 1)
        if a[mid] < key:
            lo = mid + 1
        else:
            hi = mid
    return lo


@numba.njit(cache=True, nogil=True, error_model="numpy")
def stable_argsort(x):
    """``np.argsort(x, kind="stable")`` for x > 0 (inf allowed, no NaN): an LSD radix sort.

    Positive doubles order as their bit patterns do; a radix sort is stable, so ties keep
    their first order, as the reference's sort. It does not branch on the keys: a merge sort
    of the ~700 ratios of a ring mispredicts its way to twice the time.
    """
    n = x.size
    keys = x.view(np.uint64)
    idx = np.arange(n)
    tmp = np.empty(n, np.int64)
    count = np.empty(2048, np.int64)
    mask = np.uint64(2047)
    for shift in range(0, 64, 11):
        sh = np.uint64(shift)
        count[:] = 0
        for i in range(n):
            count[(keys[idx[i]] >> sh) & mask] += 1
        if count.max() == n:
            continue  # every key has this digit: the pass would leave the order as it is
        total = 0
        for b in range(2048):
            c = count[b]
            count[b] = total
            total += c
        for i in range(n):
            b = (keys[idx[i]] >> sh) & mask
            tmp[count[b]] = idx[i]
            count[b] += 1
        idx, tmp = tmp, idx
    return idx


@numba.njit(cache=True, nogil=True, error_model="numpy")
def fill(total, weight, room, n, add):
    """``heightfield._fill`` on the first ``n`` cells, into ``add``."""
    for i in range(n):
        add[i] = 0.0
    m = 0
    for i in range(n):
        if weight[i] > 0.0 and room[i] > 0.0:
            m += 1
    if m == 0 or total <= 0.0:
        return
    # The rooms cannot hold the total: the reference finds that out after its sort (every
    # level it tries places less than the total). Each sum it compares is at most the sum of
    # all rooms, to (m + 3) roundings, so when the total clearly exceeds that sum no level can
    # reach it and the answer, every room full, is known without sorting.
    rooms = 0.0
    for i in range(n):
        if weight[i] > 0.0 and room[i] > 0.0:
            rooms += room[i]
    if total > rooms * (1.0 + (4.0 * m + 64.0) * 2.0**-53):
        for i in range(n):
            if weight[i] > 0.0 and room[i] > 0.0:
                add[i] = room[i]
        return
    idx = np.empty(m, np.int64)
    ratio = np.empty(m)
    k = 0
    for i in range(n):
        if weight[i] > 0.0 and room[i] > 0.0:
            idx[k] = i
            ratio[k] = room[i] / weight[i]
            k += 1
    order = stable_argsort(ratio)
    full_before = np.empty(m)
    w_rest = np.empty(m)
    full_before[0] = 0.0
    if m > 1:
        acc = room[idx[order[0]]]
        full_before[1] = acc
        for q in range(2, m):
            acc = acc + room[idx[order[q - 1]]]
            full_before[q] = acc
    acc = weight[idx[order[m - 1]]]
    w_rest[m - 1] = acc
    for q in range(m - 2, -1, -1):
        acc = acc + weight[idx[order[q]]]
        w_rest[q] = acc
    placed = np.empty(m)
    for q in range(m):
        placed[q] = full_before[q] + ratio[order[q]] * w_rest[q]
    k = _searchsorted_left(placed, m, total)
    if k >= m:
        for q in range(m):
            add[idx[q]] = room[idx[q]]
        return
    lam = (total - full_before[k]) / w_rest[k]
    for q in range(m):
        i = idx[q]
        v = lam * weight[i]
        r = room[i]
        add[i] = v if v <= r else r  # np.minimum


@numba.njit(cache=True, nogil=True, error_model="numpy")
def sample_height(h, x0_m, y0_m, cell_m, x, y):
    """``Dough.sample_height_m`` at one point."""
    ny, nx = h.shape
    fx = (x - x0_m) / cell_m
    fx = -1.0 if fx < -1.0 else (float(nx) if fx > float(nx) else fx)
    fy = (y - y0_m) / cell_m
    fy = -1.0 if fy < -1.0 else (float(ny) if fy > float(ny) else fy)
    j = min(math.floor(fx), nx - 1)
    i = min(math.floor(fy), ny - 1)
    tx = fx - j
    ty = fy - i
    a = h[i, j] if 0 <= i < ny and 0 <= j < nx else 0.0
    b = h[i, j + 1] if 0 <= i < ny and 0 <= j + 1 < nx else 0.0
    c = h[i + 1, j] if 0 <= i + 1 < ny and 0 <= j < nx else 0.0
    d = h[i + 1, j + 1] if 0 <= i + 1 < ny and 0 <= j + 1 < nx else 0.0
    return a * (1 - tx) * (1 - ty) + b * tx * (1 - ty) + c * (1 - tx) * ty + d * tx * ty


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _cell_range(lo_m, hi_m, origin_m, cell_m, n):
    """``heightfield._cell_range``, clipped while still a float (a far press fits no int)."""
    a = np.ceil((lo_m - origin_m) / cell_m - 0.5)
    b = np.floor((hi_m - origin_m) / cell_m - 0.5) + 1.0
    a = 0.0 if a < 0.0 else (float(n) if a > n else a)
    b = 0.0 if b < 0.0 else (float(n) if b > n else b)
    return int(a), int(b)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _surface(prof, hand, x_m, y_m, x, y, c, s, lift, i, j):
    """The hand's lower surface over cell (i, j): ``Dough._hand_window``'s look-up, plus lift."""
    nu, nv = prof.shape
    dx = x_m[j] - x
    dy = y_m[i] - y
    u = c * dx + s * dy
    v = c * dy - s * dx
    k = int(np.rint((u - hand[0]) * hand[2]))
    ll = int(np.rint((v - hand[1]) * hand[2]))
    k = 0 if k < 0 else (nu - 1 if k > nu - 1 else k)
    ll = 0 if ll < 0 else (nv - 1 if ll > nv - 1 else ll)
    sv = prof[k, ll]
    if lift != 0.0:
        sv = sv + lift
    return sv


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _bias(c, s, axial_flow, near_r, near_c, i, j):
    """The reference's ``bias`` at cell (i, j): more flow along the hand than across it."""
    dv = i - near_r[i, j]
    du = j - near_c[i, j]
    w = c * du + s * dv
    along = w * w / float(max(du * du + dv * dv, 1))
    return (1.0 - axial_flow) + axial_flow * along


@numba.njit(cache=True, nogil=True, error_model="numpy")
def press_in_place(h, x_m, y_m, prof, hand, press, material, iterations):
    """``Dough.press``'s reference, on ``h`` in place.

    Args:
        h: (ny, nx) heights, changed in place unless the press is not ``PRESSED``.
        x_m: cell centres along x.
        y_m: cell centres along y.
        prof: the hand profile's ``s_m``.
        hand: [u0, v0, 1 / res, umin, umax, vmin, vmax] of the profile.
        press: [x, y, cos yaw, sin yaw, lift].
        material: [cell, spring_back, ring_cells, flow_cells, rings, grow, source_slope * cell,
            axial_flow, bulge, max_slope * cell, relax_rate].
        iterations: relaxation sweeps.

    Returns:
        (status, initial height, contact cells, displaced height x cells, r0, r1, c0, c1).
    """
    ny, nx = h.shape
    x, y, c, s, lift = press[0], press[1], press[2], press[3], press[4]
    cell = material[0]
    h0 = sample_height(h, x_m[0], y_m[0], cell, x, y)
    i0, i1, j0, j1 = _hand_box(x_m, y_m, hand, x, y, c, s, cell)
    if i0 >= i1 or j0 >= j1:
        return MISSED, h0, 0, 0.0, 0, 0, 0, 0
    # The hand's surface at a cell, as the reference's look-up computes it (NaN: not yet).
    # Only cells under dough can be in contact (the surface is >= 0), so the contact box is
    # found from those; the worked zone asks for the rest when it needs them.
    sw = np.full((i1 - i0, j1 - j0), np.nan)
    rmin, rmax, cmin, cmax = i1, -1, j1, -1
    for a in range(i1 - i0):
        for b in range(j1 - j0):
            hv = h[i0 + a, j0 + b]
            if hv > 0.0:
                sv = _surface(prof, hand, x_m, y_m, x, y, c, s, lift, i0 + a, j0 + b)
                sw[a, b] = sv
                if hv > sv:
                    rmin = min(rmin, a)
                    rmax = max(rmax, a)
                    cmin = min(cmin, b)
                    cmax = max(cmax, b)
    if rmax < 0:
        return MISSED, h0, 0, 0.0, 0, 0, 0, 0

    spring_back, ring_cells, flow_cells = material[1], material[2], material[3]
    rings, grow = int(material[4]), int(material[5])
    slope_drop, axial_flow, bulge = material[6], material[7], material[8]
    r0 = max(i0 + rmin - grow, 0)
    r1 = min(i0 + rmax + 1 + grow, ny)
    c0 = max(j0 + cmin - grow, 0)
    c1 = min(j0 + cmax + 1 + grow, nx)
    nr, nc = r1 - r0, c1 - c0
    pre = h[r0:r1, c0:c1]  # the heights before the press: h is written only at the end
    hr = pre.copy()
    contact = np.zeros((nr, nc), np.bool_)
    diffs = np.empty(nr * nc)
    n_contact = 0
    for i in range(max(r0, i0) - r0, min(r1, i1) - r0):
        for j in range(max(c0, j0) - c0, min(c1, j1) - c0):
            before = hr[i, j]
            if before > 0.0:
                sc = sw[i + r0 - i0, j + c0 - j0]
                if before > sc:
                    contact[i, j] = True
                    after = sc + spring_back * (before - sc)
                    hr[i, j] = after
                    diffs[n_contact] = before - after
                    n_contact += 1
    displaced = pairwise_sum(diffs, 0, n_contact)

    near_r, near_c = feature_transform(contact)
    # Each cell's distance to the patch and its ring, found once: rings are disjoint, so a
    # ring's rooms do not change while the nearer rings fill.
    ring_lo = np.empty(rings)
    ring_hi = np.empty(rings)
    for k in range(rings):
        ring_lo[k] = k * ring_cells
        ring_hi[k] = min((k + 1) * ring_cells, flow_cells)
    dist = np.empty((nr, nc))
    ring_of = np.empty((nr, nc), np.int64)
    count = np.zeros(rings + 1, np.int64)
    for i in range(nr):
        for j in range(nc):
            dv = i - near_r[i, j]
            du = j - near_c[i, j]
            d = math.sqrt(float(dv * dv + du * du))
            dist[i, j] = d
            ring = -1
            if d > 0.0 and d <= flow_cells:
                for k in range(rings):
                    if d > ring_lo[k] and d <= ring_hi[k]:
                        ring = k
                        count[k + 1] += 1
                        break
            ring_of[i, j] = ring
    for k in range(rings):
        count[k + 1] += count[k]
    # A ring's cells in row-major order (the reference's boolean indexing, which fixes the
    # order of every sum), with their weight and room.
    fill_at = count[:rings].copy()
    cells = np.empty(count[rings], np.int64)
    weight = np.empty(count[rings])
    room = np.empty(count[rings])
    add = np.empty(count[rings])
    for i in range(nr):
        for j in range(nc):
            k = ring_of[i, j]
            if k < 0:
                continue
            d = dist[i, j]
            dv = i - near_r[i, j]
            du = j - near_c[i, j]
            ii, jj = i + r0, j + c0
            if i0 <= ii < i1 and j0 <= jj < j1:
                sv = sw[ii - i0, jj - j0]
                if sv != sv:  # not looked up yet (no dough there)
                    sv = _surface(prof, hand, x_m, y_m, x, y, c, s, lift, ii, jj)
            else:
                sv = np.inf  # off the hand's box
            t = pre[near_r[i, j], near_c[i, j]] - slope_drop * d
            t = t if t <= sv else sv  # np.minimum
            w = c * du + s * dv
            along = w * w / float(max(du * du + dv * dv, 1))
            bi = (1.0 - axial_flow) + axial_flow * along
            cap = pre[i, j] + bulge * bi
            t = t if t <= cap else cap
            q = fill_at[k]
            fill_at[k] += 1
            cells[q] = i * nc + j
            weight[q] = (ring_hi[k] + 1.0 - d) * bi
            rm = t - hr[i, j]
            room[q] = rm if rm >= 0.0 else 0.0  # np.maximum(rm, 0.0)
    left = displaced
    flat = hr.reshape(-1)
    for k in range(rings):
        q0, n = count[k], count[k + 1] - count[k]
        fill(left, weight[q0:], room[q0:], n, add[q0:])
        for q in range(q0, q0 + n):
            flat[cells[q]] += add[q]
        left -= pairwise_sum(add, q0, n)
        if left <= 0.0:
            break
    if left > 0.0:
        # no room left within reach: the rest raises the whole worked zone, nearest most
        n = 0
        w_all = np.empty(nr * nc)
        for i in range(nr):
            for j in range(nc):
                d = dist[i, j]
                if d > 0.0 and d <= flow_cells:
                    w_all[n] = (flow_cells + 1.0 - d) * _bias(
                        c, s, axial_flow, near_r, near_c, i, j
                    )
                    n += 1
        total_w = pairwise_sum(w_all, 0, n)
        n = 0
        for i in range(nr):
            for j in range(nc):
                d = dist[i, j]
                if d > 0.0 and d <= flow_cells:
                    hr[i, j] += left * w_all[n] / total_w
                    n += 1

    mobile = np.empty((nr, nc), np.bool_)
    for i in range(nr):
        for j in range(nc):
            mobile[i, j] = dist[i, j] <= flow_cells
    relax_in_place(hr, material[9], material[10], iterations, mobile, True, 1e-7)

    off = False
    if r0 == 0:
        for j in range(nc):
            off = off or hr[0, j] != 0.0
    if r1 == ny:
        for j in range(nc):
            off = off or hr[nr - 1, j] != 0.0
    if c0 == 0:
        for i in range(nr):
            off = off or hr[i, 0] != 0.0
    if c1 == nx:
        for i in range(nr):
            off = off or hr[i, nc - 1] != 0.0
    if off:
        return OFF_GRID, h0, n_contact, displaced, r0, r1, c0, c1
    for i in range(nr):
        for j in range(nc):
            h[r0 + i, c0 + j] = hr[i, j]
    return PRESSED, h0, n_contact, displaced, r0, r1, c0, c1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _hand_box(x_m, y_m, hand, x, y, c, s, cell):
    """``Dough._hand_bounds``: the cells the hand's profile box can cover, (i0, i1, j0, j1)."""
    eu0, eu1, ev0, ev1 = hand[3], hand[4], hand[5], hand[6]
    xs0 = x + c * eu0 - s * ev0
    xs1 = x + c * eu1 - s * ev0
    xs2 = x + c * eu1 - s * ev1
    xs3 = x + c * eu0 - s * ev1
    ys0 = y + s * eu0 + c * ev0
    ys1 = y + s * eu1 + c * ev0
    ys2 = y + s * eu1 + c * ev1
    ys3 = y + s * eu0 + c * ev1
    j0, j1 = _cell_range(
        min(xs0, xs1, xs2, xs3), max(xs0, xs1, xs2, xs3), x_m[0] - 0.5 * cell, cell, x_m.size
    )
    i0, i1 = _cell_range(
        min(ys0, ys1, ys2, ys3), max(ys0, ys1, ys2, ys3), y_m[0] - 0.5 * cell, cell, y_m.size
    )
    return i0, i1, j0, j1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def contact_patch(h, x_m, y_m, prof, hand, press, cell):
    """``h > hand_surface_m + lift`` (``Dough.contact_patch``); off the hand's box S is inf.

    Returns:
        (mask, rows, cols): the mask and its cells in row-major order.
    """
    x, y, c, s, lift = press[0], press[1], press[2], press[3], press[4]
    mask = np.zeros(h.shape, np.bool_)
    i0, i1, j0, j1 = _hand_box(x_m, y_m, hand, x, y, c, s, cell)
    n = 0
    for i in range(i0, i1):
        for j in range(j0, j1):
            # the reference adds the lift to every cell, 0 included
            if h[i, j] > _surface(prof, hand, x_m, y_m, x, y, c, s, 0.0, i, j) + lift:
                mask[i, j] = True
                n += 1
    rows = np.empty(n, np.int64)
    cols = np.empty(n, np.int64)
    n = 0
    for i in range(i0, i1):
        for j in range(j0, j1):
            if mask[i, j]:
                rows[n] = i
                cols[n] = j
                n += 1
    return mask, rows, cols


@numba.njit(cache=True, nogil=True, error_model="numpy", parallel=True)
def press_batch(h, x_m, y_m, prof, hand, presses, material, iterations, level_m):
    """``press_in_place`` of each row of ``presses`` on its own copy of ``h``, in parallel.

    Each copy is pressed exactly as one press would press it (the presses share nothing but
    ``h``, which is only read), so the fields are those of presses made one by one.

    Args:
        h: (ny, nx) heights, read only.
        x_m: cell centres along x.
        y_m: cell centres along y.
        prof: the hand profile's ``s_m``.
        hand: as ``press_in_place``.
        presses: (K, 5) rows as ``press_in_place``'s ``press``.
        material: as ``press_in_place``.
        iterations: relaxation sweeps.
        level_m: the height the scores below count from.

    Returns:
        (fields, results, above, excess, top): (K, ny, nx) heights after each press (``h``
        where it did not press), (K, 8) ``press_in_place``'s results, and per press the cells
        above ``level_m``, ``np.clip(field - level_m, 0, None).sum()`` (NumPy's order) and the
        highest cell.
    """
    k_all = presses.shape[0]
    ny, nx = h.shape
    fields = np.empty((k_all, ny, nx))
    results = np.empty((k_all, 8))
    above = np.zeros(k_all, np.int64)
    excess = np.empty(k_all)
    top = np.empty(k_all)
    for k in numba.prange(k_all):
        f = fields[k]
        f[:] = h
        r = press_in_place(f, x_m, y_m, prof, hand, presses[k], material, iterations)
        if r[0] == OFF_GRID:
            f[:] = h  # the kernel leaves its field as it was; be explicit about it
        results[k, 0] = r[0]
        results[k, 1] = r[1]
        results[k, 2] = r[2]
        results[k, 3] = r[3]
        results[k, 4] = r[4]
        results[k, 5] = r[5]
        results[k, 6] = r[6]
        results[k, 7] = r[7]
        flat = f.reshape(-1)
        over = np.empty(flat.size)
        n = 0
        best = flat[0]
        for p in range(flat.size):
            v = flat[p]
            d = v - level_m
            over[p] = d if d >= 0.0 else 0.0  # np.clip(h - level, 0, None)
            if v > level_m:
                n += 1
            if v > best:
                best = v
        above[k] = n
        excess[k] = pairwise_sum(over, 0, flat.size)
        top[k] = best
    return fields, results, above, excess, top
