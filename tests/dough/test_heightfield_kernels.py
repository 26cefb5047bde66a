"""The compiled press against the NumPy reference: the same field bit for bit, the same effect.

``benchmarks/bench_press.py`` runs the same comparison over 1,000+ presses per world; here a
few dozen per world, and each kernel against the library call it copies the order of.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from pinsa.dough import heightfield_kernels as kernels
from pinsa.dough.heightfield import (
    Dough,
    DoughParams,
    _fill,
    press_batch,
    press_yaw_rad,
    relax,
)
from pinsa.dough.world import HEIGHTFIELD_WORLDS, WORLDS, WorldDough, new_dough
from pinsa.errors import InputError

P = DoughParams()


def bits(a: np.ndarray) -> np.ndarray:
    """The float64 bit patterns (so -0.0 and 0.0 differ, NaNs compare)."""
    return np.ascontiguousarray(a, dtype=np.float64).view(np.int64)


def press_both(dough: Dough, xy, yaw: float):
    """(effect or error text, pressed copy) for the reference and for the compiled press."""
    out = []
    for reference in (True, False):
        copy = dough.copy()
        try:
            effect = copy.press(xy, yaw, reference=reference)
        except InputError as exc:
            effect = str(exc)
        out.append((effect, copy))
    return out


def press_sequence(dough: Dough, rng: np.random.Generator, n: int):
    """Presses a planner might make: near the top (jittered), along or across the spine, and
    now and then anywhere on the board (misses, rims)."""
    for k in range(n):
        if k % 6 == 5:
            xy = (float(rng.uniform(-0.19, 0.19)), float(rng.uniform(-0.19, 0.19)))
        else:
            top = dough.highest_xy_m()
            xy = (top[0] + float(rng.normal(0, 0.012)), top[1] + float(rng.normal(0, 0.012)))
        yield xy, press_yaw_rad(dough, xy) + float(rng.normal(0.0, 0.6))


@pytest.mark.parametrize("world", HEIGHTFIELD_WORLDS)
def test_the_compiled_press_is_the_reference_bit_for_bit_on_every_world(world):
    presses = contacts = 0
    for seed in range(2):
        dough = new_dough(WORLDS[world].config, P, np.random.default_rng(seed), None)
        v0 = dough.volume_m3()
        for xy, yaw in press_sequence(dough, np.random.default_rng(100 + seed), 16):
            (ref, a), (fast, b) = press_both(dough, xy, yaw)
            assert fast == ref  # the same PressEffect (window, area, volume, h0) or error
            assert np.array_equal(bits(a.h_m), bits(b.h_m))  # hence the same changed cells
            if isinstance(a, WorldDough):  # adhesion drew the same spots
                assert a.rng is not None and b.rng is not None
                assert a.rng.bit_generator.state == b.rng.bit_generator.state
            presses += 1
            contacts += not isinstance(ref, str) and ref.contact_area_m2 > 0
            dough = a
        assert abs(dough.volume_m3() - v0) < 1e-12  # conserved to rounding
    assert presses == 32 and contacts >= 20


def test_a_press_off_the_grid_raises_alike_and_leaves_the_dough():
    h = np.zeros(P.grid_shape())
    h[2:30, 2:30] = 0.05  # dough against the grid's corner: a press there spills off it
    dough = Dough(h, P)
    (ref, a), (fast, b) = press_both(dough, (-0.17, -0.17), 0.0)
    assert isinstance(ref, str) and "off the simulation grid" in ref
    assert fast == ref
    assert np.array_equal(a.h_m, h) and np.array_equal(b.h_m, h)


def test_a_press_that_misses_is_the_same_empty_effect():
    dough = Dough.random(P, np.random.default_rng(0))
    (ref, _), (fast, _) = press_both(dough, (0.19, -0.19), 0.3)
    assert fast == ref and ref.contact_area_m2 == 0.0 and ref.window == (0, 0, 0, 0)


def test_pairwise_sum_is_numpys_sum():
    rng = np.random.default_rng(1)
    for n in [*range(0, 140), 255, 256, 257, 1000, 4099, 8192, 40000]:
        a = rng.standard_normal(n) * 10.0 ** rng.uniform(-6, 3, n)
        assert kernels.pairwise_sum(a, 0, n) == a.sum()
    a = rng.random(3000)
    assert kernels.pairwise_sum(a, 100, 2000) == a[100:2100].sum()


def test_the_feature_transform_is_scipys_ties_included():
    rng = np.random.default_rng(2)
    masks = [np.ones((5, 7), bool), np.eye(9, dtype=bool)]
    for _ in range(150):
        r, c = rng.integers(1, 70, 2)
        m = rng.random((r, c)) < rng.uniform(0.001, 0.6)
        m[rng.integers(r), rng.integers(c)] = True
        masks.append(m)
    for m in masks:
        _, want = ndimage.distance_transform_edt(~m, return_indices=True)
        rows, cols = kernels.feature_transform(m)
        assert np.array_equal(rows, want[0]) and np.array_equal(cols, want[1])


def test_stable_argsort_is_numpys_stable_argsort():
    rng = np.random.default_rng(3)
    for n in (1, 2, 17, 700, 3000):
        x = rng.random(n) * 10.0 ** rng.integers(-8, 2)
        x[:: max(1, n // 10)] = x[0]  # ties
        x[rng.integers(n)] = np.inf
        assert np.array_equal(kernels.stable_argsort(x), np.argsort(x, kind="stable"))


def test_fill_is_the_reference_fill():
    rng = np.random.default_rng(4)
    for _ in range(300):
        n = int(rng.integers(1, 400))
        w = rng.random(n) * rng.choice([0.0, 1.0], n, p=[0.1, 0.9])
        room = rng.random(n) * 1e-3 * rng.choice([0.0, 1.0], n, p=[0.2, 0.8])
        total = float(room.sum() * rng.choice([1e-15, 0.3, 0.999999, 1.0, 3.0]))
        add = np.empty(n)
        kernels.fill(total, w, room, n, add)
        assert np.array_equal(bits(add), bits(_fill(total, w, room)))


@pytest.mark.parametrize("masked", [False, True])
def test_relax_compiled_is_the_reference(masked):
    rng = np.random.default_rng(5)
    base = Dough.random(P, np.random.default_rng(6)).h_m
    for _ in range(4):
        h = base + rng.random(base.shape) * 0.004 * (base > 0)
        mobile = rng.random(h.shape) < 0.9 if masked else None
        a, b = h.copy(), h.copy()
        view_a, view_b = a[20:180, 10:190], b[20:180, 10:190]  # views, as Dough.random's
        na = relax(view_a, 0.004, 0.4, 40, None if mobile is None else mobile[20:180, 10:190])
        nb = relax(
            view_b,
            0.004,
            0.4,
            40,
            None if mobile is None else mobile[20:180, 10:190],
            reference=True,
        )
        assert na == nb and np.array_equal(bits(a), bits(b))


def test_the_first_dough_settles_the_same_either_way(monkeypatch):
    import pinsa.dough.heightfield as hf

    compiled = Dough.random(P, np.random.default_rng(7)).h_m
    real = hf.relax
    monkeypatch.setattr(hf, "relax", lambda *a, **k: real(*a, **k, reference=True))
    assert np.array_equal(bits(Dough.random(P, np.random.default_rng(7)).h_m), bits(compiled))


@pytest.mark.parametrize("world", ["default", "sticky-stiff"])
def test_press_batch_is_the_presses_one_by_one(world):
    dough = new_dough(WORLDS[world].config, P, np.random.default_rng(8), None)
    rng = np.random.default_rng(9)
    presses = list(press_sequence(dough, rng, 14))
    if world == "default":  # (a world's dough reads its height before it checks the press)
        presses += [((float("nan"), 0.0), 0.0), ((0.0, 0.0), float("inf"))]
    trials = press_batch(dough, presses, level_m=0.025)
    before = dough.h_m.copy()
    for (xy, yaw), trial in zip(presses, trials, strict=True):
        copy = dough.copy()
        try:
            effect = copy.press(xy, yaw, reference=True)
        except InputError:
            assert trial is None
            continue
        assert trial is not None and trial.effect == effect
        assert np.array_equal(bits(trial.dough.h_m), bits(copy.h_m))
        assert trial.cells_above == np.count_nonzero(copy.h_m > 0.025)
        assert trial.excess_above_m == float(np.clip(copy.h_m - 0.025, 0.0, None).sum())
        assert trial.height_m == float(copy.h_m.max())
    assert np.array_equal(dough.h_m, before)  # the batch pressed copies only


def test_inside_reference_kernels_nothing_compiled_runs(monkeypatch):
    import pinsa.dough.heightfield as hf
    from pinsa.dough.grid import reference_kernels

    def compiled():
        raise AssertionError("a compiled kernel ran inside reference_kernels()")

    monkeypatch.setattr(hf, "_kernels", compiled)
    with reference_kernels():
        dough = new_dough(WORLDS["sticky-stiff"].config, P, np.random.default_rng(10), None)
        xy = dough.highest_xy_m()
        assert dough.copy().press(xy, 0.4).contact_area_m2 > 0.0
        assert press_batch(Dough(dough.h_m, P), [(xy, 0.4)])[0] is not None
