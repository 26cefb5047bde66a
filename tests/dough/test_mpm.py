"""The 3D MLS-MPM dough (``pinsa.dough.mpm``): conservation, the press, copies, selection.

Fast: a coarse grid (8 mm cells, ~5k particles, one Taichi compile per process, cached on disk
after the first); taichi is an optional extra, so the file skips without it, except the test of
the message that says what to install.
"""

from __future__ import annotations

import dataclasses
import os
import sys

import numpy as np
import pytest

from pinsa.config import StationConfig, load_station, with_options
from pinsa.dough import mpm
from pinsa.dough.heightfield import Dough, press_yaw_rad
from pinsa.dough.params import DoughParams
from pinsa.dough.world import WORLDS, WorldConfig, new_dough
from pinsa.errors import ConfigError, InputError

HAVE_TAICHI = True
try:
    import taichi  # noqa: F401
except ImportError:
    HAVE_TAICHI = False
needs_taichi = pytest.mark.skipif(not HAVE_TAICHI, reason="taichi (the mpm extra) not installed")

#: Coarse and quick: 8 mm cells, 4 mm particles; stable (validate) and the same grid in every
#: test, so one compile serves them all.
COARSE = mpm.MpmConfig(cell_m=0.008, dt_s=8e-4, initial_settle_s=0.05, settle_s=0.02)
P = DoughParams()


# a worker's Taichi gets one thread (the suite runs two workers on two cores); read once, at
# the process's first ti.init (one per process: pinsa.dough.mpm.taichi)
os.environ.setdefault(mpm.THREADS_ENV, "1")


@pytest.fixture(scope="module")
def fresh():
    if not HAVE_TAICHI:
        pytest.skip("taichi (the mpm extra) not installed")
    return mpm.MpmDough.random(COARSE, P, np.random.default_rng(3))


def _press_highest(d: Dough):
    xy = d.highest_xy_m()
    return d.press(xy, press_yaw_rad(d, xy))


@needs_taichi
def test_mass_is_conserved_exactly_and_the_fields_volume_within_five_percent(fresh):
    d = fresh.copy()
    n, m = d.n_particles, d.mass_kg()
    v_field, v_particles = d.volume_m3(), d.particle_volume_now_m3()
    for _ in range(3):
        _press_highest(d)
    assert d.n_particles == n and d.mass_kg() == m  # particles are never made nor lost
    assert abs(d.particle_volume_now_m3() - v_particles) / v_particles < 0.02  # J stays ~1
    assert abs(d.volume_m3() - v_field) / v_field < 0.05
    assert abs(d.volume_m3() - d.particle_volume_now_m3()) < 1e-3 * v_field
    assert -0.001 < d.surface_offset_m < 0.004  # about half a (4 mm) particle
    x = d.positions_m
    x0, x1, y0, y1 = P.grid_extent_m
    assert np.isfinite(x).all() and (x[:, 2] >= 0).all()
    assert (x[:, 0] > x0).all() and (x[:, 0] < x1).all()
    assert (x[:, 1] > y0).all() and (x[:, 1] < y1).all()
    assert x[:, 2].max() < fresh.positions_m[:, 2].max() + 0.002  # nothing flies off


@needs_taichi
def test_the_ball_is_the_one_every_world_draws_and_it_holds_its_dome(fresh):
    model = Dough.random(P, np.random.default_rng(3))
    assert fresh.height_m() > 0.9 * model.height_m()  # it slumps a little, not flat
    a, b = model.h_m > 0.002, fresh.h_m > 0.002
    assert (a & b).sum() / (a | b).sum() > 0.85  # the same footprint


@needs_taichi
def test_a_press_lowers_the_top_under_the_hand_and_spreads_the_dough(fresh):
    d = fresh.copy()
    xy = d.highest_xy_m()
    before = d.h_m.copy()
    effect = d.press(xy, press_yaw_rad(d, xy))
    assert effect.initial_height_m == pytest.approx(float(fresh.sample_height_m(*xy)))
    # it springs back (viscoplastic), and an 8 mm grid blurs the fingertip's imprint
    assert float(d.sample_height_m(*xy)) < 0.85 * effect.initial_height_m
    assert d.height_m() < fresh.height_m()
    assert (d.h_m > 0.0005).sum() > 1.05 * (before > 0.0005).sum()  # the footprint grows
    assert 5e-4 < effect.contact_area_m2 < 0.02 and effect.displaced_volume_m3 > 1e-6
    i0, i1, j0, j1 = effect.window
    outside = np.ones(d.h_m.shape, dtype=bool)
    outside[i0:i1, j0:j1] = False
    assert np.array_equal(d.h_m[outside], before[outside])


