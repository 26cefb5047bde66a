"""The fault layer of the simulated station: what each fault does to frames, presses and dough."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pinsa.config import (
    FAULT_NAMES,
    FaultConfig,
    StationConfig,
    load_station,
    parse_faults,
    to_toml,
)
from pinsa.errors import ConfigError, HardwareError, InputError, PerceptionError
from pinsa.perception.markers import calibrate, detect_markers
from pinsa.sim.faults import FaultInjector, widen_for_faults
from pinsa.sim.station import build_sim_station
from pinsa.station.base import SimClock
from pinsa.types import PressPoint


def station_with(seed=0, **rates):
    cfg = StationConfig(faults=FaultConfig(**rates))
    return build_sim_station(cfg, np.random.default_rng(seed))


# ---- the spec and the station file -----------------------------------------------------------


def test_spec_sets_rates_and_parameters():
    f = parse_faults("camera_timeout=0.1, empty_frame=0.05,marker_hidden=1,partial_frame_area=0.5")
    assert (f.camera_timeout, f.empty_frame, f.marker_hidden) == (0.1, 0.05, 1.0)
    assert f.partial_frame_area == 0.5 and f.press_stop == 0.0
    assert f.active == ("camera_timeout", "empty_frame", "marker_hidden")
    assert parse_faults("") == FaultConfig()
    base = FaultConfig(press_stop=0.2)
    assert parse_faults("empty_frame=0.1", base=base).press_stop == 0.2


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ("camera_timout=0.1", r"unknown fault 'camera_timout'; known faults: camera_timeout, "),
        ("press_stop", r"'press_stop' is not name=value; known faults"),
        ("press_stop=often", r"press_stop = 'often' is not a number"),
        ("press_stop=nan", r"not a finite number"),
        ("press_stop=1.5", r"probability and must be in \[0, 1\]"),
        ("noise_burst_factor=0.5", r"noise_burst_factor must be in"),
    ],
)
def test_a_bad_spec_is_one_line_listing_the_names(spec, match):
    with pytest.raises(InputError, match=match) as info:
        parse_faults(spec)
    assert "\n" not in str(info.value)
    if "known" in match:
        assert all(name in str(info.value) for name in FAULT_NAMES)


def test_faults_come_from_the_station_file(tmp_path):
    p = tmp_path / "station.toml"
    p.write_text("[faults]\npress_stop = 0.25\n")
    assert load_station(p).faults.press_stop == 0.25
    p.write_text("[faults]\npres_stop = 0.25\n")
    with pytest.raises(ConfigError, match=r"\[faults\]: unknown key 'pres_stop'"):
        load_station(p)
    p.write_text("[faults]\npress_stop = -0.1\n")
    with pytest.raises(ConfigError, match=r"\[faults\].*press_stop"):
        load_station(p)
    cfg = StationConfig(faults=FaultConfig(empty_frame=0.5))
    p.write_text(to_toml(cfg))
    assert load_station(p) == cfg


def test_the_grid_is_widened_only_for_a_push_past_the_roi():
    cfg = StationConfig()
    roi = cfg.perception.roi_m
    assert widen_for_faults(cfg.dough, FaultConfig(), roi, 0.25) is cfg.dough
    wide = widen_for_faults(cfg.dough, FaultConfig(dough_pushed=0.1), roi, 0.25)
    x0, x1, y0, y1 = wide.grid_extent_m  # type: ignore[attr-defined]
    assert (x0, x1) == cfg.dough.grid_extent_m[:2]
    assert y1 >= roi[3] + 0.01 and y0 <= roi[2] - 0.01 and y1 <= 0.25
    with pytest.raises(InputError, match="cannot hold"):
        widen_for_faults(cfg.dough, FaultConfig(dough_pushed=0.1), roi, 0.22)


# ---- camera faults ---------------------------------------------------------------------------


def test_a_timeout_raises_after_the_timeout(need_gl):
    st = station_with(camera_timeout=1.0)
    with st:
        t0 = st.clock.now_s()
        with pytest.raises(HardwareError, match="timeout"):
            st.camera.capture(timeout_s=0.5)
        assert st.clock.now_s() - t0 == pytest.approx(0.5)
    assert [e.name for e in st.faults.events] == ["camera_timeout"]


def test_empty_and_partial_frames(need_gl):
    with station_with(empty_frame=1.0) as st:
        f = st.camera.capture()
    assert not f.depth_m.any() and not f.points_m.any() and not f.image.any()
    with station_with(partial_frame=1.0, partial_frame_area=0.25) as st:
        f = st.camera.capture()
    with station_with() as st:
        healthy = st.camera.capture()
    # the camera's own noise is the same with or without faults: only the rectangle differs
    differ = f.depth_m != healthy.depth_m
    rows, cols = np.flatnonzero(differ.any(axis=1)), np.flatnonzero(differ.any(axis=0))
    box = np.zeros_like(differ)
    box[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1] = True
    assert np.all(f.depth_m[box] == 0) and np.all(f.points_m[box] == 0)
    np.testing.assert_array_equal(f.depth_m[~box], healthy.depth_m[~box])
    assert box.mean() == pytest.approx(0.25, rel=0.05)


def test_a_noise_burst_is_much_noisier(need_gl):
    with station_with(seed=3) as st:
        calm = st.camera.capture().depth_m
    with station_with(seed=3, noise_burst=1.0, noise_burst_factor=10.0) as st:
        burst = st.camera.capture().depth_m
    both = (calm > 0) & (burst > 0)
    spread = float(np.std(burst[both] - calm[both]))
    assert spread > 0.01  # sensor noise is ~2 mm at the board; x10 is ~20 mm


def test_hidden_markers_cannot_be_detected(need_gl):
    cfg = StationConfig()
    with station_with(marker_hidden=1.0) as st:
        f = st.camera.capture()
        # the covers sit where the markers really are
        with station_with() as clean_st:
            seen = detect_markers(clean_st.camera.capture().image, cfg.markers.dictionary)
        for name, px in st.camera.markers_px():
            marker_id = cfg.markers.board.id if name == "board" else cfg.markers.base.id
            np.testing.assert_allclose(px, seen[marker_id], atol=3.0)
    assert detect_markers(f.image, cfg.markers.dictionary) == {}
    with pytest.raises(PerceptionError, match="no ArUco marker"):
        calibrate(f.image, f.intrinsics, cfg.markers, cfg.board)


# ---- press faults ----------------------------------------------------------------------------


CENTRE = PressPoint((0.0, 0.0), 0.0)


def _press(st, point=CENTRE):
    st.robot.set_board_frame(st.truth_T_world_board)
    return st.robot.press(point)


def test_a_protective_stop_leaves_the_dough_and_stops_the_arm(need_gl):
    st = station_with(press_stop=1.0)
    h0 = st.truth.h_m.copy()
    with st:
        t0 = st.clock.now_s()
        res = _press(st)
        assert not res.ok and "protective stop" in res.message and "before contact" in res.message
        assert not st.robot.at_home
        assert st.clock.now_s() - t0 == pytest.approx(res.duration_s) and res.duration_s > 0
        np.testing.assert_array_equal(st.truth.h_m, h0)  # never touched
        assert st.robot.presses_done == 0
        assert st.robot.home().ok and st.robot.at_home  # Home works from where it stopped


def test_a_motion_timeout_says_whether_the_dough_was_pressed(need_gl):
    outcomes = set()
    for seed in range(8):
        st = station_with(seed=seed, motion_timeout=1.0)
        v0, h0 = st.truth.volume_m3(), st.truth.h_m.copy()
        with st:
            res = _press(st)
        assert not res.ok and "motion timeout" in res.message
        pressed = "reached the board" in res.message
        assert pressed == (not np.array_equal(st.truth.h_m, h0))
        assert st.truth.volume_m3() == pytest.approx(v0, rel=1e-9)
        outcomes.add(pressed)
    assert outcomes == {True, False}


def test_a_push_moves_part_of_the_dough_past_the_roi(need_gl):
    st = station_with(dough_pushed=1.0)
    roi = st.scene.cfg.perception.roi_m
    v0 = st.truth.volume_m3()
    with st:
        assert _press(st).ok
    h, y = st.truth.h_m, st.truth.y_m
    rows = np.flatnonzero(h.any(axis=1))
    beyond = max(y[rows[-1]] - roi[3], roi[2] - y[rows[0]])
    assert beyond >= 0.01 - 0.002
    assert not h[0].any() and not h[-1].any()
    assert st.truth.volume_m3() == pytest.approx(v0, rel=1e-12)
    assert st.faults.events[-1].name == "dough_pushed"


def _timeouts(seed, rate, captures=200):
    """Which of ``captures`` captures time out (the injector alone, nothing rendered)."""
    inj = FaultInjector(FaultConfig(camera_timeout=rate), np.random.default_rng(seed), SimClock())
    out = []
    for _ in range(captures):
        try:
            inj.capture_timeout(1.0)
            inj.corrupt_depth(np.ones((2, 2), np.float32), lambda z: z * 0.0)
            out.append(False)
        except HardwareError:
            out.append(True)
    return np.array(out)


def test_injected_faults_are_seeded_and_at_their_rate():
    a, b = _timeouts(1, 0.3), _timeouts(1, 0.3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, _timeouts(2, 0.3))
    assert a.mean() == pytest.approx(0.3, abs=0.1)


def test_a_higher_rate_fires_a_superset():
    lo, hi = _timeouts(4, 0.2), _timeouts(4, 0.5)
    assert lo.any() and hi.sum() > lo.sum() and np.all(hi[lo])


def test_faults_are_a_frozen_value():
    with pytest.raises(dataclasses.FrozenInstanceError):
        FaultConfig().press_stop = 1.0  # type: ignore[misc]
