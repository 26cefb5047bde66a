import dataclasses
import math

import cv2
import numpy as np
import pytest
from scipy.ndimage import binary_dilation

from pinsa.config import StationConfig, load_station
from pinsa.errors import ConfigError, HardwareError
from pinsa.perception.pipeline import CameraPerception
from pinsa.run import simulate_episode
from pinsa.sim.camera import SimCamera
from pinsa.sim.fastcam import FastSimCamera, hfield_mesh
from pinsa.sim.station import SimStation, build_sim_station
from pinsa.station.layout import CameraConfig

#: Presses that leave finger grooves and ridges on the dough (board x, y in m; yaw in rad).
PRESSES = ((0.0, 0.0, 0.0), (0.03, 0.01, 0.8), (-0.03, -0.02, -0.5), (0.0, 0.04, 1.6))


def with_renderer(cfg: StationConfig, renderer: str) -> StationConfig:
    return cfg.replace(camera=dataclasses.replace(cfg.camera, renderer=renderer))


def cameras(st: SimStation, seed: int = 7) -> tuple[SimCamera, FastSimCamera]:
    """MuJoCo's and the fast camera on the same scene, their noise seeded alike."""
    cfg = st.scene.cfg
    args = (st.scene, cfg.camera, cfg.noise, st.clock)
    return (
        SimCamera(*args, np.random.default_rng(seed)),
        FastSimCamera(*args, np.random.default_rng(seed)),
    )


def pressed(st: SimStation) -> None:
    for x, y, yaw in PRESSES:
        st.truth.press((x, y), yaw)
    st.scene.write_heights(st.truth.h_m)


