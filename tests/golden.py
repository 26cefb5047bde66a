"""Golden episodes and collections: the same seeds keep giving the same runs, on any x86-64 CPU.

A recorded run is compared in two parts (``compare`` says what diverged first, or None):

- **Decisions, exactly**: the outcome and its reason, the events, how many presses each scan
  made, each press's source and result, which doughs a collection ended and why, every integer
  array (cloud sizes, offsets, ids, kinds).
- **Continuous values, within a stated tolerance** (``TOLERANCE``): heights, times, volumes and
  press poses, and float arrays by per-block sums (``fingerprint``).

Why a tolerance: NumPy, OpenCV, MuJoCo and SciPy take other SIMD paths on other CPUs, so a height
read off a float32 cloud moves by a float32 ulp of the depth (~6e-8 m at 1 m) between an Intel
Xeon, an AMD EPYC with AVX-512 and an SSE4.2-only build, and the episode's time by ~3e-9 s. The
tolerances are over ten times that and far below the smallest real change: the camera's noise
is ~1 mm, a press moves by a 2 mm cell, a spring-back 1e-3 higher moves a press's yaw by 7e-4 rad
and the heights by micrometres (``tests/test_golden.py`` checks both sides).

``python tests/golden.py`` rewrites ``tests/data/golden.json``; do that only when a change of
behaviour is intended and said in the commit. Its floats are exact (JSON keeps a float's repr), so
the portable comparison can be made strict:

Strict mode, bit for bit on one machine, for refactors: record a baseline on the code before the
refactor, ``python tests/golden.py --strict-baseline DIR`` (every float and whole arrays, in DIR,
not in the repository), then ``PINSA_GOLDEN_STRICT=DIR make test`` after it.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

GOLDEN = Path(__file__).resolve().parent / "data" / "golden.json"
#: Set to a baseline folder (``--strict-baseline``) to compare bit for bit instead.
STRICT_ENV = "PINSA_GOLDEN_STRICT"

#: (strategy, seed, press budget, faults spec or "") for the episodes recorded.
EPISODES = (
    ("greedy", 0, 6, ""),
    ("greedy", 3, 6, ""),
    ("greedy-random", 1, 6, ""),
    ("human-like", 2, 12, ""),
    ("twin-greedy", 4, 8, ""),
    ("twin-search", 0, 8, ""),
    ("greedy", 5, 6, "press_stop=0.3,camera_timeout=0.3,marker_hidden=0.5,max_press_failures"),
    ("greedy", 6, 6, "dough_pushed=0.5"),
    ("greedy", 7, 60, ""),  # to the end: flat, confirmed by the 5-frame burst
    ("mpc", 1, 60, ""),
)
#: (backend, presses, seed) of the collections recorded.
COLLECTIONS = (("model", 60, 0), ("station", 8, 1))


@dataclasses.dataclass(frozen=True)
class Tolerance:
    """How far a continuous value may move between CPUs: ``|a - b| <= abs + rel * |b|``."""

    rel: float
    abs: float

    def holds(self, got: float, want: float) -> bool:
        """Whether ``got`` is within this tolerance of ``want`` (NaN only matches NaN)."""
        if math.isnan(want) or math.isnan(got):
            return math.isnan(want) and math.isnan(got)
        return abs(got - want) <= self.abs + self.rel * abs(want)


#: Per field. The camera's depth is float32 around 1 m, where an ulp is 6e-8 m: that is what a
#: height moves by between SIMD paths (seen: 5.96e-8 m between AVX-512 and SSE4.2 builds), so
#: heights get 1 um (17 ulps there; 1/1000 of the camera's noise) plus rtol 1e-6; volumes rtol
#: 1e-6; times rtol 1e-6 (50 us on a minute); a press pose 1 um and 1 urad (a dough cell is 2 mm);
#: array values 1e-6 in their SI unit plus rtol 1e-6, and a long array's block sums rtol 1e-6 of
#: the block's L1 norm.
TOLERANCE = {
    "height_m": Tolerance(rel=1e-6, abs=1e-6),
    "volume_m3": Tolerance(rel=1e-6, abs=1e-15),
    "time_s": Tolerance(rel=1e-6, abs=1e-9),
    "xy_m": Tolerance(rel=0.0, abs=1e-6),
    "yaw_rad": Tolerance(rel=0.0, abs=1e-6),
    "array": Tolerance(rel=1e-6, abs=1e-6),
}
#: Float arrays with at most this many elements are kept whole; longer ones by block sums.
WHOLE_ARRAY_MAX = 2048
#: Blocks a long float array is cut into along its first axis (or its clouds, by ``offsets``).
BLOCKS = 64


# --- recording -------------------------------------------------------------------------------


def run_episode_record(strategy: str, seed: int, budget: int, faults: str) -> dict[str, Any]:
    """Run one golden episode on the simulated station and record it (floats exact)."""
    from pinsa.config import load_station, parse_faults
    from pinsa.run import simulate_episode

    config = load_station(None)
    task = dataclasses.replace(config.task, max_presses=budget)
    if faults.endswith(",max_press_failures"):
        faults = faults.removesuffix(",max_press_failures")
        task = dataclasses.replace(task, max_press_failures=3)
    config = config.replace(task=task)
    if faults:
        config = config.replace(faults=parse_faults(faults))
    sim = simulate_episode(config, strategy, seed, "paper")
    ep = sim.episode
    return {
        "outcome": ep.outcome,
        "reason": ep.reason,
        "duration_s": ep.duration_s,
        "heights_m": [s.height_m for s in ep.scans],
        "presses_per_scan": [len(s.presses) for s in ep.scans],
        "presses": [
            [p.xy_m[0], p.xy_m[1], p.yaw_rad, p.source, p.ok] for s in ep.scans for p in s.presses
        ],
        "events": [e.kind for e in ep.events],
        "true_final_height_m": sim.true_final_height_m,
        "volume_end_m3": sim.volume_end_m3,
    }


def collect_arrays(backend: str, presses: int, seed: int) -> tuple[dict[str, np.ndarray], list]:
    """Collect one golden dataset: its arrays by name and the doughs' end reasons."""
    from pinsa.learning.collect import CollectJob, run_collect
    from pinsa.learning.dataset import load_dataset

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "d.h5"
        run_collect(CollectJob(out_path=path, presses=presses, seed=seed, backend=backend))
        ds = load_dataset(path)
        arrays = {name: np.array(a) for name, a in sorted(ds.arrays().items())}
        return arrays, list(ds.dough_end_reason)


