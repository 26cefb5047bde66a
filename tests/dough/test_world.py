"""The simulated world's extra physics: off is the model bit for bit, on does what it says."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pinsa.config import ConfigError, load_station, with_options
from pinsa.dough import Dough, DoughParams, press_yaw_rad
from pinsa.dough.world import (
    HEIGHTFIELD_WORLDS,
    WORLDS,
    WorldConfig,
    WorldDough,
    new_dough,
    world_variant,
)
from pinsa.errors import InputError


def _press_highest(d: Dough, n: int) -> None:
    for _ in range(n):
        xy = d.highest_xy_m()
        d.press(xy, press_yaw_rad(d, xy))


def test_the_default_world_is_the_model_bit_for_bit():
    a = new_dough(WorldConfig(), DoughParams(), np.random.default_rng(3), None)
    b = Dough.random(DoughParams(), np.random.default_rng(3))
    assert type(a) is Dough
    _press_highest(a, 5)
    _press_highest(b, 5)
    assert np.array_equal(a.h_m, b.h_m)


@pytest.mark.parametrize("name", [n for n in HEIGHTFIELD_WORLDS if n != "default"])
def test_every_world_keeps_volume_and_heights(name):
    d = new_dough(WORLDS[name].config, DoughParams(), np.random.default_rng(1), None)
    assert isinstance(d, WorldDough)
    v0 = d.volume_m3()
    _press_highest(d, 12)
    assert abs(d.volume_m3() - v0) / v0 < 1e-9
    assert (d.h_m >= 0).all()


def test_the_ball_is_the_same_shape_in_every_world_only_the_material_differs():
    world = WorldConfig(spring_back_range=(0.3, 0.3))
    w = WorldDough.random(world, DoughParams(), np.random.default_rng(5))
    m = Dough.random(DoughParams(), np.random.default_rng(5))
    assert w.params.spring_back == 0.3
    # the ball is settled with the same yield slope, so it is the same ball
    assert np.array_equal(w.h_m, m.h_m)


def test_material_is_drawn_per_dough_within_its_ranges():
    cfg = WORLDS["varied"].config
    draws = [
        WorldDough.random(cfg, DoughParams(), np.random.default_rng(s)).params for s in range(20)
    ]
    springs = [p.spring_back for p in draws]
    assert all(cfg.spring_back_range[0] <= v <= cfg.spring_back_range[1] for v in springs)
    assert len(set(springs)) == 20


def _one_press(world: WorldConfig, seed: int = 2) -> tuple[Dough, Dough, float]:
    """The same press on the model and on a world dough of the same ball and material.

    Returns:
        (model dough, world dough, world's displaced volume / model's).
    """
    w = WorldDough.random(world, DoughParams(), np.random.default_rng(seed))
    m = Dough(w.h_m, w.params)
    xy = m.highest_xy_m()
    yaw = press_yaw_rad(m, xy)
    em = m.press(xy, yaw)
    ew = w.press(xy, yaw)
    return m, w, ew.displaced_volume_m3 / em.displaced_volume_m3


def test_creep_spreads_the_dough_more_than_the_press_did():
    m, w, _ = _one_press(WorldConfig(creep_slope=1.0, creep_sweeps=20))
    assert (w.h_m > 0.0005).sum() > (m.h_m > 0.0005).sum()
    assert w.height_m() <= m.height_m() + 1e-12


def test_a_hand_that_stops_short_leaves_more_dough_under_it():
    m, w, displaced = _one_press(WorldConfig(stop_short_gain=0.2, stop_short_max_m=0.01))
    assert w.stop_short_m(w.highest_xy_m()) > 0.0
    assert displaced < 0.9  # less was squeezed out
    assert w.volume_m3() == pytest.approx(m.volume_m3(), rel=1e-9)


def test_adhesion_raises_spots_inside_the_patch():
    m, w, _ = _one_press(WorldConfig(adhesion_m=0.006, adhesion_spots=3))
    diff = w.h_m - m.h_m
    assert diff.max() > 0.001
    assert abs(diff.sum()) < 1e-9  # the patch paid for the spots


def test_a_world_press_the_grid_cannot_hold_leaves_the_dough_unchanged():
    ball = Dough.random(DoughParams(), np.random.default_rng(0))
    h = ball.h_m.copy()
    h[2:5, 100:103] = 0.03  # a steep crumb two cells from the grid's edge: creep spills it
    w = WorldDough(h, DoughParams(), None, WorldConfig(creep_slope=0.5, creep_sweeps=40))
    before = w.h_m.copy()
    with pytest.raises(InputError, match="crept off"):
        w.press(ball.highest_xy_m(), 0.0)
    assert np.array_equal(w.h_m, before)


@pytest.mark.parametrize(
    ("key", "value", "words"),
    [
        ("spring_back_range", [0.3, 0.1], "low <= high"),
        ("spring_back_range", [0.1, 1.5], "spring_back"),
        ("creep_slope", 0.01, "creep_slope"),
        ("adhesion_m", 0.5, "adhesion_m"),
    ],
)
def test_a_bad_world_section_is_one_clear_line(tmp_path, key, value, words):
    f = tmp_path / "station.toml"
    f.write_text(f"[world]\n{key} = {value}\n")
    with pytest.raises(ConfigError, match=words):
        load_station(f)


def test_a_world_section_is_read_and_named_worlds_replace_it(tmp_path):
    f = tmp_path / "station.toml"
    f.write_text("[world]\ncreep_slope = 1.5\ncreep_sweeps = 4\n")
    cfg = load_station(f)
    assert cfg.world == WorldConfig(creep_slope=1.5, creep_sweeps=4)
    assert with_options(cfg, "varied").world == WORLDS["varied"].config
    assert with_options(cfg, None) is cfg


def test_an_unknown_world_names_the_known_ones():
    with pytest.raises(InputError, match="known: default, varied"):
        world_variant("mars")


def test_there_are_at_least_four_worlds_and_two_mechanisms_the_model_lacks():
    assert len(WORLDS) >= 4 and WORLDS["default"].config.is_model
    mechanisms = {
        "creep": lambda c: c.creep_slope > 0,
        "adhesion": lambda c: c.adhesion_m > 0,
        "stop short": lambda c: c.stop_short_gain > 0,
    }
    used = {m for m, on in mechanisms.items() for v in WORLDS.values() if on(v.config)}
    assert len(used) >= 2
    assert all(dataclasses.is_dataclass(v.config) for v in WORLDS.values())
