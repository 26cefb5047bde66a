"""The MuJoCo scene of the simulated station: A0509-class arm with the hand, board, markers, dough.

The scene is an MJCF document written here from public facts and the station file; nothing is
downloaded. It is only ever posed (``mj_kinematics``) and rendered, never stepped: the arm is an
ideal positioner (paper 3.2) and the dough has its own physics (``pinsa.dough``).

Frames (DESIGN.md 2): world = robot base, z up; the board body sits at ``BoardConfig``'s pose
with its top face at board z = 0; the depth camera is placed at ``CameraConfig``'s OpenCV
look-at pose (MuJoCo cameras look along their -z with +y up, so the MJCF axes are the OpenCV
x and -y). The arm is a 6-axis A0509-class manipulator: J1 yaw on the base, J2/J3 pitch at the
shoulder and elbow, a spherical wrist J4 (roll about the forearm), J5 (pitch), J6 (flange roll),
link offsets 0.156 / 0.409 / 0.367 / 0.124 m (reach ~0.9 m from the shoulder), zero pose
straight up. Lateral offsets of the real arm (a few cm) are left out; they change the
kinematics, not the problem. The chain, the link solids and the hand's mount are
``pinsa.station.arm``'s (the numpy model the station file is checked with); this module writes
them as MJCF.

The dough is an ``hfield`` whose vertices are the dough grid's cell centres (row 0 at -y, as
MuJoCo orders hfield rows; column 0 at -x). MuJoCo renders an hfield's whole rectangle,
including its zero level, so the field is sunk ``HFIELD_SINK_M`` below the board top and every
cell that carries dough is lifted by the same amount: dough heights render exactly, bare cells
stay hidden under the board and the board's own colour shows there.

Example:
    >>> from pinsa.config import StationConfig
    >>> xml = scene_xml(StationConfig(), _demo_hand(), np.linspace(-0.1, 0.1, 5),
    ...                 np.linspace(-0.1, 0.1, 4))
    >>> "<hfield" in xml and 'name="tcp"' in xml
    True
"""

from __future__ import annotations

import math
from typing import Protocol

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from pinsa.config import JOINT_LIMITS_DEG, StationConfig
from pinsa.dough.hand import HandParams, HandProfile, hand_profile
from pinsa.errors import ConfigError, InputError
from pinsa.geometry import apply, invert
from pinsa.station.arm import (
    HAND_MOUNT_M,
    LINK_OFFSETS_M,
    LINK_SOLIDS,
    MOUNT_RADIUS_M,
    HandMount,
    Solid,
    hand_mount,
)
from pinsa.station.aruco import marker_image
from pinsa.station.layout import (
    CameraConfig,
    MarkerConfig,
    T_world_board_from_config,
    nominal_T_world_camera,
)

F64 = NDArray[np.float64]

ARM_JOINTS = ("j1", "j2", "j3", "j4", "j5", "j6")
TCP_SITE = "tcp"
CAMERA_NAME = "depth_camera"
#: Geom group of the arm and hand (the rest of the scene is group 0): lets tests hide the arm.
ARM_GROUP = 1

#: The hfield's zero level sits this far under the board top (see module docstring).
HFIELD_SINK_M = 0.0005
#: Cells thinner than this render as bare board (far below the camera's noise).
HFIELD_MIN_SHOWN_M = 0.0002
#: Vertical scale of the hfield: data in [0, 1] spans this many metres.
HFIELD_ELEVATION_M = 0.20
BOARD_THICKNESS_M = 0.02
#: Markers are printed sheets: their face lies this far above the surface they are glued to.
MARKER_LIFT_M = 0.0002
#: Side of a marker's black square in texture pixels (6 cells of 40 px for a 4x4 dictionary).
MARKER_TEXTURE_PX = 240
#: White margin around the black square, texture pixels (0.6 cell: 8 mm for an 8 cm marker,
#: enough contrast for the detector and clear of the dough field and the board edge).
MARKER_QUIET_PX = 24