@needs_taichi
def test_a_press_that_misses_changes_nothing(fresh):
    d = fresh.copy()
    effect = d.press((0.17, 0.17), 0.0)
    assert effect.contact_area_m2 == 0.0 and effect.window == (0, 0, 0, 0)
    assert np.array_equal(d.h_m, fresh.h_m)


@needs_taichi
def test_a_copy_presses_on_its_own_and_the_same_press_gives_the_same_dough(fresh):
    a = fresh.copy()
    b = fresh.copy()
    h, x = fresh.h_m.copy(), fresh.positions_m.copy()
    _press_highest(a)
    assert np.array_equal(fresh.h_m, h) and np.array_equal(fresh.positions_m, x)
    assert np.array_equal(b.h_m, h)
    _press_highest(b)
    # one thread: the same floats; across CPUs or threads Taichi's may differ, so a tolerance
    assert np.abs(a.h_m - b.h_m).max() < 1e-4


@needs_taichi
def test_the_same_seed_gives_the_same_dough_within_float_tolerance(fresh):
    again = mpm.MpmDough.random(COARSE, P, np.random.default_rng(3))
    assert np.abs(again.h_m - fresh.h_m).max() < 1e-4
    other = mpm.MpmDough.random(COARSE, P, np.random.default_rng(4))
    assert np.abs(other.h_m - fresh.h_m).max() > 0.005


def test_the_world_is_selectable_by_name_and_by_physics(tmp_path):
    assert WORLDS["mpm"].config.physics == "mpm"
    assert with_options(StationConfig(), "mpm").world == WorldConfig(physics="mpm")
    f = tmp_path / "station.toml"
    f.write_text('[world]\nphysics = "mpm"\n[world.mpm]\ncell_m = 0.008\ndt_s = 0.0008\n')
    cfg = load_station(f)
    assert cfg.world.physics == "mpm" and cfg.world.mpm.cell_m == 0.008
    if HAVE_TAICHI:
        d = new_dough(dataclasses.replace(cfg.world, mpm=COARSE), P, np.random.default_rng(3), None)
        assert isinstance(d, mpm.MpmDough)


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ('physics = "fem"', "physics 'fem'"),
        ('physics = "mpm"\ncreep_slope = 1.0', "creep_slope: options of the height-field"),
        ('physics = "mpm"\n[world.mpm]\ndt_s = 0.01', "dt_s 0.01 is not stable"),
        ("[world.mpm]\npress_speed_m_s = 3.0", "not quasi-static"),
    ],
)
def test_a_bad_mpm_world_is_one_clear_line(tmp_path, text, words):
    f = tmp_path / "station.toml"
    f.write_text(f"[world]\n{text}\n")
    with pytest.raises(ConfigError, match=words):
        load_station(f)


def test_without_taichi_the_cli_says_what_to_install_in_one_line(tmp_path, capsys, monkeypatch):
    from pinsa.cli import main

    monkeypatch.setitem(sys.modules, "taichi", None)  # import taichi raises ImportError
    monkeypatch.setattr(mpm, "_TI", None)
    code = main(["run", "--world", "mpm", "--out", str(tmp_path / "r"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert "pip install 'pinsa[mpm]'" in err and "taichi==1.7.4" in err
    assert err.count("\n") == 1 and "Traceback" not in err


@needs_taichi
def test_the_oracle_refuses_the_3d_dough(fresh):
    from pinsa.strategies.base import StrategyContext, make_strategy

    oracle = make_strategy("oracle", StrategyContext((-0.2, 0.2, -0.2, 0.2)))
    with pytest.raises(InputError, match="oracle on the mpm world"):
        oracle.attach_truth(fresh)


@needs_taichi
@pytest.mark.slow
def test_pinsa_run_presses_the_mpm_world(tmp_path):
    import json

    from pinsa.cli import main

    f = tmp_path / "station.toml"
    coarse = "\n".join(f"{k} = {v!r}" for k, v in dataclasses.asdict(COARSE).items())
    f.write_text(f'[world]\nphysics = "mpm"\n[world.mpm]\n{coarse}\n')
    out = tmp_path / "r"
    code = main(["run", "--station", str(f), "--max-presses", "3", "--out", str(out), "--quiet"])
    assert code in (0, 10)
    episode = json.loads((out / "episode.json").read_text())
    assert episode["presses"] >= 1
