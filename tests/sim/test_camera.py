import dataclasses

import cv2
import numpy as np
import pytest

from pinsa.config import DepthNoise, StationConfig
from pinsa.errors import HardwareError
from pinsa.geometry import apply, invert, rotation_angle_deg
from pinsa.perception.markers import calibrate
from pinsa.sim.camera import apply_noise, backproject, noise_sigma_m
from pinsa.sim.station import build_sim_station
from pinsa.station.layout import intrinsics_of


def clean(**changes):
    return dataclasses.replace(DepthNoise.none(), **changes)


# ---- noise model on synthetic depth images (no rendering) ------------------------------------


def test_depth_noise_grows_with_distance():
    noise = clean(sigma_m_at_1m=0.0015, sigma_exponent=2.0)
    rng = np.random.default_rng(0)
    at_1m = apply_noise(noise, np.full((200, 200), 1.0), rng)
    at_2m = apply_noise(noise, np.full((200, 200), 2.0), rng)
    assert float(np.std(at_1m)) == pytest.approx(0.0015, rel=0.05)
    assert float(np.std(at_2m)) == pytest.approx(0.0060, rel=0.05)
    assert abs(float(np.mean(at_1m)) - 1.0) < 1e-4


def test_depth_is_quantised_to_millimetres():
    out = apply_noise(
        clean(sigma_m_at_1m=0.002, quantize_m=0.001),
        np.full((50, 50), 0.9),
        np.random.default_rng(1),
    )
    mm = out.astype(np.float64) * 1000.0
    np.testing.assert_allclose(mm, np.round(mm), atol=1e-3)


def test_invalid_pixels_are_zero_and_out_of_range_is_invalid():
    z = np.full((300, 300), 1.0)
    z[:10] = 0.3  # nearer than the Kinect's range
    z[-10:] = 5.0  # farther
    out = apply_noise(clean(invalid_fraction=0.01), z, np.random.default_rng(2))
    assert np.all(out[:10] == 0) and np.all(out[-10:] == 0)
    mid = out[10:-10]
    frac = float(np.mean(mid == 0))
    n = mid.size
    assert abs(frac - 0.01) < 5 * np.sqrt(0.01 * 0.99 / n)
    assert np.all(mid[mid != 0] == 1.0)


def test_flying_pixels_only_at_depth_edges():
    z = np.full((60, 60), 1.0)
    z[:, 30:] = 1.4
    out = apply_noise(
        clean(flying_pixel_fraction=1.0, edge_threshold_m=0.05), z, np.random.default_rng(3)
    )
    mixed = (out > 1.0 + 1e-6) & (out < 1.4 - 1e-6)
    assert mixed[:, 29:31].mean() > 0.9  # the two columns that see both sides
    assert not mixed[:, :29].any() and not mixed[:, 31:].any()
    assert np.all((out >= 1.0 - 1e-6) & (out <= 1.4 + 1e-6))


def test_average_frames_reduces_noise():
    z = np.full((200, 200), 1.0)
    one = apply_noise(clean(sigma_m_at_1m=0.002), z, np.random.default_rng(4))
    four = apply_noise(clean(sigma_m_at_1m=0.002, average_frames=4), z, np.random.default_rng(4))
    assert float(np.std(four)) == pytest.approx(float(np.std(one)) / 2.0, rel=0.08)


def test_noise_is_seeded():
    z = np.linspace(0.8, 1.2, 400 * 300).reshape(300, 400)
    z[100:150, 100:150] = 0.7  # an object with edges
    a = apply_noise(DepthNoise(), z, np.random.default_rng(7))
    b = apply_noise(DepthNoise(), z, np.random.default_rng(7))
    c = apply_noise(DepthNoise(), z, np.random.default_rng(8))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_noise_config_is_validated():
    with pytest.raises(ValueError):
        DepthNoise(average_frames=0).validate()
    with pytest.raises(ValueError):
        DepthNoise(invalid_fraction=1.0).validate()
    with pytest.raises(ValueError):
        DepthNoise(min_range_m=4.0, max_range_m=3.0).validate()
    DepthNoise().validate()