class HeightGrid(Protocol):
    """What the scene needs from the dough: cell centres and heights (row = y, column = x)."""

    @property
    def x_m(self) -> NDArray[np.floating]:
        """(nx,) cell centres along board x, ascending."""
        ...

    @property
    def y_m(self) -> NDArray[np.floating]:
        """(ny,) cell centres along board y, ascending."""
        ...

    @property
    def h_m(self) -> NDArray[np.floating]:
        """(ny, nx) heights above the board, metres."""
        ...


def mj_camera_axes(T_world_camera: F64) -> tuple[F64, F64]:
    """The MJCF ``xyaxes`` of a camera from its OpenCV pose: MuJoCo x = OpenCV x, y = -OpenCV y."""
    R = np.asarray(T_world_camera, dtype=float)[:3, :3]
    return R[:, 0], -R[:, 1]


def _f(v: float) -> str:
    return f"{float(v):.9g}"


def _vec(v: ArrayLike) -> str:
    return " ".join(_f(x) for x in np.ravel(np.asarray(v, dtype=float)))


def _camera_xml(cam: CameraConfig, T_world_camera: F64) -> str:
    x, y = mj_camera_axes(T_world_camera)
    # Intrinsics through a notional 10 µm sensor: MuJoCo derives fovy = 2 atan(H / 2 fy)
    # and the principal point from these, so fx, fy, cx, cy all carry over exactly.
    pitch = 1e-5
    dx = cam.cx - (cam.width - 1) / 2.0
    dy = cam.cy - (cam.height - 1) / 2.0
    # MuJoCo's principal offset moves the sensor, not the image point: both signs flip against
    # OpenCV's (cx, cy) offset from the centre (checked by rendering known corners).
    return (
        f'<camera name="{CAMERA_NAME}" pos="{_vec(T_world_camera[:3, 3])}" '
        f'xyaxes="{_vec(x)} {_vec(y)}" resolution="{cam.width} {cam.height}" '
        f'sensorsize="{_f(cam.width * pitch)} {_f(cam.height * pitch)}" '
        f'focalpixel="{_f(cam.fx)} {_f(cam.fy)}" principalpixel="{_f(-dx)} {_f(-dy)}"/>'
    )


def _solid_xml(solid: Solid) -> str:
    """One arm solid as MJCF: a capsule, or the cylinder on its axis (a joint housing along y)."""
    a, b, r = np.asarray(solid.a_m), np.asarray(solid.b_m), solid.radius_m
    if solid.kind == "capsule":
        return f'<geom type="capsule" size="{_f(r)}" fromto="{_vec(a)} {_vec(b)}"/>'
    half = float(np.linalg.norm(b - a)) / 2.0
    if a[1] != b[1]:  # a housing across the link, on the joint's y axis
        return (
            f'<geom type="cylinder" size="{_f(r)} {_f(half)}" euler="1.5707963 0 0" '
            'material="joint"/>'
        )
    mid = float(a[2] + b[2]) / 2.0
    return f'<geom type="cylinder" size="{_f(r)} {_f(half)}" pos="0 0 {_f(mid)}"/>'


def _link_xml(link: int, indent: str) -> str:
    """The geoms of one arm link (``pinsa.station.arm.LINK_SOLIDS``)."""
    return f"\n{indent}".join(_solid_xml(s) for s in LINK_SOLIDS if s.link == link)


def _marker_half_m(marker: MarkerConfig, dictionary: str) -> float:
    n = marker_image(dictionary, marker.id, MARKER_TEXTURE_PX, quiet_zone_px=MARKER_QUIET_PX).shape[
        0
    ]
    return marker.size_m * n / MARKER_TEXTURE_PX / 2.0


def _marker_xml(name: str, marker: MarkerConfig, half_m: float) -> str:
    cx, cy, cz = marker.center_m
    return (
        f'<geom name="{name}" type="plane" size="{_f(half_m)} {_f(half_m)} 0.01" '
        f'pos="{_f(cx)} {_f(cy)} {_f(cz + MARKER_LIFT_M)}" '
        f'euler="0 0 {_f(math.radians(marker.yaw_deg))}" material="{name}"/>'
    )


