"""``pinsa <verb>``: a thin argparse layer over plain job functions, one per verb.

Every verb builds a job dataclass and calls a function that tests and notebooks can call directly.
A ``PinsaError`` becomes one line on stderr and a non-zero exit; only a bug shows a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence

from pinsa.errors import InputError, PinsaError


def _floats(n: int, name: str) -> Callable[[str], tuple[float, ...]]:
    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(v) for v in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{name}: expected {n} comma-separated numbers"
            ) from None
        if len(values) != n:
            raise argparse.ArgumentTypeError(f"{name}: expected {n} values, got {len(values)}")
        return values

    return parse


def _cmd_segment(args: argparse.Namespace) -> int:
    from pinsa.perception.job import SegmentJob, run_segment

    report = run_segment(
        SegmentJob(
            cloud_path=args.cloud, extrinsics_path=args.extrinsics, roi_m=args.roi, seed=args.seed
        )
    )
    print(json.dumps(report))
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage mistake in one line (exit 2), like every other error."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise InputError(f"{self.prog}: {message} (see '{self.prog} --help')")


def build_parser() -> argparse.ArgumentParser:
    """The ``pinsa`` argument parser with one sub-command per verb."""
    parser = _Parser(prog="pinsa", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="verb", required=True, parser_class=_Parser)

    p = sub.add_parser("segment", help="segment a camera-frame cloud and print the dough state")
    p.add_argument("cloud", help="cloud in the camera frame: .ply (x y z) or .npy (N,3)/(H,W,3)")
    p.add_argument("--extrinsics", required=True, help='JSON {"T_board_camera": 4x4}')
    p.add_argument(
        "--roi",
        type=_floats(6, "--roi"),
        default=None,
        help="XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX board-frame metres (use --roi=-0.2,...)",
    )
    p.add_argument("--seed", type=int, default=0, help="RANSAC seed")
    p.set_defaults(func=_cmd_segment)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pinsa`` console script."""
    try:
        args = build_parser().parse_args(argv)
        return int(args.func(args))
    except PinsaError as exc:
        print(f"pinsa: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("pinsa: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