def test_backprojection_inverts_the_pinhole():
    K = intrinsics_of(StationConfig().camera)
    depth = np.full((K.height, K.width), 2.0, dtype=np.float32)
    depth[0, 0] = 0.0
    pts = backproject(depth, K)
    assert pts.shape == (K.height, K.width, 3) and pts.dtype == np.float32
    np.testing.assert_array_equal(pts[0, 0], 0.0)
    u, v = 500, 100
    x, y, z = pts[v, u]
    assert x / z * K.fx + K.cx == pytest.approx(u, abs=1e-4)
    assert y / z * K.fy + K.cy == pytest.approx(v, abs=1e-4)


# ---- the rendered camera ---------------------------------------------------------------------


def flat_station(noise: DepthNoise, seed: int = 0):
    cfg = StationConfig().replace(noise=noise)
    st = build_sim_station(cfg, np.random.default_rng(seed))
    return st


def board_plane_depth(st):
    """Analytic z-depth of the board plane (world z = board origin z) at every pixel."""
    K = intrinsics_of(st.scene.cfg.camera)
    T = st.truth_T_world_camera
    u, v = np.meshgrid(np.arange(K.width), np.arange(K.height))
    d_cam = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones_like(u, float)], axis=-1)
    d_world = d_cam @ T[:3, :3].T
    z0 = st.truth_T_world_board[2, 3]
    return (z0 - T[2, 3]) / d_world[..., 2]


def board_pixels(st, depth_plane, margin_m=0.02):
    """Pixels whose plane point lies on the bare board, away from edges, markers and dough."""
    K = intrinsics_of(st.scene.cfg.camera)
    u, v = np.meshgrid(np.arange(K.width), np.arange(K.height))
    p_cam = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones_like(u, float)], -1)
    p_board = apply(st.truth_T_board_camera, p_cam * depth_plane[..., None])
    sx, sy = st.scene.cfg.board.size_m
    on = (np.abs(p_board[..., 0]) < sx / 2 - margin_m) & (
        np.abs(p_board[..., 1]) < sy / 2 - margin_m
    )
    marker = np.hypot(p_board[..., 0] - 0.25, p_board[..., 1]) < 0.08
    return on & ~marker, p_board


def test_bare_board_depth_matches_the_plane(need_gl):
    st = flat_station(DepthNoise.none())
    st.scene.write_heights(np.zeros_like(st.truth.h_m))
    plane = board_plane_depth(st)
    with st.camera as cam:
        frame = cam.capture()
    mask, _ = board_pixels(st, plane)
    assert mask.sum() > 50000
    err = frame.depth_m[mask] - plane[mask]
    assert np.abs(err).max() < 2e-5  # exact up to the depth buffer

    st = flat_station(DepthNoise())
    st.scene.write_heights(np.zeros_like(st.truth.h_m))
    with st.camera as cam:
        frame = cam.capture()
    valid = mask & (frame.depth_m > 0)
    err = frame.depth_m[valid] - plane[valid]
    expected = np.sqrt(np.mean(noise_sigma_m(DepthNoise(), plane[valid]) ** 2) + 0.001**2 / 12)
    assert abs(float(np.mean(err))) < 1e-4
    assert float(np.std(err)) == pytest.approx(expected, rel=0.15)
    assert 1e-3 < expected < 2.5e-3  # ~1-2 mm at the board's ~0.9 m


