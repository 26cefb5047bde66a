"""The dough model: parameters, the hand, invariants of a press, the first dough, calibration."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pinsa.config import from_table
from pinsa.dough.calibration import (
    greedy_flatten,
    greedy_presses_to_flat,
    press_effect_metrics,
    sample_press_effects,
)
from pinsa.dough.hand import FINGER_NAMES, HandParams, hand_profile
from pinsa.dough.heightfield import Dough, DoughParams, _fill, press_yaw_rad, principal_axis, relax
from pinsa.errors import ConfigError, InputError

P = DoughParams()


@pytest.fixture(scope="module")
def doughs() -> list[Dough]:
    return [Dough.random(P, np.random.default_rng(seed)) for seed in range(4)]


def random_dough_point(dough: Dough, rng: np.random.Generator) -> tuple[float, float]:
    i, j = np.nonzero(dough.h_m > 0.0005)
    k = int(rng.integers(i.size))
    return float(dough.x_m[j[k]]), float(dough.y_m[i[k]])


# --- parameters -------------------------------------------------------------------------------


def test_defaults_validate_and_load_from_toml_table() -> None:
    P.validate()
    loaded = from_table(DoughParams, {"spring_back": 0.12, "peak_m": [0.05, 0.055]}, "t [dough]")
    assert loaded.spring_back == 0.12 and loaded.peak_m == (0.05, 0.055)
    assert loaded.cell_m == P.cell_m


@pytest.mark.parametrize(
    ("table", "needle"),
    [
        ({"spring_back": 1.2}, "spring_back"),
        ({"cell_m": 0.0}, "cell_m"),
        ({"grid_extent_m": [-0.2, 0.2, 0.1, -0.1]}, "grid_extent_m"),
        ({"grid_extent_m": [-0.2, 0.2001, -0.2, 0.2]}, "whole number"),
        ({"grid_extent_m": [-0.1, 0.1, -0.1, 0.1]}, "enlarge the grid"),
        ({"peak_m": [0.06, 0.05]}, "peak_m"),
        ({"relax_rate": 0.9}, "relax_rate"),
        ({"ring_width_m": 0.05, "flow_width_m": 0.03}, "ring_width_m"),
    ],
)
def test_impossible_values_give_a_config_error_naming_them(table: dict, needle: str) -> None:
    with pytest.raises(ConfigError, match=needle):
        from_table(DoughParams, table, "station.toml [dough]")


@pytest.mark.parametrize(
    ("table", "needle"),
    [
        ({"finger_length_m": [0.06, 0.07, 0.08]}, "finger_length_m"),
        ({"tilt_deg": 1.0}, "tilt_deg"),
        ({"finger_length_m": [0.06, 0.072, 0.05, 0.075, 0.06]}, "middle fingertip"),
        # found by the reliability suite's fuzzing: a palm 1e9 times too long asked for 596 GiB
        ({"palm_v_m": [-0.04, 4e7]}, r"palm_v_m .* within 0.3 m of the fingertip"),
        ({"finger_length_m": [0.06, 0.07, 7e7, 0.07, 0.06]}, "finger_length_m"),
        ({"finger_base_u_m": [0.0, 0.0, float("inf"), 0.0, 0.0]}, "finite"),
    ],
)
def test_impossible_hands_give_a_config_error_naming_them(table: dict, needle: str) -> None:
    with pytest.raises(ConfigError, match=needle):
        from_table(HandParams, table, "station.toml [hand]")


def test_a_hand_key_left_in_the_dough_section_says_where_it_went() -> None:
    with pytest.raises(ConfigError, match=r"write it as \[hand\] tilt_deg"):
        from_table(DoughParams, {"hand_tilt_deg": 20.0}, "station.toml [dough]")


# --- the hand ---------------------------------------------------------------------------------


def test_hand_profile_tcp_is_lowest_and_palm_is_higher() -> None:
    hand = hand_profile(HandParams())
    s = hand.s_m[np.isfinite(hand.s_m)]
    assert s.min() == 0.0 and hand.height_m(0.0, 0.0) == 0.0
    # Along the middle finger the underside rises towards the palm at about the tilt.
    tilt = math.tan(math.radians(HandParams().tilt_deg))
    for u in (-0.02, -0.05):
        assert hand.height_m(u, 0.0) == pytest.approx(-u * tilt, rel=0.15)
    assert hand.height_m(-0.12, 0.0) > hand.height_m(-0.03, 0.0) > 0.0
    # Spread fingers: no hand between the index and middle fingertips; nothing a finger's radius
    # ahead of the TCP (the lowest point lies on the fingertip's rounded front, not at its end).
    assert math.isinf(hand.height_m(-0.01, 0.012))
    assert 0.0 < hand.height_m(0.004, 0.0) < 0.005
    assert math.isinf(hand.height_m(0.012, 0.0))


def test_hand_is_a_right_hand_with_the_thumb_on_the_left() -> None:
    hand = hand_profile(HandParams())
    thumb = hand.capsules[FINGER_NAMES.index("thumb")]
    little = hand.capsules[FINGER_NAMES.index("little")]
    assert thumb.b_m[1] > 0.03 and little.b_m[1] < -0.02  # +v is left of the fingers


# --- the initial dough ------------------------------------------------------------------------


def test_random_dough_is_in_range_and_deterministic(doughs: list[Dough]) -> None:
    for seed, d in enumerate(doughs):
        assert d.h_m.shape == P.grid_shape() and d.h_m.dtype == np.float64
        assert (d.h_m >= 0).all()
        assert P.peak_m[0] - 0.001 <= d.height_m() <= P.peak_m[1] + 1e-12
        (cx, cy), _ = principal_axis(d)
        assert math.hypot(cx, cy) < P.offset_radius_m + 0.01
        foot_m2 = (d.h_m > 0.0005).sum() * P.cell_m**2
        a0, a1 = P.semi_major_m
        b0, b1 = P.semi_minor_m
        assert 0.8 * math.pi * a0 * b0 < foot_m2 < 1.3 * math.pi * a1 * b1
        again = Dough.random(P, np.random.default_rng(seed))
        assert np.array_equal(again.h_m, d.h_m)
    assert not np.array_equal(doughs[0].h_m, doughs[1].h_m)


def test_random_dough_is_oblong_along_its_principal_axis() -> None:
    rng = np.random.default_rng(5)
    d = Dough.random(P, rng)
    i, j = np.nonzero(d.h_m > 0.0005)
    (cx, cy), (ax, ay) = principal_axis(d)
    along = (d.x_m[j] - cx) * ax + (d.y_m[i] - cy) * ay
    across = -(d.x_m[j] - cx) * ay + (d.y_m[i] - cy) * ax
    assert np.ptp(along) > 1.15 * np.ptp(across)


def test_constructor_rejects_bad_fields() -> None:
    with pytest.raises(InputError, match="shape"):
        Dough(np.zeros((3, 3)), P)
    bad = np.zeros(P.grid_shape())
    bad[5, 5] = -0.01
    with pytest.raises(InputError, match=">= 0"):
        Dough(bad, P)
    bad[5, 5] = np.nan
    with pytest.raises(InputError, match="finite"):
        Dough(bad, P)


# --- press invariants -------------------------------------------------------------------------


def test_presses_conserve_volume_keep_heights_non_negative_and_stay_local(
    doughs: list[Dough],
) -> None:
    rng = np.random.default_rng(11)
    for d0 in doughs:
        d = d0.copy()
        v0 = d.volume_m3()
        for k in range(25):
            if k % 3 == 0:
                xy = d.highest_xy_m()
                yaw = press_yaw_rad(d, xy)
            else:
                xy = random_dough_point(d, rng)
                yaw = float(rng.uniform(-math.pi, math.pi))
            before = d.h_m.copy()
            effect = d.press(xy, yaw)
            assert abs(d.volume_m3() - v0) / v0 < 1e-9
            assert (d.h_m >= 0).all()
            i0, i1, j0, j1 = effect.window
            outside = np.ones(d.h_m.shape, bool)
            outside[i0:i1, j0:j1] = False
            assert np.array_equal(d.h_m[outside], before[outside])  # bit for bit
            assert (i1 - i0) * (j1 - j0) < 0.4 * d.h_m.size  # a local window, not the board
            assert effect.contact_area_m2 > 0 and effect.displaced_volume_m3 > 0
            assert effect.initial_height_m == pytest.approx(
                float(Dough(before, P).sample_height_m(*xy))
            )


def test_press_compresses_to_the_hand_with_spring_back(doughs: list[Dough]) -> None:
    d = doughs[0].copy()
    xy = d.highest_xy_m()
    yaw = press_yaw_rad(d, xy)
    s = d.hand_surface_m(xy, yaw)
    before = d.h_m.copy()
    contact = before > s
    effect = d.press(xy, yaw)
    assert effect.contact_area_m2 == pytest.approx(contact.sum() * P.cell_m**2)
    expected = ((1 - P.spring_back) * (before - s))[contact].sum() * P.cell_m**2
    assert effect.displaced_volume_m3 == pytest.approx(expected, rel=1e-12)
    # The TCP went to the board: the press point ends far lower than it was (spring-back + flow).
    assert float(d.sample_height_m(*xy)) < 0.4 * effect.initial_height_m
    # A taller contact patch was pressed down on average; the ring around it rose.
    assert (d.h_m[contact] - before[contact]).mean() < -0.01
    assert d.h_m.max() <= before.max() + P.bulge_m


def test_same_inputs_give_the_same_output_bit_for_bit(doughs: list[Dough]) -> None:
    a, b = doughs[1].copy(), doughs[1].copy()
    rng_a, rng_b = np.random.default_rng(3), np.random.default_rng(3)
    for _ in range(15):
        ea = a.press(random_dough_point(a, rng_a), float(rng_a.uniform(0, 6.3)))
        eb = b.press(random_dough_point(b, rng_b), float(rng_b.uniform(0, 6.3)))
        assert ea == eb
    assert np.array_equal(a.h_m, b.h_m)


def test_press_far_from_the_dough_changes_nothing(doughs: list[Dough]) -> None:
    d = doughs[2].copy()
    before = d.h_m.copy()
    # TCP on empty board at the edge of the grid, the hand lying towards the grid's corner.
    effect = d.press((0.185, 0.185), math.radians(-135.0))
    assert effect.contact_area_m2 == 0.0 and effect.window == (0, 0, 0, 0)
    assert np.array_equal(d.h_m, before)
    # Off the grid altogether.
    effect = d.press((1.0, -2.0), 0.3)
    assert effect.initial_height_m == 0.0 and effect.contact_area_m2 == 0.0
    assert np.array_equal(d.h_m, before)


def test_press_beside_the_dough_acts_only_where_the_hand_meets_it(doughs: list[Dough]) -> None:
    d = doughs[3].copy()
    (cx, cy), (ax, ay) = principal_axis(d)
    i, j = np.nonzero(d.h_m > 0.0005)
    reach = float(np.max((d.x_m[j] - cx) * ax + (d.y_m[i] - cy) * ay))
    # TCP 1 cm beyond the end of the dough, the fingers pointing away: the palm lies over it.
    xy = (cx + (reach + 0.01) * ax, cy + (reach + 0.01) * ay)
    assert float(d.sample_height_m(*xy)) == 0.0
    yaw = math.atan2(ay, ax)
    s = d.hand_surface_m(xy, yaw)
    before = d.h_m.copy()
    effect = d.press(xy, yaw)
    assert effect.initial_height_m == 0.0
    assert effect.contact_area_m2 == pytest.approx((before > s).sum() * P.cell_m**2)
    assert effect.contact_area_m2 > 0
    assert abs(d.volume_m3() - Dough(before, P).volume_m3()) < 1e-9 * d.volume_m3()


def test_press_that_would_push_dough_off_the_grid_raises_and_changes_nothing() -> None:
    h = np.zeros(P.grid_shape())
    h[90:110, 1:30] = 0.03  # a slab touching the grid's second column
    d = Dough(h, P)
    with pytest.raises(InputError, match="grid_extent_m"):
        d.press((float(d.x_m[10]), float(d.y_m[100])), math.pi)
    assert np.array_equal(d.h_m, h)


def test_non_finite_press_is_an_input_error(doughs: list[Dough]) -> None:
    d = doughs[0].copy()
    with pytest.raises(InputError, match="non-finite"):
        d.press((float("nan"), 0.0), 0.0)
    with pytest.raises(InputError, match="non-finite"):
        d.press((0.0, 0.0), float("inf"))


@settings(max_examples=25, deadline=None)
@given(
    x=st.floats(-0.15, 0.15),
    y=st.floats(-0.15, 0.15),
    yaw=st.floats(-math.pi, math.pi),
    seed=st.integers(0, 3),
)
def test_any_press_conserves_volume_and_non_negativity(
    doughs: list[Dough], x: float, y: float, yaw: float, seed: int
) -> None:
    d = doughs[seed].copy()
    v0 = d.volume_m3()
    d.press((x, y), yaw)
    assert abs(d.volume_m3() - v0) <= 1e-9 * v0
    assert (d.h_m >= 0).all()


# --- building blocks --------------------------------------------------------------------------


def test_relax_conserves_volume_and_limits_the_slope() -> None:
    rng = np.random.default_rng(0)
    h = np.zeros((40, 50))
    h[15:25, 20:30] = rng.uniform(0.0, 0.05, (10, 10))
    v0 = h.sum()
    step = 0.004
    relax(h, step, 0.4, 2000, tol_m=1e-9)
    assert abs(h.sum() - v0) < 1e-12 * v0 and (h >= 0).all()
    assert np.abs(np.diff(h, axis=0)).max() <= step + 1e-8
    assert np.abs(np.diff(h, axis=1)).max() <= step + 1e-8
    # Immobile cells neither give nor take.
    g = np.zeros((10, 10))
    g[5, 5] = 0.05
    mobile = np.zeros(g.shape, bool)
    mobile[3:8, 5:8] = True
    relax(g, 0.001, 0.4, 50, mobile=mobile)
    assert (g[~mobile] == 0).all() and g.sum() == pytest.approx(0.05)


def test_fill_is_exact_water_filling() -> None:
    w = np.array([1.0, 1.0, 2.0, 0.5])
    room = np.array([0.1, np.inf, 0.3, 0.0])
    add = _fill(1.0, w, room)
    assert add.sum() == pytest.approx(1.0) and add[3] == 0.0 and add[0] == 0.1
    assert add[2] / w[2] == pytest.approx(add[1] / w[1]) or add[2] == 0.3
    # Not enough room: every cell is filled, and one with zero weight takes nothing.
    full = _fill(5.0, np.array([1.0, 1.0, 2.0, 0.0]), np.array([0.1, 0.2, 0.3, 0.4]))
    assert np.array_equal(full, [0.1, 0.2, 0.3, 0.0])


def test_sample_height_is_bilinear_and_zero_off_the_grid(doughs: list[Dough]) -> None:
    d = doughs[0]
    i, j = 100, 97
    assert float(d.sample_height_m(d.x_m[j], d.y_m[i])) == d.h_m[i, j]
    mid = float(d.sample_height_m((d.x_m[j] + d.x_m[j + 1]) / 2, d.y_m[i]))
    assert mid == pytest.approx((d.h_m[i, j] + d.h_m[i, j + 1]) / 2)
    assert float(d.sample_height_m(5.0, 0.0)) == 0.0
    assert d.sample_height_m(np.zeros((2, 3)), 0.0).shape == (2, 3)


def test_principal_axis_of_a_known_ellipse() -> None:
    h = np.zeros(P.grid_shape())
    d = Dough(h, P)
    X, Y = np.meshgrid(d.x_m - 0.02, d.y_m + 0.01)
    yaw = math.radians(120.0)
    u = math.cos(yaw) * X + math.sin(yaw) * Y
    v = -math.sin(yaw) * X + math.cos(yaw) * Y
    d.h_m[(u / 0.09) ** 2 + (v / 0.05) ** 2 < 1] = 0.01
    (cx, cy), (ax, ay) = principal_axis(d)
    assert (cx, cy) == pytest.approx((0.02, -0.01), abs=1e-3)
    assert ax > 0 and abs(ax * math.cos(yaw) + ay * math.sin(yaw)) == pytest.approx(1, abs=1e-3)
    # Press yaw points the fingers from the centroid towards the press point.
    for sgn in (1, -1):
        xy = (cx + sgn * 0.05 * math.cos(yaw), cy + sgn * 0.05 * math.sin(yaw))
        y = press_yaw_rad(d, xy)
        assert math.cos(y) * (xy[0] - cx) + math.sin(y) * (xy[1] - cy) > 0
    with pytest.raises(InputError, match="no dough"):
        principal_axis(Dough(np.zeros(P.grid_shape()), P))


def test_press_effect_metrics_follow_the_paper_conditions() -> None:
    before = np.array([[0.010, 0.010, 0.0004, 0.010]])
    after = np.array([[0.005, 0.0095, 0.0, 0.0003]])
    area, drop = press_effect_metrics(before, after, 0.005)
    # Only the first cell counts: the second dropped < 1.5 mm, the third held no dough before,
    # the fourth none after.
    assert area == pytest.approx(25e-6) and drop == pytest.approx(0.005)
    assert press_effect_metrics(before, before, 0.005) == (0.0, 0.0)


# --- calibration (paper) ----------------------------------------------------------------------


def test_greedy_flattens_in_a_paper_like_number_of_presses_to_a_plausible_shape() -> None:
    counts = []
    for seed in range(6):
        d = Dough.random(P, np.random.default_rng(100 + seed))
        v0 = d.volume_m3()
        effects = greedy_flatten(d)
        counts.append(len(effects))
        assert d.height_m() <= 0.025
        assert abs(d.volume_m3() - v0) < 1e-9 * v0
        # Inside the grid with a margin of 3 cm, not spread over the board, still oblong.
        i, j = np.nonzero(d.h_m > 0.0005)
        assert np.abs(d.x_m[j]).max() < 0.17 and np.abs(d.y_m[i]).max() < 0.17
        assert i.size * P.cell_m**2 < 0.06
        (cx, cy), (ax, ay) = principal_axis(d)
        along = (d.x_m[j] - cx) * ax + (d.y_m[i] - cy) * ay
        across = -(d.x_m[j] - cx) * ay + (d.y_m[i] - cy) * ax
        assert along.std() > 1.05 * across.std()
    assert 20 <= float(np.mean(counts)) <= 45, counts
    assert greedy_presses_to_flat(Dough.random(P, np.random.default_rng(100))) == counts[0]
    assert greedy_presses_to_flat(Dough.random(P, np.random.default_rng(100)), max_presses=3) == -1


def test_fig3_trend_area_and_drop_grow_with_initial_height() -> None:
    z, area, drop = sample_press_effects(
        P, np.random.default_rng(7), n_doughs=10, presses_per_dough=20
    )
    assert z.size >= 150
    r_area = float(np.corrcoef(z, area)[0, 1])
    r_drop = float(np.corrcoef(z, drop)[0, 1])
    assert r_area > 0.3 and r_drop > 0.3, (r_area, r_drop)
