"""Simulated station benchmark: frame render time, press primitive, IK, and marker calibration.

Figures (medians over repeats on this machine):

- frame: one ``SimCamera.capture`` (depth + colour render, noise, back-projection), and the two
  renders alone, with the OpenGL renderer that served them (EGL; software ``llvmpipe`` on a
  machine without a GPU);
- press primitive per timing profile: wall time of planning + checks + dough press + hfield
  rewrite, and the simulated time of a press from Home, of a second press from the last point,
  of Home, and of a scan (Home + one frame + the profile's processing charge), with the paper
  profile set against the Table 1 fit and two of its rows rebuilt from these times;
- IK: one damped-least-squares solve from Home to a random workspace pose;
- calibration: ``markers.calibrate`` on the rendered IR image against the simulator's true
  ``T_board_camera``, over camera poses jittered around the station file's.

Run: ``python benchmarks/bench_station.py`` (about half a minute on one core).
"""

from __future__ import annotations

# first: one thread a process and headless MuJoCo, before numpy loads (common.py)
from common import machine

# isort: split
import dataclasses
import math
import statistics
import time

import numpy as np

from pinsa.config import StationConfig
from pinsa.geometry import apply, invert, rotation_angle_deg
from pinsa.names import TIMING_PROFILES
from pinsa.perception.markers import calibrate
from pinsa.sim.kinematics import hand_rotation
from pinsa.sim.robot import table1_fit
from pinsa.sim.station import build_sim_station
from pinsa.types import PressPoint

SEED = 0
FRAMES = 15
PRESSES = 12
IK_SOLVES = 300
CAL_POSES = 12
_g = np.linspace(-0.15, 0.15, 7)
_DOUGH_POINTS = np.array([[x, y, z] for x in _g for y in _g for z in (0.0, 0.03, 0.06)])


def _gl_renderer(camera: object) -> str:
    try:
        from OpenGL import GL  # PyOpenGL comes with mujoco's GL backends

        camera._renderer._gl_context.make_current()  # type: ignore[attr-defined]
        return GL.glGetString(GL.GL_RENDERER).decode()
    except Exception as exc:  # only a label in the report
        return f"unknown ({type(exc).__name__})"


def _frames() -> tuple[str, str]:
    st = build_sim_station(StationConfig(), np.random.default_rng(SEED))
    with st.camera as cam:
        cam.capture()  # first frame uploads textures and warms the context
        render, capture = [], []
        for _ in range(FRAMES):
            t = time.perf_counter()
            cam.render_exact()
            render.append(time.perf_counter() - t)
            t = time.perf_counter()
            cam.capture()
            capture.append(time.perf_counter() - t)
        gl = _gl_renderer(cam)
    c = st.scene.cfg.camera
    return (
        f"| {c.width}x{c.height} frame | median ms |\n|---|---|\n"
        f"| depth + colour render (`render_exact`) | {statistics.median(render) * 1e3:.1f} |\n"
        f"| full `capture` (renders, noise, cloud, IR image) | "
        f"{statistics.median(capture) * 1e3:.1f} |"
    ), gl


class _NoDough:
    """Keeps the dough unchanged so every profile moves through the same presses."""

    def __init__(self, h_m: np.ndarray) -> None:
        self.h_m = h_m

    def press(self, xy_m: tuple[float, float], yaw_rad: float) -> None:
        pass


def _presses() -> tuple[str, dict[str, dict[str, float]]]:
    stats: dict[str, dict[str, float]] = {}
    for name in TIMING_PROFILES:
        st = build_sim_station(StationConfig(), np.random.default_rng(SEED), timing=name)
        robot = st.robot
        robot.connect()
        robot.set_board_frame(st.truth_T_world_board)
        rng = np.random.default_rng(SEED + 1)
        wall, first, second, home, scan, second_wall = [], [], [], [], [], []
        frame_s = 1.0 / st.scene.cfg.camera.fps
        for k in range(PRESSES):
            xy = rng.uniform(-0.1, 0.1, 2)
            yaw = float(rng.uniform(-math.pi / 2, math.pi / 2))
            if k == PRESSES // 2:
                robot.dough = _NoDough(st.truth.h_m)  # second half: pure motion, same plans
            t = time.perf_counter()
            first.append(robot.press(PressPoint((float(xy[0]), float(xy[1])), yaw)).duration_s)
            wall.append(time.perf_counter() - t)
            xy2 = np.clip(xy + rng.uniform(-0.04, 0.04, 2), -0.19, 0.19)
            t = time.perf_counter()
            second.append(robot.press(PressPoint((float(xy2[0]), float(xy2[1])), yaw)).duration_s)
            second_wall.append(time.perf_counter() - t)
            h = robot.home().duration_s
            home.append(h)
            fixed = st.clock.processing_s
            scan.append(h + frame_s + (fixed if fixed is not None else 0.0))
        stats[name] = {
            "wall_ms": statistics.median(wall + second_wall) * 1e3,
            "press_s": statistics.median(first),
            "second_s": statistics.median(second),
            "home_s": statistics.median(home),
            "scan_s": statistics.median(scan),
        }
    a, b = table1_fit()
    rows = [
        "| profile | press wall ms | press from Home s | 2nd press s | Home s | scan s |",
        "|---|---|---|---|---|---|",
    ]
    for name, s in stats.items():
        scan = f"{s['scan_s']:.2f}" if name == "paper" else f"{s['scan_s']:.2f} + processing"
        rows.append(
            f"| {name} | {s['wall_ms']:.1f} | {s['press_s']:.2f} | {s['second_s']:.2f} | "
            f"{s['home_s']:.2f} | {scan} |"
        )
    rows.append(f"| paper, Table 1 fit | | {a:.2f} (per press) | | | {b:.2f} |")
    return "\n".join(rows), stats