def edge_strip(st: SimStation) -> None:
    """Dough up to the grid's +x edge, facing the camera: the hfield's side wall shows."""
    h = np.zeros_like(st.truth.h_m)
    ny = h.shape[0]
    h[ny // 2 - 20 : ny // 2 + 20, -6:] = np.linspace(0.004, 0.012, 6)
    st.scene.write_heights(h)


# ---- the station-file option -----------------------------------------------------------------


def test_renderer_option_defaults_to_mujoco_and_is_validated():
    assert CameraConfig().renderer == "mujoco"
    CameraConfig(renderer="fast").validate()
    with pytest.raises(ValueError, match="'opengl' is not one of mujoco, fast") as err:
        CameraConfig(renderer="opengl").validate()
    assert "\n" not in str(err.value)


def test_the_station_file_picks_the_camera(tmp_path):
    path = tmp_path / "station.toml"
    path.write_text('[camera]\nrenderer = "fast"\n')
    cfg = load_station(path)
    assert cfg.camera.renderer == "fast"
    assert type(build_sim_station(cfg, np.random.default_rng(0)).camera) is FastSimCamera
    default = build_sim_station(StationConfig(), np.random.default_rng(0))
    assert type(default.camera) is SimCamera
    path.write_text('[camera]\nrenderer = "gpu"\n')
    with pytest.raises(ConfigError, match="renderer 'gpu' is not one of mujoco, fast"):
        load_station(path)


def test_noise_and_faults_are_the_mujoco_cameras():
    # the fast camera only renders differently: the noise, the fault hooks and the Frame are
    # SimCamera's own code, so their order and the generator's stream are the same
    assert FastSimCamera._capture is SimCamera._capture
    assert FastSimCamera.markers_px is SimCamera.markers_px


def test_render_before_connect_fails(station):
    fast = cameras(station)[1]
    with pytest.raises(HardwareError, match="connect"):
        fast.render_exact()


def test_triangles_follow_mujocos_split():
    st = build_sim_station(StationConfig(), np.random.default_rng(0))
    h = np.zeros_like(st.truth.h_m)
    h[50, 60] = 0.01  # one raised vertex: the six triangles around it, none of the walls
    st.scene.write_heights(h)
    verts, faces, normals = hfield_mesh(st.scene)
    tris = verts[faces]
    assert tris.shape == (6, 3, 3)
    assert np.all(normals[:, 2] > 0)
    np.testing.assert_allclose(tris[..., 2].max(axis=1), 0.01 + 0.0005, rtol=1e-6)
    # cells split along (r, c)-(r + 1, c + 1): the raised vertex (row 50 = y, column 60 = x)
    # shares an edge with its (+1, +1) and (-1, -1) neighbours, not with (+1, -1) or (-1, +1)
    m = st.scene.model
    sx, sy = m.hfield_size[st.scene.hfield_id][:2]
    nr, nc = h.shape
    xs = sx * (2.0 * np.arange(nc) / (nc - 1) - 1.0)
    ys = sy * (2.0 * np.arange(nr) / (nr - 1) - 1.0)
    corners = {(round(x, 9), round(y, 9)) for x, y in tris[..., :2].reshape(-1, 2)}

    def at(r, c):
        return (round(xs[c], 9), round(ys[r], 9))

    assert at(51, 61) in corners and at(49, 59) in corners
    assert at(51, 59) not in corners and at(49, 61) not in corners
    assert len(corners) == 7


# ---- agreement with MuJoCo's render ----------------------------------------------------------


@pytest.mark.parametrize("shape", ["initial", "pressed", "edge"])
def test_depth_agrees_with_mujoco(need_gl, shape):
    st = build_sim_station(StationConfig(), np.random.default_rng(3))
    {"initial": lambda s: None, "pressed": pressed, "edge": edge_strip}[shape](st)
    mj, fast = cameras(st)
    with mj, fast:
        d_mj, _ = mj.render_exact()
        d_fast, _ = fast.render_exact()
        assert fast._static is not None
        static = fast._static.depth_m
    assert fast.fast_frames == 1 and fast.fallback_frames == 0
    dough = np.abs(d_mj - static) > 1e-4  # where MuJoCo sees the dough above the board
    assert dough.sum() > 300
    err = np.abs(d_fast.astype(np.float64) - d_mj)
    assert float(np.median(err[dough])) < 1e-4  # the issue asks for < 1 mm; ~1e-7 here
    assert float(np.percentile(err[dough], 99)) < 1e-3
    assert float(np.percentile(err, 99.9)) < 1e-4  # the rest of the image is the static render
    fast_dough = np.abs(d_fast - static) > 1e-4
    assert abs(int(fast_dough.sum()) - int(dough.sum())) <= 0.02 * dough.sum()


def test_frames_calibration_and_measure_agree_with_mujoco(need_gl):
    cfg = StationConfig()
    st = build_sim_station(cfg, np.random.default_rng(1))
    pressed(st)
    mj, fast = cameras(st)
    perception = CameraPerception(cfg)
    with mj, fast:
        f_mj, f_fast = mj.capture(), fast.capture()
        _, rgb_mj = mj.render_exact()
        d_fast, rgb_fast = fast.render_exact()
        assert fast._static is not None
        static = fast._static.depth_m
    # the same noise stream: only pixels whose exact depth sits at a millimetre's rounding
    # boundary come out differently
    assert np.sum(f_mj.depth_m != f_fast.depth_m) < 50
    assert mj.rng.random() == fast.rng.random()
    # IR: the dough is lit per triangle like MuJoCo's, without its multisampling (which blends
    # the facets at creases and the rim); away from the dough the images are equal
    grey_mj = cv2.cvtColor(rgb_mj, cv2.COLOR_RGB2GRAY).astype(int)
    grey_fast = cv2.cvtColor(rgb_fast, cv2.COLOR_RGB2GRAY).astype(int)
    dough = np.abs(d_fast - static) > 0
    assert float(np.median(np.abs(grey_mj - grey_fast)[dough])) <= 5
    assert float(np.mean(np.abs(grey_mj - grey_fast)[dough])) < 12
    rim = binary_dilation(dough, iterations=2)
    np.testing.assert_array_equal(grey_mj[~rim], grey_fast[~rim])
    # the markers: the same calibration
    cal_mj, cal_fast = perception.calibrate(f_mj), perception.calibrate(f_fast)
    assert cal_fast.markers_seen == cal_mj.markers_seen == (0, 1)
    np.testing.assert_allclose(cal_fast.T_board_camera, cal_mj.T_board_camera, atol=1e-6)
    # and the same state, within the sensor's noise
    a = perception.measure(f_mj, cal_mj, np.random.default_rng(2))
    b = perception.measure(f_fast, cal_mj, np.random.default_rng(2))
    assert abs(a.height_m - b.height_m) < 5e-4
    assert np.hypot(*np.subtract(a.centroid_xy_m, b.centroid_xy_m)) < 5e-4
    assert math.degrees(math.acos(min(1.0, abs(float(np.dot(a.axis_xy, b.axis_xy)))))) < 1.0
    assert abs(a.n_points - b.n_points) <= 0.01 * a.n_points


def test_the_scene_away_from_the_static_render_falls_back_to_mujoco(need_gl):
    st = build_sim_station(with_renderer(StationConfig(), "fast"), np.random.default_rng(0))
    fast = st.camera
    assert isinstance(fast, FastSimCamera)
    mj = SimCamera(st.scene, st.scene.cfg.camera, st.scene.cfg.noise, st.clock, fast.rng)
    q_home = st.robot.q_home
    with mj, fast:
        d_home, _ = fast.render_exact()
        assert (fast.fast_frames, fast.fallback_frames) == (1, 0)
        # the arm reaching over the board, in the camera's view
        st.robot.pose_at(q_home + np.radians([0.0, 30.0, -20.0, 0.0, 10.0, 0.0]))
        d_fast, rgb_fast = fast.render_exact()
        d_mj, rgb_mj = mj.render_exact()
        assert (fast.fast_frames, fast.fallback_frames) == (1, 1)
        assert np.sum(np.abs(d_fast - d_home) > 0.01) > 1000
        np.testing.assert_array_equal(d_fast, d_mj)
        np.testing.assert_array_equal(rgb_fast, rgb_mj)
        st.robot.pose_at(q_home)
        fast.render_exact()
        assert (fast.fast_frames, fast.fallback_frames) == (2, 1)
        # any other change to the scene's looks falls back too
        st.scene.model.geom_rgba[0, 0] += 0.1
        fast.render_exact()
        assert (fast.fast_frames, fast.fallback_frames) == (2, 2)


def test_same_seed_same_fast_frames(need_gl):
    cfg = with_renderer(StationConfig(), "fast")
    frames = []
    for _ in range(2):
        st = build_sim_station(cfg, np.random.default_rng(11))
        with st.camera as cam:
            frames.append(cam.capture())
    np.testing.assert_array_equal(frames[0].depth_m, frames[1].depth_m)
    np.testing.assert_array_equal(frames[0].image, frames[1].image)


@pytest.mark.slow
def test_an_episode_comes_out_the_same(need_gl):
    cfg = StationConfig()
    a = simulate_episode(cfg, "greedy", 0)
    b = simulate_episode(with_renderer(cfg, "fast"), "greedy", 0)
    assert a.episode.outcome == b.episode.outcome
    # the first scans see the same dough through the same noise (an episode goes its own way
    # only once a differing pixel has changed a measurement's last digits)
    for s_mj, s_fast in zip(a.episode.scans[:3], b.episode.scans[:3], strict=True):
        assert s_fast.height_m == pytest.approx(s_mj.height_m, abs=1e-4)
        for p, q in zip(s_mj.presses, s_fast.presses, strict=True):
            assert np.hypot(*np.subtract(p.xy_m, q.xy_m)) < 1e-3
    assert abs(a.episode.presses - b.episode.presses) <= 3
    assert b.episode.final_height_m == pytest.approx(a.episode.final_height_m, abs=1e-3)
