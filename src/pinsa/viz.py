"""rerun recordings of an episode: what the loop saw, planned and did, scan by scan.

``pinsa run --rerun FILE.rrd`` (and ``pinsa bench --rerun DIR``, one file per episode) records an
episode for the rerun viewer (``rerun FILE.rrd``); ``pinsa run --rerun-serve`` serves the same
stream live to a web viewer (the operator's view of the real station), with or without a file.
It needs the optional extra ``pinsa[viz]`` (the ``rerun-sdk`` package), imported only here and
only when a recorder is made: ``import pinsa`` and every verb without the flags never load it.

Everything spatial is in the board frame (metres, z up, the board surface at z = 0). Two
timelines: ``scan`` (the scan's index) and ``station_time`` (the station clock). Per scan:

========================  ====================================================================
entity                    what
========================  ====================================================================
``board/camera_cloud``    the camera's whole cloud in the board frame (subsampled), IR grey
``board/dough``           the segmented dough cloud, coloured by height
``height_map``            the dough's height map (metres; the workspace, 2 mm cells, +y up)
``board/plan``            the presses planned from the scan, numbered in order
``board/plan/hand``       each planned press's hand direction (where the fingers point)
``board/presses``         each press as it reached the robot (green done, red failed,
                          grey refused by the safety envelope), logged at its station time
``board/tcp_path``        the TCP path of each press of the scan (reach, press, clear), where the
                          robot exposes it (the simulated arm's ``last_plan``)
``metrics/height_mm``     the measured H
``metrics/threshold_mm``  H_th, the target
``metrics/time_s``        the station clock at the scan
``metrics/presses``       presses made before the scan
``log``                   one line per scan, per failed press and for the outcome
========================  ====================================================================

and once (static): ``board`` (z up), ``board/workspace`` and ``board/roi``.

The recorder hooks into an episode without changing it: ``perception()`` is the loop's
``CameraPerception`` that also keeps the frame and calibration it measured from, ``attach()``
wraps the station robot's ``press`` to see each press as it happens, and ``on_scan`` is one more
consumer of the loop's per-scan callback.
"""

from __future__ import annotations

import contextlib
import math
import socket
import sys
import uuid
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any
from urllib.parse import quote

import numpy as np

from pinsa.errors import InputError, SafetyError
from pinsa.geometry import apply, invert
from pinsa.perception.pipeline import CameraPerception

if TYPE_CHECKING:
    from pinsa.config import StationConfig
    from pinsa.loop import Episode, ScanRecord
    from pinsa.station.base import Station
    from pinsa.types import Calibration, DoughState, Frame, PressPoint, PressResult

APPLICATION_ID = "pinsa"
#: The most camera points logged per scan (the cloud is subsampled on a pixel grid to fit).
MAX_CAMERA_POINTS = 60_000
#: The height map's cell (as in episode.png).
HEIGHT_MAP_CELL_M = 0.002
#: Length of a hand-direction arrow.
HAND_ARROW_M = 0.03
#: Where ``--rerun-serve`` serves the web viewer and the data (the rerun defaults).
WEB_PORT = 9090
GRPC_PORT = 9876

_PLAN_RGB = (255, 255, 255)
_DONE_RGB = (40, 200, 60)
_FAILED_RGB = (230, 40, 40)
_REFUSED_RGB = (150, 150, 150)
_SEGMENT_RGB = {"reach": (80, 160, 255), "press": (255, 140, 0), "clear": (255, 220, 0)}
_OTHER_SEGMENT_RGB = (200, 200, 200)

NO_RERUN = "{what} needs the rerun SDK: pip install 'pinsa[viz]' (rerun-sdk)"


def import_rerun(what: str = "--rerun") -> Any:
    """The ``rerun`` module, or an ``InputError`` saying how to install it.

    Raises:
        InputError: rerun-sdk is not installed.
    """
    try:
        import rerun
    except ImportError:
        raise InputError(NO_RERUN.format(what=what)) from None
    return rerun