def _table1(stats: dict[str, float]) -> str:
    p, p2, scan = stats["press_s"], stats["second_s"], stats["scan_s"]
    greedy = 30 * (p + scan) + scan  # the first scan, then press, Home, scan
    nn = 16 * (p + p2 + scan) + scan
    return (
        f"Rebuilt from the paper profile's times (scan = Home + frame + fixed latency, one more "
        f"scan at the start): Greedy, 30 presses one per scan: {greedy:.0f} s (paper 237 s); "
        f"NN-Greedy, 32 presses two per scan: {nn:.0f} s (paper 183 s). The second press of a "
        "scan starts near the first and is shorter than a press from Home, which the paper's "
        "linear fit averages away."
    )


def _ik() -> str:
    st = build_sim_station(StationConfig(), np.random.default_rng(SEED))
    kin, q_home = st.robot.kin, st.robot.q_home
    rng = np.random.default_rng(SEED + 2)
    times, iters, fails = [], [], 0
    for _ in range(IK_SOLVES):
        x, y = rng.uniform(-0.15, 0.15, 2)
        z = float(rng.uniform(0.0, 0.1))
        yaw = float(rng.uniform(-math.pi / 2, math.pi / 2))
        p = apply(st.truth_T_world_board, [x, y, z])
        t = time.perf_counter()
        res = kin.solve(p, hand_rotation(yaw), q_home)
        times.append(time.perf_counter() - t)
        iters.append(res.iterations)
        fails += not res.ok
    return (
        f"IK (damped least squares on `mj_jacSite`), {IK_SOLVES} random targets |x|, |y| <= "
        f"0.15 m, z 0-0.1 m, yaw +-90 deg, each from Home: median "
        f"{statistics.median(times) * 1e3:.2f} ms, {statistics.median(iters):.0f} iterations; "
        f"{fails} not converged."
    )


def _calibration() -> str:
    base = StationConfig()
    rng = np.random.default_rng(SEED + 3)
    rot, pos, board = [], [], []
    for _ in range(CAL_POSES):
        cam = dataclasses.replace(
            base.camera,
            position_world_m=tuple(
                np.add(base.camera.position_world_m, rng.uniform(-0.05, 0.05, 3))
            ),
            target_world_m=tuple(np.add(base.camera.target_world_m, rng.uniform(-0.04, 0.04, 3))),
        )
        cfg = base.replace(camera=cam)
        st = build_sim_station(cfg, np.random.default_rng(int(rng.integers(1 << 31))))
        with st.camera as c:
            frame = c.capture()
        cal = calibrate(frame.image, frame.intrinsics, cfg.markers, cfg.board)
        T = st.truth_T_board_camera
        rot.append(rotation_angle_deg(cal.T_board_camera, T))
        pos.append(float(np.linalg.norm(cal.T_board_camera[:3, 3] - T[:3, 3])) * 1e3)
        # where a point the camera sees on the dough lands in the board frame, estimated vs true:
        # the error a press target inherits from calibration
        T_err = cal.T_board_camera @ invert(T)
        board.append(
            float(np.max(np.linalg.norm(apply(T_err, _DOUGH_POINTS) - _DOUGH_POINTS, axis=1))) * 1e3
        )
    return (
        f"| over {CAL_POSES} camera poses (+-5 cm eye, +-4 cm target) | median | max |\n"
        f"|---|---|---|\n"
        f"| `T_board_camera` rotation error, deg | {statistics.median(rot):.3f} | "
        f"{max(rot):.3f} |\n"
        f"| `T_board_camera` position error, mm | {statistics.median(pos):.2f} | {max(pos):.2f} |\n"
        f"| worst board-frame error of a dough point (x, y within 0.15 m, z 0-6 cm), mm | "
        f"{statistics.median(board):.2f} | {max(board):.2f} |"
    )


def run() -> str:
    """Markdown section: frame time, press primitive per profile, IK, calibration accuracy."""
    frames, gl = _frames()
    presses, stats = _presses()
    return "\n\n".join(
        [
            "## Simulated station: camera frames, press primitive, IK, calibration",
            __doc__.split("\n\n", 1)[1].rsplit("\n\nRun:", 1)[0].strip(),
            f"Frames (OpenGL renderer: {gl}; {FRAMES} frames):",
            frames,
            f"Press primitive ({PRESSES} presses per profile at random points |x|, |y| <= 0.1 m, "
            "yaw +-90 deg, seed 0; a second press 0-4 cm away, then Home):",
            presses,
            _table1(stats["paper"]),
            _ik(),
            "Calibration from the rendered IR image (default noise, `markers.calibrate`):",
            _calibration(),
            f"Machine: {machine()}. Command: `python benchmarks/bench_station.py`.",
        ]
    )


if __name__ == "__main__":
    print(run())