def _blocks(name: str, a: np.ndarray, arrays: dict[str, np.ndarray]) -> list[int]:
    """Row boundaries of the blocks of a long array: its clouds where it is the clouds' points."""
    group = name.rsplit("/", 1)[0]
    offsets = arrays.get(f"{group}/offsets")
    if name.endswith("points_m") and offsets is not None and int(offsets[-1]) == len(a):
        return [int(o) for o in offsets]
    edges = np.linspace(0, len(a), min(BLOCKS, len(a)) + 1)
    return sorted({round(e) for e in edges})


def fingerprint(name: str, a: np.ndarray, arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    """What is kept of an array: integers and short float arrays whole, long ones by blocks.

    A block keeps, per column, its sum, a weighted sum (weights 1 + (row mod 7) / 7, so values
    moved between rows show) and its L1 norm (the scale the sums' tolerance is relative to).
    """
    kept: dict[str, Any] = {"shape": list(a.shape), "dtype": str(a.dtype)}
    if a.dtype.kind in "biu" or a.size <= WHOLE_ARRAY_MAX:
        kept["values"] = a.tolist()
        return kept
    rows = a.reshape(len(a), -1).astype(np.float64)
    weights = 1.0 + (np.arange(len(a)) % 7) / 7.0
    edges = _blocks(name, a, arrays)
    blocks = []
    for lo, hi in itertools.pairwise(edges):
        part = rows[lo:hi]
        blocks.append(
            {
                "rows": [lo, hi],
                "sum": part.sum(axis=0).tolist(),
                "wsum": (weights[lo:hi, None] * part).sum(axis=0).tolist(),
                "l1": np.abs(part).sum(axis=0).tolist(),
            }
        )
    kept["blocks"] = blocks
    return kept


def collection_record(backend: str, presses: int, seed: int) -> dict[str, Any]:
    """Collect one golden dataset and record it (fingerprints of its arrays)."""
    arrays, reasons = collect_arrays(backend, presses, seed)
    return {
        "arrays": {name: fingerprint(name, a, arrays) for name, a in arrays.items()},
        "end_reasons": reasons,
    }


def episode_key(strategy: str, seed: int, budget: int, faults: str) -> str:
    return f"{strategy}/{seed}/{budget}/{faults}"


def collection_key(backend: str, presses: int, seed: int) -> str:
    return f"{backend}/{presses}/{seed}"


def this_cpu() -> str:
    """The CPU's model name, as /proc/cpuinfo gives it (where it does)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return "unknown"
    names = [line.split(":", 1)[1].strip() for line in text.splitlines() if "model name" in line]
    return names[0] if names else "unknown"


def record() -> dict[str, Any]:
    return {
        "recorded_on": this_cpu(),
        "episodes": {episode_key(*e): run_episode_record(*e) for e in EPISODES},
        "collections": {collection_key(*c): collection_record(*c) for c in COLLECTIONS},
    }


# --- comparing -------------------------------------------------------------------------------


def _num(x: Any) -> float:
    """A recorded float (older records kept them as repr strings)."""
    return float(x)


def _close(field: str, kind: str, got: Any, want: Any, strict: bool) -> str | None:
    g, w = _num(got), _num(want)
    if strict:
        same = g == w or (math.isnan(g) and math.isnan(w))
        return None if same else f"{field}: {g!r} != {w!r} (strict, bit for bit)"
    tol = TOLERANCE[kind]
    if tol.holds(g, w):
        return None
    return (
        f"{field}: {g!r}, recorded {w!r}: off by {g - w:+.3g} "
        f"(tolerance {tol.abs:g} + {tol.rel:g} x |recorded|)"
    )


def _same(field: str, got: Any, want: Any) -> str | None:
    return None if got == want else f"{field}: {got!r}, recorded {want!r} (a decision, exact)"


def _episode_checks(
    got: dict[str, Any], want: dict[str, Any], strict: bool
) -> Iterator[str | None]:
    """Every comparison of an episode, in the order the episode happened."""
    per_scan = want.get("presses_per_scan")
    heights_got, heights_want = got["heights_m"], want["heights_m"]
    presses_got, presses_want = got["presses"], want["presses"]
    k = 0  # the next press
    for i in range(max(len(heights_got), len(heights_want))):
        if i >= len(heights_got) or i >= len(heights_want):
            yield f"scans: {len(heights_got)}, recorded {len(heights_want)} (a decision, exact)"
            return
        yield _close(f"scan {i} height_m", "height_m", heights_got[i], heights_want[i], strict)
        if per_scan is None:
            continue
        yield _same(f"scan {i} presses", got["presses_per_scan"][i], per_scan[i])
        for _ in range(per_scan[i]):
            g, w = presses_got[k], presses_want[k]
            where = f"scan {i} press {k}"
            yield _close(f"{where} x_m", "xy_m", g[0], w[0], strict)
            yield _close(f"{where} y_m", "xy_m", g[1], w[1], strict)
            yield _close(f"{where} yaw_rad", "yaw_rad", g[2], w[2], strict)
            yield _same(f"{where} source", g[3], w[3])
            yield _same(f"{where} ok", g[4], w[4])
            k += 1
    yield _same("presses", len(presses_got), len(presses_want))
    if per_scan is None:
        for k, (g, w) in enumerate(zip(presses_got, presses_want, strict=True)):
            yield _close(f"press {k} x_m", "xy_m", g[0], w[0], strict)
            yield _close(f"press {k} y_m", "xy_m", g[1], w[1], strict)
            yield _close(f"press {k} yaw_rad", "yaw_rad", g[2], w[2], strict)
            yield _same(f"press {k} source and ok", g[3:], w[3:])
    yield _same("events", got["events"], want["events"])
    yield _same("outcome", got["outcome"], want["outcome"])
    yield _same("reason", got["reason"], want["reason"])
    yield _close("duration_s", "time_s", got["duration_s"], want["duration_s"], strict)
    yield _close(
        "true_final_height_m",
        "height_m",
        got["true_final_height_m"],
        want["true_final_height_m"],
        strict,
    )
    yield _close("volume_end_m3", "volume_m3", got["volume_end_m3"], want["volume_end_m3"], strict)


def compare_episode(got: dict[str, Any], want: dict[str, Any], strict: bool = False) -> str | None:
    """The first way ``got`` diverges from the recorded ``want``, or None where it does not."""
    return next((d for d in _episode_checks(got, want, strict) if d is not None), None)


def _array_checks(name: str, got: dict[str, Any], want: dict[str, Any]) -> Iterator[str | None]:
    yield _same(f"{name} shape", got["shape"], want["shape"])
    yield _same(f"{name} dtype", got["dtype"], want["dtype"])
    if "values" in want:
        g, w = np.asarray(got["values"]), np.asarray(want["values"])
        if w.dtype.kind in "biu":
            bad = np.flatnonzero((g != w).ravel())
            if bad.size:
                i = int(bad[0])
                yield f"{name}[flat {i}]: {g.ravel()[i]}, recorded {w.ravel()[i]} (exact)"
            return
        tol = TOLERANCE["array"]
        bad = np.flatnonzero(~np.isclose(g, w, rtol=tol.rel, atol=tol.abs, equal_nan=True).ravel())
        if bad.size:
            i = int(bad[0])
            gi, wi = g.ravel()[i], w.ravel()[i]
            off = f"off by {gi - wi:+.3g} ({bad.size} off)"
            yield f"{name}[flat {i}]: {gi!r}, recorded {wi!r}: {off}"
        return
    yield _same(
        f"{name} blocks", [b["rows"] for b in got["blocks"]], [b["rows"] for b in want["blocks"]]
    )
    tol = TOLERANCE["array"]
    for gb, wb in zip(got["blocks"], want["blocks"], strict=True):
        lo, hi = wb["rows"]
        scale = np.asarray(wb["l1"])
        for key in ("sum", "wsum"):
            g, w = np.asarray(gb[key]), np.asarray(wb[key])
            off = np.abs(g - w) - (tol.abs + tol.rel * scale)
            if (off > 0).any():
                c = int(np.argmax(off))
                yield (
                    f"{name} rows {lo}:{hi} column {c} {key}: {g[c]!r}, recorded {w[c]!r}: "
                    f"off by {g[c] - w[c]:+.3g} (tolerance {tol.rel:g} x L1 {scale[c]:.3g})"
                )


def compare_collection(got: dict[str, Any], want: dict[str, Any]) -> str | None:
    """The first way a collection's record diverges from the recorded one, or None."""
    checks: list[Callable[[], Iterator[str | None]]] = [
        lambda: iter([_same("end_reasons", got["end_reasons"], want["end_reasons"])]),
        lambda: iter([_same("arrays", sorted(got["arrays"]), sorted(want["arrays"]))]),
    ]
    for name in sorted(want["arrays"]):
        if name in got["arrays"]:
            checks.append(
                lambda name=name: _array_checks(name, got["arrays"][name], want["arrays"][name])
            )
    for check in checks:
        for d in check():
            if d is not None:
                return d
    return None


def compare_arrays_strict(got: dict[str, np.ndarray], want: dict[str, np.ndarray]) -> str | None:
    """Strict mode for collections: every array bit for bit (same machine only)."""
    if sorted(got) != sorted(want):
        return f"arrays: {sorted(got)}, baseline {sorted(want)}"
    for name in sorted(want):
        g, w = got[name], want[name]
        if g.shape != w.shape or g.dtype != w.dtype:
            return f"{name}: {g.dtype}{g.shape}, baseline {w.dtype}{w.shape}"
        bad = np.flatnonzero((g.view(np.uint8) != w.view(np.uint8)).ravel())
        if bad.size:
            i = int(bad[0]) // g.dtype.itemsize
            return f"{name}[flat {i}]: {g.ravel()[i]!r}, baseline {w.ravel()[i]!r} (strict)"
    return None


def strict_baseline() -> Path | None:
    """The strict baseline folder named by ``PINSA_GOLDEN_STRICT``, or None (portable mode)."""
    value = os.environ.get(STRICT_ENV, "")
    return Path(value) if value else None


def write_strict_baseline(folder: Path) -> None:
    """Record every golden run on this machine into ``folder``, whole, for strict mode."""
    folder.mkdir(parents=True, exist_ok=True)
    episodes = {episode_key(*e): run_episode_record(*e) for e in EPISODES}
    (folder / "episodes.json").write_text(json.dumps(episodes, indent=1, sort_keys=True) + "\n")
    for spec in COLLECTIONS:
        arrays, reasons = collect_arrays(*spec)
        key = collection_key(*spec).replace("/", "_")
        np.savez(folder / f"{key}.npz", **{n.replace("/", "__"): a for n, a in arrays.items()})
        (folder / f"{key}.json").write_text(json.dumps(reasons) + "\n")


def load_strict_collection(folder: Path, spec: tuple[str, int, int]) -> tuple[dict, list]:
    key = collection_key(*spec).replace("/", "_")
    with np.load(folder / f"{key}.npz") as z:
        arrays = {n.replace("__", "/"): z[n] for n in z.files}
    return arrays, json.loads((folder / f"{key}.json").read_text())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--strict-baseline",
        type=Path,
        metavar="DIR",
        help=f"record a bit-for-bit baseline of this machine in DIR (for {STRICT_ENV}=DIR)",
    )
    parser.add_argument(
        "--only",
        nargs="+",
        metavar="KEY",
        help="re-record only these entries (e.g. twin-search/0/8/), keeping the others",
    )
    args = parser.parse_args(argv)
    if args.strict_baseline is not None:
        write_strict_baseline(args.strict_baseline)
        print(
            f"wrote {args.strict_baseline}; now {STRICT_ENV}={args.strict_baseline}",
            file=sys.stderr,
        )
        return 0
    if args.only:
        doc = json.loads(GOLDEN.read_text())
        episodes = {episode_key(*e): e for e in EPISODES}
        collections = {collection_key(*c): c for c in COLLECTIONS}
        for key in args.only:
            if key in episodes:
                doc["episodes"][key] = run_episode_record(*episodes[key])
            elif key in collections:
                doc["collections"][key] = collection_record(*collections[key])
            else:
                parser.error(f"{key}: no such entry; known: {', '.join([*episodes, *collections])}")
        doc["recorded_on"] = f"{doc.get('recorded_on', '')}; {', '.join(args.only)}: {this_cpu()}"
    else:
        doc = record()
    GOLDEN.parent.mkdir(exist_ok=True)
    GOLDEN.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    print(f"wrote {GOLDEN}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
