"""The marker texture convention holds in MuJoCo: textured planes render where calibrate expects."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
mujoco = pytest.importorskip("mujoco")
cv2 = pytest.importorskip("cv2")

from pinsa.config import BoardConfig, MarkerConfig, MarkersConfig, StationConfig  # noqa: E402
from pinsa.geometry import look_at, rotation_angle_deg  # noqa: E402
from pinsa.perception.markers import calibrate  # noqa: E402
from pinsa.station.aruco import marker_image  # noqa: E402
from pinsa.station.layout import T_world_board_from_config, marker_transform  # noqa: E402
from pinsa.types import Intrinsics  # noqa: E402

W, H, FOVY_DEG = 640, 576, 59.5
MARKER_PX = 240


def _quat(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    return q


def render(markers: MarkersConfig, board: BoardConfig, T_world_cvcam: np.ndarray) -> np.ndarray:
    xml = f"""
    <mujoco>
      <visual><global offwidth="{W}" offheight="{H}"/></visual>
      <worldbody>
        <light pos="0.5 0 2" dir="0 0 -1" directional="true"/>
        <geom type="plane" size="2 2 0.01" rgba="0.3 0.3 0.3 1"/>
      </worldbody>
    </mujoco>"""
    spec = mujoco.MjSpec.from_string(xml)
    T_wb = T_world_board_from_config(board)
    spec.worldbody.add_geom(
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        pos=T_wb[:3, 3] + [0, 0, 0.0005],
        quat=_quat(T_wb[:3, :3]),
        size=[board.size_m[0] / 2, board.size_m[1] / 2, 0.01],
        rgba=[0.55, 0.55, 0.55, 1],
    )
    for m, T_parent in ((markers.board, T_wb), (markers.base, np.eye(4))):
        img = marker_image(markers.dictionary, m.id, MARKER_PX)
        n = img.shape[0]
        tex = spec.add_texture(
            name=f"m{m.id}", type=mujoco.mjtTexture.mjTEXTURE_2D, width=n, height=n, nchannel=3
        )
        tex.data = np.repeat(img[:, :, None], 3, axis=2).tobytes()
        mat = spec.add_material(name=f"m{m.id}")
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = f"m{m.id}"
        T = T_parent @ marker_transform(m)
        half = m.size_m * n / MARKER_PX / 2
        spec.worldbody.add_geom(
            type=mujoco.mjtGeom.mjGEOM_PLANE,
            pos=T[:3, 3] + [0, 0, 0.001],
            quat=_quat(T[:3, :3]),
            size=[half, half, 0.01],
            material=f"m{m.id}",
        )
    # MuJoCo cameras look along -z with +y up; OpenCV's look along +z with +y down.
    R_mj = T_world_cvcam[:3, :3] @ np.diag([1.0, -1.0, -1.0])
    spec.worldbody.add_camera(name="cam", pos=T_world_cvcam[:3, 3], quat=_quat(R_mj), fovy=FOVY_DEG)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    try:
        renderer = mujoco.Renderer(model, H, W)
    except Exception as exc:  # no EGL/GL on this machine
        pytest.skip(f"MuJoCo offscreen rendering unavailable: {exc}")
    try:
        renderer.update_scene(data, "cam")
        rgb = renderer.render()
    finally:
        renderer.close()
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)


def test_calibrate_on_a_mujoco_render_of_rotated_markers():
    cfg = StationConfig()
    board = BoardConfig(origin_world_m=(0.47, 0.03, 0.0), yaw_deg=10.0)
    markers = MarkersConfig(
        board=MarkerConfig(id=0, size_m=0.08, center_m=(0.22, 0.05, 0.0), yaw_deg=35.0),
        base=MarkerConfig(id=1, size_m=0.10, center_m=(0.10, -0.32, 0.0), yaw_deg=-60.0),
    )
    T = look_at(cfg.camera.position_world_m, (0.38, -0.12, 0.0))
    f = (H / 2) / np.tan(np.radians(FOVY_DEG) / 2)
    K = Intrinsics(W, H, f, f, (W - 1) / 2, (H - 1) / 2)
    img = render(markers, board, T)
    cal = calibrate(img, K, markers, board)
    assert cal.markers_seen == (0, 1)
    assert rotation_angle_deg(cal.T_world_camera, T) < 1.0
    assert np.linalg.norm(cal.T_world_camera[:3, 3] - T[:3, 3]) < 0.005