def _hand_xml(hand: HandProfile, mount: HandMount) -> str:
    parts = []
    for k, cap in enumerate(hand.capsules):
        a = mount.to_flange(np.asarray(cap.a_m))
        b = mount.to_flange(np.asarray(cap.b_m))
        parts.append(
            f'<geom name="hand_capsule{k}" type="capsule" size="{_f(cap.radius_m)}" '
            f'fromto="{_vec(a)} {_vec(b)}" material="hand"/>'
        )
    corners = mount.to_flange(hand.palm_corners_m)
    e1, e2 = corners[1] - corners[0], corners[3] - corners[0]
    centre = corners.mean(axis=0)
    re = hand.palm_edge_radius_m
    parts.append(
        f'<geom name="palm" type="box" pos="{_vec(centre)}" '
        f'size="{_f(float(np.linalg.norm(e1)) / 2)} {_f(float(np.linalg.norm(e2)) / 2)} {_f(re)}" '
        f'xyaxes="{_vec(e1 / np.linalg.norm(e1))} {_vec(e2 / np.linalg.norm(e2))}" '
        f'material="hand"/>'
    )
    palm_top = mount.to_flange(
        np.array([*hand.palm_corners_m.mean(axis=0)[:2], mount.flange_m[2] - HAND_MOUNT_M])
    )
    parts.append(
        f'<geom name="hand_mount" type="cylinder" size="{_f(MOUNT_RADIUS_M)}" '
        f'fromto="0 0 0 {_vec(palm_top)}" material="link"/>'
    )
    tcp = mount.to_flange(np.zeros(3))
    # The TCP site's frame is the hand frame (u along the fingers, z up when pressing):
    # the flange frame turned half a turn about x.
    parts.append(f'<site name="{TCP_SITE}" pos="{_vec(tcp)}" quat="0 1 0 0" size="0.004"/>')
    return "\n              ".join(parts)


