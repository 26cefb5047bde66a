"""The station file: one TOML document, loaded into frozen dataclasses and validated on load.

Each section is a dataclass owned by the part that uses it (``DoughParams`` lives beside the dough
physics); this module only composes them and checks what a user wrote. The shipped defaults
(``pinsa/data/station.toml``, equal to ``StationConfig()``) reproduce the paper's station.

Example:
    >>> cfg = StationConfig()
    >>> cfg.task.height_threshold_m
    0.025
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from pinsa.errors import ConfigError

T = TypeVar("T")


@dataclass(frozen=True)
class BoardConfig:
    """The board and where it stands in front of the robot.

    Attributes:
        size_m: board extent (x, y), centred on the board-frame origin.
        workspace_m: (xmin, xmax, ymin, ymax) board-frame box where a press may land.
        origin_world_m: board-frame origin in the world (robot base) frame.
        yaw_deg: board rotation about world z.
    """

    size_m: tuple[float, float] = (0.60, 0.50)
    workspace_m: tuple[float, float, float, float] = (-0.19, 0.19, -0.19, 0.19)
    origin_world_m: tuple[float, float, float] = (0.45, 0.0, 0.0)
    yaw_deg: float = 0.0

    def validate(self) -> None:
        """Check the workspace lies on the board."""
        x0, x1, y0, y1 = self.workspace_m
        if not (x0 < x1 and y0 < y1):
            raise ValueError("workspace_m must be (xmin, xmax, ymin, ymax) with min < max")
        hx, hy = self.size_m[0] / 2, self.size_m[1] / 2
        if x0 < -hx or x1 > hx or y0 < -hy or y1 > hy:
            raise ValueError(
                f"workspace_m {self.workspace_m} extends beyond the board {self.size_m}"
            )


@dataclass(frozen=True)
class MarkerConfig:
    """One square ArUco marker lying flat, pose given by its centre and yaw in its parent frame."""

    id: int
    size_m: float
    center_m: tuple[float, float, float]
    yaw_deg: float = 0.0

    def validate(self) -> None:
        """Check the marker is physically possible."""
        if not (0.01 <= self.size_m <= 0.5):
            raise ValueError(f"size_m {self.size_m} must be between 0.01 and 0.5 m")
        if self.id < 0:
            raise ValueError("id must be >= 0")


@dataclass(frozen=True)
class MarkersConfig:
    """The two fiducials: one on the board (board frame), one by the robot base (world frame)."""

    dictionary: str = "DICT_4X4_50"
    board: MarkerConfig = MarkerConfig(id=0, size_m=0.08, center_m=(0.25, 0.0, 0.0))
    base: MarkerConfig = MarkerConfig(id=1, size_m=0.10, center_m=(0.10, -0.32, 0.0))

    def validate(self) -> None:
        """Check the ids differ."""
        if self.board.id == self.base.id:
            raise ValueError("board and base markers need different ids")


@dataclass(frozen=True)
class CameraConfig:
    """The fixed depth camera (Azure Kinect NFOV unbinned) and where it looks from.

    Attributes:
        width, height, fx, fy, cx, cy: depth intrinsics, pixels.
        position_world_m: optical centre in the world frame.
        target_world_m: a point on the optical axis.
        fps: frame rate.
    """

    width: int = 640
    height: int = 576
    fx: float = 504.0
    fy: float = 504.0
    cx: float = 319.5
    cy: float = 287.5
    position_world_m: tuple[float, float, float] = (1.02, 0.0, 0.70)
    target_world_m: tuple[float, float, float] = (0.42, 0.0, 0.0)
    fps: float = 30.0

    def validate(self) -> None:
        """Check the intrinsics are sane."""
        if self.width <= 0 or self.height <= 0 or self.fx <= 0 or self.fy <= 0:
            raise ValueError("width, height, fx and fy must be positive")
        if not (0 <= self.cx < self.width and 0 <= self.cy < self.height):
            raise ValueError("the principal point (cx, cy) must lie inside the image")
        if self.position_world_m[2] <= 0.05:
            raise ValueError("the camera must be above the board (position_world_m z > 0.05 m)")


@dataclass(frozen=True)
class PerceptionConfig:
    """Segmentation settings (paper 3.1).

    Attributes:
        roi_m: board-frame crop (xmin, xmax, ymin, ymax, zmin, zmax).
        above_plane_m: a point is dough if it lies this far above the fitted board plane.
        ransac_inlier_m: RANSAC inlier distance for the board plane.
        ransac_iterations: plane hypotheses tried.
        ransac_sample: points subsampled for hypothesis scoring.
    """

    roi_m: tuple[float, float, float, float, float, float] = (-0.22, 0.22, -0.22, 0.22, -0.03, 0.15)
    above_plane_m: float = 0.003
    ransac_inlier_m: float = 0.003
    ransac_iterations: int = 64
    ransac_sample: int = 4000

    def validate(self) -> None:
        """Check the ROI and thresholds."""
        x0, x1, y0, y1, z0, z1 = self.roi_m
        if not (x0 < x1 and y0 < y1 and z0 < z1):
            raise ValueError("roi_m must be (xmin, xmax, ymin, ymax, zmin, zmax) with min < max")
        if self.above_plane_m <= 0 or self.ransac_inlier_m <= 0:
            raise ValueError("above_plane_m and ransac_inlier_m must be positive")
        if self.ransac_iterations < 1 or self.ransac_sample < 3:
            raise ValueError("ransac_iterations >= 1 and ransac_sample >= 3")


@dataclass(frozen=True)
class TaskConfig:
    """When the dough is done and when to give up (paper 2; DESIGN.md 6).

    Attributes:
        height_threshold_m: H_th, flat when H <= this.
        max_presses: press budget.
        stall_scans: end as ``stalled`` when H fell less than ``stall_min_drop_m`` over this many
            scans.
        stall_min_drop_m: see ``stall_scans``.
        capture_retries: extra captures tried when a frame is unusable (no frame, no markers,
            a frame the checks below reject, no dough found).
        max_press_failures: failed presses (protective stop, motion timeout) the episode takes:
            after each the arm goes Home and the dough is scanned afresh; this many end it as
            ``aborted``. 1 (the default) aborts at the first: a cobot's protective stop may mean
            it touched someone.
        calibration_file: where the last good (two-marker) calibration is kept, JSON; when the
            markers are not seen it is used instead, if it was made for this station layout.
            Empty: none kept (the loop then refuses to start without markers).
        min_valid_fraction: a frame whose board ROI has depth in fewer of its pixels than this
            is rejected (a partly dropped frame would hide part of the dough).
        max_below_board_fraction: a frame with more than this share of its ROI points over
            1 cm below the board surface is rejected (nothing can be seen under the board: a
            noise burst, or a calibration that no longer fits).
    """

    height_threshold_m: float = 0.025
    max_presses: int = 100
    # 12, not fewer: near H_th a large dough falls ~0.1 mm per Greedy press, and a window of 6
    # scans ended 3 of 120 benchmark episodes that went on to be flat within 10 more presses
    stall_scans: int = 12
    stall_min_drop_m: float = 0.0005
    capture_retries: int = 2
    max_press_failures: int = 1
    calibration_file: str = ""
    min_valid_fraction: float = 0.9
    max_below_board_fraction: float = 0.01

    def validate(self) -> None:
        """Check the thresholds."""
        if not (0.0 < self.height_threshold_m < 0.2):
            raise ValueError("height_threshold_m must be in (0, 0.2) m")
        if self.max_presses < 1 or self.stall_scans < 2 or self.capture_retries < 0:
            raise ValueError("max_presses >= 1, stall_scans >= 2, capture_retries >= 0")
        if self.stall_min_drop_m < 0:
            raise ValueError("stall_min_drop_m must be >= 0")
        if self.capture_retries > 100:
            raise ValueError("capture_retries must be <= 100")
        if self.max_press_failures < 1:
            raise ValueError("max_press_failures must be >= 1")
        if not 0.0 < self.min_valid_fraction <= 1.0:
            raise ValueError("min_valid_fraction must be in (0, 1]")
        if not 0.0 <= self.max_below_board_fraction <= 1.0:
            raise ValueError("max_below_board_fraction must be in [0, 1]")


def _dough_params() -> Any:
    from pinsa.sim.dough import DoughParams

    return DoughParams()


def _robot_config() -> Any:
    from pinsa.sim.robot import RobotConfig

    return RobotConfig()


def _camera_noise() -> Any:
    from pinsa.sim.camera import DepthNoise

    return DepthNoise()


def _faults() -> Any:
    from pinsa.sim.faults import FaultConfig

    return FaultConfig()


@dataclass(frozen=True)
class StationConfig:
    """The whole station: board, markers, camera, perception, task, robot, simulated dough.

    ``faults`` are injected by the simulated station only (all 0 by default: a healthy station).
    """

    board: BoardConfig = BoardConfig()
    markers: MarkersConfig = MarkersConfig()
    camera: CameraConfig = CameraConfig()
    perception: PerceptionConfig = PerceptionConfig()
    task: TaskConfig = TaskConfig()
    robot: Any = field(default_factory=_robot_config)
    noise: Any = field(default_factory=_camera_noise)
    dough: Any = field(default_factory=_dough_params)
    faults: Any = field(default_factory=_faults)

    def replace(self, **changes: Any) -> StationConfig:
        """A copy with whole sections replaced."""
        return dataclasses.replace(self, **changes)


def _section_types() -> dict[str, type]:
    from pinsa.sim.camera import DepthNoise
    from pinsa.sim.dough import DoughParams
    from pinsa.sim.faults import FaultConfig
    from pinsa.sim.robot import RobotConfig

    return {
        "board": BoardConfig,
        "markers": MarkersConfig,
        "camera": CameraConfig,
        "perception": PerceptionConfig,
        "task": TaskConfig,
        "robot": RobotConfig,
        "noise": DepthNoise,
        "dough": DoughParams,
        "faults": FaultConfig,
    }


def _convert(value: Any, hint: Any, where: str, default: Any = None) -> Any:
    """Convert a TOML value to the annotated type, or raise ConfigError naming ``where``.

    A nested table updates ``default`` (the field's current value), so a file may name only the
    keys it changes.
    """
    origin = typing.get_origin(hint)
    if dataclasses.is_dataclass(hint) and isinstance(hint, type):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a table, got {type(value).__name__}")
        return from_table(hint, value, where, base=default)
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, list):
            raise ConfigError(f"{where}: expected an array, got {type(value).__name__}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
        return tuple(
            _convert(v, a, f"{where}[{i}]")
            for i, (v, a) in enumerate(zip(value, args, strict=True))
        )
    if origin in (typing.Union, types.UnionType):
        members = [a for a in typing.get_args(hint) if a is not type(None)]
        return _convert(value, members[0], where)
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{where}: expected a finite number, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    raise ConfigError(f"{where}: unsupported field type {hint!r}")  # a bug in pinsa, not the user


def from_table(cls: type[T], table: dict[str, Any], where: str, base: T | None = None) -> T:
    """Build dataclass ``cls`` from a TOML table, checking keys, types and ``cls.validate()``.

    Args:
        cls: a frozen dataclass.
        table: the parsed TOML table; missing keys keep the values of ``base``.
        where: a location for messages, e.g. ``station.toml [camera]``.
        base: the instance the table updates (default: ``cls()``).

    Raises:
        ConfigError: an unknown key, a wrong type, or a value ``validate`` rejects.
    """
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
    unknown = sorted(set(table) - set(names))
    if unknown:
        raise ConfigError(f"{where}: unknown key {unknown[0]!r}; known keys: {', '.join(names)}")
    try:
        if base is None:
            base = cls()
        kwargs = {
            k: _convert(v, hints[k], f"{where}.{k}", getattr(base, k)) for k, v in table.items()
        }
        obj = dataclasses.replace(base, **kwargs)  # type: ignore[type-var]
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from None
    validate = getattr(obj, "validate", None)
    if validate is not None:
        try:
            validate()
        except ValueError as exc:
            raise ConfigError(f"{where}: {exc}") from None
    return obj


def load_station(path: str | Path | None = None) -> StationConfig:
    """Load and validate a station file; ``None`` gives the shipped defaults.

    Raises:
        ConfigError: the file is missing, not TOML, or has an invalid section or value.
    """
    if path is None:
        cfg = StationConfig()
        _validate_all(cfg, "default station")
        return cfg
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{path}: station file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read station file ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    sections = _section_types()
    unknown = sorted(set(doc) - set(sections))
    if unknown:
        raise ConfigError(
            f"{path}: unknown section [{unknown[0]}]; known sections: {', '.join(sections)}"
        )
    parts: dict[str, Any] = {}
    for name, table in doc.items():
        if not isinstance(table, dict):
            raise ConfigError(f"{path}: {name} must be a table [{name}]")
        parts[name] = from_table(sections[name], table, f"{path} [{name}]")
    cfg = StationConfig(**parts)
    _validate_all(cfg, str(path))
    return cfg


def _validate_all(cfg: StationConfig, where: str) -> None:
    """Cross-section checks: things that are only wrong together."""
    x0, x1, y0, y1 = cfg.board.workspace_m
    rx0, rx1, ry0, ry1, _, _ = cfg.perception.roi_m
    if x0 < rx0 or x1 > rx1 or y0 < ry0 or y1 > ry1:
        raise ConfigError(f"{where}: [board] workspace_m must lie inside [perception] roi_m")
    _check_camera_view(cfg, where)


def _check_camera_view(cfg: StationConfig, where: str) -> None:
    """The camera must stand above the board and see its centre (both only wrong together)."""
    import numpy as np

    cam = cfg.camera
    eye = np.asarray(cam.position_world_m, dtype=float)
    axis = np.asarray(cam.target_world_m, dtype=float) - eye
    if np.linalg.norm(axis) < 0.05:
        raise ConfigError(
            f"{where}: [camera] target_world_m must lie at least 5 cm from position_world_m "
            "(it sets the viewing direction)"
        )
    axis /= np.linalg.norm(axis)
    if abs(axis[2]) > 1.0 - 1e-9:
        raise ConfigError(
            f"{where}: [camera] looks straight up or down; tilt it (move target_world_m in x "
            "or y) so the image has an 'up'"
        )
    b = cfg.board
    yaw = math.radians(b.yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    d = eye - np.asarray(b.origin_world_m, dtype=float)
    eye_board = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])
    if eye_board[2] <= 0.05:
        raise ConfigError(
            f"{where}: [camera] position_world_m is {eye_board[2]:.3f} m above the board surface "
            "(inside or under the board); it must be more than 0.05 m above it"
        )
    # the board origin must be in front of the camera and inside the image
    x = np.cross(axis, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(axis, x)
    p = np.asarray(b.origin_world_m, dtype=float) - eye
    z = float(p @ axis)
    u = cam.fx * float(p @ x) / z + cam.cx if z > 0 else -1.0
    v = cam.fy * float(p @ y) / z + cam.cy if z > 0 else -1.0
    if z <= 0 or not (0 <= u < cam.width and 0 <= v < cam.height):
        raise ConfigError(
            f"{where}: [camera] does not see the board's centre {b.origin_world_m} (it projects "
            f"outside the {cam.width}x{cam.height} image); aim target_world_m at the board"
        )


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, tuple | list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _toml_table(obj: Any, name: str, out: list[str]) -> None:
    scalars: list[tuple[str, Any]] = []
    tables: list[tuple[str, Any]] = []
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        (tables if dataclasses.is_dataclass(v) else scalars).append((f.name, v))
    out.append(f"[{name}]")
    out.extend(f"{k} = {_toml_value(v)}" for k, v in scalars)
    out.append("")
    for k, v in tables:
        _toml_table(v, f"{name}.{k}", out)


def to_toml(cfg: StationConfig) -> str:
    """The station file for ``cfg``; ``load_station`` of it gives ``cfg`` back.

    Example:
        >>> import tomllib
        >>> tomllib.loads(to_toml(StationConfig()))["task"]["height_threshold_m"]
        0.025
    """
    out = ["# pinsa station file: every section and key, with the shipped defaults.", ""]
    for f in dataclasses.fields(cfg):
        _toml_table(getattr(cfg, f.name), f.name, out)
    return "\n".join(out)