def test_cloud_in_board_frame_shows_board_and_dough(need_gl):
    st = flat_station(DepthNoise.none())
    with st.camera as cam:
        frame = cam.capture()
    valid = frame.depth_m > 0
    p = apply(st.truth_T_board_camera, frame.points_m[valid].astype(np.float64))
    sx, sy = st.scene.cfg.board.size_m
    on_board = (np.abs(p[:, 0]) < sx / 2 - 0.02) & (np.abs(p[:, 1]) < sy / 2 - 0.02)
    h = st.truth.sample_height_m(p[:, 0], p[:, 1])
    bare = on_board & (h == 0) & (np.hypot(p[:, 0] - 0.25, p[:, 1]) > 0.08)
    dough = on_board & (h > 0.003)
    assert bare.sum() > 50000 and dough.sum() > 2000
    assert np.abs(p[bare, 2]).max() < 1e-4
    err = p[dough, 2] - h[dough]
    assert float(np.median(np.abs(err))) < 2e-4
    assert float(np.percentile(np.abs(err), 99)) < 2e-3
    assert p[dough, 2].max() == pytest.approx(st.truth.height_m(), abs=1.5e-3)


def test_frame_fields_and_clock(need_gl):
    st = flat_station(DepthNoise(average_frames=3))
    with st.camera as cam:
        f1 = cam.capture()
        f2 = cam.capture()
    fps = st.scene.cfg.camera.fps
    assert f1.timestamp_s == pytest.approx(3 / fps)
    assert f2.timestamp_s == pytest.approx(6 / fps)
    assert st.clock.now_s() == pytest.approx(6 / fps)
    K = f1.intrinsics
    assert f1.depth_m.shape == (K.height, K.width) and f1.depth_m.dtype == np.float32
    assert f1.image.shape == (K.height, K.width) and f1.image.dtype == np.uint8
    np.testing.assert_array_equal(f1.points_m[..., 2], f1.depth_m)
    assert np.all(f1.points_m[f1.depth_m == 0] == 0)


def test_same_seed_same_frames(need_gl):
    frames = []
    for _ in range(2):
        st = build_sim_station(StationConfig(), np.random.default_rng(11))
        with st.camera as cam:
            frames.append(cam.capture())
    np.testing.assert_array_equal(frames[0].depth_m, frames[1].depth_m)
    np.testing.assert_array_equal(frames[0].image, frames[1].image)


def test_calibration_from_the_ir_image_is_accurate(need_gl):
    st = build_sim_station(StationConfig(), np.random.default_rng(5))
    cfg = st.scene.cfg
    with st.camera as cam:
        frame = cam.capture()
    cal = calibrate(frame.image, frame.intrinsics, cfg.markers, cfg.board)
    assert cal.markers_seen == (cfg.markers.board.id, cfg.markers.base.id)
    T = st.truth_T_board_camera
    assert rotation_angle_deg(cal.T_board_camera, T) < 0.2
    assert np.linalg.norm(cal.T_board_camera[:3, 3] - T[:3, 3]) < 0.003
    T_world_board = cal.T_world_camera @ invert(cal.T_board_camera)
    assert np.linalg.norm(T_world_board[:3, 3] - st.truth_T_world_board[:3, 3]) < 0.003


def test_ir_image_shows_markers_and_dough(need_gl, tmp_path):
    st = build_sim_station(StationConfig(), np.random.default_rng(5))
    with st.camera as cam:
        frame = cam.capture()
    img = frame.image
    assert img.min() < 40 and img.max() > 200  # black marker cells and white quiet zones
    assert cv2.imwrite(str(tmp_path / "ir.png"), img)


def test_capture_before_connect_fails():
    st = build_sim_station(StationConfig(), np.random.default_rng(0))
    with pytest.raises(HardwareError, match="connect"):
        st.camera.capture()


def test_gl_failure_is_a_hardware_error_naming_mujoco_gl(monkeypatch):
    import mujoco

    def broken(*args, **kwargs):
        raise RuntimeError("no display")

    monkeypatch.setattr(mujoco, "Renderer", broken)
    st = build_sim_station(StationConfig(), np.random.default_rng(0))
    with pytest.raises(HardwareError, match="MUJOCO_GL") as err:
        st.camera.connect()
    assert "\n" not in str(err.value)
    assert not st.camera.connected
