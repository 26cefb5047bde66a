"""Fast simulated camera (``[camera] renderer = "fast"``) against MuJoCo's render per frame.

``pinsa.sim.fastcam.FastSimCamera`` renders the static scene once with MuJoCo and rasterises
only the dough's hfield triangles in numpy per frame; noise, faults and the ``Frame`` are
``SimCamera``'s. Figures, both renderers side by side in one process (medians):

- agreement on one scene: noise-free depth on the dough's pixels (those where MuJoCo's depth
  differs from the static render's), pixels where the noisy frames differ (same camera seed),
  the IR grey level on the dough, the marker calibration and ``measure`` (H, centroid, axis);
  on the initial dough and on one pressed six times;
- speed: ``render_exact`` alone, a scan (``capture`` + ``CameraPerception.measure``, the loop's
  per-scan work; ``capture`` beyond ``render_exact`` is ``SimCamera``'s noise model, IR noise
  and back-projection, the same code for both) and whole Greedy episodes
  (``pinsa.run.simulate_episode``) with their outcomes: the noise streams are the same, so an
  episode stays the same until a pixel that differs changes a measurement in its last digits;
  the loop then goes its own way (as with another seed).

Run: ``python benchmarks/bench_fastcam.py`` (about a minute on one core).
"""

from __future__ import annotations

import dataclasses
import math
import statistics
import time

import numpy as np

from pinsa.config import StationConfig
from pinsa.perception.pipeline import CameraPerception
from pinsa.run import simulate_episode
from pinsa.sim.camera import SimCamera
from pinsa.sim.fastcam import FastSimCamera
from pinsa.sim.station import SimStation, build_sim_station
from pinsa.types import DoughState

SEED = 0
SCANS = 9
EPISODE_SEEDS = (0, 1, 2)
#: Presses made on the dough for the "pressed" scene (board frame, m; yaw, rad).
PRESSES = ((0.0, 0.0, 0.0), (0.03, 0.01, 0.8), (-0.03, -0.02, -0.5), (0.0, 0.04, 1.6),
           (0.02, -0.04, 2.4), (-0.04, 0.03, 0.3))  # fmt: skip


def _machine() -> str:
    from run_all import machine  # the one description of the machine, beside this file

    return machine()


def _config(renderer: str) -> StationConfig:
    cfg = StationConfig()
    return cfg.replace(camera=dataclasses.replace(cfg.camera, renderer=renderer))


def _pressed(st: SimStation) -> None:
    for x, y, yaw in PRESSES:
        st.truth.press((x, y), yaw)
    st.scene.write_heights(st.truth.h_m)


def _axis_deg(a: DoughState, b: DoughState) -> float:
    c = abs(float(np.dot(a.axis_xy, b.axis_xy)))
    return math.degrees(math.acos(min(c, 1.0)))


