"""Render a simulated dough as the station's depth camera sees it, then segment and measure it.

Writes ``cloud.ply`` and ``extrinsics.json`` into ``--out`` and prints what ``pinsa segment``
reports next to the ground truth of the simulated dough.

Run: ``python examples/segment_cloud.py --out out/examples``
(then ``pinsa segment out/examples/cloud.ply --extrinsics out/examples/extrinsics.json``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from pinsa.dough.heightfield import Dough, DoughParams
from pinsa.perception.io import write_extrinsics, write_ply
from pinsa.perception.job import SegmentJob, run_segment
from pinsa.perception.measure import principal_axis
from pinsa.testing.clouds import default_view, render_cloud


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/examples"))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)

    dough = Dough.random(DoughParams(), rng)
    T_board_camera, intrinsics = default_view()
    cloud = render_cloud(dough.h_m, dough.x_m, dough.y_m, T_board_camera, intrinsics, rng)
    args.out.mkdir(parents=True, exist_ok=True)
    cloud_path, extrinsics_path = args.out / "cloud.ply", args.out / "extrinsics.json"
    write_ply(cloud_path, cloud)
    write_extrinsics(extrinsics_path, T_board_camera)

    report = run_segment(SegmentJob(cloud_path, extrinsics_path, seed=args.seed))

    X, Y = np.meshgrid(dough.x_m, dough.y_m)
    on = dough.h_m > 0.003  # what a 3 mm threshold above the board can see at best
    centroid, axis = principal_axis(np.column_stack([X[on], Y[on]]))
    i, j = np.unravel_index(np.argmax(dough.h_m), dough.h_m.shape)
    yaw = np.degrees(np.arctan2(report["axis"][1], report["axis"][0]))
    yaw_truth = np.degrees(np.arctan2(axis[1], axis[0]))
    rows = [
        ("height H [mm]", report["height_m"] * 1e3, dough.height_m() * 1e3),
        ("centroid x [mm]", report["centroid_m"][0] * 1e3, centroid[0] * 1e3),
        ("centroid y [mm]", report["centroid_m"][1] * 1e3, centroid[1] * 1e3),
        ("spine yaw [deg]", yaw, yaw_truth),
        ("highest x [mm]", report["highest_m"][0] * 1e3, dough.x_m[j] * 1e3),
        ("highest y [mm]", report["highest_m"][1] * 1e3, dough.y_m[i] * 1e3),
    ]
    print(
        f"wrote {cloud_path} ({np.count_nonzero(cloud[..., 2])} valid points) and {extrinsics_path}"
    )
    print(json.dumps(report))
    print(f"{'':18}{'measured':>10}{'truth':>10}")
    for name, got, want in rows:
        print(f"{name:18}{got:10.1f}{want:10.1f}")
    ok = abs(report["height_m"] - dough.height_m()) < 0.005
    print("height within 5 mm of the truth" if ok else "height off by more than 5 mm")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