def _free_port(preferred: int) -> int:
    """``preferred`` if nothing listens there, else (or for 0) a port the OS has free."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("", preferred))
        except OSError:
            s.bind(("", 0))
        return int(s.getsockname()[1])


class _SeeingPerception(CameraPerception):
    """The loop's perception, unchanged, that also keeps the last frame it measured from."""

    def __init__(self, config: StationConfig) -> None:
        super().__init__(config)
        self.seen: tuple[Frame, Calibration] | None = None

    def measure(
        self, frame: Frame, calibration: Calibration, rng: np.random.Generator, *more: Any
    ) -> DoughState:
        """``CameraPerception.measure``, keeping ``frame`` and ``calibration`` first.

        ``more``: the base's further arguments (a scan's burst of frames), passed on as given.
        """
        self.seen = (frame, calibration)
        return super().measure(frame, calibration, rng, *more)


class RerunRecorder:
    """Logs one episode to a rerun recording: a file, a live web viewer, or both.

    Use it as a context manager (or call ``close``): the file is complete only once closed.

    Args:
        config: the station file the episode runs with (workspace, ROI, H_th).
        path: the .rrd file to write (its folder is created; an existing file is replaced);
            None: no file.
        serve: serve the recording live (a gRPC server and a web viewer on this machine).
        name: the recording's name in the viewer.
        web_port: the web viewer's port when serving (another free one if it is taken).
        grpc_port: the data server's port when serving (another free one if it is taken).

    Raises:
        InputError: rerun-sdk is not installed, or neither a path nor ``serve`` is given.
    """

    def __init__(
        self,
        config: StationConfig,
        *,
        path: str | Path | None = None,
        serve: bool = False,
        name: str = "pinsa episode",
        web_port: int = WEB_PORT,
        grpc_port: int = GRPC_PORT,
    ) -> None:
        if path is None and not serve:
            raise InputError("a rerun recorder needs a file (--rerun FILE.rrd) or --rerun-serve")
        rr = import_rerun("--rerun-serve" if path is None else "--rerun")
        self._rr = rr
        self.config = config
        self.path = Path(path) if path is not None else None
        self.web_url: str | None = None
        self.grpc_url: str | None = None
        self._rec = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4().hex)
        sinks: list[Any] = []
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(str(self.path)))
        if serve:
            grpc_port = _free_port(grpc_port)
            web_port = _free_port(web_port)
            sinks.append(rr.GrpcServerSink(port=grpc_port))
            self.grpc_url = f"rerun+http://localhost:{grpc_port}/proxy"
            self.web_url = f"http://localhost:{web_port}/?url={quote(self.grpc_url, safe='')}"
        self._rec.set_sinks(*sinks)
        if serve:
            rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=self.grpc_url)
        self._rec.send_recording_name(name)
        self._station: Station | None = None
        self._perception: _SeeingPerception | None = None
        self._scan = -1
        self._paths: list[tuple[str, np.ndarray]] = []
        self._pressed: list[tuple[tuple[float, float], tuple[int, int, int]]] = []
        self._closed = False
        self._log_static()

    # -- hooking into an episode ----------------------------------------------------------------

    def perception(self) -> CameraPerception:
        """The perception for ``run_episode``: the default one, also keeping what it measured."""
        self._perception = _SeeingPerception(self.config)
        return self._perception

    def attach(self, station: Station) -> None:
        """Watch the station robot's presses (wraps its ``press``; the press itself is as before).

        After each press the robot's ``last_plan`` (the simulated arm's planned segments, each
        with ``tcp_world_m``) is logged as the press's TCP path when the press made a new one; a
        robot without it gets its press points only.
        """
        self._station = station
        robot = station.robot
        inner = robot.press

        def press(point: PressPoint) -> PressResult:
            before = getattr(robot, "last_plan", None)
            try:
                result = inner(point)
            except SafetyError as exc:
                self._log_press(point, _REFUSED_RGB, f"refused: {exc}", None)
                raise
            after = getattr(robot, "last_plan", None)
            path = after if after is not None and after is not before else None
            if result.ok:
                self._log_press(point, _DONE_RGB, "", path)
            else:
                self._log_press(point, _FAILED_RGB, f"press failed: {result.message}", path)
            return result

        # an instance attribute shadows the method for this robot only
        vars(robot)["press"] = press

    def on_scan(self, record: ScanRecord, presses: int) -> None:
        """Log one scan (the loop's ``on_scan`` callback; compose it with the others)."""
        rec, rr = self._rec, self._rr
        self._scan = record.index
        self._paths, self._pressed = [], []
        rec.set_time("scan", sequence=record.index)
        rec.set_time("station_time", duration=record.time_s)
        seen = self._perception.seen if self._perception is not None else None
        if seen is not None:
            self._log_camera_cloud(*seen)
        state = record.state
        self._log_dough(state)
        th_mm = self.config.task.height_threshold_m * 1000
        rec.log("metrics/height_mm", rr.Scalars(record.height_m * 1000))
        rec.log("metrics/threshold_mm", rr.Scalars(th_mm))
        rec.log("metrics/time_s", rr.Scalars(record.time_s))
        rec.log("metrics/presses", rr.Scalars(float(presses)))
        self._log_plan(record.plan)
        for entity in ("board/presses", "board/tcp_path"):
            rec.log(entity, rr.Clear(recursive=False))
        rec.log(
            "log",
            rr.TextLog(
                f"scan {record.index}: H {record.height_m * 1000:.1f} mm (target {th_mm:.0f}), "
                f"{presses} presses so far, {len(record.plan)} planned",
                level="INFO",
            ),
        )

    def finish(self, episode: Episode) -> None:
        """Log the episode's outcome (after ``run_episode`` returns)."""
        self._rec.log(
            "log",
            self._rr.TextLog(
                f"{episode.strategy}: {episode.outcome} ({episode.reason}); N_a = "
                f"{episode.presses}, T = {episode.duration_s:.1f} s, {episode.n_scans} scans",
                level="INFO" if episode.outcome in ("flat", "max_presses", "dry_run") else "WARN",
            ),
        )

    def linger(self) -> None:
        """While serving, keep the live view up until Enter (only when stdin is a terminal)."""
        if self.web_url is None or not sys.stdin.isatty():
            return
        print(
            f"pinsa: the live view stays at {self.web_url} until you press Enter",
            file=sys.stderr,
            flush=True,
        )
        with contextlib.suppress(EOFError):
            input()

    def close(self) -> None:
        """Flush everything and close the file and the servers (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._rec.flush()
        self._rec.disconnect()

    def __enter__(self) -> RerunRecorder:
        return self

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    # -- what is logged -------------------------------------------------------------------------

    def _log_static(self) -> None:
        rec, rr = self._rec, self._rr
        rec.log("board", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        x0, x1, y0, y1 = self.config.board.workspace_m
        rec.log(
            "board/workspace",
            rr.LineStrips3D(
                [[(x0, y0, 0.0), (x1, y0, 0.0), (x1, y1, 0.0), (x0, y1, 0.0), (x0, y0, 0.0)]],
                colors=[(120, 120, 255)],
                radii=0.0008,
            ),
            static=True,
        )
        r = self.config.perception.roi_m
        rec.log(
            "board/roi",
            rr.Boxes3D(mins=[(r[0], r[2], r[4])], sizes=[(r[1] - r[0], r[3] - r[2], r[5] - r[4])]),
            static=True,
        )

    def _log_camera_cloud(self, frame: Frame, calibration: Calibration) -> None:
        pts = np.asarray(frame.points_m)
        h, w = pts.shape[:2]
        step = max(1, math.ceil(math.sqrt(h * w / MAX_CAMERA_POINTS)))
        sub = pts[::step, ::step].reshape(-1, 3)
        grey = np.asarray(frame.image)[::step, ::step].reshape(-1)
        valid = np.asarray(frame.depth_m)[::step, ::step].reshape(-1) > 0
        board = apply(calibration.T_board_camera, sub[valid].astype(float))
        colours = np.repeat(grey[valid, None], 3, axis=1)
        self._rec.log("board/camera_cloud", self._rr.Points3D(board, colors=colours, radii=0.0008))

    def _log_dough(self, state: DoughState) -> None:
        from matplotlib import colormaps

        from pinsa.perception.heightmap import height_map

        rec, rr = self._rec, self._rr
        pts = np.asarray(state.cloud.points_m, dtype=float)
        top = max(float(state.height_m), 1e-3)
        colours = colormaps["viridis"](np.clip(pts[:, 2] / top, 0.0, 1.0))[:, :3]
        rec.log(
            "board/dough",
            rr.Points3D(pts, colors=(colours * 255).astype(np.uint8), radii=0.001),
        )
        x0, x1, y0, y1 = self.config.board.workspace_m
        n = round(max(x1 - x0, y1 - y0) / HEIGHT_MAP_CELL_M)
        centre = ((x0 + x1) / 2, (y0 + y1) / 2)
        hm = height_map(pts, centre, n, HEIGHT_MAP_CELL_M)
        # row 0 of the map is the lowest y: flipped, the image has +y up like the board's plots
        rec.log(
            "height_map",
            rr.DepthImage(
                np.ascontiguousarray(hm[::-1], dtype=np.float32), meter=1.0, colormap="viridis"
            ),
        )

    def _log_plan(self, plan: tuple[PressPoint, ...]) -> None:
        rec, rr = self._rec, self._rr
        if not plan:
            for entity in ("board/plan", "board/plan/hand"):
                rec.log(entity, rr.Clear(recursive=False))
            return
        xy = np.array([p.xy_m for p in plan], dtype=float)
        u = np.array([(math.cos(p.yaw_rad), math.sin(p.yaw_rad)) for p in plan])
        z = np.full((len(plan), 1), 0.002)
        rec.log(
            "board/plan",
            rr.Points3D(
                np.hstack([xy, z]),
                colors=[_PLAN_RGB],
                radii=0.003,
                labels=[f"{k + 1} {p.source}" for k, p in enumerate(plan)],
            ),
        )
        # the fingers point along u; the palm lies behind the point (pinsa.types)
        vec = np.hstack([u * HAND_ARROW_M, np.zeros((len(plan), 1))])
        rec.log(
            "board/plan/hand",
            rr.Arrows3D(origins=np.hstack([xy, z]) - vec, vectors=vec, colors=[_PLAN_RGB]),
        )

    def _log_press(
        self,
        point: PressPoint,
        rgb: tuple[int, int, int],
        message: str,
        segments: Any,
    ) -> None:
        rec, rr = self._rec, self._rr
        if self._station is not None:
            rec.set_time("station_time", duration=self._station.clock.now_s())
        self._pressed.append((point.xy_m, rgb))
        rec.log(
            "board/presses",
            rr.Points3D(
                [(x, y, 0.002) for (x, y), _ in self._pressed],
                colors=[c for _, c in self._pressed],
                radii=0.004,
            ),
        )
        T_world_board = self._station.robot.T_world_board if self._station is not None else None
        if segments and T_world_board is not None:
            T_board_world = invert(T_world_board)
            for seg in segments:
                tcp = getattr(seg, "tcp_world_m", None)
                if tcp is not None and len(tcp) > 1:
                    self._paths.append((str(seg.name), apply(T_board_world, tcp)))
        if self._paths:
            rec.log(
                "board/tcp_path",
                rr.LineStrips3D(
                    [p for _, p in self._paths],
                    colors=[_SEGMENT_RGB.get(name, _OTHER_SEGMENT_RGB) for name, _ in self._paths],
                    radii=0.0006,
                    labels=[name for name, _ in self._paths],
                ),
            )
        if message:
            rec.log("log", rr.TextLog(message, level="WARN"))


def read_recording(path: str | Path) -> dict[str, list[int]]:
    """Each entity of a recording and the ``scan`` indices it was logged at (static: ``[]``).

    For tests and quick checks: ``rerun.chunk.RrdReader`` reads the file back (rerun-sdk 0.46).

    Raises:
        InputError: rerun-sdk is not installed.
    """
    import_rerun("reading a recording")
    from rerun.chunk import RrdReader

    found: dict[str, list[int]] = {}
    for chunk in RrdReader(str(path)).stream():
        scans = found.setdefault(chunk.entity_path, [])
        if "scan" in chunk.timeline_names:
            scans.extend(int(v) for v in chunk.to_record_batch().column("scan").to_pylist())
    return {entity: sorted(scans) for entity, scans in found.items()}
