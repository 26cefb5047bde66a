"""The real station's adapters: a Kinect capture against 30 fps, the force guard's read rate.

Run: ``python benchmarks/run_all.py --only bench_hardware`` (or ``make bench``).

- Kinect: the adapter's own work per capture (uint16 mm depth and IR -> ``Frame``: fusion, IR
  scaling, back-projection through the lens's ray table) on 576x640 NFOV-unbinned frames, against
  the pinhole back-projection of the same depth (no distortion: what a pinhole-only pipeline
  would cost) and the 33 ms between frames. The sensor frames are made here, not by a device.
- Doosan: the force guard polls ``check_motion`` + ``get_tool_force`` during the descent; its
  period through roslibpy and rosbridge is measured against the fake rosbridge server on
  127.0.0.1 (a real robot PC adds the network and the driver's own latency).
"""

from __future__ import annotations

# first: one thread a process and headless MuJoCo, before numpy loads (common.py)
from common import ROOT

# isort: split
import json
import statistics
import subprocess
import sys
import time

import numpy as np

KINECT_LENS = (0.548, -0.021, 0.0, 0.0, -0.0027, 0.890, 0.086, -0.0139)


def _median_ms(fn, repeats: int = 30) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1000 * statistics.median(times)


def kinect_rows() -> list[str]:
    from pinsa.backends.depthframe import frame_from_depth, fuse_depth_mm, ir_to_uint8
    from pinsa.station.lens import pixel_rays
    from pinsa.types import Intrinsics

    rng = np.random.default_rng(0)
    lens = Intrinsics(640, 576, 504.6, 504.7, 332.8, 348.8, KINECT_LENS)
    pinhole = Intrinsics(640, 576, 504.6, 504.7, 332.8, 348.8)
    t0 = time.perf_counter()
    pixel_rays(Intrinsics(640, 576, 504.0, 504.0, 332.0, 348.0, KINECT_LENS))  # a fresh table
    build_ms = 1000 * (time.perf_counter() - t0)
    depth = rng.integers(600, 1400, size=(10, 576, 640)).astype(np.uint16)
    depth[:, :40] = 0  # invalid margin
    ir = rng.integers(0, 3000, size=(10, 576, 640)).astype(np.uint16)

    def capture(k: Intrinsics, n: int):
        def go():
            d = fuse_depth_mm(depth[:n])
            image = ir_to_uint8(np.mean(ir[:n], axis=0, dtype=np.float64), 99.0)
            return frame_from_depth(d, image, k, 0.0)

        return go

    rows = []
    for n in (1, 3, 10):
        lens_ms = _median_ms(capture(lens, n))
        pin_ms = _median_ms(capture(pinhole, n))
        period_ms = 1000 * n / 30
        rows.append(
            f"| {n} | {lens_ms:.1f} | {pin_ms:.1f} | {lens_ms / pin_ms:.2f} | {period_ms:.0f} | "
            f"{lens_ms / period_ms:.0%} |"
        )
    return [
        "Kinect adapter per capture (median of 30, one process; the ray table is built once per "
        f"device: {build_ms:.0f} ms):",
        "",
        "| frames fused | through the lens [ms] | pinhole [ms] | ratio | camera time for the "
        "frames [ms] | share of it |",
        "|---|---|---|---|---|---|",
        *rows,
    ]


_POLL_CLIENT = r"""
import json, sys, time
import roslibpy
sys.path.insert(0, sys.argv[2])
from pinsa.backends.doosan.config import DoosanConfig
from pinsa.station.base import WallClock
from pinsa.backends.doosan.robot import DoosanRobot
from pinsa.station.safety import SafetyEnvelope
robot = DoosanRobot(DoosanConfig(port=int(sys.argv[1])), (0, -40, 132, 0, 88, 0),
                    SafetyEnvelope(workspace_m=(-0.19, 0.19, -0.19, 0.19)), WallClock())
robot.connect()
periods = []
for _ in range(200):
    t0 = time.perf_counter()
    robot._call("motion/check_motion", {}, 1.0)
    robot._call("aux_control/get_tool_force", {"ref": 0}, 1.0)
    periods.append(time.perf_counter() - t0)
robot.close()
print("RESULT " + json.dumps(periods))
"""


def doosan_rows() -> list[str]:
    sys.path.insert(0, str(ROOT / "tests" / "backends"))
    from fake_rosbridge import FakeRosbridge

    with FakeRosbridge(time_factor=0.02) as fake:
        done = subprocess.run(
            [sys.executable, "-c", _POLL_CLIENT, str(fake.port), str(ROOT / "src")],
            capture_output=True,
            text=True,
            timeout=120,
        )
    line = [x for x in done.stdout.splitlines() if x.startswith("RESULT ")]
    if done.returncode != 0 or not line:
        return [f"Doosan force-guard poll: not measured ({done.stderr.strip()[-200:]})"]
    periods = np.array(json.loads(line[0][len("RESULT ") :])) * 1000
    p50, p95 = np.percentile(periods, [50, 95])
    # how far the hand travels between two reads at the press speed
    mm_per_read = 50.0 * (20.0 + p50) / 1000  # 50 mm/s, force_poll_s 20 ms + the reads
    return [
        "Doosan force guard, one poll (`check_motion` + `get_tool_force`) through roslibpy and "
        "rosbridge to the fake robot on 127.0.0.1, 200 polls:",
        "",
        "| median [ms] | p95 [ms] | hand travel per poll at 50 mm/s with force_poll_s 0.02 [mm] |",
        "|---|---|---|",
        f"| {p50:.1f} | {p95:.1f} | {mm_per_read:.1f} |",
    ]


def run() -> str:
    lines = [
        "## The real station's adapters (`bench_hardware`)",
        "",
        "Does a capture keep up with the camera, and how often does the force guard read the "
        "tool force? (Both without hardware: see the module docstring for what is and is not in "
        "the figure.)",
        "",
        *kinect_rows(),
        "",
        *doosan_rows(),
        "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    print(run())