def _agreement() -> str:
    rows = [
        "| dough | dough px | depth diff median / p99 / max (µm) | noisy frame px differing "
        "| IR grey diff on dough, median / mean | calibration diff | H, centroid diff (mm) "
        "| axis diff (deg) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    cfg = StationConfig()
    for label, press in (("initial", False), ("pressed x6", True)):
        st = build_sim_station(cfg, np.random.default_rng(SEED))
        if press:
            _pressed(st)
        scene, clock = st.scene, st.clock
        mj = SimCamera(scene, cfg.camera, cfg.noise, clock, np.random.default_rng(7))
        fast = FastSimCamera(scene, cfg.camera, cfg.noise, clock, np.random.default_rng(7))
        perception = CameraPerception(cfg)
        with mj, fast:
            d_mj, rgb_mj = mj.render_exact()
            d_fast, rgb_fast = fast.render_exact()
            assert fast._static is not None
            dough = np.abs(d_mj - fast._static.depth_m) > 1e-4
            err = np.abs(d_fast.astype(np.float64) - d_mj)[dough] * 1e6
            f_mj, f_fast = mj.capture(), fast.capture()
            cal_mj, cal_fast = perception.calibrate(f_mj), perception.calibrate(f_fast)
            m_mj = perception.measure(f_mj, cal_mj, np.random.default_rng(1))
            m_fast = perception.measure(f_fast, cal_mj, np.random.default_rng(1))
        grey = np.abs(_grey(rgb_mj) - _grey(rgb_fast))[dough]
        n_diff = int(np.sum(f_mj.depth_m != f_fast.depth_m))
        cal = float(np.abs(cal_mj.T_board_camera - cal_fast.T_board_camera).max())
        dh = abs(m_mj.height_m - m_fast.height_m) * 1e3
        dc = float(np.linalg.norm(np.subtract(m_mj.centroid_xy_m, m_fast.centroid_xy_m))) * 1e3
        rows.append(
            f"| {label} | {int(dough.sum())} | {np.median(err):.2f} / "
            f"{np.percentile(err, 99):.2f} / {err.max():.2f} | {n_diff} of {f_mj.depth_m.size} "
            f"| {np.median(grey):.0f} / {grey.mean():.1f} | {cal:.1e} | {dh:.3f}, {dc:.3f} "
            f"| {_axis_deg(m_mj, m_fast):.3f} |"
        )
    return "\n".join(rows)


def _grey(rgb: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.int32)


def _speed() -> str:
    rows = [
        "| dough | renderer | `render_exact` ms | `capture` ms | of which noise, IR, cloud ms "
        "| perception ms | scan ms |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, press in (("initial", False), ("pressed x6", True)):
        times: dict[str, dict[str, list[float]]] = {}
        stations = {}
        for renderer in ("mujoco", "fast"):
            st = build_sim_station(_config(renderer), np.random.default_rng(SEED))
            if press:
                _pressed(st)
            st.camera.connect()
            perception = CameraPerception(st.scene.cfg)
            cal = perception.calibrate(st.camera.capture())
            stations[renderer] = (st, perception, cal)
            times[renderer] = {"render": [], "capture": [], "perception": []}
        for _ in range(SCANS):  # interleaved, so both meet the same machine load
            for renderer, (st, perception, cal) in stations.items():
                t0 = time.perf_counter()
                st.camera.render_exact()
                t1 = time.perf_counter()
                frame = st.camera.capture()
                t2 = time.perf_counter()
                perception.measure(frame, cal, np.random.default_rng(1))
                t3 = time.perf_counter()
                times[renderer]["render"].append(t1 - t0)
                times[renderer]["capture"].append(t2 - t1)
                times[renderer]["perception"].append(t3 - t2)
        med = {r: {k: statistics.median(v) * 1e3 for k, v in t.items()} for r, t in times.items()}
        for renderer, m in med.items():
            rows.append(
                f"| {label} | {renderer} | {m['render']:.1f} | {m['capture']:.1f} | "
                f"{m['capture'] - m['render']:.1f} | {m['perception']:.1f} | "
                f"{m['capture'] + m['perception']:.1f} |"
            )
        a, b = med["mujoco"], med["fast"]
        rows.append(
            f"| {label} | speed-up | {a['render'] / b['render']:.1f}x | "
            f"{a['capture'] / b['capture']:.1f}x | | | "
            f"{(a['capture'] + a['perception']) / (b['capture'] + b['perception']):.1f}x |"
        )
        for st, _, _ in stations.values():
            st.camera.close()
    return "\n".join(rows)


def _episodes() -> str:
    rows = [
        "| seed | outcome (mujoco / fast) | presses | measured final H (mm) | true final H (mm) "
        "| wall s |",
        "|---|---|---|---|---|---|",
    ]
    wall: dict[str, list[float]] = {"mujoco": [], "fast": []}
    for seed in EPISODE_SEEDS:
        res = {}
        for renderer in ("mujoco", "fast"):
            t = time.perf_counter()
            res[renderer] = simulate_episode(_config(renderer), "greedy", seed)
            wall[renderer].append(time.perf_counter() - t)
        a, b = res["mujoco"], res["fast"]
        rows.append(
            f"| {seed} | {a.episode.outcome} / {b.episode.outcome} | {a.episode.presses} / "
            f"{b.episode.presses} | {a.episode.final_height_m * 1e3:.2f} / "
            f"{b.episode.final_height_m * 1e3:.2f} | {a.true_final_height_m * 1e3:.2f} / "
            f"{b.true_final_height_m * 1e3:.2f} | {wall['mujoco'][-1]:.1f} / "
            f"{wall['fast'][-1]:.1f} |"
        )
    mj, fa = statistics.median(wall["mujoco"]), statistics.median(wall["fast"])
    rows.append(f"| median | | | | | {mj:.1f} / {fa:.1f} ({mj / fa:.1f}x) |")
    return "\n".join(rows)


def run() -> str:
    """Markdown section: agreement with MuJoCo's render, scan and episode speed."""
    return "\n\n".join(
        [
            "## Fast simulated camera: static MuJoCo render + numpy dough",
            __doc__.split("\n\n", 1)[1].rsplit("\n\nRun:", 1)[0].strip(),
            f"Agreement (station seed {SEED}, camera seed 7, default noise):",
            _agreement(),
            f"Speed per scan ({SCANS} scans per renderer, interleaved; scan = capture + "
            "perception):",
            _speed(),
            "Greedy episodes (paper timing), each renderer on the same seeds:",
            _episodes(),
            f"Machine: {_machine()}. Command: `python benchmarks/bench_fastcam.py`.",
        ]
    )


if __name__ == "__main__":
    print(run())