def scene_xml(
    cfg: StationConfig,
    hand: HandProfile,
    x_m: NDArray[np.floating],
    y_m: NDArray[np.floating],
    joint_limits_deg: tuple[tuple[float, float], ...] = JOINT_LIMITS_DEG,
) -> str:
    """Write the station's MJCF.

    Args:
        cfg: the station file (board, markers, camera).
        hand: the end-effector's profile (its capsules and palm become the hand's geoms).
        x_m: dough grid cell centres along board x (ascending, evenly spaced).
        y_m: dough grid cell centres along board y (ascending, evenly spaced).
        joint_limits_deg: (min, max) per arm joint.

    Returns:
        The MJCF document. Marker textures are blank here; ``SimScene`` writes them.

    Raises:
        ConfigError: a marker overlaps the dough field, or the grid is not ascending.
    """
    x_m = np.asarray(x_m, dtype=np.float64)
    y_m = np.asarray(y_m, dtype=np.float64)
    if len(x_m) < 2 or len(y_m) < 2 or np.any(np.diff(x_m) <= 0) or np.any(np.diff(y_m) <= 0):
        raise ConfigError("[dough] grid: cell centres must be ascending with at least 2 per axis")
    board, markers, cam = cfg.board, cfg.markers, cfg.camera
    T_world_board = T_world_board_from_config(board)
    T_world_camera = nominal_T_world_camera(cam)
    rx, ry = float(x_m[-1] - x_m[0]) / 2.0, float(y_m[-1] - y_m[0]) / 2.0
    hx, hy = float(x_m[-1] + x_m[0]) / 2.0, float(y_m[-1] + y_m[0]) / 2.0
    half_board = _marker_half_m(markers.board, markers.dictionary)
    half_base = _marker_half_m(markers.base, markers.dictionary)
    _check_marker_clear(markers.board, half_board, (hx - rx, hx + rx, hy - ry, hy + ry), "board")
    base_in_board = MarkerConfig(
        markers.base.id,
        markers.base.size_m,
        tuple(apply(invert(T_world_board), markers.base.center_m)),
        markers.base.yaw_deg - board.yaw_deg,
    )
    _check_marker_clear(base_in_board, half_base, (hx - rx, hx + rx, hy - ry, hy + ry), "base")
    sx, sy = board.size_m
    table_z = min(0.0, board.origin_world_m[2]) - BOARD_THICKNESS_M
    bz = markers.base.center_m[2]
    o1, o2, o3, o4 = LINK_OFFSETS_M
    lim = [f"{_f(math.radians(a))} {_f(math.radians(b))}" for a, b in joint_limits_deg]
    tex_n = {
        "board_marker": marker_image(
            markers.dictionary, markers.board.id, MARKER_TEXTURE_PX, quiet_zone_px=MARKER_QUIET_PX
        ),
        "base_marker": marker_image(
            markers.dictionary, markers.base.id, MARKER_TEXTURE_PX, quiet_zone_px=MARKER_QUIET_PX
        ),
    }
    mount = hand_mount(hand)
    return f"""<mujoco model="pinsa_station">
  <compiler angle="radian"/>
  <option gravity="0 0 0"/>
  <statistic extent="2" center="0.4 0 0.3"/>
  <visual>
    <global offwidth="{max(640, cam.width)}" offheight="{max(576, cam.height)}"/>
    <map znear="0.01" zfar="10"/>
    <quality shadowsize="0"/>
    <headlight ambient="0.30 0.30 0.30" diffuse="0.55 0.55 0.55" specular="0 0 0"/>
  </visual>
  <default>
    <geom contype="0" conaffinity="0"/>
    <default class="arm"><geom group="{ARM_GROUP}" material="link"/></default>
  </default>
  <asset>
    <texture name="board_marker" type="2d" builtin="flat" rgb1="1 1 1"
      width="{tex_n["board_marker"].shape[1]}" height="{tex_n["board_marker"].shape[0]}"/>
    <texture name="base_marker" type="2d" builtin="flat" rgb1="1 1 1"
      width="{tex_n["base_marker"].shape[1]}" height="{tex_n["base_marker"].shape[0]}"/>
    <material name="board_marker" texture="board_marker" texrepeat="1 1" specular="0"
      shininess="0" reflectance="0"/>
    <material name="base_marker" texture="base_marker" texrepeat="1 1" specular="0"
      shininess="0" reflectance="0"/>
    <material name="table" rgba="0.32 0.33 0.36 1" specular="0"/>
    <material name="board" rgba="0.78 0.64 0.45 1" specular="0"/>
    <material name="dough" rgba="0.95 0.88 0.70 1" specular="0.05"/>
    <material name="link" rgba="0.90 0.91 0.93 1" specular="0.1"/>
    <material name="joint" rgba="0.20 0.42 0.72 1" specular="0.1"/>
    <material name="hand" rgba="0.22 0.22 0.24 1" specular="0.05"/>
    <hfield name="dough" nrow="{len(y_m)}" ncol="{len(x_m)}"
      size="{_f(rx)} {_f(ry)} {_f(HFIELD_ELEVATION_M)} 0.001"/>
  </asset>
  <worldbody>
    <light name="top" directional="true" pos="0.4 0 2" dir="0 0 -1" castshadow="false"
      diffuse="0.35 0.35 0.35" specular="0 0 0"/>
    {_camera_xml(cam, T_world_camera)}
    <geom name="table" type="box" pos="0.3 0 {_f(table_z - 0.02)}" size="1.2 1.0 0.02"
      material="table"/>
    <geom name="pedestal" type="cylinder" size="0.09 {_f((0.0 - table_z) / 2)}"
      pos="0 0 {_f(table_z / 2)}" material="joint"/>
    <geom name="base_plate" type="box" size="{_f(half_base + 0.005)} {_f(half_base + 0.005)}
      {_f((bz - table_z) / 2)}" pos="{_f(markers.base.center_m[0])}
      {_f(markers.base.center_m[1])} {_f((bz + table_z) / 2)}"
      euler="0 0 {_f(math.radians(markers.base.yaw_deg))}" material="table"/>
    {_marker_xml("base_marker", markers.base, half_base)}
    <body name="board" pos="{_vec(board.origin_world_m)}"
      euler="0 0 {_f(math.radians(board.yaw_deg))}">
      <geom name="board" type="box" size="{_f(sx / 2)} {_f(sy / 2)} {_f(BOARD_THICKNESS_M / 2)}"
        pos="0 0 {_f(-BOARD_THICKNESS_M / 2)}" material="board"/>
      {_marker_xml("board_marker", markers.board, half_board)}
      <geom name="dough" type="hfield" hfield="dough" pos="{_f(hx)} {_f(hy)} {_f(-HFIELD_SINK_M)}"
        material="dough"/>
    </body>
    <body name="link1" childclass="arm">
      <joint name="j1" axis="0 0 1" range="{lim[0]}"/>
      {_link_xml(0, "      ")}
      <body name="link2" pos="0 0 {_f(o1)}">
        <joint name="j2" axis="0 1 0" range="{lim[1]}"/>
        {_link_xml(1, "        ")}
        <body name="link3" pos="0 0 {_f(o2)}">
          <joint name="j3" axis="0 1 0" range="{lim[2]}"/>
          {_link_xml(2, "          ")}
          <body name="link4">
            <joint name="j4" axis="0 0 1" range="{lim[3]}"/>
            {_link_xml(3, "            ")}
            <body name="link5" pos="0 0 {_f(o3)}">
              <joint name="j5" axis="0 1 0" range="{lim[4]}"/>
              {_link_xml(4, "              ")}
              <body name="link6">
                <joint name="j6" axis="0 0 1" range="{lim[5]}"/>
                {_link_xml(5, "                ")}
                <body name="hand" pos="0 0 {_f(o4)}">
              {_hand_xml(hand, mount)}
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def _check_marker_clear(
    marker: MarkerConfig, half_m: float, field: tuple[float, float, float, float], which: str
) -> None:
    """Raise when a marker's printed sheet overlaps the dough field's rectangle (board frame)."""
    x0, x1, y0, y1 = field
    c = np.asarray(marker.center_m[:2], dtype=float)
    a = math.radians(marker.yaw_deg)
    # half extents of the yawed square sheet along x and y
    r = half_m * (abs(math.cos(a)) + abs(math.sin(a)))
    if c[0] + r > x0 and c[0] - r < x1 and c[1] + r > y0 and c[1] - r < y1:
        raise ConfigError(
            f"[markers] {which} marker at ({c[0]:.3f}, {c[1]:.3f}) overlaps the dough "
            f"field x [{x0:.3f}, {x1:.3f}], y [{y0:.3f}, {y1:.3f}] (board frame); move it out"
        )


class SimScene:
    """The compiled station model and its pose: arm joints and the dough height field.

    Args:
        cfg: the station file.
        hand: the end-effector's profile.
        dough: the dough grid (cell centres and heights), e.g. a ``pinsa.dough.Dough``.
        joint_limits_deg: (min, max) per arm joint.

    Attributes:
        model, data: the MuJoCo model and its (kinematic) state.
        T_world_board: the true board pose (the station layout).
        T_world_camera: the true OpenCV pose of the depth camera.
        hfield_version: bumped on every height write, so renderers know to re-upload.
    """

    def __init__(
        self,
        cfg: StationConfig,
        hand: HandProfile,
        dough: HeightGrid,
        joint_limits_deg: tuple[tuple[float, float], ...] = JOINT_LIMITS_DEG,
    ) -> None:
        self.cfg = cfg
        self.hand = hand
        self.mount = hand_mount(hand)
        self.x_m = np.asarray(dough.x_m, dtype=float)
        self.y_m = np.asarray(dough.y_m, dtype=float)
        self.xml = scene_xml(cfg, hand, self.x_m, self.y_m, joint_limits_deg)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        self.T_world_board = T_world_board_from_config(cfg.board)
        self.T_world_camera = nominal_T_world_camera(cfg.camera)
        m = self.model
        self.joint_ids = np.array(
            [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in ARM_JOINTS]
        )
        self.qpos_adr = m.jnt_qposadr[self.joint_ids]
        self.tcp_site_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, TCP_SITE)
        self.camera_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_NAME)
        self.hfield_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_HFIELD, "dough")
        self.dough_geom_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "dough")
        self.hfield_version = 0
        self._write_marker_textures()
        self.write_heights(dough.h_m)
        self._update()

    @property
    def joint_limits_rad(self) -> F64:
        """(6, 2) joint ranges of the arm."""
        return np.asarray(self.model.jnt_range[self.joint_ids], dtype=float)

    def _write_marker_textures(self) -> None:
        mk = self.cfg.markers
        for name, marker in (("board_marker", mk.board), ("base_marker", mk.base)):
            tid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_TEXTURE, name)
            img = marker_image(
                mk.dictionary, marker.id, MARKER_TEXTURE_PX, quiet_zone_px=MARKER_QUIET_PX
            )
            n_ch = int(self.model.tex_nchannel[tid])
            adr = int(self.model.tex_adr[tid])
            # MuJoCo lays tex_data row 0 along the plane's +y edge: the image's top row goes
            # there unflipped, so image-up is the marker's +y (pinsa.perception.markers).
            rgb = np.repeat(img[:, :, None], n_ch, axis=2)
            self.model.tex_data[adr : adr + rgb.size] = rgb.ravel()

    def set_joints(self, q_rad: NDArray[np.floating]) -> None:
        """Pose the arm (no limit check: callers check before moving) and update kinematics."""
        q = np.asarray(q_rad, dtype=float)
        self.data.qpos[self.qpos_adr] = q
        self._update()

    def _update(self) -> None:
        # Cameras and lights are placed by mj_camlight, which mj_kinematics alone skips.
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)

    @property
    def joints_rad(self) -> F64:
        """Current arm joint angles."""
        return np.array(self.data.qpos[self.qpos_adr], dtype=float)

    def tcp_world(self) -> tuple[F64, F64]:
        """The TCP site's world position and rotation (x along the fingers, z up when pressing)."""
        p = np.array(self.data.site_xpos[self.tcp_site_id], dtype=float)
        R = np.array(self.data.site_xmat[self.tcp_site_id], dtype=float).reshape(3, 3)
        return p, R

    def write_heights(self, h_m: NDArray[np.floating]) -> None:
        """Rewrite the dough hfield in place from (ny, nx) heights; renderers re-upload it.

        Raises:
            InputError: wrong shape, NaN, negative or taller than the field can show.
        """
        h = np.asarray(h_m, dtype=float)
        shape = (len(self.y_m), len(self.x_m))
        if h.shape != shape:
            raise InputError(f"dough heights: expected shape {shape} (rows = y), got {h.shape}")
        if not np.all(np.isfinite(h)) or h.min() < 0.0:
            raise InputError("dough heights: must be finite and >= 0")
        if h.max() + HFIELD_SINK_M > HFIELD_ELEVATION_M:
            raise InputError(
                f"dough heights: {h.max():.3f} m exceeds the field's {HFIELD_ELEVATION_M} m"
            )
        shown = np.where(h >= HFIELD_MIN_SHOWN_M, h + HFIELD_SINK_M, 0.0) / HFIELD_ELEVATION_M
        adr = int(self.model.hfield_adr[self.hfield_id])
        self.model.hfield_data[adr : adr + shown.size] = shown.ravel()
        self.hfield_version += 1

    def rendered_heights_m(self) -> F64:
        """The dough heights as the hfield holds them (bare cells 0), for checks."""
        adr = int(self.model.hfield_adr[self.hfield_id])
        n = len(self.x_m) * len(self.y_m)
        raw = self.model.hfield_data[adr : adr + n].reshape(len(self.y_m), len(self.x_m))
        z = raw.astype(float) * HFIELD_ELEVATION_M
        return np.where(z > 0, z - HFIELD_SINK_M, 0.0)

    def T_board_camera(self) -> F64:
        """The true camera pose in the board frame."""
        return invert(self.T_world_board) @ self.T_world_camera


def _demo_hand() -> HandProfile:
    """A small hand for the module example (the station uses the dough parameters' hand)."""
    return hand_profile(
        HandParams(
            finger_base_u_m=(-0.03, 0.0, 0.0, 0.0, -0.01),
            finger_base_v_m=(0.045, 0.025, 0.0, -0.022, -0.042),
            finger_length_m=(0.06, 0.08, 0.09, 0.085, 0.065),
            finger_angle_deg=(40.0, 5.0, 0.0, -5.0, -10.0),
            finger_radius_m=(0.01, 0.009, 0.009, 0.009, 0.008),
            palm_u_m=(-0.09, 0.0),
            palm_v_m=(-0.05, 0.05),
            palm_edge_radius_m=0.01,
            tilt_deg=20.0,
        )
    )
