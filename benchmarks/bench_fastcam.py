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
  and back-projection, the same code for both), the scans of both renderers interleaved, the
  dough one press different at every scan (as in the loop, where each scan follows presses);
- whole Greedy episodes (``pinsa.run.simulate_episode``) with their outcomes: the noise streams
  are the same, so an episode stays the same until a pixel that differs changes a measurement in
  its last digits; the loop then goes its own way (as with another seed);
- the whole Table 1 (``pinsa.bench.table1.run_bench``: the paper's four strategies, timing
  ``paper``, 2 workers), strategy by strategy with the renderers in turn (so both meet the same
  machine load; each run pays its own start-up), its wall time and whether the rows (outcome
  and presses per strategy and seed) are the same.

Run: ``python benchmarks/bench_fastcam.py [--table1-seeds N]`` (about a minute, plus Table 1
twice: ~2 x 200 s at the default 20 seeds on 2 cores).
"""

from __future__ import annotations

# first: one thread a process and headless MuJoCo, before numpy loads (common.py)
from common import PAPER_PREDICTOR, machine, station_file, station_with

# isort: split
import argparse
import math
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from pinsa.config import StationConfig
from pinsa.perception.pipeline import CameraPerception
from pinsa.run import simulate_episode
from pinsa.sim.camera import SimCamera
from pinsa.sim.fastcam import FastSimCamera
from pinsa.sim.station import SimStation, build_sim_station
from pinsa.types import DoughState

SEED = 0
SCANS = 15
EPISODE_SEEDS = (0, 1, 2)
TABLE1_SEEDS = 20
PAPER = ("greedy", "nn-greedy", "human-like", "greedy-random")
#: The issue's target: a scan this many times faster than MuJoCo's, in the same run.
SCAN_TARGET = 10.0
#: Presses made on the dough for the "pressed" scene (board frame, m; yaw, rad).
PRESSES = ((0.0, 0.0, 0.0), (0.03, 0.01, 0.8), (-0.03, -0.02, -0.5), (0.0, 0.04, 1.6),
           (0.02, -0.04, 2.4), (-0.04, 0.03, 0.3))  # fmt: skip


def _config(renderer: str) -> StationConfig:
    return station_with(camera={"renderer": renderer})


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


def _speed() -> tuple[str, str]:
    rows = [
        "| dough | renderer | `render_exact` ms | `capture` ms | of which noise, IR, cloud ms "
        "| perception ms | scan ms |",
        "|---|---|---|---|---|---|---|",
    ]
    verdicts = []
    for label, n_presses in (("initial / 1 press", 0), ("5 / 6 presses", 5)):
        times: dict[str, dict[str, list[float]]] = {}
        stations = {}
        for renderer in ("mujoco", "fast"):
            st = build_sim_station(_config(renderer), np.random.default_rng(SEED))
            for x, y, yaw in PRESSES[:n_presses]:
                st.truth.press((x, y), yaw)
            before = st.truth.h_m.copy()
            st.truth.press(PRESSES[n_presses][:2], PRESSES[n_presses][2])
            shapes = (before, st.truth.h_m.copy())
            st.scene.write_heights(shapes[0])
            st.camera.connect()
            perception = CameraPerception(st.scene.cfg)
            cal = perception.calibrate(st.camera.capture())
            stations[renderer] = (st, perception, cal, shapes)
            times[renderer] = {"render": [], "capture": [], "perception": []}
        for k in range(SCANS):  # interleaved, so both meet the same machine load
            for renderer, (st, perception, cal, shapes) in stations.items():
                # each render and each capture meets a dough other than the last one's (MuJoCo
                # uploads the hfield, the noise model re-tests the dough's depth edges)
                st.scene.write_heights(shapes[k % 2])
                t0 = time.perf_counter()
                st.camera.render_exact()
                t1 = time.perf_counter()
                st.scene.write_heights(shapes[(k + 1) % 2])
                t2 = time.perf_counter()
                frame = st.camera.capture()
                t3 = time.perf_counter()
                perception.measure(frame, cal, np.random.default_rng(1))
                t4 = time.perf_counter()
                times[renderer]["render"].append(t1 - t0)
                times[renderer]["capture"].append(t3 - t2)
                times[renderer]["perception"].append(t4 - t3)
        med = {r: {k: statistics.median(v) * 1e3 for k, v in t.items()} for r, t in times.items()}
        for renderer, m in med.items():
            rows.append(
                f"| {label} | {renderer} | {m['render']:.1f} | {m['capture']:.1f} | "
                f"{m['capture'] - m['render']:.1f} | {m['perception']:.1f} | "
                f"{m['capture'] + m['perception']:.1f} |"
            )
        a, b = med["mujoco"], med["fast"]
        scan_a, scan_b = a["capture"] + a["perception"], b["capture"] + b["perception"]
        rows.append(
            f"| {label} | speed-up | {a['render'] / b['render']:.1f}x | "
            f"{a['capture'] / b['capture']:.1f}x | | | {scan_a / scan_b:.1f}x |"
        )
        # with a render that cost nothing the fast scan would still pay the rest
        bound = scan_a / (scan_b - b["render"])
        verdicts.append(
            f"{label}: {scan_a / scan_b:.1f}x "
            f"({'holds' if scan_a / scan_b >= SCAN_TARGET else 'does not hold'}; "
            f"at most {bound:.1f}x with a free render)"
        )
        for st, _, _, _ in stations.values():
            st.camera.close()
    verdict = (
        f"Scan speed-up, fast against mujoco (median of {SCANS} interleaved scans each), target "
        f">= {SCAN_TARGET:.0f}x: " + "; ".join(verdicts) + ". The scan's part beyond the render "
        "is the same code for both renderers: the noise model's full-frame Gaussian and uniform "
        "draws and the IR image's Gaussian (which the same-stream rule fixes), the in-place "
        "arithmetic around them, the back-projection, and perception."
    )
    return "\n".join(rows), verdict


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


def _table1(seeds: int) -> str:
    from pinsa.bench.table1 import BenchJob, run_bench

    # nn-greedy's predictor from bench_paper (the default world); without it nn-greedy is left out
    model = PAPER_PREDICTOR if PAPER_PREDICTOR.exists() else None
    strategies = PAPER if model else tuple(s for s in PAPER if s != "nn-greedy")
    wall: dict[tuple[str, str], float] = {}
    rows: dict[tuple[str, str], dict[int, tuple[str, int]]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        # run_bench's workers load the station from a file
        stations = {
            renderer: station_file(
                _config(renderer),
                Path(tmp),
                f"benchmarks/bench_fastcam.py: the {renderer} renderer",
                f"station_{renderer}.toml",
            )
            for renderer in ("mujoco", "fast")
        }
        # strategy by strategy, the renderers in turn (each first every other time), so both
        # meet the same machine load; the whole table's wall time is the sum
        for i, strategy in enumerate(strategies):
            for renderer in ("mujoco", "fast")[:: 1 if i % 2 == 0 else -1]:
                t0 = time.perf_counter()
                result = run_bench(
                    BenchJob(
                        strategies=(strategy,),
                        seeds=seeds,
                        timing="paper",
                        workers=2,
                        out_dir=Path(tmp) / renderer / strategy,
                        station_path=stations[renderer],
                        model_path=model,
                    )
                )
                wall[strategy, renderer] = time.perf_counter() - t0
                rows[strategy, renderer] = {r.seed: (r.outcome, r.presses) for r in result.rows}
    lines = [
        "| strategy | wall s, mujoco / fast | speed-up | rows the same | mean presses, mujoco / "
        "fast | flat, mujoco / fast |",
        "|---|---|---|---|---|---|",
    ]
    for s in strategies:
        a, b = rows[s, "mujoco"], rows[s, "fast"]
        same = sum(a[k] == b.get(k) for k in a)
        presses = [statistics.mean(p for _, p in x.values()) for x in (a, b)]
        flat = [sum(o == "flat" for o, _ in x.values()) for x in (a, b)]
        lines.append(
            f"| {s} | {wall[s, 'mujoco']:.0f} / {wall[s, 'fast']:.0f} | "
            f"{wall[s, 'mujoco'] / wall[s, 'fast']:.1f}x | {same}/{len(a)} | "
            f"{presses[0]:.1f} / {presses[1]:.1f} | {flat[0]} / {flat[1]} |"
        )
    total = {r: sum(wall[s, r] for s in strategies) for r in ("mujoco", "fast")}
    n_same = sum(
        rows[s, "mujoco"][k] == rows[s, "fast"].get(k)
        for s in strategies
        for k in rows[s, "mujoco"]
    )
    lines.append(
        f"| whole table | {total['mujoco']:.0f} / {total['fast']:.0f} | "
        f"{total['mujoco'] / total['fast']:.1f}x | {n_same}/{seeds * len(strategies)} | | |"
    )
    predictor = (
        f"nn-greedy's predictor `{PAPER_PREDICTOR}`"
        if model
        else f"nn-greedy left out (no predictor at `{PAPER_PREDICTOR}`)"
    )
    return "\n\n".join(
        [
            f"Table 1 ({len(strategies)} strategies x seeds 0-{seeds - 1}, timing paper, 2 "
            f"workers, {predictor}), each strategy once per renderer, in turn:",
            "\n".join(lines),
            "A row is the same when its outcome and presses are: an episode on the fast camera "
            "goes its own way once a pixel that differs from MuJoCo's render has changed a "
            "measurement (as with another seed), so the rows are compared per strategy as a "
            "whole too.",
        ]
    )


def run(table1_seeds: int = TABLE1_SEEDS) -> str:
    """Markdown section: agreement with MuJoCo's render, scan, episode and Table 1 speed.

    Args:
        table1_seeds: doughs per strategy in the Table 1 run (0: no Table 1 run).
    """
    speed, verdict = _speed()
    parts = [
        "## Fast simulated camera: static MuJoCo render + numpy dough",
        __doc__.split("\n\n", 1)[1].rsplit("\n\nRun:", 1)[0].strip(),
        f"Agreement (station seed {SEED}, camera seed 7, default noise):",
        _agreement(),
        f"Speed per scan ({SCANS} scans per renderer, interleaved; scan = capture + perception):",
        speed,
        verdict,
        "Greedy episodes (paper timing), each renderer on the same seeds:",
        _episodes(),
    ]
    if table1_seeds > 0:
        parts.append(_table1(table1_seeds))
    command = "python benchmarks/bench_fastcam.py"
    if table1_seeds != TABLE1_SEEDS:
        command += f" --table1-seeds {table1_seeds}"
    parts.append(f"Machine: {machine()}. Command: `{command}`.")
    return "\n\n".join(parts)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--table1-seeds",
        type=int,
        default=TABLE1_SEEDS,
        help="doughs per strategy in the Table 1 run, twice (0: skip it)",
    )
    print(run(parser.parse_args().table1_seeds))
